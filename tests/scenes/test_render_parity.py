"""EGL draws what TinyRenderer draws, wherever the agent or a reward can tell.

Both renderers render the same 10 rooms from the same 5 start poses each at 320×240. What the
agent and the rewards read is compared: the depth (the state vector is made from it), the
128-value depth state, the segmentation (objects and the VLM's ground truth come from it) and
the ORB keypoint count (the geometric reward), and the RGB frames themselves (the two renderers
light differently; semx shades EGL's shell to TinyRenderer's, see ``semx.scenes.shading``). Runs wherever pybullet's EGL plugin loads (Mesa's
llvmpipe on a CPU machine: ``.ci/run`` installs it); skipped with the reason elsewhere.
"""

from __future__ import annotations

import numpy as np
import pytest

from semx.env import depth_state
from semx.protocols import CameraIntrinsics
from semx.scenes.parity import compare, render_poses

ROOMS = ("kitchen-01", "kitchen-06", "living_room-02", "living_room-05", "bedroom-03", "bedroom-07",
         "bathroom-04", "bathroom-08", "kitchen-11", "living_room-12")
POSES = 5
CAMERA = CameraIntrinsics(width=320, height=240, fov_deg=90.0, height_m=1.5)


def _egl_or_skip() -> None:
    from semx.scenes import rendering

    if rendering.egl_device() is None:
        pytest.skip("pybullet's EGL plugin does not load here (no EGL library or device)")


@pytest.fixture(scope="module")
def frames() -> tuple[list, list]:
    _egl_or_skip()
    return render_poses("tiny", ROOMS, POSES, CAMERA)[0], render_poses("egl", ROOMS, POSES, CAMERA)[0]


def test_depth_and_state_agree(frames):
    tiny, egl = frames
    assert len(tiny) == len(egl) == len(ROOMS) * POSES
    off = []
    for a, b in zip(tiny, egl):
        assert (b.depth < CAMERA.far * 0.999).mean() > 0.9, f"{b.scene_id}: EGL frame mostly far plane"
        med = float(np.median(np.abs(a.depth - b.depth)))
        assert med <= 0.01, f"{a.scene_id}: median depth difference {med:.4f} m"
        diff = np.abs(depth_state(a.depth, 128, 5.0) - depth_state(b.depth, 128, 5.0))
        assert float(diff.mean()) <= 0.01, f"{a.scene_id}: 128-value state differs by {diff.mean():.4f} on average"
        off.append(diff > 0.01)
    # a bin can differ more where an object one pixel wide is drawn by one renderer only (the
    # two rasterise silhouette edges by different rules): rare, and bounded here
    share = float(np.mean(off))
    assert share <= 0.01, f"{100 * share:.2f} % of state values differ by more than 0.01"


def test_segmentation_agrees(frames):
    tiny, egl = frames
    agree = np.mean([float((a.seg == b.seg).mean()) for a, b in zip(tiny, egl)])
    assert agree >= 0.99, f"segmentation agrees on {100 * agree:.2f} % of pixels"
    for a, b in zip(tiny, egl):
        ids_a = {o.instance_id for o in a.objects if o.pixels >= 50}
        ids_b = {o.instance_id for o in b.objects}
        assert ids_a <= ids_b, f"{a.scene_id}: objects seen by TinyRenderer only: {ids_a - ids_b}"


def test_keypoint_counts_agree(frames, record_property):
    parity = compare(*frames)
    rel = parity.orb_rel
    rgb_mad = float(parity.rgb_mad.mean())
    record_property("orb_median_rel_diff", float(np.median(rel)))
    record_property("orb_frames_within_15pct", float((rel <= 0.15).mean()))
    record_property("rgb_mean_abs_diff", rgb_mad)
    print(parity.summary())
    assert float(np.median(rel)) <= 0.05
    # per frame: the shell and the boxes are shaded alike (semx.scenes.shading) and both renderers
    # sample textures without filtering
    worst = int(np.argmax(rel))
    assert float(rel.max()) <= 0.15, f"{parity.scene_ids[worst]}: ORB counts differ by {100 * rel.max():.0f} %"
    assert rgb_mad <= 4.0, f"RGB mean absolute difference {rgb_mad:.1f} grey levels"


def test_the_parity_benchmark_prints_the_same_measures(capsys):
    from tests.helpers.scripts import load_script

    _egl_or_skip()
    bench = load_script("benchmarks/render_parity.py", "render_parity")
    assert bench.main(["--rooms", "kitchen-03", "--poses", "2", "--size", "160x120"]) == 0
    out = capsys.readouterr().out
    assert "2 frames: ORB counts within 15 % on" in out and "reset, median over frames" in out
    assert bench.main(["--size", "wide"]) == 2
    assert "--size: expected WxH, not 'wide'" in capsys.readouterr().err
