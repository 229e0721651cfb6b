"""The evaluation tables (the paper's Table 1 and Table 2 layouts) and their writers.

A :class:`Table` is plain data: columns with titles and units, and rows of values, where a value
is a number, a string, or a :class:`~semx.evaluation.metrics.Estimate` (mean ± 95 % interval). Writers turn
it into CSV (an estimate becomes two columns, ``key`` and ``key_ci95``), JSON (an estimate
becomes ``{"mean", "ci95", "n"}``), Markdown, or a rich renderable for the terminal.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Sequence

from semx.evaluation.metrics import EpisodeRecord, Estimate, format_estimate, group, overall_summary, scene_summary

if TYPE_CHECKING:
    from rich.table import Table as RichTable


@dataclass(frozen=True)
class Column:
    key: str
    title: str
    unit: str = ""
    digits: int = 2

    @property
    def header(self) -> str:
        return f"{self.title} ({self.unit})" if self.unit else self.title


@dataclass
class Table:
    name: str
    title: str
    columns: list[Column]
    rows: list[dict[str, Any]] = field(default_factory=list)
    note: str = ""

    def keys(self) -> list[str]:
        return [c.key for c in self.columns]

    def subset(self, keys: Sequence[str], title: str | None = None) -> Table:
        cols = [c for c in self.columns if c.key in keys]
        return Table(self.name, title or self.title, cols, self.rows, self.note)

    def cell(self, row: dict[str, Any], col: Column) -> str:
        return format_value(row.get(col.key), col.digits)


def format_value(v: Any, digits: int = 2) -> str:
    if v is None:
        return "–"
    if isinstance(v, Estimate):
        return format_estimate(v, digits)
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "–" if math.isnan(v) else f"{v:.{digits}f}"
    return str(v)


# ---------------------------------------------------------------------------------------------
# Building the tables
# ---------------------------------------------------------------------------------------------

TABLE1_PAPER = ("label", "max_pl", "tdo_total", "tcs_total")

TABLE1_COLUMNS = [
    Column("label", "Policy"),
    Column("max_pl", "Max PL", "m"),
    Column("tdo_total", "TDO", digits=1),
    Column("tcs_total", "TCS"),
    Column("mc", "MC", digits=3),
    Column("path_length_m", "PL/ep", "m"),
    Column("tdo", "TDO/ep", digits=1),
    Column("tcs", "TCS/ep"),
    Column("tdc", "TDC/ep", digits=1),
    Column("unique_instances", "Instances/ep", digits=1),
    Column("unique_classes", "Classes/ep", digits=1),
    Column("coverage", "Coverage", "%", digits=1),
    Column("explored_m2", "Explored", "m²", digits=1),
    Column("collisions", "Collisions/ep", digits=1),
    Column("vlm_queries", "VLM q/ep", digits=1),
    Column("vlm_query_rate", "VLM q/step", digits=3),
    Column("vlm_failed", "VLM failed/ep", digits=1),
    Column("vlm_cost_usd", "VLM cost/ep", "USD", digits=4),
    Column("steps_per_s", "Steps/s", digits=0),
    Column("scenes", "Scenes"),
    Column("episodes", "Episodes"),
]

NOT_MEASURED_1 = ("tdo_total", "tcs_total", "mc", "tdo", "tcs", "unique_instances", "unique_classes")

TABLE2_MEASURES = (("pl", "PL", "m"), ("tdo", "TDO", ""), ("tcs", "TCS", ""), ("mc", "MC", ""))


def labels_in_order(records: Iterable[EpisodeRecord]) -> list[str]:
    """Agent phases first (by phase index), then baselines in the order they appear."""
    seen: dict[str, tuple[int, int]] = {}
    for i, r in enumerate(records):
        if r.label not in seen:
            seen[r.label] = (0, r.phase) if r.phase is not None else (1, i)
    return sorted(seen, key=lambda k: seen[k])


def _scale(e: Estimate, k: float) -> Estimate:
    return Estimate(e.mean * k, e.ci95 * k, e.n)


def table1(records: Sequence[EpisodeRecord]) -> Table:
    """Overall results, one row per phase or baseline (the paper's Table 1, extended).

    ``Max PL`` is averaged over scenes, ``TDO``/``TCS`` add up the per-scene values as the
    paper's table does, ``…/ep`` columns are per-episode means with a 95 % interval.
    """
    rows = []
    by_label = group(records, "label")
    for label in labels_in_order(records):
        s = overall_summary(by_label[(label,)])
        row = {k: v for k, v in s.items()}
        row["label"] = label
        if not any(r.detector_frames for r in by_label[(label,)]):
            for key in NOT_MEASURED_1:  # no detector ran: the paper's '/'
                row[key] = "/"
        row["coverage"] = _scale(s["coverage"], 100.0)
        rows.append(row)
    return Table(
        "table1",
        "Overall results (Table 1 layout)",
        list(TABLE1_COLUMNS),
        rows,
        note="Max PL: mean over scenes of each scene's largest PL. TDO, TCS: sum over scenes of "
        "each scene's per-episode mean (as the paper adds up). MC = TCS / TDO. '/ep' columns: "
        "mean over episodes ± 95 % interval.",
    )


def table2(records: Sequence[EpisodeRecord]) -> Table:
    """Per-scene results: one row per scene, PL/TDO/TCS/MC for each phase or baseline."""
    labels = labels_in_order(records)
    cols = [Column("scene", "Scene")]
    for label in labels:
        for key, title, unit in TABLE2_MEASURES:
            cols.append(Column(f"{label}|{key}", f"{label} {title}", unit, digits=3 if key == "mc" else 2))
    cells = group(records, "scene_id", "label")
    scenes = list(dict.fromkeys(r.scene_id for r in records))
    rows = []
    for scene in scenes:
        row: dict[str, Any] = {"scene": scene}
        for label in labels:
            recs = cells.get((scene, label))
            if not recs:
                continue
            s = scene_summary(recs)
            measured = any(r.detector_frames for r in recs)
            for key, _, _ in TABLE2_MEASURES:
                row[f"{label}|{key}"] = s[key] if measured or key == "pl" else "/"
        rows.append(row)
    return Table(
        "table2",
        "Per-scene results (Table 2 layout)",
        cols,
        rows,
        note="PL, TDO, TCS: mean over the scene's episodes (± 95 % interval with several). "
        "MC = TCS / TDO.",
    )


# ---------------------------------------------------------------------------------------------
# Writers
# ---------------------------------------------------------------------------------------------


def _json_value(v: Any) -> Any:
    if isinstance(v, Estimate):
        return {
            "mean": None if math.isnan(v.mean) else v.mean,
            "ci95": None if math.isnan(v.ci95) else v.ci95,
            "n": v.n,
        }
    if isinstance(v, float) and math.isnan(v):
        return None
    return v


def to_json(table: Table) -> str:
    data = {
        "name": table.name,
        "title": table.title,
        "note": table.note,
        "columns": [{"key": c.key, "title": c.title, "unit": c.unit} for c in table.columns],
        "rows": [{c.key: _json_value(r.get(c.key)) for c in table.columns} for r in table.rows],
    }
    return json.dumps(data, indent=2, ensure_ascii=False)


def to_csv(table: Table) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    header: list[str] = []
    for c in table.columns:
        if any(isinstance(r.get(c.key), Estimate) for r in table.rows):
            header += [c.key, f"{c.key}_ci95"]
        else:
            header.append(c.key)
    w.writerow(header)
    for r in table.rows:
        line: list[Any] = []
        for c in table.columns:
            v = r.get(c.key)
            est = any(isinstance(x.get(c.key), Estimate) for x in table.rows)
            if est:
                if isinstance(v, Estimate):
                    line += ["" if math.isnan(v.mean) else v.mean, "" if math.isnan(v.ci95) else v.ci95]
                else:
                    line += ["" if v is None else v, ""]
            else:
                line.append("" if v is None else v)
        w.writerow(line)
    return buf.getvalue()


def to_markdown(table: Table, with_title: bool = True) -> str:
    lines = []
    if with_title:
        lines += [f"### {table.title}", ""]
    lines.append("| " + " | ".join(c.header for c in table.columns) + " |")
    lines.append("|" + "|".join("---" for _ in table.columns) + "|")
    for r in table.rows:
        lines.append("| " + " | ".join(table.cell(r, c) for c in table.columns) + " |")
    if table.note:
        lines += ["", f"*{table.note}*"]
    return "\n".join(lines) + "\n"


def to_rich(table: Table, transpose: bool = False) -> RichTable:
    """A rich renderable of the table (the caller prints it).

    ``transpose`` puts the columns down the side (one column per row), which reads better in a
    narrow terminal when there are many measures and few rows.
    """
    from rich.table import Table as RichTable

    t = RichTable(title=table.title, caption=table.note or None, caption_justify="left")
    if transpose:
        first, rest = table.columns[0], table.columns[1:]
        t.add_column("")
        for r in table.rows:
            t.add_column(format_value(r.get(first.key)), justify="right")
        for c in rest:
            t.add_row(c.header, *(table.cell(r, c) for r in table.rows))
        return t
    for i, c in enumerate(table.columns):
        t.add_column(c.header, justify="left" if i == 0 else "right", overflow="fold", no_wrap=i == 0)
    for r in table.rows:
        t.add_row(*(table.cell(r, c) for c in table.columns))
    return t


def table2_long(table: Table) -> Table:
    """Table 2 with one row per (scene, policy) instead of one column group per policy."""
    labels = list(dict.fromkeys(c.key.split("|")[0] for c in table.columns[1:]))
    cols = [Column("scene", "Scene"), Column("label", "Policy")] + [
        Column(key, title, unit, digits=3 if key == "mc" else 2) for key, title, unit in TABLE2_MEASURES
    ]
    rows = []
    for r in table.rows:
        for label in labels:
            if f"{label}|pl" in r:
                rows.append({"scene": r["scene"], "label": label,
                             **{key: r.get(f"{label}|{key}") for key, _, _ in TABLE2_MEASURES}})
    return Table(table.name, table.title, cols, rows, table.note)


def write_records(path: str | Path, records: Iterable[EpisodeRecord]) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        for r in records:
            fh.write(json.dumps(r.to_json()) + "\n")


def read_records(path: str | Path) -> list[EpisodeRecord]:
    p = Path(path)
    if not p.exists():
        return []
    out = []
    for line in p.read_text(encoding="utf-8").splitlines():
        if line.strip():
            out.append(EpisodeRecord.from_json(json.loads(line)))
    return out


def write_tables(folder: str | Path, tables: Sequence[Table]) -> list[Path]:
    """Write each table as ``<name>.csv``, ``.json`` and ``.md`` into ``folder``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for t in tables:
        for ext, fn in (("csv", to_csv), ("json", to_json), ("md", to_markdown)):
            p = folder / f"{t.name}.{ext}"
            p.write_text(fn(t), encoding="utf-8")
            written.append(p)
    return written
