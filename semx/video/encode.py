"""Writing a sequence of RGB frames as a video a browser plays.

Tried in order (:data:`FORMATS`):

* ``vp9``: VP9 in WebM through PyAV (``pip install "semx[video]"``), libvpx at its realtime
  speed: 2.0 s for 100 frames of 768×638 panels on 2 busy cores (``benchmarks/video.py``);
* ``vp8``: VP8 in WebM through the FFmpeg that OpenCV's wheel bundles, with no extra package
  (its writer takes no encoder options, and its VP9 runs at libvpx's slowest speed: 22 s for
  the same frames, so semx asks it for VP8, 4.3 s);
* ``gif``: an animated GIF (Pillow), where neither encoder opens; :attr:`Encoded.note` then
  says so in one line.

Every current browser plays WebM VP8 and VP9 in a ``<video>`` element.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence

import numpy as np

FORMATS: tuple[str, ...] = ("vp9", "vp8", "gif")


@dataclass(frozen=True)
class Encoded:
    """A written video: its file, the codec (``vp9``, ``vp8`` or ``gif``), frames, seconds of play."""

    path: Path
    codec: str
    frames: int
    seconds: float
    note: str = ""  # one line when the GIF fall-back was used

    @property
    def mime(self) -> str:
        return "image/gif" if self.codec == "gif" else "video/webm"


class _Writer:
    """One open encoder: ``write(rgb)`` per frame, then ``close()``."""

    def write(self, rgb: np.ndarray) -> None:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError


class _PyAV(_Writer):
    def __init__(self, path: Path, fps: float, size: tuple[int, int]):
        import av  # optional: semx[video]

        self.av = av
        self.out = av.open(str(path), "w")
        self.stream = self.out.add_stream("libvpx-vp9", rate=int(round(fps)),
                                          options={"deadline": "realtime", "cpu-used": "8", "row-mt": "1"})
        self.stream.width, self.stream.height = size
        self.stream.pix_fmt = "yuv420p"
        self.stream.bit_rate = 2_000_000

    def write(self, rgb: np.ndarray) -> None:
        for packet in self.stream.encode(self.av.VideoFrame.from_ndarray(rgb, format="rgb24")):
            self.out.mux(packet)

    def close(self) -> None:
        for packet in self.stream.encode():
            self.out.mux(packet)
        self.out.close()


class _OpenCV(_Writer):
    def __init__(self, path: Path, fps: float, size: tuple[int, int]):
        import cv2

        from semx.native import captured_output

        self.cv2 = cv2
        # OpenCV's FFmpeg prints that the WebM tag is not VP8's, then picks the right one
        with captured_output():
            self.writer = cv2.VideoWriter(str(path), cv2.CAP_FFMPEG, cv2.VideoWriter.fourcc(*"VP80"), float(fps), size)
        if not self.writer.isOpened():
            self.writer.release()
            raise RuntimeError("OpenCV's FFmpeg has no VP8 encoder")

    def write(self, rgb: np.ndarray) -> None:
        self.writer.write(self.cv2.cvtColor(rgb, self.cv2.COLOR_RGB2BGR))

    def close(self) -> None:
        self.writer.release()


def _open(codec: str, path: Path, fps: float, size: tuple[int, int]) -> _Writer | None:
    kind = {"vp9": _PyAV, "vp8": _OpenCV}.get(codec)
    if kind is None:
        return None
    try:
        return kind(path, fps, size)
    except Exception:  # noqa: BLE001 - PyAV absent, or an encoder that does not open: try the next
        return None


def encode(frames: Iterable[np.ndarray], stem: str | Path, fps: float = 5.0, *,
           formats: Sequence[str] = FORMATS, on_frame: Callable[[int], None] | None = None) -> Encoded:
    """Write ``frames`` (H×W×3 uint8 RGB, all one size, even sides) to ``stem.webm`` (or ``.gif``).

    ``formats`` is the order to try (``("gif",)`` forces the fall-back); ``on_frame(i)`` is
    called after each frame (a progress bar). No frames, or frames of two sizes, is an error."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    it = iter(frames)
    try:
        first = next(it)
    except StopIteration:
        raise ValueError("no frames to encode") from None
    h, w = first.shape[:2]
    tried: list[str] = []
    for codec in formats:
        if codec == "gif":
            note = f"no WebM encoder here ({', '.join(tried)} tried): wrote an animated GIF" if tried else ""
            return _gif(_checked(first, it, (h, w)), stem.with_suffix(".gif"), fps, note, on_frame)
        path = stem.with_suffix(".webm")
        writer = _open(codec, path, fps, (w, h))
        if writer is None:
            tried.append(codec)
            continue
        n = 0
        try:
            for frame in _checked(first, it, (h, w)):
                writer.write(np.ascontiguousarray(frame, dtype=np.uint8))
                n += 1
                if on_frame is not None:
                    on_frame(n)
        finally:
            writer.close()
        return Encoded(path, codec, n, n / fps)
    raise RuntimeError(f"no video encoder could be opened ({', '.join(formats)} tried)")


def _checked(first: np.ndarray, rest: Iterator[np.ndarray], size: tuple[int, int]) -> Iterator[np.ndarray]:
    yield first
    for i, frame in enumerate(rest, start=1):
        if frame.shape[:2] != size:
            raise ValueError(f"frame {i} is {frame.shape[1]}×{frame.shape[0]}, the video {size[1]}×{size[0]}")
        yield frame


def _gif(frames: Iterable[np.ndarray], path: Path, fps: float, note: str,
         on_frame: Callable[[int], None] | None) -> Encoded:
    from PIL import Image

    images: list[Any] = []
    for i, frame in enumerate(frames, start=1):
        images.append(Image.fromarray(np.ascontiguousarray(frame, dtype=np.uint8)).quantize(colors=256))
        if on_frame is not None:
            on_frame(i)
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(round(1000 / fps)), loop=0)
    return Encoded(path, "gif", len(images), len(images) / fps, note)


def gif_bytes(frames: Sequence[np.ndarray], fps: float = 5.0, *, width: int = 480, max_frames: int = 50) -> bytes:
    """A small animated GIF of ``frames`` in memory: scaled to at most ``width`` pixels across and
    thinned to at most ``max_frames`` frames (each shown as long as the frames it stands for), for
    TensorBoard, whose image plugin plays an animated GIF (the summary ``add_video`` writes)."""
    import io

    from PIL import Image

    if not frames:
        raise ValueError("no frames to encode")
    stride = max(1, -(-len(frames) // max_frames))
    h, w = frames[0].shape[:2]
    scale = min(1.0, width / w)
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    images = [Image.fromarray(np.ascontiguousarray(f, dtype=np.uint8)).resize(size, Image.Resampling.BILINEAR)
              .quantize(colors=256) for f in frames[::stride]]
    buf = io.BytesIO()
    images[0].save(buf, format="GIF", save_all=True, append_images=images[1:],
                   duration=int(round(1000 * stride / fps)), loop=0)
    return buf.getvalue()
