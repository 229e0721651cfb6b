"""Figures, drawn with matplotlib's Agg backend into PNG files.

* :func:`trajectory_figure`: the paper's Fig. 4: for each chosen scene a row, for each phase (and
  baseline) a column, the episode's path on the scene's top-down map, with the start, the end,
  the steps with detections and the VLM queries marked.
* :func:`training_curves`: scalars from a run's ``metrics.jsonl`` against env steps.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402
from scipy import stats as scipy_stats  # noqa: E402

from semx.evaluation.metrics import EpisodeRecord  # noqa: E402
from semx.protocols import TopDownMap  # noqa: E402

# floor that is reachable, free but unreachable, blocked
_MAP_COLOURS = ListedColormap(["#ffffff", "#e6e6e6", "#9a9a9a"])


def _save(fig: Any, path: str | Path, dpi: int) -> Path:
    """Lay out, write the PNG (creating its folder) and free the figure."""
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


def _map_image(top: TopDownMap) -> np.ndarray:
    img = np.ones(top.occupancy.shape, dtype=np.int8)
    img[np.asarray(top.reachable, dtype=bool)] = 0
    img[np.asarray(top.occupancy, dtype=bool)] = 2
    return img


def _extent(top: TopDownMap) -> tuple[float, float, float, float]:
    h, w = top.occupancy.shape
    x0, y0 = top.origin
    return (x0, x0 + w * top.cell_size, y0, y0 + h * top.cell_size)


def draw_map(ax: Any, top: TopDownMap, objects: bool = True) -> None:
    """The top-down map in world metres (x right, y up), with the outline and object labels."""
    ax.imshow(_map_image(top), origin="lower", extent=_extent(top), cmap=_MAP_COLOURS, vmin=0, vmax=2,
              interpolation="nearest")
    if top.outline:
        xs = [p[0] for p in top.outline] + [top.outline[0][0]]
        ys = [p[1] for p in top.outline] + [top.outline[0][1]]
        ax.plot(xs, ys, color="black", lw=1.2)
    if objects and top.objects:
        ox = [o[2] for o in top.objects]
        oy = [o[3] for o in top.objects]
        ax.scatter(ox, oy, s=6, c="#4c72b0", marker="s", alpha=0.6, lw=0)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    _scale_bar(ax, top)


def _scale_bar(ax: Any, top: TopDownMap, length_m: float = 1.0) -> None:
    """A 1 m bar in the lower-left corner, so a reader can judge distances without ticks."""
    x0, x1, y0, y1 = _extent(top)
    pad = 0.04 * max(x1 - x0, y1 - y0)
    ax.plot([x0 + pad, x0 + pad + length_m], [y0 + pad, y0 + pad], color="black", lw=2.0, solid_capstyle="butt")
    ax.text(x0 + pad + length_m / 2, y0 + 1.6 * pad, f"{length_m:g} m", ha="center", va="bottom", fontsize=6)


def draw_path(ax: Any, rec: EpisodeRecord, show_legend: bool = False) -> None:
    tr = np.asarray(rec.trace, dtype=np.float64)
    if not len(tr):
        return
    ax.plot(tr[:, 0], tr[:, 1], color="#d62728", lw=1.4, alpha=0.9, label="path")
    ax.scatter([tr[0, 0]], [tr[0, 1]], s=36, c="#2ca02c", marker="o", zorder=5, label="start")
    ax.scatter([tr[-1, 0]], [tr[-1, 1]], s=36, c="black", marker="X", zorder=5, label="end")
    # start heading
    ax.annotate("", xy=(tr[0, 0] + 0.35 * math.cos(tr[0, 2]), tr[0, 1] + 0.35 * math.sin(tr[0, 2])),
                xytext=(tr[0, 0], tr[0, 1]), arrowprops=dict(arrowstyle="->", color="#2ca02c", lw=1.2))
    if rec.detect_steps:
        idx = np.array([i for i, _ in rec.detect_steps])
        cnt = np.array([n for _, n in rec.detect_steps], dtype=float)
        ax.scatter(tr[idx, 0], tr[idx, 1], s=6 + 6 * cnt, facecolors="none", edgecolors="#ff7f0e",
                   lw=0.8, zorder=4, label="detections")
    if rec.query_steps:
        q = np.array(rec.query_steps)
        ax.scatter(tr[q, 0], tr[q, 1], s=60, c="#9467bd", marker="*", zorder=6, label="VLM query")
    if show_legend:
        ax.legend(loc="upper left", fontsize=6, framealpha=0.8)


def trajectory_figure(
    path: str | Path,
    maps: Mapping[str, TopDownMap],
    records: Sequence[EpisodeRecord],
    scenes: Sequence[str],
    labels: Sequence[str],
    episode: int = 0,
) -> Path:
    """Fig. 4 layout: one row per scene, one column per label; each panel one episode's path."""
    pick = {(r.scene_id, r.label): r for r in records if r.episode == episode}
    scenes = [s for s in scenes if s in maps]
    nrows, ncols = max(1, len(scenes)), max(1, len(labels))
    fig, axes = plt.subplots(nrows, ncols, figsize=(2.8 * ncols, 2.8 * nrows), squeeze=False)
    for i, scene in enumerate(scenes):
        for j, label in enumerate(labels):
            ax = axes[i][j]
            draw_map(ax, maps[scene])
            rec = pick.get((scene, label))
            if rec is not None:
                draw_path(ax, rec, show_legend=(i == 0 and j == 0))
                ax.set_xlabel(
                    f"PL {rec.path_length_m:.2f} m · TDO {rec.tdo} · cov {100 * rec.coverage:.0f}%",
                    fontsize=7,
                )
            if i == 0:
                ax.set_title(label, fontsize=9)
            if j == 0:
                ax.set_ylabel(scene, fontsize=9)
    return _save(fig, path, dpi=120)


def _series(rows: Sequence[Mapping[str, Any]]) -> tuple[dict[str, list[tuple[float, float]]], list[float]]:
    """Numeric series keyed by name, and the steps where a phase ended.

    Records of ``type: episode`` give ``episode/<field>`` (dict fields one level deep, e.g.
    ``episode/terms/geometric``); other records give their own scalar keys.
    """
    out: dict[str, list[tuple[float, float]]] = {}
    ends: list[float] = []
    skip = {"step", "phase", "episode", "type", "name", "scene", "time", "wall_s"}
    for i, r in enumerate(rows):
        if not isinstance(r, Mapping):
            continue
        x = float(r.get("step", r.get("global_step", i)))
        kind = r.get("type")
        if kind == "phase_end":
            ends.append(x)
            continue
        prefix = "episode/" if kind == "episode" else ""
        for k, v in r.items():
            if k in skip:
                continue
            if isinstance(v, Mapping):
                for k2, v2 in v.items():
                    if isinstance(v2, (int, float)) and not isinstance(v2, bool):
                        out.setdefault(f"{prefix}{k}/{k2}", []).append((x, float(v2)))
            elif isinstance(v, (int, float)) and not isinstance(v, bool):
                out.setdefault(f"{prefix}{k}", []).append((x, float(v)))
    return out, ends


_ORDER = ("episode/return", "episode/length", "episode/collisions", "episode/vlm_queries",
          "losses/critic", "losses/actor", "losses/q", "charts/steps_per_second")


def training_curves(path: str | Path, rows: Sequence[Mapping[str, Any]], max_panels: int = 8) -> Path | None:
    """Scalars of a run's ``metrics.jsonl`` against env steps, one panel each, with a moving
    average and the phase ends as dashed lines. None when there is nothing to plot."""
    series, ends = _series(rows)
    series = {k: v for k, v in series.items() if len(v) >= 2}
    if not series:
        return None

    def rank(k: str) -> tuple[int, str]:
        for i, prefix in enumerate(_ORDER):
            if k.startswith(prefix):
                return (i, k)
        return (len(_ORDER) + (0 if k.startswith("episode/terms") else 1), k)

    keys = sorted(series, key=rank)[:max_panels]
    ncols = min(4, len(keys))
    nrows = int(math.ceil(len(keys) / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.2 * ncols, 2.4 * nrows), squeeze=False)
    for ax, key in zip(axes.flat, keys):
        xs = np.array([p[0] for p in series[key]])
        ys = np.array([p[1] for p in series[key]])
        ax.plot(xs, ys, lw=0.8, color="#1f77b4", alpha=0.6)
        if len(ys) >= 8:
            k = max(2, len(ys) // 10)
            ax.plot(xs[k - 1:], np.convolve(ys, np.ones(k) / k, mode="valid"), lw=1.6, color="#d62728")
        for x in ends[:-1]:
            ax.axvline(x, color="gray", ls="--", lw=0.8)
        ax.set_title(key, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.set_xlabel("env step", fontsize=7)
    for ax in list(axes.flat)[len(keys):]:
        ax.axis("off")
    return _save(fig, path, dpi=110)


def coverage_figure(path: str | Path, records: Sequence[EpisodeRecord], labels: Sequence[str]) -> Path | None:
    """Coverage against steps: per label the mean curve over its episodes, a band of ±1 standard
    error over episodes, and the area under the curve (mean coverage over steps 1..T) in the
    legend. None when no record has a curve (records written before curves were kept)."""
    curves: dict[str, np.ndarray] = {}
    for label in labels:
        rows = [r.coverage_curve for r in records if r.label == label and r.coverage_curve]
        if rows:
            n = min(len(c) for c in rows)  # an episode that ended early is cut to the shortest
            curves[label] = 100.0 * np.asarray([c[:n] for c in rows], dtype=float)
    if not curves:
        return None
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for label, arr in curves.items():
        mean = arr.mean(axis=0)
        se = scipy_stats.sem(arr, axis=0) if len(arr) > 1 else np.zeros_like(mean)
        steps = np.arange(len(mean))
        auc = float(arr[:, 1:].mean()) if arr.shape[1] > 1 else float(mean[0])
        ax.plot(steps, mean, lw=1.6, label=f"{label} (AUC {auc:.1f} %, {len(arr)} episodes)")
        ax.fill_between(steps, mean - se, mean + se, alpha=0.2)
    ax.set_xlabel("step")
    ax.set_ylabel("coverage (% of reachable floor)")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title("Coverage against steps (mean ± 1 s.e. over episodes)", fontsize=9)
    return _save(fig, path, 120)
