"""The depth state's row band loses low furniture nearer than (c − h)/(0.5·tan(fov/2)) = 3 − 2h m.

``depth_state`` keeps rows ``[H/4, 3H/4)``; TinyRenderer samples the lowest of them along
``tan = 0.5·tan(fov/2)`` below the horizon, so from a level camera at ``c`` metres the band's
lowest ray reaches height ``h`` at a z-depth of ``d* = (c − h)/(0.5·tan(fov/2))``. A table whose
top is at ``h`` is read at its true distance from ``d*`` outwards; nearer, the state reads the
point of its top at ``d*``; once its far edge is nearer than ``d*`` it is not in the band at all.
Checked here on a real dining table (``kitchen-11``) with seven TinyRenderer frames at 128×96
(``docs/state.md``, "What the band sees"; ``scripts/state_band_figure.py`` draws the full curve).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from semx.env import depth_state
from semx.protocols import CameraIntrinsics, PluginContext, Pose
from semx.spec import EnvSettings

SCENE, LABEL = "kitchen-11", "dining_table"


@pytest.fixture(scope="module")
def room():
    from semx.scenes.layout import blocked, path_blocked
    from semx.scenes.rooms import RoomsParams, RoomsScene

    e = EnvSettings(width=128, height=96)  # the quickstart's frame; the defaults' camera and fov
    cam = CameraIntrinsics(width=e.width, height=e.height, fov_deg=e.fov_deg, height_m=e.camera_height_m)
    scene = RoomsScene(RoomsParams(renderer="tiny"), PluginContext(camera=cam))
    scene.load(SCENE)
    layout = scene.layout
    table = next(o for o in layout.objects if o.label == LABEL)
    for o in layout.objects:  # what stands on the table is higher than it: move it out of sight
        if o.support == table.instance_id:
            p = scene.world.p
            p.resetBasePositionAndOrientation(scene.world.bodies[o.instance_id], [0, 0, -50], [0, 0, 0, 1],
                                              physicsClientId=scene.world.client)
    others = [o.aabb for o in layout.objects if o.blocks and o.instance_id != table.instance_id]
    boxes = np.vstack([layout.wall_boxes(), np.asarray(others).reshape(-1, 4)])
    hx, hy = table.half_extents_xy

    def clear(u):  # how far back from this side the agent can stand with nothing in between
        half = hx if u[0] else hy
        face = (table.x + u[0] * half, table.y + u[1] * half)
        reach = 0.0
        for d in np.arange(0.25, 2.5, 0.05):
            x, y = table.x + u[0] * (half + d), table.y + u[1] * (half + d)
            if blocked(boxes, x, y, 0.2) or path_blocked(boxes, *face, x, y, 0.02):
                break
            reach = float(d)
        return reach

    u = max(((1, 0), (-1, 0), (0, 1), (0, -1)), key=clear)
    half = hx if u[0] else hy
    yield scene, e, table, u, half, clear(u)
    scene.close()


def _look(room, d: float) -> tuple[float, bool, float]:
    """``(state value of the two central bins in metres, the table's pixels in the band, farthest
    depth of the band's lowest row)`` with the camera ``d`` m from the table's edge, facing it."""
    scene, e, table, u, half, _ = room
    pose = Pose(table.x + u[0] * (half + d), table.y + u[1] * (half + d), math.atan2(-u[1], -u[0]))
    f = scene.render_pose(pose)
    h, w = f.depth.shape
    state = depth_state(f.depth, e.state_size, e.depth_max_m)
    mid = e.state_size // 2
    band = f.seg[h // 4:(3 * h) // 4]
    return (float(state[mid - 1:mid + 1].min() * e.depth_max_m), bool((band == table.instance_id).any()),
            float(f.depth[(3 * h) // 4 - 1].max()))


def test_the_band_loses_a_table_nearer_than_the_formula(room):
    scene, e, table, u, half, reach = room
    tan = 0.5 * math.tan(math.radians(e.fov_deg) / 2)
    d_star = (e.camera_height_m - table.top) / tan  # 3 − 2h at the defaults
    depth = 2 * half  # the table top's extent along the line of sight
    assert reach > d_star + 0.1 and d_star - depth - 0.05 > 0.2, "the room no longer gives a clear approach"

    # the band's lowest row meets open floor at c / tan = 3 m
    _, _, floor = _look(room, d_star + 0.05)
    assert floor == pytest.approx(e.camera_height_m / tan, abs=0.01)
    # from d* on, the state reads the table's near edge
    for d in (d_star + 0.05, d_star + 0.01):
        value, seen, _ = _look(room, d)
        assert seen and value == pytest.approx(d, abs=0.005), (d, value)
    # nearer, it reads the point of the top that the lowest ray meets, d*, not the near edge
    for d in (d_star - 0.01, d_star - 0.3):
        value, seen, _ = _look(room, d)
        assert seen and value == pytest.approx(d_star, abs=0.005), (d, value)
    # and once the far edge is nearer than d*, the table is not in the band at all
    assert _look(room, d_star - depth + 0.05)[1]
    assert not _look(room, d_star - depth - 0.05)[1]


def test_the_obstacles_reading_keeps_the_table_the_band_loses(room):
    """``env.state_reduction: obstacles`` reads the table top inside d*, where the band reads past it."""
    from semx.env import obstacle_state

    scene, e, table, u, half, reach = room
    tan = 0.5 * math.tan(math.radians(e.fov_deg) / 2)
    d_star = (e.camera_height_m - table.top) / tan
    cam = CameraIntrinsics(width=e.width, height=e.height, fov_deg=e.fov_deg, height_m=e.camera_height_m)
    d = d_star - 0.3  # inside d*: the band no longer sees the table's edge
    pose = Pose(table.x + u[0] * (half + d), table.y + u[1] * (half + d), math.atan2(-u[1], -u[0]))
    f = scene.render_pose(pose)
    mid = e.state_size // 2
    band = float(depth_state(f.depth, e.state_size, e.depth_max_m)[mid - 1:mid + 1].min() * e.depth_max_m)
    seen = float(obstacle_state(f.depth, e.state_size, e.depth_max_m, cam)[mid - 1:mid + 1].min() * e.depth_max_m)
    assert band > d + 0.2, f"the band should read past the table: {band:.2f} m at {d:.2f} m"
    assert seen == pytest.approx(d, abs=0.02), f"the obstacles reading gives {seen:.3f} m for the edge at {d:.3f} m"
