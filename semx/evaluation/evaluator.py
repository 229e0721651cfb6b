"""Evaluation: phase checkpoints and baselines on one scene set, with the same start poses.

Every row of the tables comes from the same protocol (:class:`EvalPlan`): the same scene ids,
the same number of episodes per scene, the same episode length and the same start pose for a
given (scene, episode), drawn from ``derive(eval.seed, "eval", scene_id, episode)``. So a phase
and a baseline are compared on identical episodes.

* The agent acts deterministically: the actor's output without noise, whose argmax the env
  executes (:func:`load_phase_agent` loads ``checkpoints/phase-<k>.pt``).
* While phase ``k`` is evaluated the env carries phase ``k``'s reward weights (so the VLM is only
  asked where the semantic layer is on); baselines run with the last phase's weights.
* With ``eval.detections = every_step`` (the default) the evaluator runs its own instance of the
  spec's detector on every new frame (not on a query's or a blocked move's repeated one), whatever
  the env detected for its reward, so TDO/TCS measure what came into view alike for every row,
  phase 1 and baselines included, under any spec.

:func:`evaluate` plans the rows and runs their episodes (here, or on worker processes:
:mod:`semx.evaluation.parallel`), each with :func:`~semx.evaluation.episodes.run_episode`; it
returns an :class:`EvalResult`; :func:`~semx.evaluation.outputs.write_outputs` writes the
tables, the per-episode records and the trajectory figure into ``<run>/eval/``.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Container, Mapping, Sequence

from semx.composition import run_detects_always
from semx.env import make_env, unwrap_env
from semx.errors import CheckpointError, RunError, SemxError
from semx.evaluation.videos import VideoRequest, stem_for
from semx.evaluation.episodes import (MAP_CELL_M, AgentPolicy, EvalPlan, EvalProgress, PolicyFn,
                                      ProgressFn, agent_policy, measuring_detector, build_baseline, load_phase_agent, record_context,
                                      run_episode, scene_map, to_env_action)
from semx.evaluation.metrics import EpisodeRecord
from semx.evaluation.outputs import (COVERAGE_FIGURE_FILE, EVAL_DIR, FIGURE_FILE, PROTOCOL_FILE, RECORDS_FILE,
                                     EvalResult, check_figure_scenes, merge_previous, run_phases_present,
                                     write_outputs)
from semx.evaluation.tables import Table
from semx.protocols import TopDownMap
from semx.spec import RunSpec

if TYPE_CHECKING:
    from semx.evaluation.parallel import PolicyJob

__all__ = ["COVERAGE_FIGURE_FILE", "EVAL_DIR", "FIGURE_FILE", "MAP_CELL_M", "PROTOCOL_FILE", "RECORDS_FILE",
           "AgentPolicy", "EvalPlan", "EvalProgress", "EvalResult", "PolicyFn", "ProgressFn", "build_baseline",
           "check_figure_scenes",
           "evaluate", "load_phase_agent", "merge_previous", "parse_phases", "plan_from", "policy_jobs",
           "quick_summary", "record_context", "run_episode", "run_phases_present", "scene_map", "summary_tables",
           "to_env_action", "write_outputs"]


# ---------------------------------------------------------------------------------------------
# Policies
# ---------------------------------------------------------------------------------------------


def parse_phases(text: str, n_phases: int) -> list[int]:
    """``all`` or ``1,3`` → 1-based phase numbers, checked against the curriculum."""
    text = (text or "all").strip().lower()
    if text == "all":
        return list(range(1, n_phases + 1))
    out = []
    for part in text.split(","):
        part = part.strip()
        if not part.isdigit() or not 1 <= int(part) <= n_phases:
            raise SemxError(f"--phases: {part!r} is not a phase number 1..{n_phases} (or 'all')")
        out.append(int(part))
    return sorted(set(out))


def plan_from(spec: RunSpec, env: Any, scenes: str | Sequence[str] | None = None, episodes: int | None = None,
              steps: int | None = None, seed: int | None = None) -> EvalPlan:
    """The protocol from the spec's ``eval`` section and any command-line overrides."""
    e = spec.eval
    ids = unwrap_env(env).scene.resolve(scenes if scenes is not None else e.scenes)
    if not ids:
        raise SemxError(f"--scenes {scenes!r}: names no scene")
    n = episodes if episodes is not None else e.episodes
    if n < 1:
        raise SemxError(f"--episodes: must be ≥ 1, not {n}")
    max_steps = steps if steps is not None else (e.max_steps or spec.env.max_steps)
    if max_steps < 1:
        raise SemxError(f"--steps: must be ≥ 1, not {max_steps}")
    return EvalPlan(list(ids), int(n), int(max_steps), int(seed if seed is not None else e.seed),
                    float(e.visibility_m), e.detections)


def evaluate(
    spec: RunSpec,
    *,
    run_dir: str | Path | None = None,
    phases: Sequence[int] = (),
    baselines: Sequence[Any] = (),
    scenes: str | Sequence[str] | None = None,
    episodes: int | None = None,
    steps: int | None = None,
    seed: int | None = None,
    progress: ProgressFn | None = None,
    env: Any = None,
    figure_scenes: Sequence[str] | None = None,
    workers: int | str | None = None,
    video: VideoRequest | None = None,
    known: EvalResult | None = None,
) -> EvalResult:
    """Evaluate phase checkpoints (1-based numbers, needs ``run_dir``) and baselines
    (:class:`~semx.spec.BaselineSpec` entries, or plugin names with default params).

    ``known``: episodes already run under this protocol (:mod:`semx.evaluation.ahead` runs some
    while the run trains). Those of the same plan are not run again: their records (and scene
    maps) join the new ones in the in-process order. A ``known`` of another plan is ignored.

    ``figure_scenes`` is only checked here (each must be among the evaluated scenes), so that a
    typo fails before any episode runs. ``workers`` (default the spec's ``eval.workers``): 0 runs
    the episodes in this process, ``N`` on N worker processes, ``auto`` picks
    (:func:`semx.evaluation.parallel.resolve_eval_workers`); the records are the same. With an
    ``env`` given, the episodes run in this process on it. ``video``: :mod:`semx.evaluation.videos`.
    """
    from semx.baselines import check_baselines
    from semx.evaluation.parallel import parse_workers
    from semx.scenes import rendering
    from semx.spec import BaselineSpec
    from semx.training.run_training import renderer_pin

    baselines = [b if isinstance(b, BaselineSpec) else BaselineSpec(name=str(b)) for b in baselines]
    check_baselines(baselines)
    if phases and run_dir is None:
        raise RunError("evaluating the agent needs a run folder with phase checkpoints")
    wanted = parse_workers(workers if workers is not None else spec.eval.workers)
    # the run's renderer (its metadata.json), for this process and every eval worker
    with rendering.pinned(*(renderer_pin(spec, run_dir) if env is None else (None, ""))):
        own_env = env is None
        env = env if env is not None else make_env(spec, run_dir, detect_always=run_detects_always(spec))
        threads = _torch_threads(spec.agent.torch_threads or 1) if phases else None
        try:
            plan = plan_from(spec, env, scenes, episodes, steps, seed)
            check_figure_scenes(figure_scenes, plan)
            # load every checkpoint first: a bad one fails before any episode runs
            agents = {k: load_phase_agent(run_dir, k, env, spec) for k in phases} if phases and run_dir is not None else {}
            labels = policy_jobs(spec, phases, baselines)
            return _run_plan(spec, run_dir, env, plan, labels, agents, wanted if own_env else 0, progress, video,
                             known)
        finally:
            if threads is not None:
                _torch_threads(threads)
            if own_env:
                env.close()


def _run_plan(spec: RunSpec, run_dir: str | Path | None, env: Any, plan: EvalPlan, labels: list[PolicyJob],
              agents: Mapping[int, Any], wanted: int | str, progress: ProgressFn | None, video: VideoRequest | None,
              known: EvalResult | None) -> EvalResult:
    """``labels``' episodes on ``plan`` but those ``known`` holds: on worker processes (``wanted``,
    as ``--workers``; 0 here on ``env``), joined with the known ones in the in-process order."""
    have = known_episodes(known, plan, [job.label for job in labels])
    n = _workers_for(wanted, len(labels), plan, len(have))
    if n > 0:
        from semx.evaluation.parallel import run_parallel

        records, maps = run_parallel(spec, run_dir, labels, plan, n, progress, video=video, skip=have)
    else:
        records, maps = _run_here(spec, env, plan, _policies(spec, env, labels, agents), progress, video, skip=have)
    if have and known is not None:
        return _joined(plan, labels, records, maps, have, known.maps)
    return EvalResult(plan, records, maps)


def _workers_for(wanted: int | str, labels: int, plan: EvalPlan, known: int = 0) -> int:
    from semx.evaluation.parallel import resolve_eval_workers

    episodes = labels * len(plan.scenes) * plan.episodes - known
    return resolve_eval_workers(wanted, episodes, episodes * plan.max_steps)


def known_episodes(known: EvalResult | None, plan: EvalPlan, labels: Sequence[str]
                   ) -> dict[tuple[str, str, int], EpisodeRecord]:
    """``known``'s records of the rows ``labels`` on ``plan``'s episodes, by ``(label, scene,
    episode)``; none when ``known`` ran another plan."""
    if known is None or known.plan != plan:
        return {}
    wanted = set(labels)
    planned = set(plan.scenes)
    return {(r.label, r.scene_id, r.episode): r for r in known.records
            if r.label in wanted and r.scene_id in planned and r.episode < plan.episodes}


def _joined(plan: EvalPlan, labels: Sequence[PolicyJob], records: list[EpisodeRecord], maps: dict[str, TopDownMap],
            have: Mapping[tuple[str, str, int], EpisodeRecord], known_maps: Mapping[str, TopDownMap]) -> EvalResult:
    """The new and the known records in the in-process order (policy, scene, episode), and a map per scene."""
    ran = {(r.label, r.scene_id, r.episode): r for r in records}
    keys = [(job.label, s, e) for job in labels for s in plan.scenes for e in range(plan.episodes)]
    joined = [ran[k] if k in ran else have[k] for k in keys]
    scene_maps = {s: maps[s] if s in maps else known_maps[s] for s in plan.scenes if s in maps or s in known_maps}
    return EvalResult(plan, joined, scene_maps, reused=len(joined) - len(records))


def _run_here(spec: RunSpec, env: Any, plan: EvalPlan, jobs: list[tuple[str, int | None, Any, Mapping[str, float]]],
              progress: ProgressFn | None, video: VideoRequest | None = None,
              skip: Container[tuple[str, str, int]] = ()) -> tuple[list[EpisodeRecord], dict[str, TopDownMap]]:
    """The episodes in this process, on ``env``, with the measuring detector if the plan asks for it."""
    base = unwrap_env(env)
    forced = getattr(base, "force_segmentation", None)
    measure = measuring_detector(env, spec, plan)
    try:
        return _run_jobs(env, jobs, plan, measure, progress, record_context(spec), video, skip)
    finally:
        if measure is not None and forced is not None:
            base.force_segmentation = forced


def policy_jobs(spec: RunSpec, phases: Sequence[int], baselines: Sequence[Any]) -> list[PolicyJob]:
    """What is evaluated, in order: a :class:`~semx.evaluation.parallel.PolicyJob` (label, phase or
    baseline, reward weights) per phase (two with ``eval.acting: both``: greedy, then sampled,
    labelled ``Phase k (name, sampled)``), then per baseline."""
    from semx.evaluation.parallel import PolicyJob

    acting = spec.eval.acting
    modes = [False, True] if acting == "both" else [acting == "sampled"]
    out = [PolicyJob(f"Phase {k} ({spec.curriculum[k - 1].name}{', sampled' if sampled else ''})", k, None,
                     dict(spec.curriculum[k - 1].weights), sampled=sampled)
           for k in phases for sampled in modes]
    return out + [PolicyJob(b.row, None, b.name, dict(spec.curriculum[-1].weights), dict(b.params)) for b in baselines]


def _policies(spec: RunSpec, env: Any, labels: Sequence[PolicyJob], agents: Mapping[int, Any]
              ) -> list[tuple[str, int | None, Any, Mapping[str, float]]]:
    """The in-process policies of ``labels``: (label, phase or None, policy, reward weights) each."""
    jobs: list[tuple[str, int | None, Any, Mapping[str, float]]] = []
    for job in labels:
        if job.phase is not None:
            policy: Any = agent_policy(agents[job.phase], job.phase, spec, sampled=job.sampled)
        else:
            policy = build_baseline(spec, env, job)
        jobs.append((job.label, job.phase, policy, job.weights))
    return jobs


def _run_jobs(env: Any, jobs: list[tuple[str, int | None, Any, Mapping[str, float]]], plan: EvalPlan, measure: Any,
              progress: ProgressFn | None, context: Mapping[str, Any], video: VideoRequest | None = None,
              skip: Container[tuple[str, str, int]] = ()) -> tuple[list[EpisodeRecord], dict[str, TopDownMap]]:
    """Every job's episodes on every planned scene but those in ``skip``, reporting progress; the
    records and one top-down map per scene that ran an episode."""
    total = sum((label, s, e) not in skip for label, *_ in jobs for s in plan.scenes for e in range(plan.episodes))
    records: list[EpisodeRecord] = []
    maps: dict[str, TopDownMap] = {}
    done = 0
    for label, phase, policy, weights in jobs:
        unwrap_env(env).set_phase(dict(weights), scenes=plan.scenes, max_steps=plan.max_steps)
        for si, scene_id in enumerate(plan.scenes):
            for ep in range(plan.episodes):
                if (label, scene_id, ep) in skip:
                    continue
                tick = None
                if progress is not None:
                    def tick(step: int, _l: str = label, _s: str = scene_id, _si: int = si, _e: int = ep,
                             _d: int = done) -> None:
                        progress(EvalProgress(_l, _s, _si, len(plan.scenes), _e, plan.episodes, step,
                                              plan.max_steps, _d, total))
                    tick(0)
                stem = stem_for(video, label, si, scene_id, ep, plan.episodes)
                vtick = None
                if progress is not None and stem is not None:
                    def vtick(frames: int, of: int, _l: str = label, _s: str = scene_id, _si: int = si,
                              _e: int = ep, _d: int = done) -> None:
                        progress(EvalProgress(_l, _s, _si, len(plan.scenes), _e, plan.episodes, plan.max_steps,
                                              plan.max_steps, _d, total, video=(frames, of)))
                rec, top = run_episode(env, policy, plan, scene_id, ep, label, phase=phase, measure=measure,
                                       progress=tick, video=stem, video_fps=video.fps if video else 5.0,
                                       video_progress=vtick, **context)
                records.append(rec)
                maps.setdefault(scene_id, top)
                done += 1
    if progress is not None and jobs:
        last = jobs[-1][0]
        progress(EvalProgress(last, plan.scenes[-1], len(plan.scenes) - 1, len(plan.scenes),
                              plan.episodes - 1, plan.episodes, plan.max_steps, plan.max_steps, total, total))
    return records, maps


def _torch_threads(n: int) -> int:
    """Set torch's intra-op threads, returning the previous count. Acting on one observation at a
    time is fastest on one thread; more only contend (``agent.torch_threads`` overrides)."""
    import torch

    previous = torch.get_num_threads()
    torch.set_num_threads(int(n))
    return previous



def quick_summary(run_dir: str | Path, *, progress: ProgressFn | None = None, episodes: int | None = 1,
                  steps: int | None = None, baselines: Sequence[Any] | None = None,
                  workers: int | str | None = None) -> Table:
    """The Table-1 part of :func:`summary_tables` (the same arguments)."""
    return summary_tables(run_dir, progress=progress, episodes=episodes, steps=steps, baselines=baselines,
                          workers=workers)[0]


def summary_tables(run_dir: str | Path, *, progress: ProgressFn | None = None, episodes: int | None = 1,
                   steps: int | None = None, baselines: Sequence[Any] | None = None,
                   workers: int | str | None = None, known: EvalResult | None = None) -> list[Table]:
    """Evaluate every phase checkpoint of a run and the ``baselines`` (default the spec's
    ``eval.baselines``) on its spec's ``eval`` scenes from the same start poses, write the
    outputs into ``<run>/eval/``, and return the Table-1 layout's paper columns and a few more,
    then (with a baseline) each phase minus each baseline on coverage and instances, paired by
    start pose, so a user sees at once whether training helped.

    This is a *quick protocol*: one start pose per scene by default, so the summary that ends
    ``semx train`` costs about as much as the quickstart's training, and the tables say so;
    ``episodes=None`` takes ``eval.episodes``, and ``semx eval RUN`` runs the full protocol.
    ``workers`` as for :func:`evaluate` (default the spec's ``eval.workers``, ``auto``: the
    quickstart's 160 episodes run on one worker per core). ``known``: episodes run already, as
    :func:`evaluate` takes them (:class:`~semx.evaluation.ahead.EvalAhead` runs them while the run
    trains); the tables say how many."""
    from semx.spec import load_spec

    run_dir = Path(run_dir)
    spec_path = run_dir / "spec.yaml"
    if not spec_path.is_file():
        raise RunError(f"{run_dir}: not a run folder (no spec.yaml)")
    spec = load_spec(spec_path)
    phases = run_phases_present(run_dir)
    if not phases:
        raise CheckpointError(f"{run_dir}: no phase checkpoints to evaluate (checkpoints/phase-<k>.pt)")
    t0 = time.perf_counter()
    result = evaluate(spec, run_dir=run_dir, phases=phases,
                      baselines=spec.eval.baselines if baselines is None else baselines, progress=progress,
                      episodes=episodes, steps=steps, workers=workers, known=known)
    out = write_outputs(run_dir / EVAL_DIR, result, merge=False)
    t1: Table = out["tables"][0]
    p = result.plan
    quick = p.episodes < spec.eval.episodes
    protocol = (f"Quick protocol: {len(p.scenes)} scenes × {p.episodes} start pose(s) × {p.max_steps} steps "
                f"(`semx eval {run_dir}` runs the full one, {spec.eval.episodes} poses per scene)" if quick else
                f"{len(p.scenes)} scenes × {p.episodes} start pose(s) × {p.max_steps} steps")
    while_training = f" ({result.reused} of its {len(result.records)} episodes while training)" if result.reused else ""
    t1.note = (t1.note + f" {protocol}, evaluated in {time.perf_counter() - t0:.0f} s{while_training}; all "
               f"tables in {run_dir / EVAL_DIR}.")
    tables = [t1.subset(SUMMARY_COLUMNS, title="Evaluation summary (Table 1 layout)"
                        + (", quick protocol" if quick else ""))]
    paired = next((t for t in out["tables"] if t.name == "paired"), None)
    if paired is not None:
        tables.append(summary_paired(paired, p.episodes * len(p.scenes)))
    return tables


def summary_paired(paired: Table, poses: int) -> Table:
    """The closing summary's paired table: each phase minus each baseline on coverage and
    instances, the interval over the ``poses`` start poses and P(better)."""
    from semx.evaluation.measures import MEASURES

    headers = {MEASURES[k].header for k in SUMMARY_PAIRED_MEASURES}
    compact = paired.subset(SUMMARY_PAIRED_COLUMNS, title="Each phase minus each baseline, same start poses")
    compact.rows = [r for r in paired.rows if r["measure"] in headers]
    compact.note = ("Δ: the phase's value minus the baseline's; ± is the 95 % interval over the "
                    f"{poses} start poses (one training seed). P(better): the chance the "
                    "phase beats the baseline on a start pose. The full table: eval/paired.md.")
    return compact


SUMMARY_COLUMNS = ("label", "max_pl", "tdo_total", "tcs_total", "mc", "coverage", "unique_instances", "collisions",
                   "vlm_queries")
SUMMARY_PAIRED_COLUMNS = ("label", "baseline", "measure", "over_episodes", "better")
SUMMARY_PAIRED_MEASURES = ("coverage", "unique_instances")
