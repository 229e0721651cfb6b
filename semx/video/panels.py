"""One video frame of an episode step, panels side by side.

Top row: the RGB view with the step's detections drawn on it, and the depth (near bright, far
dark, up to ``depth_max``). Second row: the agent's own map and the scene's ground truth
(:mod:`semx.video.maps`). Bottom: a strip with the step, the action, each reward term, the
collision flag and, on a query, the VLM's score and level. The camera panels are the run's
resolution scaled up by a whole factor (nearest neighbour), so each pixel the agent saw stays
one visible block.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import cv2
import numpy as np

#: camera panels are scaled up until they are at least this wide
MIN_PANEL_WIDTH = 320
STRIP_LINE_PX = 18
BACKGROUND = (24, 24, 28)
TEXT = (235, 235, 235)
BOX = (60, 230, 90)


@dataclass
class StepView:
    """What one step showed and did (the video's frame is :func:`compose` of it)."""

    rgb: np.ndarray
    depth: np.ndarray
    depth_max: float
    own_map: np.ndarray  # square RGB images, any size (scaled to the panel)
    truth_map: np.ndarray
    step: int
    action: str
    reward: float = 0.0
    terms: Mapping[str, float] = field(default_factory=dict)
    collided: bool = False
    detections: Sequence[tuple[str, float, tuple[int, int, int, int]]] = ()
    vlm: tuple[float | None, int | None] | None = None  # (score, level) on a query
    title: str = ""


def scale_for(width: int) -> int:
    """The whole factor the camera panels of a ``width``-pixel frame are scaled up by."""
    return max(1, math.ceil(MIN_PANEL_WIDTH / max(1, width)))


def _caption(img: np.ndarray, text: str) -> None:
    cv2.putText(img, text, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(img, text, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, TEXT, 1, cv2.LINE_AA)


def _rgb_panel(view: StepView, k: int) -> np.ndarray:
    img = np.ascontiguousarray(np.repeat(np.repeat(view.rgb[..., :3], k, axis=0), k, axis=1), dtype=np.uint8)
    for label, conf, (x0, y0, x1, y1) in view.detections:
        cv2.rectangle(img, (x0 * k, y0 * k), (x1 * k - 1, y1 * k - 1), BOX, 1)
        cv2.putText(img, f"{label} {conf:.2f}", (x0 * k + 2, max(12, y0 * k - 3)), cv2.FONT_HERSHEY_SIMPLEX, 0.38,
                    BOX, 1, cv2.LINE_AA)
    _caption(img, "RGB + detections")
    return img


def _depth_panel(view: StepView, k: int) -> np.ndarray:
    d = np.clip(view.depth / max(view.depth_max, 1e-6), 0.0, 1.0)
    grey = ((1.0 - d) * 255).astype(np.uint8)
    img = cv2.cvtColor(cv2.applyColorMap(grey, cv2.COLORMAP_VIRIDIS), cv2.COLOR_BGR2RGB)
    img = np.ascontiguousarray(np.repeat(np.repeat(img, k, axis=0), k, axis=1))
    _caption(img, f"depth (0-{view.depth_max:g} m)")
    return img


def _boxed(square: np.ndarray, width: int, height: int, caption: str) -> np.ndarray:
    side = min(width, height)
    img = np.full((height, width, 3), BACKGROUND, dtype=np.uint8)
    scaled = cv2.resize(square, (side, side), interpolation=cv2.INTER_NEAREST)
    x, y = (width - side) // 2, (height - side) // 2
    img[y:y + side, x:x + side] = scaled
    _caption(img, caption)
    return img


def _strip(view: StepView, width: int) -> np.ndarray:
    terms = "  ".join(f"{name} {value:+.3f}" for name, value in view.terms.items())
    lines = [f"{view.title}  step {view.step}  {view.action}  collided: {'yes' if view.collided else 'no'}".strip(),
             f"reward {view.reward:+.3f}" + (f"   raw terms: {terms}" if terms else "")]
    if view.vlm is not None:
        score, level = view.vlm
        lines.append("VLM query: " + ("failed" if score is None else f"score {score:+.2f}, level {level:+d}"
                                      if level is not None else f"score {score:+.2f}"))
    img = np.full((STRIP_LINE_PX * 3 + 8, width, 3), BACKGROUND, dtype=np.uint8)
    for i, line in enumerate(lines):
        cv2.putText(img, line, (8, STRIP_LINE_PX * (i + 1)), cv2.FONT_HERSHEY_SIMPLEX, 0.48, TEXT, 1, cv2.LINE_AA)
    return img


def compose(view: StepView) -> np.ndarray:
    """The frame of ``view``: H×W×3 uint8 RGB (see the module doc). Frames of one episode all
    have the same size, as a video needs."""
    h, w = view.rgb.shape[:2]
    k = scale_for(w)
    ph, pw = h * k, w * k
    top = np.hstack([_rgb_panel(view, k), _depth_panel(view, k)])
    maps = np.hstack([_boxed(view.own_map, pw, ph, "own map (depth + odometry)"),
                      _boxed(view.truth_map, pw, ph, "ground truth")])
    frame = np.vstack([top, maps, _strip(view, 2 * pw)])
    # even sizes: VP9 and most players want them
    return np.ascontiguousarray(frame[: frame.shape[0] // 2 * 2, : frame.shape[1] // 2 * 2])
