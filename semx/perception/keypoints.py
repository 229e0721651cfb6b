"""Keypoints from OpenCV on an RGB frame: ORB (default), FAST, GFTT or SIFT.

:class:`KeypointExtractor` builds the OpenCV detector once and returns keypoint positions as an
``(N, 2)`` float array of ``(x, y)`` pixel coordinates (column, row), strongest first and at
most ``max_features`` of them. Every method is deterministic for a given image.
"""

from __future__ import annotations

from typing import Any, Literal

import cv2
import numpy as np

from semx.errors import SemxError

#: OpenCV's stubs leave out the feature-detector factories and KeyPoint_convert
_cv2: Any = cv2

KeypointMethod = Literal["orb", "fast", "gftt", "sift"]
METHODS: tuple[str, ...] = ("orb", "fast", "gftt", "sift")


class KeypointExtractor:
    """Detect keypoints with one of OpenCV's classic detectors.

    * ``orb``: ``cv2.ORB_create(nfeatures=max_features)`` (FAST corners ranked by Harris score,
      over an 8-level pyramid).
    * ``fast``: ``cv2.FastFeatureDetector_create(threshold=fast_threshold)`` with non-max
      suppression; the ``max_features`` strongest responses are kept.
    * ``gftt``: Shi-Tomasi "good features to track" (``cv2.GFTTDetector_create``).
    * ``sift``: ``cv2.SIFT_create(nfeatures=max_features)``.
    """

    def __init__(self, method: str = "orb", max_features: int = 500, fast_threshold: int = 20):
        method = method.lower()
        if method not in METHODS:
            raise SemxError(f"keypoint method {method!r} is not one of {', '.join(METHODS)}")
        if max_features < 1:
            raise SemxError(f"keypoint max_features must be >= 1, got {max_features}")
        self.method = method
        self.max_features = int(max_features)
        if method == "orb":
            self._det = _cv2.ORB_create(nfeatures=self.max_features)
        elif method == "fast":
            self._det = _cv2.FastFeatureDetector_create(threshold=int(fast_threshold), nonmaxSuppression=True)
        elif method == "gftt":
            self._det = _cv2.GFTTDetector_create(maxCorners=self.max_features, qualityLevel=0.01, minDistance=3)
        else:
            self._det = _cv2.SIFT_create(nfeatures=self.max_features)

    def __call__(self, rgb: np.ndarray) -> np.ndarray:
        """``(N, 2)`` float32 array of ``(x, y)`` keypoint positions, strongest first."""
        img = np.asarray(rgb)
        if img.ndim == 3:
            if img.shape[2] == 4:
                img = img[..., :3]
            gray = cv2.cvtColor(np.ascontiguousarray(img, dtype=np.uint8), cv2.COLOR_RGB2GRAY)
        elif img.ndim == 2:
            gray = np.ascontiguousarray(img, dtype=np.uint8)
        else:
            raise SemxError(f"keypoints need an H×W×3 RGB or H×W grey image, got shape {img.shape}")
        kps = self._det.detect(gray, None)
        if not kps:
            return np.zeros((0, 2), dtype=np.float32)
        # strongest first (a stable sort, so ties keep OpenCV's order), in NumPy: the Python
        # sort and list of points took a third of this call at 320x240
        pts = _cv2.KeyPoint_convert(kps).reshape(-1, 2).astype(np.float32, copy=False)
        response = np.fromiter((k.response for k in kps), dtype=np.float32, count=len(kps))
        order = np.argsort(-response, kind="stable")[: self.max_features]
        strongest: np.ndarray = pts[order]
        return strongest
