"""``play``: one episode of one policy on one scene and start pose, filmed (``semx play``).

The episode is the one ``semx eval`` runs for that (scene, start pose) under the same protocol
(``eval.seed``, steps, detections): the same start pose, the same actions, the same record; the
video is that of ``semx eval --video`` (:mod:`semx.video`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from semx.errors import SemxError


@dataclass
class Played:
    record: Any  # the EpisodeRecord
    video: Any  # the semx.video.Encoded


def play(run: str | Path | None = None, *, policy: str | None = None, phase: int | None = None, scene: str,
         pose: int = 0, steps: int | None = None, seed: int | None = None, spec_path: str | Path | None = None,
         overrides: Sequence[str] = (), out: str | Path | None = None, fps: float = 5.0,
         progress: Callable[[int, int], None] | None = None) -> Played:
    """Film ``policy`` (``agent``, default with a run; else one baseline, with options) on
    ``scene`` from start pose ``pose`` (0-based: the ``pose``-th episode of that scene under the
    protocol). ``phase`` picks the agent's checkpoint (default its last). ``out`` is the video's
    stem or file (default ``<run or output_dir>/play/<policy>-<scene>-pose<k>``)."""
    from semx.composition import run_detects_always
    from semx.env import make_env, unwrap_env
    from semx.evaluation.episodes import (agent_policy, build_baseline, load_phase_agent, measuring_detector,
                                          record_context, run_episode)
    from semx.evaluation.evaluator import plan_from
    from semx.evaluation.run_evaluation import _check_writable
    from semx.evaluation.videos import slug
    from semx.scenes import rendering
    from semx.training.run_training import renderer_pin
    from semx.video.encode import Encoded

    if pose < 0:
        raise SemxError(f"--pose: a start pose is 0 or more, not {pose}")
    if fps <= 0:
        raise SemxError(f"--fps: must be above 0, not {fps}")
    if policy is None and run is None:
        raise SemxError("--policy: name a baseline (e.g. frontier), or give a RUN to film its agent")
    run_dir, spec, job = _job(run, policy, phase, spec_path, overrides)
    base_dir = run_dir if run_dir is not None else Path(spec.output_dir)
    stem = Path(out) if out is not None else base_dir / "play" / f"{slug(job.label)}-{slug(scene)}-pose{pose}"
    if stem.suffix in (".webm", ".gif"):
        stem = stem.with_suffix("")
    _check_writable(stem.parent, "--out")
    with rendering.pinned(*renderer_pin(spec, run_dir)):
        env = make_env(spec, run_dir, detect_always=run_detects_always(spec))
        try:
            plan = plan_from(spec, env, [scene], pose + 1, steps, seed)
            if job.phase is not None:
                assert run_dir is not None  # an agent comes with its run folder (checked above)
                agent = load_phase_agent(run_dir, job.phase, env, spec)
                fn: Any = agent_policy(agent, job.phase, spec, sampled=job.sampled)
            else:
                fn = build_baseline(spec, env, job)
            unwrap_env(env).set_phase(dict(job.weights), scenes=plan.scenes, max_steps=plan.max_steps)
            measure = measuring_detector(env, spec, plan)
            record, _ = run_episode(env, fn, plan, plan.scenes[0], pose, job.label, phase=job.phase, measure=measure,
                                    video=str(stem), video_fps=fps, video_progress=progress,
                                    **record_context(spec))
        finally:
            env.close()
    path = next((stem.with_suffix(s) for s in (".webm", ".gif") if stem.with_suffix(s).is_file()), stem)
    codec = "gif" if path.suffix == ".gif" else "webm"
    note = "no WebM encoder here (install semx[video] for VP9): wrote an animated GIF" if codec == "gif" else ""
    return Played(record, Encoded(path, codec, record.steps + 1, (record.steps + 1) / fps, note))


def _job(run: Any, policy: str | None, phase: int | None, spec_path: Any, overrides: Sequence[str]) -> tuple[Any, Any, Any]:
    """The run folder (or None), the spec, and the one PolicyJob to film."""
    from semx.baselines import check_baselines, choose_baselines
    from semx.evaluation.evaluator import policy_jobs, run_phases_present
    from semx.evaluation.run_evaluation import _spec_for

    wants_agent = policy is None or policy.strip() == "agent"
    run_dir, spec = _spec_for(run, spec_path, overrides, wants_agent)
    if wants_agent:
        present = run_phases_present(run_dir) if run_dir is not None else []
        if not present:
            raise SemxError(f"{run_dir}: no phase checkpoints to film")
        k = phase if phase is not None else present[-1]
        if k not in present:
            raise SemxError(f"--phase: {run_dir} has phase checkpoints {', '.join(map(str, present))}, not {k}")
        return run_dir, spec, policy_jobs(spec, [k], [])[0]
    if phase is not None:
        raise SemxError("--phase: only the agent has phases; a baseline has none")
    _, baselines = choose_baselines(spec, policy, default_agent=False)
    if len(baselines) != 1:
        raise SemxError(f"--policy: film one policy at a time, not {len(baselines)}")
    check_baselines(baselines)
    return run_dir, spec, policy_jobs(spec, [], baselines)[0]
