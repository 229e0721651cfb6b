"""Recording an episode of any policy as a video (:mod:`semx.video.panels`, :mod:`semx.video.encode`).

:class:`EpisodeRecorder` is fed what an episode loop already has: the env after ``reset`` and
after each ``step`` with the step's ``info``. It reads only what the env exposes to every
policy (``env.last_frame``, the detections of the step, the reward terms, the VLM result), so
recording changes nothing the episode does. Each step's panels are composed when it happens
(the own map grows step by step); :meth:`write` encodes them.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from semx.protocols import Action, Frame, TopDownMap
from semx.video.encode import Encoded, encode
from semx.video.maps import DisplayMap, own_map_image, truth_map_image, window_of
from semx.video.panels import StepView, compose, scale_for

ACTION_LABELS = {Action.ROTATE_LEFT: "RotateLeft", Action.MOVE_FORWARD: "MoveForward",
                 Action.ROTATE_RIGHT: "RotateRight", Action.QUERY: "VLM-Query"}


class EpisodeRecorder:
    """The frames of one episode's video (see the module doc); ``title`` heads each strip."""

    def __init__(self, env: Any, title: str = "", truth: TopDownMap | None = None):
        base = getattr(env, "unwrapped", env)
        self.env = base
        self.title = title
        self.depth_max = float(getattr(base, "depth_max_m", 5.0))
        self.frames: list[np.ndarray] = []
        self._map = DisplayMap(base.camera)
        self._given = truth  # the scene's map, when the caller has it already
        self._truth: TopDownMap | None = truth
        self._found: set[int] = set()
        self._size = 0

    def _truth_map(self) -> TopDownMap | None:
        scene = getattr(self.env, "scene", None)
        try:
            return scene.top_down() if scene is not None and hasattr(scene, "top_down") else None
        except Exception:  # noqa: BLE001 - a scene without a map gets a blank panel, not a failed episode
            return None

    def reset(self) -> None:
        """After ``env.reset``: the start frame."""
        frame: Frame = self.env.last_frame
        self.frames.clear()
        self._map = DisplayMap(self.env.camera)
        self._truth = self._given if self._given is not None else self._truth_map()
        self._found = set()
        self._size = frame.depth.shape[0] * scale_for(frame.depth.shape[1])
        self._add(frame, step=0, action="start", info={})

    def step(self, info: Mapping[str, Any], reward: float) -> None:
        """After ``env.step``, with its ``info`` and reward."""
        frame: Frame = self.env.last_frame
        action = ACTION_LABELS.get(Action(int(info.get("action", 0))), str(info.get("action")))
        self._add(frame, step=len(self.frames), action=action, info=info, reward=reward)

    def _add(self, frame: Frame, step: int, action: str, info: Mapping[str, Any], reward: float = 0.0) -> None:
        collided = bool(info.get("collided", False))
        if action != "VLM-Query":  # a query shows the frame of the step before: nothing new to map
            self._map.update(frame, collided)
        detections: list[tuple[str, float, tuple[int, int, int, int]]] = []
        found = info.get("detections")  # the evaluator's measuring detector, where it ran
        if found is None and info.get("detector_ran"):
            found = getattr(getattr(self.env, "perception", None), "last_detections", None)
        if found:
            for d in found:
                x0, y0, x1, y1 = (int(v) for v in d.bbox)
                detections.append((str(d.label), float(d.confidence), (x0, y0, x1, y1)))
                if d.instance_id >= 0:
                    self._found.add(int(d.instance_id))
        vlm = None
        result = info.get("vlm")
        if result is not None:
            metrics = info.get("reward_metrics") or {}
            level = next((int(v) for k, v in metrics.items() if k.endswith("/level")), None)
            vlm = (float(result.score) if getattr(result, "ok", False) and result.score is not None else None, level)
        terms = {k: float(v) for k, v in (info.get("reward_terms") or {}).items()}
        window = window_of(self._truth, self._map.path)
        view = StepView(
            rgb=frame.rgb, depth=frame.depth, depth_max=self.depth_max,
            own_map=own_map_image(self._map, window, self._size),
            truth_map=truth_map_image(self._truth, self._map.path, frame.pose, window, self._size, self._found),
            step=step, action=action, reward=float(reward), terms=terms,
            collided=collided, detections=detections, vlm=vlm, title=self.title,
        )
        self.frames.append(compose(view))

    def write(self, stem: str | Path, fps: float = 5.0, on_frame: Callable[[int], None] | None = None) -> Encoded:
        """Encode the episode to ``stem.webm`` (or ``stem.gif``, see :func:`semx.video.encode.encode`)."""
        return encode(self.frames, stem, fps, on_frame=on_frame)
