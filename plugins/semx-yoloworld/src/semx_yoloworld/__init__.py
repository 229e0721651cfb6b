"""semx-yoloworld: the paper's YOLO-World detector as a semx detector plugin."""

from semx_yoloworld.detector import YoloWorldDetector

__all__ = ["YoloWorldDetector"]
