"""``semx eval``: a run's phase checkpoints and/or baselines on a scene set."""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional

import typer

from semx.cli._common import app, console, handles_errors
from semx.errors import CheckpointError, SemxError


def _progress_display(quiet: bool):
    """A rich progress bar and the callback that feeds it (a no-op when quiet)."""
    if quiet:
        return None, None
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                   TextColumn("episodes"), TimeElapsedColumn(), console=console, transient=True)
    task = bar.add_task("starting", total=None)

    def update(ev) -> None:
        desc = (f"{ev.label} · {ev.scene_id} ({ev.scene_index + 1}/{ev.scenes}) · "
                f"episode {ev.episode + 1}/{ev.episodes} · step {ev.step}/{ev.max_steps}")
        bar.update(task, description=desc, completed=ev.done, total=ev.total)

    return bar, update


def _fitting(table):
    """The table as rich renders it, transposed (measures down the side) when its natural width
    would not fit the terminal, so that no number is broken across lines."""
    from rich.measure import Measurement

    from semx.evaluation.tables import to_rich

    wide = to_rich(table)
    natural = Measurement.get(console, console.options.update(max_width=10_000), wide).maximum
    return wide if natural <= console.width else to_rich(table, transpose=True)


def print_tables(tables, quiet: bool = False) -> None:
    from semx.evaluation.tables import TABLE1_PAPER, table2_long, to_rich

    t1, t2 = tables
    head = t1.subset(TABLE1_PAPER + ("mc", "coverage"), title=t1.title)
    head.note = ""
    console.print(_fitting(head))
    if quiet:
        return
    extra = [k for k in t1.keys() if k not in TABLE1_PAPER or k == "label"]
    console.print(to_rich(t1.subset(extra, title="Further measures"), transpose=True))
    console.print(to_rich(table2_long(t2)))


@app.command("eval")
@handles_errors
def evaluate(
    run: Optional[Path] = typer.Argument(
        None, help="Run folder (or run name under runs/). Leave out to evaluate baselines only."),
    scenes: Optional[str] = typer.Option(
        None, "--scenes", help="Scene set (train, val, test, all), ids, a glob, or a comma-separated "
        "list. Default: the spec's eval.scenes."),
    episodes: Optional[int] = typer.Option(None, "--episodes", help="Episodes per scene (default eval.episodes)."),
    steps: Optional[int] = typer.Option(None, "--steps", help="Steps per episode (default eval.max_steps or env.max_steps)."),
    phases: str = typer.Option("all", "--phases", help="Phase checkpoints to evaluate: all, or e.g. 1,3."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Seed of the start poses (default eval.seed)."),
    policy: Optional[str] = typer.Option(
        None, "--policy", help="agent, random, frontier, or a comma-separated list such as "
        "agent,random,frontier. Default: agent with a RUN, else random,frontier."),
    figure_scenes: Optional[str] = typer.Option(
        None, "--figure-scenes", help="Comma-separated scenes for the trajectory figure (default: first 4)."),
    spec_path: Optional[Path] = typer.Option(
        None, "--spec", help="Spec for a baseline-only evaluation without RUN (default: the built-in quickstart)."),
    set_: Optional[List[str]] = typer.Option(
        None, "--set", metavar="KEY=VALUE", help="Override a spec field, e.g. --set env.width=160 (repeatable)."),
    out: Optional[Path] = typer.Option(
        None, "--out", help="Output folder (default RUN/eval, or <output_dir>/baselines/eval without RUN)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress display; print Table 1 only."),
) -> None:
    """Evaluate a run's phase checkpoints and baselines on the same scenes and start poses.

    Writes Table 1 and Table 2 (CSV, JSON, Markdown), the per-episode records (episodes.jsonl) and the trajectory figure (trajectories.png) into the output folder. Baselines evaluated later under the same protocol join the earlier rows.
    """
    from semx.evaluation.evaluator import EVAL_DIR, evaluate as run_eval, parse_phases, run_phases_present, write_outputs
    from semx.spec import dump_spec, load_spec

    names = [p.strip() for p in (policy or ("agent" if run else "random,frontier")).split(",") if p.strip()]
    wants_agent = "agent" in names
    baselines = [n for n in names if n != "agent"]
    run_dir: Optional[Path] = None
    if run is not None:
        from semx.training.runs import RunFolder

        if spec_path is not None:
            raise SemxError("--spec: a RUN brings its own spec (spec.yaml); use --set to override fields")
        folder = RunFolder.find(run)
        run_dir = folder.path
        spec = load_spec(folder.spec_path, set_ or ())
    else:
        if wants_agent:
            raise SemxError("--policy agent needs a RUN folder with phase checkpoints; "
                            "without one, use --policy random,frontier")
        from semx.cli.train_cmd import quickstart_path

        spec = load_spec(spec_path or quickstart_path(), set_ or ())
    phase_numbers: list[int] = []
    if wants_agent:
        present = run_phases_present(run_dir)
        if not present:
            raise CheckpointError(f"{run_dir}: no phase checkpoints (checkpoints/phase-<k>.pt); "
                                  "a run gets one at the end of each curriculum phase")
        phase_numbers = present if phases.strip().lower() == "all" else parse_phases(phases, len(spec.curriculum))
    figs = [s.strip() for s in figure_scenes.split(",") if s.strip()] if figure_scenes else None

    default_out = out is None
    if out is None:
        out = run_dir / EVAL_DIR if run_dir is not None else Path(spec.output_dir) / "baselines" / EVAL_DIR
    bar, update = _progress_display(quiet)
    if bar is not None:
        bar.start()
    try:
        result = run_eval(spec, run_dir=run_dir, phases=phase_numbers, baselines=baselines, scenes=scenes,
                          episodes=episodes, steps=steps, seed=seed, progress=update, figure_scenes=figs)
    finally:
        if bar is not None:
            bar.stop()
    if run_dir is None:  # record the spec the baselines ran under
        if default_out:  # <output_dir>/baselines is then a run folder of its own (for `semx report`)
            out.parent.mkdir(parents=True, exist_ok=True)
            dump_spec(spec, out.parent / "spec.yaml")
        else:  # never write beside a folder the user named: that may hold their own spec.yaml
            out.mkdir(parents=True, exist_ok=True)
            dump_spec(spec, out / "eval_spec.yaml")
    written = write_outputs(out, result, figure_scenes=figs)
    print_tables(written["tables"], quiet=quiet)
    plan = result.plan
    console.print(f"{len(plan.scenes)} scenes × {plan.episodes} episodes × {plan.max_steps} steps, "
                  f"seed {plan.seed}; outputs in [bold]{out}[/bold] "
                  f"(table1/table2 .csv .json .md, episodes.jsonl, trajectories.png)")


def print_summary(run_dir: Path, quiet: bool = False) -> None:
    """Evaluate a freshly trained run with its spec's eval protocol and print the Table-1 summary
    (``semx train`` ends with this)."""
    from semx.evaluation.evaluator import quick_summary
    from semx.evaluation.tables import to_rich

    bar, update = _progress_display(quiet)
    if bar is not None:
        bar.start()
    try:
        table = quick_summary(run_dir, progress=update)
    finally:
        if bar is not None:
            bar.stop()
    console.print(_fitting(table))
