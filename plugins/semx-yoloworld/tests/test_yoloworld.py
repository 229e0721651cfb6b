"""The yolo-world plugin with an injected stand-in model (no YOLO-World weights ship here)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

HERE = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(HERE / "src"))

from semx_yoloworld.detector import YoloWorldDetector  # noqa: E402

from semx.errors import PluginError  # noqa: E402
from semx.protocols import Frame, Pose  # noqa: E402
from semx.registry import protocol_problems  # noqa: E402


class StandIn:
    """Behaves like ultralytics.YOLOWorld: set_classes, then predict -> [Results]."""

    def __init__(self):
        self.classes, self.calls, self.set_calls = [], [], 0

    def set_classes(self, classes):
        self.classes = list(classes)
        self.set_calls += 1

    def predict(self, image, **kw):
        self.calls.append((image, kw))
        boxes = SimpleNamespace(
            xyxy=np.array([[10.4, 5.2, 50.7, 40.1], [-3.0, 100.0, 400.0, 300.0]]),
            conf=np.array([0.82, 0.31]),
            cls=np.array([1.0, 0.0]),
        )
        return [SimpleNamespace(boxes=boxes, names=dict(enumerate(self.classes)))]


def frame():
    rgb = np.zeros((240, 320, 3), np.uint8)
    rgb[..., 0] = 255  # pure red in RGB
    return Frame(rgb=rgb, depth=np.ones((240, 320), np.float32), seg=-np.ones((240, 320), np.int32), pose=Pose(0, 0, 0))


def test_detections_from_the_model():
    model = StandIn()
    det = YoloWorldDetector(YoloWorldDetector.Params(weights="injected.pt", conf=0.2, device="cpu"), None, model=model)
    assert protocol_problems("detector", det) == []
    det.set_vocabulary(["sofa", "chair", "chair"])
    det.set_vocabulary(["sofa", "chair"])
    assert model.classes == ["sofa", "chair"] and model.set_calls == 1  # re-encoded only on change
    out = det.detect(frame())
    assert [(d.label, d.confidence) for d in out] == [("chair", pytest.approx(0.82)), ("sofa", pytest.approx(0.31))]
    assert out[0].bbox == (10, 5, 51, 41)
    assert out[1].bbox == (0, 100, 320, 240)  # clipped to the frame
    image, kw = model.calls[0]
    assert image[0, 0, 2] == 255 and image[0, 0, 0] == 0  # BGR, as Ultralytics expects
    assert kw["conf"] == 0.2 and kw["device"] == "cpu" and kw["verbose"] is False


def test_detect_needs_a_vocabulary():
    det = YoloWorldDetector(YoloWorldDetector.Params(weights="injected.pt"), None, model=StandIn())
    with pytest.raises(PluginError, match="set_vocabulary"):
        det.detect(frame())


def test_missing_weights_is_a_clear_error(tmp_path):
    with pytest.raises(PluginError, match="params.weights"):
        YoloWorldDetector(YoloWorldDetector.Params(weights=str(tmp_path / "none.pt")), None)


@pytest.mark.parametrize("params", [{}, {"weights": ""}, {"weights": "<path to yolov8s-worldv2.pt>"}],
                         ids=["absent", "empty", "placeholder"])
def test_weights_are_required_and_a_placeholder_is_refused(params):
    from semx.errors import SpecError
    from semx.registry import Registry

    reg = Registry()
    reg.register("detector", "yw-under-test", YoloWorldDetector)
    with pytest.raises(SpecError) as info:
        reg.validate_params("detector", "yw-under-test", params, path="detector.params")
    (line,) = info.value.lines()
    assert line.startswith("<spec>: detector.params.weights: ") and "local path" in line


def test_paper_example_fails_validation_on_the_weights_placeholder_only():
    from semx.errors import Problem
    from semx.registry import Registry, spec_plugin_problems
    from semx.spec import load_spec

    reg = Registry()
    if "yolo-world" not in reg.names("detector"):
        reg.register("detector", "yolo-world", YoloWorldDetector)
    paper = HERE.parents[1] / "examples" / "paper.yaml"
    problems = spec_plugin_problems(load_spec(paper), reg, source=str(paper))
    assert [p.path for p in problems] == ["detector.params.weights"]
    assert "placeholder" in problems[0].message
    assert isinstance(problems[0], Problem)


def test_entry_point_is_found_when_installed(tmp_path, monkeypatch):
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
                    "--target", str(tmp_path), str(HERE)], check=True, capture_output=True)
    monkeypatch.syspath_prepend(str(tmp_path))
    from semx.registry import Registry

    reg = Registry()
    assert "yolo-world" in reg.names("detector")
    assert reg.info("detector", "yolo-world").dist == "semx-yoloworld"
    assert reg.load("detector", "yolo-world").__name__ == "YoloWorldDetector"
