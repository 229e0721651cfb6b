"""The evaluation tables (the paper's Table 1 and Table 2 layouts, and the paired comparison) and
their writers.

A :class:`Table` is plain data: columns with titles and units, and rows of values, where a value
is a number, a string, an :class:`~semx.evaluation.stats.Estimate` (mean ± 95 % interval) or an
:class:`~semx.evaluation.stats.Interval` (value [low, high]). Writers turn it into CSV (an
estimate becomes two columns, ``key`` and ``key_ci95``), JSON (an estimate becomes
``{"mean", "ci95", "n"}``), Markdown, or a rich renderable for the terminal.

The columns come from the measures' declarations (:mod:`semx.evaluation.measures`); every row
says what its intervals are over (its ``interval`` column).
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Mapping, Sequence

from semx.evaluation.measures import MEASURES, Comparison, Measure, compare, interval_text
from semx.evaluation.metrics import EpisodeRecord, group
from semx.evaluation.stats import Estimate, Interval, format_estimate, format_interval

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

    @classmethod
    def of(cls, m: Measure, key: str | None = None, title: str | None = None) -> Column:
        """The column of a declared measure."""
        return cls(key or m.key, title or m.title, m.unit, m.digits)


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
    if isinstance(v, Interval):
        return format_interval(v, digits)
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

#: Table 1's measures, in column order (declared in semx.evaluation.measures)
TABLE1_MEASURES = (
    "max_pl", "tdo_total", "tcs_total", "mc", "path_length_m", "tdo", "tcs", "tdc", "unique_instances",
    "unique_classes", "instance_confidence", "coverage", "coverage_auc", "explored_m2", "collisions", "stuck_share",
    "vlm_queries", "vlm_query_rate", "query_level", "vlm_failed", "vlm_cost_usd", "steps_per_s",
)

TABLE1_COLUMNS = [
    Column("label", "Policy"),
    *(Column.of(MEASURES[k]) for k in TABLE1_MEASURES),
    Column("scenes", "Scenes"),
    Column("episodes", "Episodes"),
    Column("interval", "± over"),
]

#: Table 2's per-scene measures: (column key, measure key), titled by the measure's symbol
TABLE2_MEASURES = (("pl", "path_length_m"), ("tdo", "tdo"), ("tcs", "tcs"), ("mc", "mc"))


def labels_in_order(records: Iterable[EpisodeRecord]) -> list[str]:
    """Agent phases first (by phase index), then baselines in the order they appear."""
    seen: dict[str, tuple[int, int]] = {}
    for i, r in enumerate(records):
        if r.label not in seen:
            seen[r.label] = (0, r.phase) if r.phase is not None else (1, i)
    return sorted(seen, key=lambda k: seen[k])


def measure_cell(m: Measure, records: Sequence[EpisodeRecord]) -> Any:
    """A measure's table cell over records of one label: in display units, '/' where it needs a
    detector and none ran (the paper's mark)."""
    if not m.measured(records):
        return "/"
    return m.scaled(m.summarize(records))


PRIVILEGED = " (privileged)"
PRIVILEGED_NOTE = (" '(privileged)': the baseline reads the scene's ground truth, so it is a reference for how "
                   "much there is to find in the steps, not a policy that could run from what the agent sees.")


def shown_label(label: str, records: Iterable[EpisodeRecord]) -> str:
    """A row's label as tables show it: a privileged baseline's says so."""
    return label + PRIVILEGED if any(r.privileged for r in records if r.label == label) else label


def table1(records: Sequence[EpisodeRecord]) -> Table:
    """Overall results, one row per phase or baseline (the paper's Table 1, extended).

    ``Max PL`` is averaged over scenes, ``TDO``/``TCS`` add up the per-scene values as the
    paper's table does, ``…/ep`` columns are per-episode means with a 95 % interval; with
    several training seeds every value is the mean over seeds and its interval is over seeds.
    The ``± over`` column says which.
    """
    rows = []
    by_label = group(records, "label")
    for label in labels_in_order(records):
        recs = by_label[(label,)]
        row: dict[str, Any] = {"label": shown_label(label, recs), "scenes": len({r.scene_id for r in recs}), "episodes": len(recs),
                               "interval": interval_text(recs)}
        for key in TABLE1_MEASURES:
            row[key] = measure_cell(MEASURES[key], recs)
        rows.append(row)
    return Table(
        "table1",
        "Overall results (Table 1 layout)",
        list(TABLE1_COLUMNS),
        rows,
        note="Max PL: mean over scenes of each scene's largest PL. TDO, TCS: sum over scenes of "
        "each scene's per-episode mean (as the paper adds up). MC = TCS / TDO. '/ep' columns: "
        "mean over episodes. ± is the 95 % Student-t interval over what the row's '± over' says: "
        "training seeds (of the per-seed values) where a row has several, else its episodes "
        "(Max PL: its rooms); a total of one evaluation has none."
        + (PRIVILEGED_NOTE if any(r.privileged for r in records) else ""),
    )


def table2(records: Sequence[EpisodeRecord]) -> Table:
    """Per-scene results: one row per scene, PL/TDO/TCS/MC for each phase or baseline."""
    labels = labels_in_order(records)
    cols = [Column("scene", "Scene")]
    for label in labels:
        shown = shown_label(label, records)
        for key, mkey in TABLE2_MEASURES:
            m = MEASURES[mkey]
            cols.append(Column(f"{label}|{key}", f"{shown} {m.symbol}", m.unit, m.digits))
        cols.append(Column(f"{label}|over", f"{shown} ± over"))
    cells = group(records, "scene_id", "label")
    scenes = list(dict.fromkeys(r.scene_id for r in records))
    rows = []
    for scene in scenes:
        row: dict[str, Any] = {"scene": scene}
        for label in labels:
            recs = cells.get((scene, label))
            if not recs:
                continue
            for key, mkey in TABLE2_MEASURES:
                row[f"{label}|{key}"] = measure_cell(MEASURES[mkey], recs)
            row[f"{label}|over"] = interval_text(recs, keys=())
        rows.append(row)
    return Table(
        "table2",
        "Per-scene results (Table 2 layout)",
        cols,
        rows,
        note="PL, TDO, TCS: mean over the scene's episodes, ± the 95 % interval over its episodes with "
        "several, or over training seeds (of the per-seed means) where a policy has several. "
        "MC = TCS / TDO." + (PRIVILEGED_NOTE if any(r.privileged for r in records) else ""),
    )


def comparisons(records: Sequence[EpisodeRecord]) -> list[Comparison]:
    """Every phase against every baseline, on the start poses both were evaluated from."""
    by_label = group(records, "label")
    labels = labels_in_order(records)
    phases = [lb for lb in labels if by_label[(lb,)][0].phase is not None]
    baselines = [lb for lb in labels if by_label[(lb,)][0].phase is None]
    return [compare(p, by_label[(p,)], shown_label(b, by_label[(b,)]), by_label[(b,)])
            for p in phases for b in baselines]


PAIRED_COLUMNS = [
    Column("label", "Policy"),
    Column("baseline", "Baseline"),
    Column("measure", "Measure"),
    Column("seeds", "Seeds"),
    Column("episodes", "Episodes"),
    Column("over_seeds", "Δ ± over seeds"),
    Column("over_episodes", "Δ ± over episodes"),
    Column("bootstrap", "Δ [bootstrap seeds × episodes]"),
    Column("better", "P(better) [bootstrap]", digits=2),
]


def paired_rows(comps: Sequence[Comparison]) -> list[dict[str, Any]]:
    """One row per comparison and measure: the phase (or arm) and its baseline, the seeds and
    episodes the difference rests on, the difference over seeds, over episodes and bootstrapped
    (formatted in the measure's unit), and P(better) as an interval."""
    rows = []
    for c in comps:
        for key, d in c.differences.items():
            m = MEASURES[key]
            rows.append({"label": c.label, "baseline": c.baseline, "measure": m.header, "seeds": d.seeds,
                         "episodes": d.over_episodes.n, "over_seeds": m.format(d.over_seeds, sign=True),
                         "over_episodes": m.format(d.over_episodes, sign=True),
                         "bootstrap": m.format(d.bootstrap, sign=True), "better": c.better[key]})
    return rows


PAIRED_HEAD = ["measure", "seeds × episodes", "Δ ± over seeds", "Δ ± over episodes", "Δ [bootstrap]"]


def paired_cells(row: Mapping[str, Any]) -> list[str]:
    """A :func:`paired_rows` row as the text cells of a plain table (after :data:`PAIRED_HEAD`'s
    first column, which names the pair, and before the P(better) column)."""
    return [f"{row['label']} − {row['baseline']}", row["measure"], f"{row['seeds']} × {row['episodes']}",
            row["over_seeds"], row["over_episodes"], row["bootstrap"], format_interval(row["better"], 2)]


def paired_table(records: Sequence[EpisodeRecord], comps: Sequence[Comparison] | None = None) -> Table:
    """Each phase minus each baseline, measure by measure, on the same start poses (a baseline
    evaluated once pairs with every seed's episode of the same scene and episode): the mean
    difference with its 95 % interval over training seeds, over episodes, and a stratified
    bootstrap; P(better) as rliable defines it. The note holds the power lines."""
    comps = comparisons(records) if comps is None else comps
    lines = power_lines(comps)
    return Table(
        "paired",
        "Paired differences, each phase minus each baseline",
        list(PAIRED_COLUMNS),
        paired_rows(comps),
        note="Δ: the phase's value minus the baseline's on the same start poses, in the measure's unit "
        "(coverage in points). ± over seeds: 95 % Student-t interval of the per-seed mean differences; "
        "over episodes: of the per-episode differences averaged over seeds; bootstrap: resampling seeds, "
        "then episodes within seed. P(better): the probability that the phase beats the baseline on a "
        "start pose (Mann–Whitney U / (n·m), ties 1/2), with its bootstrap interval."
        + (" Seeds needed for 80 % power (paired t-test, two-sided α = 0.05), from the spread of the "
           "per-seed differences: " + "; ".join(lines) + "." if lines else ""),
    )


def power_lines(comps: Sequence[Comparison], sep: str = " vs ") -> list[str]:
    """One line per comparison and planned effect (:data:`~semx.evaluation.measures.POWER_EFFECTS`):
    the training seeds needed for 80 % power given the observed per-seed variance."""
    return [f"{c.label}{sep}{c.baseline}, {p.text}" for c in comps for p in c.powers]


def room_type(scene_id: str) -> str:
    """The room type of a scene id: the id without its trailing number (``kitchen-07`` → ``kitchen``)."""
    return re.sub(r"[-_]?\d+$", "", scene_id) or scene_id


#: the measures of the per-room-type table
ROOM_TYPE_MEASURES = ("coverage", "unique_instances", "collisions")


def room_type_table(records: Sequence[EpisodeRecord]) -> Table:
    """One row per room type (:func:`room_type`), each policy's coverage, instances and collisions
    over that type's episodes."""
    labels = labels_in_order(records)
    cols = [Column("room_type", "Room type"), Column("episodes", "Episodes per policy")]
    for label in labels:
        shown = shown_label(label, records)
        cols += [Column(f"{label}|{k}", f"{shown} {MEASURES[k].title}", MEASURES[k].unit, MEASURES[k].digits)
                 for k in ROOM_TYPE_MEASURES]
    by_type: dict[tuple[str, str], list[EpisodeRecord]] = {}
    for r in records:
        by_type.setdefault((room_type(r.scene_id), r.label), []).append(r)
    rows = []
    for kind in dict.fromkeys(room_type(r.scene_id) for r in records):
        row: dict[str, Any] = {"room_type": kind}
        for label in labels:
            recs = by_type.get((kind, label))
            if recs:
                row["episodes"] = len(recs)
                for k in ROOM_TYPE_MEASURES:
                    row[f"{label}|{k}"] = measure_cell(MEASURES[k], recs)
        rows.append(row)
    return Table("room_types", "Per room type", cols, rows,
                 note="Mean over the room type's episodes, ± the 95 % interval as in Table 1.")


def evaluation_tables(records: Sequence[EpisodeRecord]) -> list[Table]:
    """Table 1, Table 2 and the paired comparison (when there is a phase and a baseline)."""
    tables = [table1(records), table2(records)]
    comps = comparisons(records)
    if comps:
        tables.append(paired_table(records, comps))
    return tables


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
    if isinstance(v, Interval):
        return v.to_json()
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


def _csv_kind(table: Table, key: str) -> type | None:
    for r in table.rows:
        if isinstance(r.get(key), (Estimate, Interval)):
            return type(r.get(key))
    return None


def _csv_num(v: float) -> Any:
    return "" if math.isnan(v) else v


def to_csv(table: Table) -> str:
    """CSV: an estimate column becomes ``key`` and ``key_ci95``, an interval column ``key``,
    ``key_low`` and ``key_high``."""
    buf = io.StringIO()
    w = csv.writer(buf)
    kinds = {c.key: _csv_kind(table, c.key) for c in table.columns}
    header: list[str] = []
    for c in table.columns:
        kind = kinds[c.key]
        header += ([c.key, f"{c.key}_ci95"] if kind is Estimate else
                   [c.key, f"{c.key}_low", f"{c.key}_high"] if kind is Interval else [c.key])
    w.writerow(header)
    for r in table.rows:
        line: list[Any] = []
        for c in table.columns:
            v, kind = r.get(c.key), kinds[c.key]
            if isinstance(v, Estimate):
                line += [_csv_num(v.mean), _csv_num(v.ci95)]
            elif isinstance(v, Interval):
                line += [_csv_num(v.value), _csv_num(v.low), _csv_num(v.high)]
            else:
                line += ["" if v is None else v] + [""] * (1 if kind is Estimate else 2 if kind is Interval else 0)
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
    from rich.markup import escape
    from rich.table import Table as RichTable

    # the text is the table's own, never rich markup: "[bootstrap]" in a header stays on screen
    t = RichTable(title=escape(table.title), caption=escape(table.note) if table.note else None,
                  caption_justify="left")
    if transpose:
        first, rest = table.columns[0], table.columns[1:]
        t.add_column("")
        for r in table.rows:
            t.add_column(escape(format_value(r.get(first.key))), justify="right")
        for c in rest:
            t.add_row(escape(c.header), *(escape(str(table.cell(r, c))) for r in table.rows))
        return t
    for i, c in enumerate(table.columns):
        t.add_column(escape(c.header), justify="left" if i == 0 else "right", overflow="fold", no_wrap=i == 0)
    for r in table.rows:
        t.add_row(*(escape(str(table.cell(r, c))) for c in table.columns))
    return t


def table2_long(table: Table) -> Table:
    """Table 2 with one row per (scene, policy) instead of one column group per policy."""
    labels = list(dict.fromkeys(c.key.split("|")[0] for c in table.columns[1:]))
    cols = [Column("scene", "Scene"), Column("label", "Policy")] + [
        Column(key, MEASURES[mkey].symbol, MEASURES[mkey].unit, MEASURES[mkey].digits)
        for key, mkey in TABLE2_MEASURES
    ] + [Column("over", "± over")]
    rows = []
    for r in table.rows:
        for label in labels:
            if f"{label}|pl" in r:
                rows.append({"scene": r["scene"], "label": label,
                             **{key: r.get(f"{label}|{key}") for key, _ in TABLE2_MEASURES},
                             "over": r.get(f"{label}|over")})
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
