"""The built-in scenes in real pybullet: catalogue, determinism, frames, motion, every room."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semx.errors import SceneNotFoundError
from semx.protocols import Action, CameraIntrinsics, PluginContext, Pose
from semx.registry import Registry
from semx.scenes.generator import generate
from semx.scenes.vocabulary import CLASSES, ROOM_PRIORS


def make(kind="rooms", w=64, h=48, params=None, **extras):
    ctx = PluginContext(camera=CameraIntrinsics(w, h, 90.0), extras={"renderer": "tiny", **extras})
    return Registry().create("scene", kind, params or {}, ctx)


@pytest.fixture(scope="module")
def rooms():
    scene = make()
    yield scene
    scene.close()


def test_catalogue_sets_and_resolution(rooms):
    sets = rooms.scene_sets()
    assert len(sets["all"]) == 120 and len(sets["test"]) == 32 and len(sets["val"]) == 8
    assert len(sets["train"]) == 80 and not set(sets["train"]) & set(sets["test"])
    assert rooms.resolve("kitchen-*") == [f"kitchen-{i:02d}" for i in range(1, 31)]
    assert rooms.resolve("bedroom-03, bathroom-2?") == ["bedroom-03"] + [f"bathroom-{i}" for i in range(20, 30)]
    assert rooms.resolve(["val", "kitchen-21"]) == sets["val"]
    with pytest.raises(SceneNotFoundError, match="did you mean 'kitchen-07'"):
        rooms.resolve("kitchen-7")
    with pytest.raises(SceneNotFoundError, match="matches no scene"):
        rooms.resolve("garage-*")


def test_vocabulary_has_forty_classes_with_room_priors(rooms):
    assert len(rooms.object_classes()) >= 40
    for kind, prior in ROOM_PRIORS.items():
        assert len(prior.furniture) + len(prior.small) >= 10, kind
    assert "mug" in rooms.object_classes() and "toilet" in rooms.object_classes()


def test_same_id_same_room_and_ids_differ():
    a, b = generate("living_room-12"), generate("living_room-12")
    assert a == b
    c = generate("living_room-13")
    assert (a.extent, len(a.objects)) != (c.extent, len(c.objects))


def test_common_sense_placement():
    for sid in ("kitchen-04", "bedroom-05", "bathroom-06", "living_room-07"):
        layout = generate(sid)
        by_id = {o.instance_id: o for o in layout.objects}
        for o in layout.objects:
            cls = CLASSES[o.label]
            if cls.placement == "on":
                assert o.support >= 0 and by_id[o.support].label in cls.on, (sid, o.label)
                s = by_id[o.support]
                assert abs(o.x - s.x) <= s.half_extents_xy[0] + 1e-6 and abs(o.y - s.y) <= s.half_extents_xy[1] + 1e-6
                assert o.z > 0.0
            if cls.placement == "wall":  # back within 2 cm of a wall
                x0, y0, x1, y1 = o.aabb
                gaps = [abs(v - w) for v in (x0, x1) for (a, b, _) in layout.walls() for w in (a[0],) if a[0] == b[0]
                        and min(a[1], b[1]) - 0.01 <= o.y <= max(a[1], b[1]) + 0.01]
                gaps += [abs(v - w) for v in (y0, y1) for (a, b, _) in layout.walls() for w in (a[1],) if a[1] == b[1]
                         and min(a[0], b[0]) - 0.01 <= o.x <= max(a[0], b[0]) + 0.01]
                assert min(gaps) < 0.02, (sid, o.label)
        blocking = [o.aabb for o in layout.objects if o.blocks]
        for i, p in enumerate(blocking):
            for q in blocking[i + 1:]:
                assert p[2] <= q[0] or q[2] <= p[0] or p[3] <= q[1] or q[3] <= p[1], sid


def test_frame_contract(rooms):
    rooms.load("kitchen-05")
    f = rooms.reset(11)
    assert f.rgb.shape == (48, 64, 3) and f.rgb.dtype == np.uint8
    assert f.depth.shape == (48, 64) and f.depth.dtype == np.float32
    assert f.seg.dtype == np.int32 and f.seg.min() >= -1
    assert 0.05 <= f.depth.min() and f.depth.max() < 10.0  # walls and ceiling close every ray
    assert f.scene_id == "kitchen-05" and rooms.renderer == "tiny"
    for o in f.objects:
        mask = f.seg == o.instance_id
        assert mask.sum() == o.pixels > 0
        ys, xs = np.nonzero(mask)
        assert o.bbox == (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)
        assert abs(o.distance - float(np.median(f.depth[mask]))) < 0.3


def test_depth_is_linear_z_depth():
    """An empty 4 m room seen from its centre: the facing wall is 2 m away at every pixel that
    sees it (z-depth, not ray length), the side walls nearer."""
    scene = make("test-boxes", 64, 48, params={"boxes": 0})
    scene.load("boxes-01")
    f = scene.set_pose(Pose(2.0, 2.0, 0.0))
    fx = scene.camera.fx
    cols = np.arange(64)
    facing = np.abs(cols - scene.camera.cx) < fx - 1.5  # rays that reach the x = 4 wall
    rows = np.arange(48)
    wall_rows = np.abs(rows - scene.camera.cy) < fx * 0.9 / 2.0 - 1.5  # below the 2.4 m ceiling
    np.testing.assert_allclose(f.depth[np.ix_(wall_rows, facing)], 2.0, atol=0.02)
    assert (f.depth[24, ~facing] <= 2.0 + 1e-3).all() and f.depth[24, 0] < 1.6 and f.depth[24, -1] < 1.6
    assert (f.seg == -1).all() and f.objects == []
    scene.close()


def test_start_pose_from_seed_and_collision_keeps_pose(rooms):
    rooms.load("bedroom-02")
    a = rooms.reset(3).pose
    b = rooms.reset(3).pose
    c = rooms.reset(4).pose
    assert a == b and a != c
    rooms.set_pose(Pose(a.x, a.y, a.yaw))
    hit = None
    for _ in range(60):
        before = rooms.pose
        f = rooms.step(Action.MOVE_FORWARD)
        if f.collided:
            hit = (before, f.pose)
            break
    assert hit is not None and hit[0] == hit[1]
    with pytest.raises(Exception, match="QUERY"):
        rooms.step(Action.QUERY)


def test_top_down_map(rooms):
    rooms.load("living_room-04")
    rooms.reset(0)
    td = rooms.top_down()
    assert td.cell_size == 0.25 and td.occupancy.shape == td.reachable.shape
    assert not (td.reachable & td.occupancy).any()
    assert td.reachable.sum() * 0.0625 > 3.0  # square metres
    r, c = td.cell_of(rooms.pose.x, rooms.pose.y)
    assert 0 <= r < td.reachable.shape[0] and 0 <= c < td.reachable.shape[1]
    assert len(td.objects) == len(rooms.layout.objects) and len(td.outline) in (4, 6)


def test_domain_randomisation_changes_the_view_not_the_room():
    plain = make(domain_randomization={})
    dr = make(domain_randomization={"textures": True, "lights": True, "small_objects": True,
                                    "furniture_jitter_m": 0.1})
    for s in (plain, dr):
        s.load("kitchen-08")
    plain.reset(5)
    dr.reset(5)
    pose = Pose(*[plain.layout.extent[0] / 2, plain.layout.extent[1] / 2, 0.0])
    moved = [o for o, q in zip(dr.layout.objects, plain.layout.objects) if (o.x, o.y) != (q.x, q.y)]
    assert moved and [o.label for o in dr.layout.objects] == [o.label for o in plain.layout.objects]
    va, vb = plain.render_pose(pose), dr.render_pose(pose)
    assert not np.array_equal(va.rgb, vb.rgb)
    plain.close()
    dr.close()


@pytest.mark.slow
def test_every_scene_builds_with_reachable_floor_and_objects_in_view():
    """All 120 rooms: a full turn from some reachable point sees ≥ 8 objects of ≥ 5 classes."""
    scene = make("rooms", 48, 36)
    bad = []
    for sid in scene.scene_sets()["all"]:
        scene.load(sid)
        td = scene.top_down()
        if td.reachable.sum() * td.cell_size**2 < 2.0:
            bad.append(f"{sid}: reachable floor {td.reachable.sum()} cells")
            continue
        best = (0, 0)
        rng = np.random.default_rng(0)
        for k in range(4):
            start = scene.reset(int(rng.integers(1 << 30))).pose
            seen: dict[int, str] = {}
            for j in range(12):
                f = scene.render_pose(Pose(start.x, start.y, start.yaw + j * math.pi / 6))
                seen.update({o.instance_id: o.label for o in f.objects if o.pixels >= 2})
            best = max(best, (len(seen), len(set(seen.values()))), key=lambda t: (min(t[0], 8) + min(t[1], 5), t))
            if best[0] >= 8 and best[1] >= 5:
                break
        if best[0] < 8 or best[1] < 5:
            bad.append(f"{sid}: best turn saw {best[0]} objects of {best[1]} classes")
    scene.close()
    assert bad == []
