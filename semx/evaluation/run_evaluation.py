"""``evaluate_run``: what ``semx eval`` does, callable from a script.

It picks the spec (the run folder's, or a given one for baselines alone), the phase
checkpoints and baselines to evaluate, runs them on the same scenes and start poses, records
the spec the baselines ran under, and writes the tables, records and figure.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from semx.errors import CheckpointError, SemxError


@dataclass
class Evaluation:
    """An evaluation written to :attr:`out`."""

    result: Any  # the EvalResult (plan, records, maps)
    tables: list[Any]  # Table 1 and Table 2 over the merged records
    out: Path
    videos: list[dict[str, Any]] = field(default_factory=list)  # the videos' index (semx.evaluation.videos)
    video_note: str = ""  # one line when GIFs were written instead of WebM videos


def evaluate_run(
    run: str | Path | None = None,
    *,
    policy: str | None = None,
    phases: str | None = None,
    scenes: str | None = None,
    episodes: int | None = None,
    steps: int | None = None,
    seed: int | None = None,
    figure_scenes: Sequence[str] | None = None,
    spec_path: str | Path | None = None,
    overrides: Sequence[str] = (),
    out: str | Path | None = None,
    progress: Any = None,
    video: int = 0,
) -> Evaluation:
    """Evaluate a run folder's phase checkpoints and/or baselines (``policy``: a comma-separated
    list of ``agent``, row labels of the spec's ``eval.baselines`` and baseline plugin names with
    options, ``frontier(turn_cost=0.5)``; default ``agent`` with a run, else ``eval.baselines``)
    and write the outputs into ``out`` (default ``<run>/eval``, or
    ``<output_dir>/baselines/eval`` without a run, a run folder of its own for ``semx report``).
    ``video``: film the first that many episodes of each policy (:mod:`semx.evaluation.videos`)."""
    from semx.evaluation.evaluator import EVAL_DIR, evaluate, write_outputs
    from semx.spec import dump_spec

    from semx.baselines import check_baselines, choose_baselines, split_policies
    from semx.evaluation.videos import VIDEO_DIR, VideoRequest

    if isinstance(video, bool) or not isinstance(video, int) or video < 0:
        raise SemxError(f"--video: expected a number of episodes per policy, 0 or more, not {video!r}")
    wants_agent = ("agent" in split_policies(policy)) if policy is not None else run is not None
    run_dir, spec = _spec_for(run, spec_path, overrides, wants_agent)
    _, baselines = choose_baselines(spec, policy, default_agent=run is not None)
    check_baselines(baselines)
    phase_numbers = _phases_to_evaluate(run_dir, phases, len(spec.curriculum), spec.eval.phases) if wants_agent else []
    default_out = out is None
    target = Path(out) if out is not None else (
        run_dir / EVAL_DIR if run_dir is not None else Path(spec.output_dir) / "baselines" / EVAL_DIR)
    _check_writable(target, "--out" if not default_out else "output folder")
    request = VideoRequest(str(target / VIDEO_DIR), video) if video else None
    result = evaluate(spec, run_dir=run_dir, phases=phase_numbers, baselines=baselines,
                      scenes=scenes, episodes=episodes, steps=steps, seed=seed, progress=progress,
                      figure_scenes=figure_scenes, video=request)
    if run_dir is None:  # record the spec the baselines ran under
        if default_out:  # <output_dir>/baselines is then a run folder of its own (for `semx report`)
            target.parent.mkdir(parents=True, exist_ok=True)
            dump_spec(spec, target.parent / "spec.yaml")
        else:  # never write beside a folder the user named: that may hold their own spec.yaml
            target.mkdir(parents=True, exist_ok=True)
            dump_spec(spec, target / "eval_spec.yaml")
    outputs = write_outputs(target, result, figure_scenes=figure_scenes)
    videos, note = _video_index(request, result, target) if request is not None else ([], "")
    return Evaluation(result, outputs["tables"], target, videos, note)


def _video_index(request: Any, result: Any, target: Path) -> tuple[list[dict[str, Any]], str]:
    """The videos written (``videos.json``) and a note when they are GIFs."""
    from semx.evaluation.videos import stem_for, write_index, written

    plan = result.plan
    filmed = [(r.label, r.scene_id, r.episode) for r in result.records
              if stem_for(request, r.label, plan.scenes.index(r.scene_id), r.scene_id, r.episode,
                          plan.episodes) is not None]
    videos = written(request, filmed)
    write_index(target, videos)
    gif = any(v["mime"] == "image/gif" for v in videos)
    return videos, ("no WebM encoder here (install semx[video] for VP9): the episodes were written as animated "
                    "GIFs" if gif else "")


def _check_writable(folder: Path, what: str) -> None:
    """``folder`` exists (made if need be) and takes a file: else one line, before any episode runs."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".semx-write-probe-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise SemxError(f"{what}: cannot write to {folder}: {err.strerror or err}") from None


def _spec_for(run: Any, spec_path: Any, overrides: Sequence[str], wants_agent: bool) -> tuple[Path | None, Any]:
    """The run folder (or None) and the spec to evaluate under."""
    from semx.spec import load_spec, quickstart_path
    from semx.training.run_folder import RunFolder

    if run is not None:
        if spec_path is not None:
            raise SemxError("--spec: a RUN brings its own spec (spec.yaml); use --set to override fields")
        folder = RunFolder.find(run)
        return folder.path, load_spec(folder.spec_path, overrides)
    if wants_agent:
        raise SemxError("--policy agent needs a RUN folder with phase checkpoints; "
                        "without one, name baselines only (--policy random,frontier)")
    return None, load_spec(spec_path or quickstart_path(), overrides)


def _phases_to_evaluate(run_dir: Path | None, phases: str | None, n_phases: int, spec_phases: str = "auto") -> list[int]:
    from semx.evaluation.evaluator import parse_phases, run_phases_present

    present = run_phases_present(run_dir) if run_dir is not None else []
    if not present:
        raise CheckpointError(f"{run_dir}: no phase checkpoints (checkpoints/phase-<k>.pt); "
                              "a run gets one at the end of each curriculum phase")
    if phases is None:  # the spec's eval.phases: the last checkpoint present, or every phase (`all`, `auto`)
        phases = "all" if spec_phases != "last" else str(present[-1])
    return present if phases.strip().lower() == "all" else parse_phases(phases, n_phases)
