"""Episode videos: what the agent saw, chose and earned, step by step.

* :mod:`semx.video.recorder`: :class:`EpisodeRecorder`, fed by an episode loop;
* :mod:`semx.video.panels`: one frame of panels per step;
* :mod:`semx.video.maps`: the own map (display only, from depth and odometry) and the ground truth;
* :mod:`semx.video.encode`: VP9/WebM through OpenCV's FFmpeg, an animated GIF where it cannot.
"""

from semx.video.encode import Encoded, encode
from semx.video.recorder import EpisodeRecorder

__all__ = ["Encoded", "EpisodeRecorder", "encode"]
