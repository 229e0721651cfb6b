"""Render the pictures of docs/scenes.md: one room per type, the agent's view and a top-down view.

    python scripts/render_scenes.py [--out docs/img] [--width 640 --height 480]

For each room it writes ``<id>_view.png`` (the agent's RGB view from the reachable pose, of a
few drawn from the room's seed, that sees the most objects), ``<id>_top.png`` (rendered from
above with the ceiling lifted away) and ``<id>_map.png`` (the TopDownMap: occupancy, reachable
0.25 m cells, labelled objects, the agent's pose).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

ROOMS = ("kitchen-03", "living_room-02", "bedroom-02", "bathroom-03")


def best_pose(scene, tries: int = 12):
    from semx.protocols import Pose

    best, best_n = None, -1
    for seed in range(tries):
        start = scene.reset(seed).pose
        for k in range(12):
            pose = Pose(start.x, start.y, start.yaw + k * math.pi / 6)
            frame = scene.render_pose(pose)
            n = len({o.label for o in frame.objects if o.pixels > 150}) * 10 + len(frame.objects)
            if n > best_n:
                best, best_n = frame, n
    return best


def top_render(scene, size: int):
    """An almost orthographic view from high above, with the ceiling moved out of the way."""
    p, c = scene.world.p, scene.world.client
    ceiling = scene.world.structure["ceiling"]
    p.resetBasePositionAndOrientation(ceiling, [0, 0, -50], [0, 0, 0, 1], physicsClientId=c)
    ex, ey = scene.layout.extent
    height = 30.0
    fov = math.degrees(2 * math.atan((max(ex, ey) / 2 + 0.4) / (height - 0.5)))
    view = p.computeViewMatrix([ex / 2, ey / 2, height], [ex / 2, ey / 2, 0], [0, 1, 0], physicsClientId=c)
    proj = p.computeProjectionMatrixFOV(fov, 1.0, height - 3.0, height + 1.0, physicsClientId=c)
    rgba, _, _ = scene.world.render_raw(view, proj, size, size)
    p.resetBasePositionAndOrientation(ceiling, [0, 0, 0], [0, 0, 0, 1], physicsClientId=c)
    return np.asarray(rgba, dtype=np.uint8).reshape(size, size, 4)[:, :, :3]


def map_figure(td, pose, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    img = np.ones((*td.occupancy.shape, 3))
    img[td.occupancy] = (0.35, 0.35, 0.38)
    img[td.reachable] = (0.78, 0.9, 0.78)
    h, w = td.occupancy.shape
    fig, ax = plt.subplots(figsize=(6, 6 * h / w + 0.3), dpi=100)
    ax.imshow(img, origin="lower", extent=(0, w * td.cell_size, 0, h * td.cell_size))
    xs, ys = zip(*(td.outline + td.outline[:1]))
    ax.plot(xs, ys, "k-", lw=2)
    for _, label, x, y in td.objects:
        ax.plot(x, y, "o", ms=3, color="tab:blue")
        ax.annotate(label, (x, y), fontsize=6, xytext=(2, 2), textcoords="offset points")
    ax.arrow(pose.x, pose.y, 0.4 * math.cos(pose.yaw), 0.4 * math.sin(pose.yaw), width=0.05, color="tab:red")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("occupancy (grey), reachable 0.25 m cells (green), agent (red)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main() -> None:
    import cv2

    from semx.protocols import CameraIntrinsics, PluginContext
    from semx.registry import Registry

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/img")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--renderer", default="tiny", choices=("tiny", "egl", "auto"),
                    help="the pictures in docs/scenes.md are TinyRenderer's")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ctx = PluginContext(camera=CameraIntrinsics(args.width, args.height, 90.0), extras={"renderer": args.renderer})
    scene = Registry().create("scene", "rooms", {}, ctx)
    for sid in ROOMS:
        scene.load(sid)
        frame = best_pose(scene)
        scene.set_pose(frame.pose)
        cv2.imwrite(str(out / f"{sid}_view.png"), frame.rgb[:, :, ::-1])
        cv2.imwrite(str(out / f"{sid}_top.png"), top_render(scene, 480)[:, :, ::-1])
        map_figure(scene.top_down(), frame.pose, out / f"{sid}_map.png")
    scene.close()


if __name__ == "__main__":
    main()
