"""``semx eval``: a run's phase checkpoints and/or baselines on a scene set."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Optional

import typer

from semx.cli._common import app, console, handles_errors


PHASES_HELP = ("Phase checkpoints to evaluate: all, or e.g. 1,3. Default: the spec's eval.phases (every phase "
               "unless it says last).")
VIDEO_HELP = ("Film the first N episodes of each policy (the same scenes and start poses for every row) into "
              "OUT/videos: RGB, depth, own map beside the ground truth, actions and rewards, as WebM (or GIF where "
              "no WebM encoder opens). 0: none.")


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
    phases: Optional[str] = typer.Option(None, "--phases", help=PHASES_HELP),
    seed: Optional[int] = typer.Option(None, "--seed", help="Seed of the start poses (default eval.seed)."),
    policy: Optional[str] = typer.Option(
        None, "--policy", help="What to evaluate, comma-separated: agent, a row label of the spec's "
        "eval.baselines, or a baseline plugin (semx plugins list) with options in parentheses, e.g. "
        "'agent,random,frontier(turn_cost=0.5)'. Default: agent with a RUN, else the spec's eval.baselines."),
    figure_scenes: Optional[str] = typer.Option(
        None, "--figure-scenes", help="Comma-separated scenes for the trajectory figure (default: first 4)."),
    spec_path: Optional[Path] = typer.Option(
        None, "--spec", help="Spec for a baseline-only evaluation without RUN (default: the built-in quickstart)."),
    set_: Optional[list[str]] = typer.Option(
        None, "--set", metavar="KEY=VALUE", help="Override a spec field, e.g. --set env.width=160 (repeatable)."),
    out: Optional[Path] = typer.Option(
        None, "--out", help="Output folder (default RUN/eval, or <output_dir>/baselines/eval without RUN)."),
    workers: Optional[str] = typer.Option(
        None, "--workers", metavar="N|auto", help="Worker processes for the episodes: 0 runs them in this "
        "process, N on N processes, auto one per core (in this process under 2000 env steps in all). "
        "Default: the spec's eval.workers (auto). The records are the same either way."),
    video: int = typer.Option(0, "--video", metavar="N", help=VIDEO_HELP),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress display; print Table 1 only."),
) -> None:
    """Evaluate a run's phase checkpoints and baselines on the same scenes and start poses.

    Writes Table 1 and Table 2 (CSV, JSON, Markdown), the per-episode records (episodes.jsonl), the trajectory figure (trajectories.png) and, with --video, episode videos into the output folder. Baselines evaluated later under the same protocol join the earlier rows."""
    from semx.cli._display import eval_progress, print_tables
    from semx.evaluation.parallel import parse_workers
    from semx.evaluation.run_evaluation import evaluate_run

    # the spec's eval.workers for this evaluation
    overrides = list(set_ or ()) + ([f"eval.workers={parse_workers(workers)}"] if workers is not None else [])
    figs = [s.strip() for s in figure_scenes.split(",") if s.strip()] if figure_scenes else None
    bar, update = eval_progress(quiet)
    try:
        done = evaluate_run(run, policy=policy, phases=phases, scenes=scenes, episodes=episodes, steps=steps,
                            seed=seed, figure_scenes=figs, spec_path=spec_path, overrides=overrides, out=out,
                            progress=update, video=video)
    except KeyboardInterrupt:
        if bar is not None:
            bar.stop()
        print("stopped by Ctrl-C (SIGINT): the evaluation did not finish; earlier records were left as they were",
              file=sys.stderr)
        raise typer.Exit(130) from None
    finally:
        if bar is not None:
            bar.stop()
    print_tables(done.tables, quiet=quiet)
    plan = done.result.plan
    console.print(f"{len(plan.scenes)} scenes × {plan.episodes} episodes × {plan.max_steps} steps, "
                  f"seed {plan.seed}; outputs in [bold]{done.out}[/bold] "
                  f"(table1/table2{'/paired' if len(done.tables) > 2 else ''} .csv .json .md, episodes.jsonl, "
                  f"trajectories.png, coverage.png)")
    _say_videos(done)


def _say_videos(done: object) -> None:
    videos, note, out = getattr(done, "videos", []), getattr(done, "video_note", ""), getattr(done, "out", "")
    if videos:
        console.print(f"{len(videos)} episode videos in [bold]{out}/videos[/bold] (videos.json lists them)")
    if note:
        print(note, file=sys.stderr)
