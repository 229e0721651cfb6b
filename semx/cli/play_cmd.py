"""``semx play``: film one episode of one policy on one scene and start pose."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Optional

import typer

from semx.cli._common import app, console, handles_errors


@app.command("play")
@handles_errors
def play(
    run: Optional[Path] = typer.Argument(None, help="Run folder (or run name under runs/) whose agent is filmed."),
    scene: str = typer.Option(..., "--scene", help="The scene to film in, e.g. kitchen-01."),
    pose: int = typer.Option(0, "--pose", help="Start pose: the episode index under the protocol's eval.seed "
                             "(semx eval's episode k+1 of that scene starts from pose k)."),
    policy: Optional[str] = typer.Option(
        None, "--policy", help="agent (default with a RUN), or one baseline with options, e.g. 'frontier' or "
        "'nbv(horizon=3)'."),
    phase: Optional[int] = typer.Option(None, "--phase", help="The agent's phase checkpoint (default: the last)."),
    steps: Optional[int] = typer.Option(None, "--steps", help="Steps (default eval.max_steps or env.max_steps)."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Seed of the start poses (default eval.seed)."),
    spec_path: Optional[Path] = typer.Option(
        None, "--spec", help="Spec for a baseline without RUN (default: the built-in quickstart)."),
    set_: Optional[list[str]] = typer.Option(
        None, "--set", metavar="KEY=VALUE", help="Override a spec field (repeatable)."),
    out: Optional[Path] = typer.Option(
        None, "--out", help="Video file or stem (default RUN/play/<policy>-<scene>-pose<k>.webm)."),
    fps: float = typer.Option(5.0, "--fps", help="Frames (steps) per second of the video."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress display."),
) -> None:
    """Film one episode: RGB with detections, depth, the agent's own map beside the ground truth,
    and each step's action, reward terms, collision and VLM level, as WebM (or GIF)."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    from semx.evaluation.play import play as run_play

    bar = None if quiet else Progress(TextColumn("encoding"), BarColumn(), MofNCompleteColumn(),
                                      TextColumn("frames"), console=console, transient=True)
    task = bar.add_task("encoding", total=None) if bar is not None else None

    def tick(done: int, total: int) -> None:
        if bar is not None and task is not None:
            if not bar.live.is_started:
                bar.start()
            bar.update(task, completed=done, total=total)

    try:
        played = run_play(run, policy=policy, phase=phase, scene=scene, pose=pose, steps=steps, seed=seed,
                          spec_path=spec_path, overrides=list(set_ or ()), out=out, fps=fps, progress=tick)
    finally:
        if bar is not None:
            bar.stop()
    r = played.record
    console.print(f"{r.label} on {r.scene_id}, start pose {pose}: {r.steps} steps, coverage {100 * r.coverage:.1f} %, "
                  f"{r.unique_instances} instances, {r.collisions} collisions, path {r.path_length_m:.2f} m")
    console.print(f"video: [bold]{played.video.path}[/bold]")
    if played.video.note:
        print(played.video.note, file=sys.stderr)
