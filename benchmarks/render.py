"""Render time of semx's room build against the build it replaced, on the same poses.

TinyRenderer tests every pixel of each triangle's screen bounding box, and it tests depth before
it shades. Two choices in :class:`semx.scenes.world.BulletWorld` follow from that:

* ``shell_quad_m = 1.0``: the floor, ceiling and walls are built of quads at most 1 m on a side.
  Before, each floor rectangle and each wall was one quad, whose triangles, when they reached
  behind the camera, spanned the whole screen.
* ``furniture_first = True``: the furniture is built (and so drawn) before the shell, so the
  shell's pixels hidden behind furniture fail the depth test and are never shaded.

For each resolution and room this script walks a random path (turns and moves) once, then
renders those poses with both builds in alternating blocks (``old`` = one quad per rectangle
and wall, shell first), and prints the median ms per frame, the ratio, and how far the images
differ (share of RGB pixels that differ at all, largest depth-buffer difference, whether the
segmentations are equal). The last line is the median speed-up over all rows.

A second table compares the renderers on the same poses: TinyRenderer against pybullet's EGL
plugin (on a CPU machine Mesa's llvmpipe, on a GPU machine the GPU), in alternating blocks,
with what the agent reads compared (median depth difference, share of equal segmentation
pixels). Its last line is the speed-up of EGL over TinyRenderer per resolution, the figures
behind ``auto``'s rule (``semx/scenes/rendering.py``).

    python benchmarks/render.py                  # 640x480, 320x240, 128x96; 4 rooms; 5 blocks
    python benchmarks/render.py --quick          # 160x120, 1 room, 2 blocks (a check)
    python benchmarks/render.py --compare renderers --sizes 640x480,320x240,224x168,160x120,128x96
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

ROOMS = ("kitchen-01", "living_room-01", "bedroom-01", "bathroom-01")


def _spec(width: int, height: int, room: str) -> dict:
    return {"seed": 0, "scene": {"plugin": "rooms", "scenes": room},
            "env": {"width": width, "height": height, "renderer": "tiny", "max_steps": 10_000,
                    "state_size": min(128, width)},
            "reward": {"layers": []}, "curriculum": [{"name": "bench", "weights": {}, "steps": 1}]}


def _build(world, layout, paintings, old: bool) -> None:
    world.shell_quad_m = math.inf if old else type(world).shell_quad_m
    world.furniture_first = not old
    world.build(layout, paintings)


def _render(world, views) -> tuple[float, list]:
    out = []
    t = time.perf_counter()
    for view in views:
        out.append(world.render_raw(view))
    return (time.perf_counter() - t) / len(views), out


def row(width: int, height: int, room: str, poses: int, blocks: int) -> tuple[float, float, float, float, bool]:
    from semx.env import ExploreEnv

    env = ExploreEnv(_spec(width, height, room))
    env.reset(seed=0)
    scene, world = env.scene, env.scene.world
    rng = np.random.default_rng(0)
    path = []
    for a in rng.integers(0, 3, size=poses):
        env.step(np.eye(4, dtype=np.float32)[a])
        path.append(scene.pose)
    views = [world.view_matrix(p) for p in path]
    layout, paintings = scene.layout, scene.paintings()
    times: dict[bool, list[float]] = {False: [], True: []}
    images: dict[bool, list] = {}
    for b in range(blocks):
        for old in ((False, True) if b % 2 == 0 else (True, False)):  # alternate which goes first
            _build(world, layout, paintings, old)
            dt, out = _render(world, views)
            times[old].append(dt)
            images.setdefault(old, out)
    lut = {}
    for old in (False, True):  # each build's body uid → instance id, to compare segmentations
        _build(world, layout, paintings, old)
        lut[old] = world._lut.copy()
    env.close()
    new_ms, old_ms = statistics.median(times[False]) * 1e3, statistics.median(times[True]) * 1e3
    rgb_differ, depth_diff, seg_same = [], 0.0, True
    for (rgb_n, z_n, seg_n), (rgb_o, z_o, seg_o) in zip(images[False], images[True]):
        rgb_differ.append(float((np.asarray(rgb_n)[..., :3] != np.asarray(rgb_o)[..., :3]).any(-1).mean()))
        depth_diff = max(depth_diff, float(np.abs(np.asarray(z_n, np.float64) - np.asarray(z_o, np.float64)).max()))
        seg_same &= bool(np.array_equal(lut[False][np.asarray(seg_n) + 1], lut[True][np.asarray(seg_o) + 1]))
    return old_ms, new_ms, 100.0 * float(np.mean(rgb_differ)), depth_diff, seg_same


def _walk(env, poses: int) -> list:
    rng = np.random.default_rng(0)
    path = []
    for a in rng.integers(0, 3, size=poses):
        env.step(np.eye(4, dtype=np.float32)[a])
        path.append(env.scene.pose)
    return path


def renderer_row(width: int, height: int, room: str, poses: int, blocks: int) -> tuple[float, float, float, float]:
    """``(TinyRenderer ms, EGL ms, largest median depth difference in m, equal segmentation share)``."""
    from semx.env import ExploreEnv

    envs = {}
    for name in ("tiny", "egl"):
        spec = _spec(width, height, room)
        spec["env"]["renderer"] = name
        envs[name] = ExploreEnv(spec)
        envs[name].reset(seed=0)
    try:
        path = _walk(envs["tiny"], poses)
        times: dict[str, list[float]] = {"tiny": [], "egl": []}
        frames: dict[str, list] = {}
        for b in range(blocks):
            for name in (("tiny", "egl") if b % 2 == 0 else ("egl", "tiny")):
                scene = envs[name].scene
                t = time.perf_counter()
                out = [scene.render_pose(p) for p in path]
                times[name].append((time.perf_counter() - t) / len(path))
                frames.setdefault(name, out)
    finally:
        for env in envs.values():
            env.close()
    depth = max(float(np.median(np.abs(a.depth - b.depth))) for a, b in zip(frames["tiny"], frames["egl"]))
    seg = float(np.mean([(a.seg == b.seg).mean() for a, b in zip(frames["tiny"], frames["egl"])]))
    return statistics.median(times["tiny"]) * 1e3, statistics.median(times["egl"]) * 1e3, depth, seg


def compare_renderers(sizes: list, rooms: list[str], poses: int, blocks: int) -> None:
    from semx.scenes import rendering

    device = rendering.egl_device()
    if device is None:
        print("EGL rows skipped: pybullet's EGL plugin does not load here")
        return
    print(f"\nTinyRenderer against EGL ({device}), full frame with segmentation:")
    print(f"{'resolution':>10} {'room':>16} {'tiny ms':>8} {'egl ms':>8} {'speed-up':>8} {'depth diff':>10} {'seg equal':>9}")
    per_size: dict[str, list[float]] = {}
    for w, h in sizes:
        for room in rooms:
            tiny_ms, egl_ms, dz, seg = renderer_row(w, h, room, poses, blocks)
            per_size.setdefault(f"{w}x{h}", []).append(tiny_ms / egl_ms)
            print(f"{f'{w}x{h}':>10} {room:>16} {tiny_ms:8.1f} {egl_ms:8.1f} {tiny_ms / egl_ms:8.2f} "
                  f"{100 * dz:8.2f}cm {100 * seg:8.2f}%", flush=True)
    print("EGL speed-up over TinyRenderer, median over rooms: "
          + ", ".join(f"{size} {statistics.median(r):.2f}" for size, r in per_size.items()))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="640x480,320x240,128x96", help="comma-separated WxH rows")
    ap.add_argument("--rooms", default=",".join(ROOMS), help="comma-separated room ids")
    ap.add_argument("--poses", type=int, default=20, help="poses of the random walk, rendered per block")
    ap.add_argument("--blocks", type=int, default=5, help="timed blocks per build (the median is reported)")
    ap.add_argument("--quick", action="store_true", help="160x120, one room, 2 blocks of 8 poses")
    ap.add_argument("--compare", default="both", choices=("builds", "renderers", "both"),
                    help="old against new room build, TinyRenderer against EGL, or both tables")
    args = ap.parse_args()
    if args.quick:
        args.sizes, args.rooms, args.poses, args.blocks = "160x120", ROOMS[0], 8, 2
    try:
        sizes = [tuple(int(v) for v in s.lower().split("x")) for s in args.sizes.split(",")]
        assert all(len(s) == 2 and s[0] > 0 and s[1] > 0 for s in sizes)
    except (ValueError, AssertionError):
        raise SystemExit(f"--sizes: expected WxH[,WxH...], not {args.sizes!r}") from None
    for name, value in (("--poses", args.poses), ("--blocks", args.blocks)):
        if value < 1:
            raise SystemExit(f"{name}: must be at least 1, not {value}")
    rooms = args.rooms.split(",")
    if args.compare in ("builds", "both"):
        compare_builds(sizes, rooms, args.poses, args.blocks)
    if args.compare in ("renderers", "both"):
        compare_renderers(sizes, rooms, args.poses, args.blocks)
    return 0


def compare_builds(sizes: list, rooms: list[str], poses: int, blocks: int) -> None:
    print("TinyRenderer, the room build before and after (shell quads, furniture first):")
    print(f"{'resolution':>10} {'room':>16} {'old ms':>8} {'new ms':>8} {'speed-up':>8} "
          f"{'rgb px differ':>13} {'zbuf diff':>10} {'seg same':>8}")
    ratios = []
    for w, h in sizes:
        for room in rooms:
            old_ms, new_ms, differ, dz, seg_same = row(w, h, room, poses, blocks)
            ratios.append(old_ms / new_ms)
            print(f"{f'{w}x{h}':>10} {room:>16} {old_ms:8.1f} {new_ms:8.1f} {old_ms / new_ms:8.2f} "
                  f"{differ:12.3f}% {dz:10.1e} {seg_same!s:>8}", flush=True)
    print(f"render speed-up old / new build: median {statistics.median(ratios):.2f} over {len(ratios)} rows "
          f"(min {min(ratios):.2f}, max {max(ratios):.2f})")


if __name__ == "__main__":
    raise SystemExit(main())
