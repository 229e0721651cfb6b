"""Evaluation: phase checkpoints and baselines on one scene set, with the same start poses.

Every row of the tables comes from the same protocol (:class:`EvalPlan`): the same scene ids,
the same number of episodes per scene, the same episode length and the same start pose for a
given (scene, episode), drawn from ``derive(eval.seed, "eval", scene_id, episode)``. So a phase
and a baseline are compared on identical episodes.

* The agent acts deterministically: the actor's output without noise, whose argmax the env
  executes (:func:`load_phase_agent` loads ``checkpoints/phase-<k>.pt``).
* While phase ``k`` is evaluated the env carries phase ``k``'s reward weights (so the VLM is only
  asked where the semantic layer is on); baselines run with the last phase's weights.
* With ``eval.detections = every_step`` (the default) the evaluator runs the spec's detector on
  every frame the env did not already detect on, so TDO/TCS measure what came into view for
  every row, phase 1 and baselines included.

:func:`evaluate` returns an :class:`EvalResult`; :func:`write_outputs` writes the tables, the
per-episode records and the trajectory figure into ``<run>/eval/``.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Mapping, Sequence

import numpy as np

from semx.env import make_env
from semx.errors import CheckpointError, RunError, SemxError, did_you_mean
from semx.evaluation.metrics import EpisodeMeter, EpisodeRecord
from semx.protocols import Action, PluginContext, TopDownMap
from semx.seeding import derive
from semx.spec import RunSpec
from semx.evaluation.tables import Table, evaluation_tables, labels_in_order, read_records, write_records, write_tables

if TYPE_CHECKING:
    from semx.evaluation.parallel import PolicyJob

EVAL_DIR = "eval"
RECORDS_FILE = "episodes.jsonl"
PROTOCOL_FILE = "protocol.json"
COVERAGE_FIGURE_FILE = "coverage.png"
FIGURE_FILE = "trajectories.png"


@dataclass(frozen=True)
class EvalPlan:
    """The protocol every row shares."""

    scenes: list[str]
    episodes: int
    max_steps: int
    seed: int
    visibility_m: float
    detections: str = "every_step"

    def episode_seed(self, scene_id: str, episode: int) -> int:
        return derive(self.seed, "eval", scene_id, episode)

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class EvalProgress:
    """What the progress callback is told, once per step and at each episode's start."""

    label: str
    scene_id: str
    scene_index: int
    scenes: int
    episode: int
    episodes: int
    step: int
    max_steps: int
    done: int  # episodes finished so far, over every label
    total: int  # episodes to run, over every label


ProgressFn = Callable[[EvalProgress], None]
PolicyFn = Callable[[Any, Any], Any]


@dataclass
class EvalResult:
    plan: EvalPlan
    records: list[EpisodeRecord]
    maps: dict[str, TopDownMap] = field(default_factory=dict)

    def tables(self) -> list[Table]:
        """Table 1, Table 2 and, when there is a phase and a baseline, the paired comparison."""
        return evaluation_tables(self.records)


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


def load_phase_agent(run_dir: str | Path, phase: int, env: Any, spec: RunSpec) -> Any:
    """The DDPG agent of ``<run>/checkpoints/phase-<phase>.pt``, checked against the env."""
    from semx.training import checkpoints as ckpt
    from semx.agent.ddpg import DDPG

    found = ckpt.phase_checkpoints(Path(run_dir) / "checkpoints")
    if phase not in found:
        have = ", ".join(str(k) for k in sorted(found)) or "none"
        raise CheckpointError(
            f"{run_dir}: no checkpoint for phase {phase} (phase checkpoints present: {have}); "
            "train the run to that phase's end first"
        )
    path = found[phase]
    data = ckpt.load(path)
    ckpt.check_fits(data, env.observation_space.shape, env.action_space.shape, source=str(path))
    agent = DDPG.from_spaces(env.observation_space, env.action_space, spec.agent, device="cpu")
    try:
        agent.load_state_dict(data["agent"], networks_only=True)
    except (KeyError, RuntimeError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise CheckpointError(
            f"{path}: network shapes do not fit the spec's agent (agent.actor_hidden / "
            f"critic_hidden changed?): {first}"
        ) from None
    agent.actor.eval()
    return agent


class AgentPolicy:
    """The actor without noise. The env takes the continuous vector's argmax."""

    def __init__(self, agent: Any, name: str):
        self.agent = agent
        self.name = name

    def reset(self, seed: int) -> None:
        pass

    def __call__(self, obs: Any, env: Any) -> Any:
        return self.agent.act(obs, noise=None)


def to_env_action(env: Any, action: Any) -> Any:
    """An :class:`Action` (or int) in the env's own action format; vectors pass unchanged."""
    if isinstance(action, (Action, int, np.integer)):
        a = int(action)
        if type(env.action_space).__name__ == "Box":
            vec = np.full(env.action_space.shape, -1.0, dtype=np.float32)
            vec[a] = 1.0
            return vec
        return a
    return action


# ---------------------------------------------------------------------------------------------
# The loop
# ---------------------------------------------------------------------------------------------


class _MeasureDetector:
    """The spec's detector, run on frames where the env ran none (``eval.detections``)."""

    def __init__(self, env: Any, spec: RunSpec):
        ctx = PluginContext(seed=derive(spec.seed, "eval-detector"), camera=getattr(env, "camera", None))
        self.detector = env.registry.create("detector", spec.detector.plugin, spec.detector.params, ctx,
                                            path="detector.params")
        self.detector.set_vocabulary(env.scene.object_classes())

    def reset(self, seed: int) -> None:
        self.detector.reset(seed)

    def detect(self, frame: Any) -> list[Any]:
        return list(self.detector.detect(frame))


#: cell size of the top-down map used for coverage and the figure, when the scene offers a choice
MAP_CELL_M = 0.1


def scene_map(scene: Any) -> TopDownMap:
    """The loaded scene's top-down map at :data:`MAP_CELL_M` where the plugin takes a cell size
    (the built-in scenes do), else at the plugin's own resolution."""
    top: TopDownMap
    try:
        top = scene.top_down(cell_size=MAP_CELL_M)
    except TypeError:
        top = scene.top_down()
    return top


def run_episode(
    env: Any,
    policy: PolicyFn,
    plan: EvalPlan,
    scene_id: str,
    episode: int,
    label: str,
    *,
    phase: int | None = None,
    measure: _MeasureDetector | None = None,
    progress: Callable[[int], None] | None = None,
    training_seed: int | None = None,
    levels: tuple[float, float] = (-0.3, 0.3),
) -> tuple[EpisodeRecord, TopDownMap]:
    """One episode of ``policy`` from the plan's start pose for (scene, episode). An agent row
    carries its run's ``training_seed``; ``levels`` are the thresholds that discretise a query's
    VLM score (the semantic layer's)."""
    seed = plan.episode_seed(scene_id, episode)
    obs, _ = env.reset(seed=seed, options={"scene_id": scene_id})
    top = scene_map(env.scene)
    reset = getattr(policy, "reset", None)
    if callable(reset):
        reset(seed)
    if measure is not None:
        measure.reset(derive(seed, "eval-detector"))
    meter = EpisodeMeter(label, scene_id, episode, seed, top, plan.visibility_m, phase=phase,
                         training_seed=training_seed if phase is not None else None, levels=levels)
    first = env.last_frame
    meter.start(first)
    for t in range(plan.max_steps):
        action = policy(obs, env)
        obs, _, terminated, truncated, info = env.step(to_env_action(env, action))
        if measure is not None and "detections" not in info:
            info = dict(info)
            # a query or a blocked move shows the very frame of the step before: measuring it
            # again would credit a policy for standing still and asking
            unchanged = info.get("collided") or info.get("action") == int(Action.QUERY)
            info["detections"] = [] if unchanged else measure.detect(env.last_frame)
        meter.step(env.last_frame, info)
        if progress is not None:
            progress(t + 1)
        if terminated or truncated:
            break
    return meter.finish(), top


def record_context(spec: RunSpec) -> dict[str, Any]:
    """What each record takes from the spec: the training seed and the semantic layer's
    thresholds (``run_episode``'s ``training_seed`` and ``levels``)."""
    low, high = -0.3, 0.3
    for layer in spec.reward.layers:
        if layer.plugin_name == "semantic":
            low, high = float(layer.params.get("low", low)), float(layer.params.get("high", high))
    return {"training_seed": int(spec.seed), "levels": (low, high)}


def plan_from(spec: RunSpec, env: Any, scenes: str | Sequence[str] | None = None, episodes: int | None = None,
              steps: int | None = None, seed: int | None = None) -> EvalPlan:
    """The protocol from the spec's ``eval`` section and any command-line overrides."""
    e = spec.eval
    ids = env.scene.resolve(scenes if scenes is not None else e.scenes)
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
) -> EvalResult:
    """Evaluate phase checkpoints (1-based numbers, needs ``run_dir``) and baselines
    (:class:`~semx.spec.BaselineSpec` entries, or plugin names with default params).

    ``figure_scenes`` is only checked here (each must be among the evaluated scenes), so that a
    typo fails before any episode runs. ``workers`` (default the spec's ``eval.workers``): 0 runs
    the episodes in this process, ``N`` on N worker processes, ``auto`` picks
    (:func:`semx.evaluation.parallel.resolve_eval_workers`); the records are the same. With an
    ``env`` given, the episodes run in this process on it.
    """
    from semx.evaluation.parallel import parse_workers
    from semx.scenes import rendering
    from semx.training.session import renderer_pin

    from semx.baselines import check_baselines
    from semx.spec import BaselineSpec

    baselines = [b if isinstance(b, BaselineSpec) else BaselineSpec(name=str(b)) for b in baselines]
    check_baselines(baselines)
    if phases and run_dir is None:
        raise RunError("evaluating the agent needs a run folder with phase checkpoints")
    wanted = parse_workers(workers if workers is not None else spec.eval.workers)
    # the run's renderer (its metadata.json), for this process and every eval worker
    with rendering.pinned(*(renderer_pin(spec, run_dir) if env is None else (None, ""))):
        own_env = env is None
        env = env if env is not None else make_env(spec, run_dir)
        threads = _torch_threads(spec.agent.torch_threads or 1) if phases else None
        try:
            plan = plan_from(spec, env, scenes, episodes, steps, seed)
            check_figure_scenes(figure_scenes, plan)
            # load every checkpoint first: a bad one fails before any episode runs
            agents = {k: load_phase_agent(run_dir, k, env, spec) for k in phases} if phases and run_dir is not None else {}
            labels = policy_jobs(spec, phases, baselines)
            n = _workers_for(wanted, len(labels), plan) if own_env else 0
            if n > 0:
                from semx.evaluation.parallel import run_parallel

                records, maps = run_parallel(spec, run_dir, labels, plan, n, progress)
            else:
                records, maps = _run_here(spec, env, plan, _policies(spec, env, labels, agents), progress)
            return EvalResult(plan, records, maps)
        finally:
            if threads is not None:
                _torch_threads(threads)
            if own_env:
                env.close()


def _workers_for(wanted: int | str, labels: int, plan: EvalPlan) -> int:
    from semx.evaluation.parallel import resolve_eval_workers

    episodes = labels * len(plan.scenes) * plan.episodes
    return resolve_eval_workers(wanted, episodes, episodes * plan.max_steps)


def _run_here(spec: RunSpec, env: Any, plan: EvalPlan, jobs: list[tuple[str, int | None, Any, Mapping[str, float]]],
              progress: ProgressFn | None) -> tuple[list[EpisodeRecord], dict[str, TopDownMap]]:
    """The episodes in this process, on ``env``, with the measuring detector if the plan asks for it."""
    measure = _MeasureDetector(env, spec) if plan.detections == "every_step" else None
    forced = getattr(env, "force_segmentation", None)
    if measure is not None and forced is not None:
        env.force_segmentation = True  # the measuring detector reads every frame
    try:
        return _run_jobs(env, jobs, plan, measure, progress, record_context(spec))
    finally:
        if measure is not None and forced is not None:
            env.force_segmentation = forced


def policy_jobs(spec: RunSpec, phases: Sequence[int], baselines: Sequence[Any]) -> list[PolicyJob]:
    """What is evaluated, in order: a :class:`~semx.evaluation.parallel.PolicyJob` (label, phase or
    baseline, reward weights) per phase, then per baseline."""
    from semx.evaluation.parallel import PolicyJob

    out = [PolicyJob(f"Phase {k} ({spec.curriculum[k - 1].name})", k, None, dict(spec.curriculum[k - 1].weights))
           for k in phases]
    return out + [PolicyJob(b.row, None, b.name, dict(spec.curriculum[-1].weights), dict(b.params)) for b in baselines]


def build_baseline(spec: RunSpec, env: Any, job: PolicyJob) -> Any:
    """The baseline of ``job``, built with the env's camera and motion and the coverage radius."""
    from semx.baselines import baseline_context, make_baseline

    ctx = baseline_context(getattr(env, "camera", None), step_size_m=spec.env.step_size_m,
                           rotation_deg=spec.env.rotation_deg, visibility_m=spec.eval.visibility_m,
                           max_steps=spec.eval.max_steps or spec.env.max_steps)
    return make_baseline(str(job.baseline), job.params, ctx, label=job.label, source="--policy", path=job.label)


def _policies(spec: RunSpec, env: Any, labels: Sequence[PolicyJob], agents: Mapping[int, Any]
              ) -> list[tuple[str, int | None, Any, Mapping[str, float]]]:
    """The in-process policies of ``labels``: (label, phase or None, policy, reward weights) each."""
    jobs: list[tuple[str, int | None, Any, Mapping[str, float]]] = []
    for job in labels:
        if job.phase is not None:
            policy: Any = AgentPolicy(agents[job.phase], f"phase-{job.phase}")
        else:
            policy = build_baseline(spec, env, job)
        jobs.append((job.label, job.phase, policy, job.weights))
    return jobs


def _run_jobs(env: Any, jobs: list[tuple[str, int | None, Any, Mapping[str, float]]], plan: EvalPlan, measure: Any,
              progress: ProgressFn | None, context: Mapping[str, Any]) -> tuple[list[EpisodeRecord], dict[str, TopDownMap]]:
    """Every job's episodes on every planned scene, reporting progress; the records and one top-down map per scene."""
    total = len(jobs) * len(plan.scenes) * plan.episodes
    records: list[EpisodeRecord] = []
    maps: dict[str, TopDownMap] = {}
    done = 0
    for label, phase, policy, weights in jobs:
        env.set_phase(dict(weights), scenes=plan.scenes, max_steps=plan.max_steps)
        for si, scene_id in enumerate(plan.scenes):
            for ep in range(plan.episodes):
                tick = None
                if progress is not None:
                    def tick(step: int, _l: str = label, _s: str = scene_id, _si: int = si, _e: int = ep,
                             _d: int = done) -> None:
                        progress(EvalProgress(_l, _s, _si, len(plan.scenes), _e, plan.episodes, step,
                                              plan.max_steps, _d, total))
                    tick(0)
                rec, top = run_episode(env, policy, plan, scene_id, ep, label, phase=phase,
                                       measure=measure, progress=tick, **context)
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


# ---------------------------------------------------------------------------------------------
# Outputs
# ---------------------------------------------------------------------------------------------


def check_figure_scenes(figure_scenes: Sequence[str] | None, plan: EvalPlan) -> None:
    for s in figure_scenes or ():
        if s not in plan.scenes:
            shown = ", ".join(plan.scenes[:6]) + (", …" if len(plan.scenes) > 6 else "")
            raise SemxError(f"--figure-scenes: {s!r} is not among the evaluated scenes "
                            f"({shown}){did_you_mean(s, plan.scenes)}")


def merge_previous(folder: str | Path, result: EvalResult) -> list[EpisodeRecord]:
    """This result's records plus earlier ones in ``folder`` made under the same protocol.

    Rows of labels evaluated now replace their earlier rows; a different protocol (scenes,
    episodes, steps, seed, visibility, detections) discards the earlier records entirely, since
    they would not be comparable.
    """
    folder = Path(folder)
    proto = folder / PROTOCOL_FILE
    if not proto.is_file():
        return list(result.records)
    try:
        previous_plan = json.loads(proto.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return list(result.records)
    if previous_plan != result.plan.to_json():
        return list(result.records)
    now = {r.label for r in result.records}
    kept = [r for r in read_records(folder / RECORDS_FILE) if r.label not in now]
    return kept + list(result.records)


def write_outputs(
    folder: str | Path,
    result: EvalResult,
    *,
    figure_scenes: Sequence[str] | None = None,
    merge: bool = True,
) -> dict[str, Any]:
    """Write tables (CSV, JSON, Markdown), ``episodes.jsonl``, ``protocol.json`` and the figure.

    Returns ``{"records": [...], "tables": [...], "files": [...]}`` with the merged records.
    """
    from semx.evaluation.plots import coverage_figure, trajectory_figure

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    records = merge_previous(folder, result) if merge else list(result.records)
    tables = evaluation_tables(records)
    files = write_tables(folder, tables)
    partial = folder / (RECORDS_FILE + ".partial")  # an interrupted write leaves the earlier records whole
    write_records(partial, records)
    os.replace(partial, folder / RECORDS_FILE)
    (folder / PROTOCOL_FILE).write_text(json.dumps(result.plan.to_json(), indent=2) + "\n", encoding="utf-8")
    files += [folder / RECORDS_FILE, folder / PROTOCOL_FILE]
    chosen = list(figure_scenes) if figure_scenes else result.plan.scenes[:4]
    check_figure_scenes(chosen, result.plan)
    if records:
        files.append(trajectory_figure(folder / FIGURE_FILE, result.maps, records, chosen, labels_in_order(records)))
        curve = coverage_figure(folder / COVERAGE_FIGURE_FILE, records, labels_in_order(records))
        if curve is not None:
            files.append(curve)
    return {"records": records, "tables": tables, "files": files}


def run_phases_present(run_dir: str | Path) -> list[int]:
    from semx.training import checkpoints as ckpt

    return sorted(ckpt.phase_checkpoints(Path(run_dir) / "checkpoints"))


def quick_summary(run_dir: str | Path, *, progress: ProgressFn | None = None, episodes: int | None = 1,
                  steps: int | None = None, baselines: Sequence[Any] | None = None,
                  workers: int | str | None = None) -> Table:
    """The Table-1 part of :func:`summary_tables` (the same arguments)."""
    return summary_tables(run_dir, progress=progress, episodes=episodes, steps=steps, baselines=baselines,
                          workers=workers)[0]


def summary_tables(run_dir: str | Path, *, progress: ProgressFn | None = None, episodes: int | None = 1,
                   steps: int | None = None, baselines: Sequence[Any] | None = None,
                   workers: int | str | None = None) -> list[Table]:
    """Evaluate every phase checkpoint of a run and the ``baselines`` (default the spec's
    ``eval.baselines``) on its spec's ``eval`` scenes from the same start poses, write the
    outputs into ``<run>/eval/``, and return the Table-1 layout's paper columns and a few more,
    then (with a baseline) each phase minus each baseline on coverage and instances, paired by
    start pose, so a user sees at once whether training helped.

    This is a *quick protocol*: one start pose per scene by default, so the summary that ends
    ``semx train`` costs about as much as the quickstart's training, and the tables say so;
    ``episodes=None`` takes ``eval.episodes``, and ``semx eval RUN`` runs the full protocol.
    ``workers`` as for :func:`evaluate` (default the spec's ``eval.workers``, ``auto``: the
    quickstart's 160 episodes run on one worker per core)."""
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
                      episodes=episodes, steps=steps, workers=workers)
    out = write_outputs(run_dir / EVAL_DIR, result, merge=False)
    t1: Table = out["tables"][0]
    p = result.plan
    quick = p.episodes < spec.eval.episodes
    protocol = (f"Quick protocol: {len(p.scenes)} scenes × {p.episodes} start pose(s) × {p.max_steps} steps "
                f"(`semx eval {run_dir}` runs the full one, {spec.eval.episodes} poses per scene)" if quick else
                f"{len(p.scenes)} scenes × {p.episodes} start pose(s) × {p.max_steps} steps")
    t1.note = (t1.note + f" {protocol}, evaluated in {time.perf_counter() - t0:.0f} s; all tables in "
               f"{run_dir / EVAL_DIR}.")
    tables = [t1.subset(SUMMARY_COLUMNS, title="Evaluation summary (Table 1 layout)"
                        + (", quick protocol" if quick else ""))]
    paired = next((t for t in out["tables"] if t.name == "paired"), None)
    if paired is not None:
        from semx.evaluation.measures import MEASURES

        headers = {MEASURES[k].header for k in SUMMARY_PAIRED_MEASURES}
        rows = [r for r in paired.rows if r["measure"] in headers]
        compact = paired.subset(SUMMARY_PAIRED_COLUMNS, title="Each phase minus each baseline, same start poses")
        compact.rows = rows
        compact.note = ("Δ: the phase's value minus the baseline's; ± is the 95 % interval over the "
                        f"{p.episodes * len(p.scenes)} start poses (one training seed). P(better): the chance the "
                        "phase beats the baseline on a start pose. The full table: eval/paired.md.")
        tables.append(compact)
    return tables


SUMMARY_COLUMNS = ("label", "max_pl", "tdo_total", "tcs_total", "mc", "coverage", "unique_instances", "collisions",
                   "vlm_queries")
SUMMARY_PAIRED_COLUMNS = ("label", "baseline", "measure", "over_episodes", "better")
SUMMARY_PAIRED_MEASURES = ("coverage", "unique_instances")
