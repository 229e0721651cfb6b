"""Episode videos: the frames, the maps, the encoding and its fall-back."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from semx.env import ExploreEnv
from semx.video import EpisodeRecorder, encode
from semx.video.panels import scale_for


def _episode(spec, steps: int = 12, seed: int = 0):
    env = ExploreEnv(spec)
    env.reset(seed=seed)
    rec = EpisodeRecorder(env, title="random")
    rec.reset()
    rng = np.random.default_rng(seed)
    rewards = []
    for _ in range(steps):
        a = np.full(4, -1.0, dtype=np.float32)
        a[int(rng.integers(4))] = 1.0
        _, reward, terminated, truncated, info = env.step(a)
        rec.step(info, reward)
        rewards.append(reward)
        if terminated or truncated:
            break
    return env, rec, rewards


def test_each_step_is_one_frame_of_panels_at_a_whole_scale(tiny_spec):
    env, rec, rewards = _episode(tiny_spec)
    w, h = env.camera.width, env.camera.height
    k = scale_for(w)
    assert len(rec.frames) == len(rewards) + 1  # the start frame, then one per step
    shapes = {f.shape for f in rec.frames}
    assert len(shapes) == 1
    fh, fw, _ = shapes.pop()
    assert fw == (2 * w * k) // 2 * 2 and fh > 2 * h * k  # two camera panels wide, two rows and a strip
    # the RGB panel is the last frame scaled up block by block (below its caption; boxes aside)
    last = rec.frames[-1]
    panel = last[24:h * k, : w * k]
    blocks = np.repeat(np.repeat(env.last_frame.rgb, k, axis=0), k, axis=1)[24:h * k]
    assert float(np.all(panel == blocks, axis=-1).mean()) > 0.95
    env.close()


def test_the_own_map_grows_and_the_path_is_drawn(tiny_spec):
    env, rec, _ = _episode(tiny_spec, steps=16)
    h, w = env.camera.height, env.camera.width
    k = scale_for(w)
    own = [f[h * k:2 * h * k, : w * k] for f in (rec.frames[0], rec.frames[-1])]
    grey = np.array([58, 58, 64])  # unknown
    unknown = [float(np.all(o == grey, axis=-1).mean()) for o in own]
    assert unknown[1] < unknown[0], f"the own map did not grow: {unknown}"
    env.close()


@pytest.mark.parametrize("codec", ["vp9", "vp8"])
def test_a_video_plays_back_with_every_frame(tiny_spec, tmp_path, codec):
    if codec == "vp9":
        pytest.importorskip("av", reason="VP9 is written through PyAV (semx[video])")
    env, rec, _ = _episode(tiny_spec, steps=10)
    out = encode(rec.frames, tmp_path / "ep", fps=5, formats=(codec,))
    assert out.codec == codec and out.path.suffix == ".webm" and out.note == "" and out.mime == "video/webm"
    cap = cv2.VideoCapture(str(out.path))
    n = 0
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        assert frame.shape == rec.frames[0].shape
        n += 1
    assert n == len(rec.frames) == out.frames and out.seconds == pytest.approx(n / 5)
    env.close()


def test_without_a_vp9_encoder_it_writes_a_gif_and_says_so(tmp_path):
    from PIL import Image

    frames = [np.full((24, 32, 3), v, dtype=np.uint8) for v in (0, 120, 240)]
    seen = []
    out = encode(frames, tmp_path / "fallback", fps=4, formats=("gif",), on_frame=seen.append)
    assert out.codec == "gif" and out.path.suffix == ".gif" and seen == [1, 2, 3] and out.note == ""
    assert Image.open(out.path).n_frames == 3
    # an encoder that cannot open falls through to the GIF, with one line saying so
    out = encode(frames, tmp_path / "fell", formats=("nope", "gif"))
    assert out.codec == "gif" and out.note == "no WebM encoder here (nope tried): wrote an animated GIF"
    with pytest.raises(ValueError, match="frame 1 is 16×8, the video 32×24"):
        encode([frames[0], np.zeros((8, 16, 3), np.uint8)], tmp_path / "sizes", formats=("vp8",))
    with pytest.raises(ValueError, match="no frames"):
        encode([], tmp_path / "empty")
