"""Table 3 (the paper's ablation table) and its bar plots (the paper's Fig. 5).

One row per cell: its ID (the figure's "Experiment ID"), Input Shape (``env.state_size``),
Reward Type (the layers its last phase weights), Max PL, TDO and TDC, and Info (the grid's
description). With several seeds a measure is the mean over seeds ± the half-width of its 95 %
Student-t interval (:func:`semx.evaluation.metrics.estimate`); a cell whose every seed failed shows
``failed``. A ``degraded`` trial (trained on broken inputs: a VLM that failed, broken frames) is
left out, counted in Seeds and the table's note, unless ``include_degraded``. The table is a
:class:`semx.evaluation.tables.Table`, so it has the project's CSV, JSON, Markdown and terminal
writers.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping, Sequence

from semx.ablation.grid import Cell
from semx.evaluation.metrics import Estimate, estimate
from semx.evaluation.tables import Column, Table

TABLE3_COLUMNS = [
    Column("id", "ID"),
    Column("input_shape", "Input Shape"),
    Column("reward_type", "Reward Type"),
    Column("max_pl", "Max PL", "m"),
    Column("tdo", "TDO", digits=1),
    Column("tdc", "TDC", digits=1),
    Column("info", "Info"),
    Column("seeds", "Seeds"),
]

#: the measures plotted in Fig. 5, with their axis titles
FIG5_MEASURES = (("max_pl", "Max PL (m)"), ("tdo", "TDO"), ("tdc", "TDC"))


def counted(include_degraded: bool = False) -> tuple[str, ...]:
    """The trial statuses whose measures Table 3 and Fig. 5 use."""
    return ("completed", "degraded") if include_degraded else ("completed",)


def cell_values(cell: Cell, results: Mapping[str, Mapping[str, Any]],
                include_degraded: bool = False) -> dict[str, list[float]]:
    """Per measure, the value of each of the cell's completed seeds (in seed order)."""
    out: dict[str, list[float]] = {k: [] for k, _ in FIG5_MEASURES}
    for t in cell.trials:
        r = results.get(t.key)
        if not r or r.get("status") not in counted(include_degraded):
            continue
        summary = r.get("summary") or {}
        for k in out:
            v = summary.get(k)
            if v is not None:
                out[k].append(float(v))
    return out


def _statuses(cell: Cell, results: Mapping[str, Mapping[str, Any]]) -> list[Any]:
    return [(results.get(t.key) or {}).get("status") for t in cell.trials]


def _seed_note(cell: Cell, results: Mapping[str, Mapping[str, Any]], include_degraded: bool = False) -> str:
    statuses = _statuses(cell, results)
    done = sum(statuses.count(s) for s in counted(include_degraded))
    failed, degraded = statuses.count("failed"), statuses.count("degraded")
    n = len(statuses)
    note = str(n) if done == n else f"{done}/{n}"
    extras = [f"{failed} failed"] if failed else []
    if degraded:
        extras.append(f"{degraded} degraded" + (", included" if include_degraded else ""))
    return note + (f" ({'; '.join(extras)})" if extras else "")


def _degraded_note(cells: Sequence[Cell], results: Mapping[str, Mapping[str, Any]], include_degraded: bool) -> str:
    n = sum(_statuses(c, results).count("degraded") for c in cells)
    if not n:
        return ""
    if include_degraded:
        return f" {n} degraded trial(s) (trained on broken inputs, see their result.json) are included."
    return (f" {n} degraded trial(s) (trained on broken inputs, see their result.json) are left out; "
            "`semx ablate --include-degraded` counts them.")


def table3(cells: Sequence[Cell], results: Mapping[str, Mapping[str, Any]], include_degraded: bool = False) -> Table:
    """Table 3 of the grid's cells from the trials' stored results (by trial key); degraded trials
    are left out (and counted in Seeds and the note) unless ``include_degraded``."""
    rows = []
    for cell in cells:
        values = cell_values(cell, results, include_degraded)
        statuses = _statuses(cell, results)
        row: dict[str, Any] = {"id": cell.id, "input_shape": cell.input_shape, "reward_type": cell.reward_type,
                               "info": cell.info, "seeds": _seed_note(cell, results, include_degraded)}
        done = sum(statuses.count(s) for s in counted(include_degraded))
        for key, _ in FIG5_MEASURES:
            if values[key]:
                row[key] = estimate(values[key])
            elif done:
                row[key] = "/"  # evaluated, but no detector ran (TDO not measured)
            else:
                row[key] = next((s for s in ("failed", "degraded") if s in statuses), None)
        rows.append(row)
    seeds = {len(c.trials) for c in cells}
    per = f"{seeds.pop()} seed(s) per cell" if len(seeds) == 1 else "seeds per cell as listed"
    return Table(
        "table3",
        "Ablation results (Table 3 layout)",
        list(TABLE3_COLUMNS),
        rows,
        note=f"Max PL: mean over the evaluation scenes of each scene's largest PL. TDO, TDC: sum over "
        f"scenes of each scene's per-episode mean. {per}; with several, mean ± 95 % interval over seeds."
        + _degraded_note(cells, results, include_degraded),
    )


def fig5(path: str | Path, cells: Sequence[Cell], results: Mapping[str, Mapping[str, Any]],
         include_degraded: bool = False) -> Path:
    """The paper's Fig. 5: one bar subplot each for Max PL, TDO and TDC over the cells' IDs,
    with the 95 % interval over seeds as error bars and each seed's value as a dot (the same
    trials as :func:`table3`)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.patches import Patch

    n = max(1, len(cells))
    legend_rows = (n + 1) // 2
    legend_h = 0.15 + 0.17 * legend_rows  # inches under the plots for the ID legend
    height = 2.8 + legend_h
    fig, axes = plt.subplots(1, 3, figsize=(max(9.0, 3 * (1.0 + 0.4 * n)), height), squeeze=False)
    x = np.arange(len(cells))
    colours = [matplotlib.colormaps["tab10"]((c.id - 1) % 10) for c in cells]
    for ax, (key, title) in zip(axes[0], FIG5_MEASURES):
        means, errs, highest = [], [], 0.0
        for i, cell in enumerate(cells):
            vals = cell_values(cell, results, include_degraded)[key]
            e = estimate(vals) if vals else Estimate(math.nan, math.nan, 0)
            means.append(0.0 if math.isnan(e.mean) else e.mean)
            errs.append(0.0 if math.isnan(e.ci95) else e.ci95)
            highest = max([highest, means[-1] + errs[-1], *vals])
            if len(vals) > 1:
                ax.scatter(np.full(len(vals), i) + np.linspace(-0.15, 0.15, len(vals)), vals, s=10,
                           color="black", zorder=3, lw=0)
            if not vals:
                ax.text(i, 0, "n/a", ha="center", va="bottom", fontsize=7, color="gray")
        ax.bar(x, means, yerr=errs if any(errs) else None, capsize=3, color=colours, edgecolor="black", lw=0.5)
        ax.set_title(title, fontsize=10)
        ax.set_xticks(x)
        ax.set_xticklabels([str(c.id) for c in cells], fontsize=8)
        ax.set_xlabel("Experiment ID", fontsize=8)
        ax.set_ylim(0, highest * 1.1 if highest > 0 else 1.0)
        ax.tick_params(axis="y", labelsize=7)
        ax.grid(axis="y", lw=0.3, alpha=0.6)
        ax.set_axisbelow(True)
    handles = [Patch(facecolor=col, edgecolor="black", lw=0.5) for col in colours]
    labels = [f"{c.id}: {c.input_shape}, {c.reward_type}" + (f" ({c.info})" if c.info else "") for c in cells]
    fig.legend(handles, labels, loc="lower center", ncol=2 if n > 1 else 1, fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, legend_h / height, 1, 1))
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
