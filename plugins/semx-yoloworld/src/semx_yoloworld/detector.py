"""``yolo-world``: Ultralytics YOLO-World, the open-vocabulary detector the paper uses.

The vocabulary is the scene's object classes, given through :meth:`set_vocabulary` and passed
to ``model.set_classes``. Weights come from the local file named by ``params.weights``; this
plugin never asks for a download (see the README for what Ultralytics itself may fetch).
A host or a test may inject a ready model object with ``model=``; it must offer
``set_classes(list[str])`` and ``predict(image_bgr, **kwargs) -> [result]`` where ``result.boxes``
has ``xyxy``, ``conf`` and ``cls`` arrays (torch tensors or NumPy) and ``result.names`` maps
class index to name, as Ultralytics' ``YOLOWorld`` does.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np
from pydantic import Field, model_validator

from semx.errors import PluginError
from semx.protocols import Detection, Frame, PluginContext, PluginParams
from semx.spec import CrossFieldError, FieldProblem


_WEIGHTS_HELP = ("required: set it to the local path of a YOLO-World .pt file, e.g. "
                 "yolov8s-worldv2.pt (nothing is downloaded)")


def _array(x: Any) -> np.ndarray:
    for step in ("detach", "cpu", "numpy"):
        if hasattr(x, step):
            x = getattr(x, step)()
    return np.asarray(x)


class YoloWorldDetector:
    """Open-vocabulary detections from YOLO-World on the RGB frame."""

    class Params(PluginParams):
        weights: str = Field(
            ..., description="Local path of the YOLO-World weights (e.g. yolov8s-worldv2.pt); required, "
            "nothing is downloaded."
        )
        device: str = Field("cpu", description="Torch device for inference, e.g. cpu or cuda:0.")
        conf: float = Field(0.1, ge=0.0, le=1.0, description="Ultralytics confidence threshold.")
        iou: float = Field(0.5, ge=0.0, le=1.0, description="NMS IoU threshold.")
        imgsz: int = Field(640, ge=32, le=4096, description="Inference image size.")
        max_det: int = Field(100, ge=1, le=10_000, description="Most detections per frame.")

        @model_validator(mode="before")
        @classmethod
        def _weights_given(cls, data: Any) -> Any:
            # a CrossFieldError puts each message on its field (semx's per-field problem lines)
            if isinstance(data, dict):
                w = data.get("weights")
                if "weights" not in data or w is None or (isinstance(w, str) and not w.strip()):
                    raise CrossFieldError([FieldProblem("weights", _WEIGHTS_HELP)])
                if isinstance(w, str) and w.strip().startswith("<") and w.strip().endswith(">"):
                    raise CrossFieldError([FieldProblem("weights", f"{w.strip()} is a placeholder; {_WEIGHTS_HELP}")])
            return data

    def __init__(self, params: "YoloWorldDetector.Params", ctx: PluginContext | None = None, *, model: Any = None):
        self.params = params
        self.vocabulary: list[str] = []
        if model is None:
            model = self._load(params)
        self.model = model

    def __repr__(self) -> str:
        return f"YoloWorldDetector(weights={self.params.weights!r}, device={self.params.device!r})"

    @staticmethod
    def _load(params: "YoloWorldDetector.Params") -> Any:
        path = Path(params.weights).expanduser()
        if not path.is_file():
            raise PluginError(
                f"detector 'yolo-world': detector.params.weights: no weights file at {params.weights!r}; "
                "give the local path of a YOLO-World .pt file (nothing is downloaded)",
                kind="detector", name="yolo-world",
            )
        try:
            from ultralytics import YOLOWorld
        except ImportError:
            raise PluginError(
                "detector 'yolo-world' needs Ultralytics: pip install 'semx-yoloworld[ultralytics]'",
                kind="detector", name="yolo-world",
            ) from None
        return YOLOWorld(str(path))

    def set_vocabulary(self, classes: Sequence[str]) -> None:
        classes = list(dict.fromkeys(classes))  # unique, order kept
        if classes and classes != self.vocabulary:
            self.model.set_classes(classes)  # re-encodes the text prompts: only when they change
        self.vocabulary = classes

    def reset(self, seed: int) -> None:
        """YOLO-World inference is deterministic; nothing to reseed."""

    def detect(self, frame: Frame) -> list[Detection]:
        if not self.vocabulary:
            raise PluginError(
                "detector 'yolo-world': set_vocabulary() must be called before detect()",
                kind="detector", name="yolo-world",
            )
        p = self.params
        bgr = np.ascontiguousarray(frame.rgb[..., :3][..., ::-1])
        results = self.model.predict(bgr, conf=p.conf, iou=p.iou, imgsz=p.imgsz, max_det=p.max_det,
                                     device=p.device, verbose=False)
        if not results:
            return []
        res = results[0]
        boxes = res.boxes
        xyxy, conf, cls = _array(boxes.xyxy).reshape(-1, 4), _array(boxes.conf).ravel(), _array(boxes.cls).ravel()
        names = getattr(res, "names", None) or dict(enumerate(self.vocabulary))
        h, w = frame.rgb.shape[:2]
        out = []
        for (x0, y0, x1, y1), c, k in zip(xyxy, conf, cls):
            label = names.get(int(k)) if isinstance(names, dict) else names[int(k)]
            if label is None:
                continue
            box = (int(max(0, np.floor(x0))), int(max(0, np.floor(y0))),
                   int(min(w, np.ceil(x1))), int(min(h, np.ceil(y1))))
            out.append(Detection(str(label), float(c), box, -1))
        return out
