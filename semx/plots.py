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

from semx.metrics import EpisodeRecord  # noqa: E402
from semx.protocols import TopDownMap  # noqa: E402

# floor that is reachable, free but unreachable, blocked
_MAP_COLOURS = ListedColormap(["#ffffff", "#e6e6e6", "#9a9a9a"])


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
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def _x_of(rows: Sequence[Mapping[str, Any]]) -> tuple[str, np.ndarray]:
    for key in ("global_step", "step", "env_step", "steps"):
        if all(key in r for r in rows):
            return key, np.array([float(r[key]) for r in rows])
    return "record", np.arange(len(rows), dtype=float)


def training_curves(path: str | Path, rows: Sequence[Mapping[str, Any]], max_panels: int = 8) -> Path | None:
    """Every numeric scalar of ``metrics.jsonl`` against env steps, one panel each.

    Phase boundaries (a change of the ``phase`` field) are drawn as dashed lines. Returns None
    when there is nothing numeric to plot.
    """
    rows = [r for r in rows if isinstance(r, Mapping)]
    if not rows:
        return None
    xkey, _ = _x_of(rows)
    skip = {xkey, "phase", "phase_index", "time", "wall_s", "timestamp", "t"}
    keys: list[str] = []
    for r in rows:
        for k, v in r.items():
            if k not in skip and k not in keys and isinstance(v, (int, float)) and not isinstance(v, bool):
                keys.append(k)
    # the reward and episode measures first, then losses, then the rest
    def rank(k: str) -> tuple[int, str]:
        for i, word in enumerate(("return", "reward", "episode", "coverage", "loss", "q")):
            if word in k:
                return (i, k)
        return (9, k)

    keys = sorted(keys, key=rank)[:max_panels]
    if not keys:
        return None
    ncols = min(4, len(keys))
    nrows = int(math.ceil(len(keys) / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.2 * ncols, 2.4 * nrows), squeeze=False)
    phase_key = next((k for k in ("phase", "phase_index") if any(k in r for r in rows)), None)
    for ax, key in zip(axes.flat, keys):
        pts = [(r.get(xkey, i), r[key]) for i, r in enumerate(rows) if isinstance(r.get(key), (int, float))]
        xs = np.array([p[0] for p in pts], dtype=float)
        ys = np.array([p[1] for p in pts], dtype=float)
        ax.plot(xs, ys, lw=1.0, color="#1f77b4")
        if len(ys) >= 8:
            k = max(2, len(ys) // 10)
            smooth = np.convolve(ys, np.ones(k) / k, mode="valid")
            ax.plot(xs[k - 1:], smooth, lw=1.6, color="#d62728")
        if phase_key:
            prev = None
            for r in rows:
                ph = r.get(phase_key)
                if prev is not None and ph != prev and xkey in r:
                    ax.axvline(float(r[xkey]), color="gray", ls="--", lw=0.8)
                prev = ph
        ax.set_title(key, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.set_xlabel(xkey, fontsize=7)
    for ax in list(axes.flat)[len(keys):]:
        ax.axis("off")
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
