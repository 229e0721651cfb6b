"""What the commands show while they work: progress bars and tables (rich, on the console)."""

from __future__ import annotations

import re

import time
from pathlib import Path
from typing import Any

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from semx.cli._common import console
from semx.training.events import Callback, StepEvent


class ProgressDisplay(Callback):
    """A rich progress bar per phase: steps, steps/s, episode return, collisions, VLM queries, ETA."""

    def __init__(self) -> None:
        self.progress = Progress(
            TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
            TextColumn("{task.fields[rate]:>8}"), TimeRemainingColumn(),
            TextColumn("{task.fields[stats]}"), console=console, transient=False,
        )
        self.task: Any = None
        self.t_last = 0.0

    def on_train_start(self, trainer: Any) -> None:
        self.progress.start()

    def on_phase_start(self, trainer: Any, phase_index: int) -> None:
        phase = trainer.spec.curriculum[phase_index]
        self.phase_label = f"Phase {phase_index + 1}/{len(trainer.spec.curriculum)} {phase.name}"
        self.task = self.progress.add_task(self.phase_label, total=phase.steps, completed=trainer.phase_step,
                                           rate="", stats="")
        self.t0, self.s0 = time.perf_counter(), trainer.phase_step
        self.ret: float | None = None
        self.collisions, self.queries, self.episodes = 0, 0, 0

    def on_imitation(self, trainer: Any, done: int, total: int) -> None:
        if done == 0:
            # the imitation runs before the first phase's first step: its bar goes above that phase's
            self.progress.remove_task(self.task)
            teacher = trainer.spec.agent.imitation.teacher
            self.imitation_task = self.progress.add_task(f"Imitation of {teacher}", total=total, rate="",
                                                         stats="")
            self.t_imitation = time.perf_counter()
        now = time.perf_counter()
        if now - self.t_last > 0.25 or done == total:
            self.t_last = now
            rate = done / max(now - self.t_imitation, 1e-9)
            self.progress.update(self.imitation_task, completed=done, rate=f"{rate:.1f}/s")

    def on_imitation_end(self, trainer: Any, rounds: list[dict[str, Any]]) -> None:
        last = rounds[-1]
        self.progress.update(self.imitation_task, stats=f"{last['labels']} labels · fit accuracy {last['accuracy']:.0%}")
        self.task = self.progress.add_task(self.phase_label, total=trainer.spec.curriculum[0].steps,
                                           completed=trainer.phase_step, rate="", stats="")
        self.t0 = time.perf_counter()  # the phase's steps/s counts its own steps

    def on_step(self, trainer: Any, event: StepEvent) -> bool:
        res = event.result
        self.collisions += int(res.collided)
        self.queries += int(res.vlm_queried)
        if res.episode is not None:
            self.ret, self.episodes = res.episode.reward, self.episodes + 1
        now = time.perf_counter()
        if now - self.t_last > 0.25 or event.phase_step == event.phase_steps:
            self.t_last = now
            rate = (event.phase_step - self.s0) / max(now - self.t0, 1e-9)
            ret = "–" if self.ret is None else f"{self.ret:.2f}"
            stats = f"ep {self.episodes} · return {ret} · collisions {self.collisions} · VLM {self.queries}"
            self.progress.update(self.task, completed=event.phase_step, rate=f"{rate:.1f}/s", stats=stats)
        return True

    def on_train_end(self, trainer: Any, result: Any) -> None:
        self.progress.stop()


def eval_progress(quiet: bool) -> tuple[Progress | None, Any]:
    """A rich progress bar for an evaluation and the callback that feeds it (None when quiet).

    The bar shows from the first episode on, so that a refused request prints no bar; stop it
    when the evaluation returns."""
    if quiet:
        return None, None
    bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                   TextColumn("episodes"), TimeElapsedColumn(), console=console, transient=True)
    task = bar.add_task("starting", total=None)

    def update(ev: Any) -> None:
        if not bar.live.is_started:
            bar.start()
        desc = (f"{ev.label} · {ev.scene_id} ({ev.scene_index + 1}/{ev.scenes}) · "
                f"episode {ev.episode + 1}/{ev.episodes} · step {ev.step}/{ev.max_steps}")
        if getattr(ev, "video", None):
            desc += f" · video {ev.video[0]}/{ev.video[1]} frames"
        bar.update(task, description=desc, completed=ev.done, total=ev.total)

    return bar, update


#: column headers in a narrow terminal (the legend under the table spells them out)
SHORT_HEADERS = {"label": "Policy", "max_pl": "PL (m)", "tdo_total": "TDO", "tcs_total": "TCS", "mc": "MC",
                 "coverage": "Cov (%)", "unique_instances": "Inst", "collisions": "Coll", "vlm_queries": "Q/ep",
                 "baseline": "vs", "measure": "Measure", "over_episodes": "Δ ± eps", "over_seeds": "Δ ± seeds",
                 "better": "P(better)"}
_PHASE = re.compile(r"^Phase (\d+) \((.+)\)$")


def _natural(renderable: Any) -> int:
    from rich.measure import Measurement

    return int(Measurement.get(console, console.options.update(max_width=10_000), renderable).maximum)


def shortened(table: Any) -> Any:
    """``table`` for a narrow terminal: phases as ``P1``, ``P2``, ..., short column headers,
    ``±`` without spaces, and a legend of what was shortened before the table's own note."""
    from semx.evaluation.measures import MEASURES
    from semx.evaluation.tables import Column

    legend: dict[str, str] = {}
    by_header = {m.header: m.key for m in MEASURES.values()}

    def short(value: Any) -> Any:
        text = str(value)
        found = _PHASE.match(text)
        if found:
            legend[f"P{found.group(1)}"] = text
            return f"P{found.group(1)}"
        if text in by_header and by_header[text] in SHORT_HEADERS:
            name = SHORT_HEADERS[by_header[text]]
            legend[name] = text
            return name
        return value

    rows = [{k: short(v) if isinstance(v, str) else v for k, v in r.items()} for r in table.rows]
    cols = []
    for c in table.columns:
        head = SHORT_HEADERS.get(c.key)
        if head is not None and head not in (c.header, c.title) and c.key not in ("label", "baseline", "measure"):
            legend[head] = c.header
        cols.append(Column(c.key, head or c.header, "", c.digits) if head else c)
    note = "; ".join(f"{k} = {v}" for k, v in legend.items())
    out = _Narrow(table.name, table.title, cols, rows, " ".join(x for x in (note + "." if note else "", table.note) if x))
    return out


class _Narrow:
    """A table whose cells drop the spaces around ``±`` (see :func:`shortened`)."""

    def __init__(self, name: str, title: str, columns: list[Any], rows: list[dict[str, Any]], note: str):
        from semx.evaluation.tables import Table

        self.table = Table(name, title, columns, rows, note)
        self.name, self.title, self.columns, self.rows, self.note = name, title, columns, rows, note

    def cell(self, row: dict[str, Any], col: Any) -> str:
        return str(self.table.cell(row, col)).replace(" ± ", "±")


def fitting(table: Any) -> Any:
    """The table as rich renders it where it fits the terminal; else shortened
    (:func:`shortened`); else shortened and transposed (measures down the side): no number is
    broken across lines, and the paired differences keep their columns."""
    from semx.evaluation.tables import to_rich

    wide = to_rich(table)
    if _natural(wide) <= console.width:
        return wide
    short = shortened(table)
    for candidate in (to_rich(short), to_rich(short, transpose=True)):
        if _natural(candidate) <= console.width:
            return candidate
    return to_rich(short, transpose=True)


def print_tables(tables: Any, quiet: bool = False) -> None:
    """Table 1 (the paper's columns) and, unless quiet, the further measures, Table 2 and the
    paired comparison of each phase with each baseline (when both were evaluated)."""
    from semx.evaluation.tables import TABLE1_PAPER, table2_long, to_rich

    t1, t2, *rest = tables
    head = t1.subset((*TABLE1_PAPER, "mc", "coverage"), title=t1.title)
    head.note = ""
    console.print(fitting(head))
    if quiet:
        return
    extra = [k for k in t1.keys() if k not in TABLE1_PAPER or k == "label"]
    console.print(to_rich(t1.subset(extra, title="Further measures"), transpose=True))
    console.print(to_rich(table2_long(t2)))
    for table in rest:
        console.print(fitting(table))


def print_summary(run_dir: Path, quiet: bool = False, known: Any = None) -> None:
    """Evaluate a freshly trained run with its spec's eval protocol and print the Table-1 summary
    (``semx train`` of the built-in quickstart ends with this). ``known``: the episodes that ran
    while it trained (:class:`~semx.evaluation.ahead.EvalAhead`), not run again."""
    from semx.evaluation.evaluator import summary_tables

    bar, update = eval_progress(quiet)
    try:
        tables = summary_tables(run_dir, progress=update, known=known)
    finally:
        if bar is not None:
            bar.stop()
    for table in tables:
        console.print(fitting(table))
