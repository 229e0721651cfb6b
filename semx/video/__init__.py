"""Episode videos: what the agent saw, chose and earned, step by step.

* :mod:`semx.video.recorder`: :class:`EpisodeRecorder`, fed by an episode loop;
* :mod:`semx.video.panels`: one frame of panels per step;
* :mod:`semx.video.maps`: the own map (display only, from depth and odometry) and the ground truth;
* :mod:`semx.video.encode`: VP9/WebM (PyAV) or VP8/WebM (OpenCV's FFmpeg), an animated GIF where
  neither opens; :func:`gif_bytes`, a small GIF in memory for TensorBoard.
"""

from semx.video.encode import Encoded, encode, gif_bytes
from semx.video.recorder import EpisodeRecorder

__all__ = ["Encoded", "EpisodeRecorder", "encode", "gif_bytes"]
