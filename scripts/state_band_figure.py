"""Draw docs/figures/state_band.png: what the depth state's row band sees, and what it loses.

    python scripts/state_band_figure.py [--out docs/figures/state_band.png] [--renderer tiny|egl]
                                        [--step 0.05]

``semx.env.depth_state`` keeps image rows ``H//4 ≤ r < 3H//4``. TinyRenderer samples row ``r``
along the ray through the lower edge of that row (EGL's projection is shifted to match it, see
``BulletWorld._aligned``), so the band's lowest row looks down at ``tan = 0.5·tan(fov/2)`` below
the horizon (for H divisible by 4): 0.5 with the default 90° field of view. From a camera at
``c`` metres the lowest ray therefore reaches height ``h`` at a forward distance (z-depth) of

    d*(h) = (c − h) / (0.5·tan(fov/2))        = 3 − 2h metres at c = 1.5 m, fov = 90°,

and the top of an object of height ``h`` whose near face is nearer than ``d*(h)`` is under the
band: the state reads it at ``d*`` (where the ray meets its top) while its top reaches that far,
and not at all once its far edge is nearer than ``d*``. The band's top row looks up at
``(H/4 − 1)/(H/2)·tan(fov/2)`` (0.496 at 480 rows) and meets the ceiling nearer than anything
behind it: no value exceeds ``(ceiling − c)/0.496``, 2.02–2.62 m in the built-in rooms.

Panel 1 draws this geometry with heights from the room catalogue. Panel 2 measures it in the
built-in rooms with the real renderer: the agent is put in front of a piece of furniture
(looking straight at it, the small objects standing on it moved away), at near-face distances
from 0.25 m outwards; each frame's 128-value state is read in the two central bins (the
object's columns), and the distances where the reading leaves the true distance and where the
object's own pixels leave the band are found by bisection. Prints a table of what it measured,
and checks in the rooms of ``tests/scenes/test_render_parity.py`` (10 start frames each, at 640×480 and
128×96) that the largest state value is the distance at which the top row meets the ceiling.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

#: (scene id, class, colour) measured in panel 2: the instance of the class in that room with the
#: longest clear approach (rooms picked for one: most dining tables are hemmed in by their chairs);
#: living_room-22's ceiling (2.55 m) is nearer in the band's top row than its coffee table's d*
TARGETS = (("living_room-21", "coffee_table", "tab:red"), ("kitchen-11", "dining_table", "tab:blue"),
           ("bedroom-04", "desk", "tab:cyan"), ("kitchen-03", "counter", "tab:green"),
           ("bedroom-27", "bed", "tab:purple"), ("living_room-22", "coffee_table", "tab:orange"))

#: what panel 1 labels: (name, top height in metres, where the height comes from)
EXAMPLES = (
    ("counter", 0.90, "class height (instances 0.82–0.98)"),
    ("dining table", 0.75, "class height (instances 0.64–0.86)"),
    ("bed (mattress)", 0.54, "mattress top of the bed model"),
    ("coffee table", 0.42, "class height (instances 0.37–0.47)"),
    ("basket", 0.30, "class height (instances 0.26–0.34)"),
)

#: the range of the built-in rooms' ceiling heights (``semx.scenes.generator``: wall_height)
CEILINGS = (2.5, 2.8)


def lowest_ray_tan(height_px: int, fov_deg: float) -> float:
    """tan of the angle below the horizon of the band's lowest row (``3H//4 − 1``), sampled at
    the row's lower edge as TinyRenderer does."""
    r = (3 * height_px) // 4 - 1
    return (r + 1 - height_px / 2) / (height_px / 2) * math.tan(math.radians(fov_deg) / 2)


def top_ray_tan(height_px: int, fov_deg: float) -> float:
    """tan of the angle above the horizon of the band's top row (``H//4``)."""
    r = height_px // 4
    return (height_px / 2 - (r + 1)) / (height_px / 2) * math.tan(math.radians(fov_deg) / 2)


def lost_nearer_than(h: float, camera_m: float = 1.5, tan: float = 0.5) -> float:
    """The near-face distance below which the top of an object of height ``h`` is under the band."""
    return (camera_m - h) / tan


# measurement ------------------------------------------------------------------------------------

@dataclass
class Approach:
    """One object, and the line the camera backs off along, looking straight at it."""

    scene_id: str
    label: str
    instance_id: int
    top: float  # height of the top of the part that makes its face towards the camera, metres
    near: float  # that part's front, behind the object's footprint edge (negative: in front), metres
    far: float  # that part's back, behind the footprint edge, metres
    cx: float
    cy: float
    ux: float  # unit vector from the object's centre towards the camera
    uy: float
    half: float  # half the footprint along (ux, uy)
    clear_m: float  # how far back the camera can stand with nothing in between

    def pose(self, d: float):
        """The camera ``d`` metres from the footprint edge, facing the object."""
        from semx.protocols import Pose

        x = self.cx + self.ux * (self.half + d)
        y = self.cy + self.uy * (self.half + d)
        return Pose(x, y, math.atan2(-self.uy, -self.ux))


def top_part(o, ux: float, uy: float, half: float) -> tuple[float, float, float]:
    """``(top, near, far)`` of the highest part among those that make the object's face towards
    ``(ux, uy)`` (fronts within 5 cm of the frontmost): a table's or counter's top slab, a bed's
    mattress (not its headboard at the far end); near and far are measured from the footprint edge."""
    from semx.scenes.models import parts

    c, s = math.cos(o.yaw), math.sin(o.yaw)
    lu, lv = c * ux + s * uy, -s * ux + c * uy  # the direction in the object's local frame
    rows = []
    for part in parts(o):
        hu = part.dims[0] if part.shape in ("cyl", "sphere") else abs(lu) * part.dims[0] / 2 + abs(lv) * part.dims[1] / 2
        top = o.z + part.pos[2] + (part.dims[2] if part.shape == "sphere" else part.dims[2] / 2)
        centre = lu * part.pos[0] + lv * part.pos[1]
        rows.append((centre + hu, centre - hu, top))
    front = max(r[0] for r in rows)
    f, b, top = max((r for r in rows if r[0] >= front - 0.05), key=lambda r: r[2])
    return top, half - f, half - b


def find_approach(scene, label: str, radius: float = 0.2, reach: float = 4.0, step: float = 0.05) -> Approach:
    """The ``label`` of the loaded room, and the side, from which the camera can back off the
    farthest (up to ``reach``) with the agent's body free and nothing between it and the object."""
    from semx.scenes.layout import blocked, path_blocked

    layout = scene.layout
    best = None
    for o in (q for q in layout.objects if q.label == label):
        others = [q.aabb for q in layout.objects if q.blocks and q.instance_id != o.instance_id]
        boxes = np.vstack([layout.wall_boxes(), np.asarray(others, dtype=np.float64).reshape(-1, 4)])
        hx, hy = o.half_extents_xy
        for ux, uy in ((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)):
            half = hx if ux else hy
            face = (o.x + ux * half, o.y + uy * half)
            clear = 0.0
            for d in np.arange(radius + step, reach + 1e-9, step):
                x, y = o.x + ux * (half + d), o.y + uy * (half + d)
                if blocked(boxes, x, y, radius) or path_blocked(boxes, face[0], face[1], x, y, 0.02):
                    break
                clear = float(d)
            if best is None or clear > best[0]:
                best = (clear, o, ux, uy, half)
    assert best is not None, f"{layout.scene_id} has no {label}"
    clear, o, ux, uy, half = best
    top, near, far = top_part(o, ux, uy, half)
    return Approach(layout.scene_id, label, o.instance_id, top, near, far, o.x, o.y, ux, uy, half, clear)


def hide_supported(scene, instance_id: int) -> int:
    """Move the objects standing on ``instance_id`` far below the floor (out of every frame)."""
    n = 0
    for q in scene.layout.objects:
        if q.support == instance_id:
            scene.world.move_object(replace(q, z=-50.0))
            n += 1
    return n


def read(scene, a: Approach, d: float, n: int, depth_max: float) -> tuple[float, bool, bool, float]:
    """``(state value in the two central bins in metres, the object's pixels in the band's central
    columns, the object's pixels anywhere in the band, farthest depth in the band's lowest row)``
    with the camera ``d`` metres from the object's footprint edge."""
    from semx.env import depth_state

    f = scene.render_pose(a.pose(d))
    h, w = f.depth.shape
    state = depth_state(f.depth, n, depth_max)
    edges = np.append(np.linspace(0, w, n + 1).astype(np.intp)[:-1], w)
    b0 = int(np.searchsorted(edges, w // 2 - 1, side="right") - 1)  # bins of the two central columns
    b1 = int(np.searchsorted(edges, w // 2, side="right") - 1)
    band = f.seg[h // 4: max(h // 4 + 1, (3 * h) // 4)]
    central = bool((band[:, edges[b0]:edges[b1 + 1]] == a.instance_id).any())
    reading = float(state[b0:b1 + 1].min() * depth_max)
    return reading, central, bool((band == a.instance_id).any()), float(f.depth[(3 * h) // 4 - 1].max())


def bisect(pred, lo: float, hi: float, iters: int = 14) -> float:
    """The boundary between ``lo`` (pred False) and ``hi`` (pred True)."""
    for _ in range(iters):
        mid = (lo + hi) / 2
        if pred(mid):
            hi = mid
        else:
            lo = mid
    return (lo + hi) / 2


def measure_one(scene, a: Approach, cam, n: int, depth_max: float, step: float) -> dict:
    """Panel 2's curve for one object, and where its value turns right and its pixels leave the band."""
    tan, up = lowest_ray_tan(cam.height, cam.fov_deg), top_ray_tan(cam.height, cam.fov_deg)
    ds = np.round(np.arange(0.25, min(a.clear_m, 3.6) + 1e-9, step), 4)
    rows = [read(scene, a, float(d), n, depth_max) for d in ds]
    reading = np.array([r[0] for r in rows])

    def right(d: float, value: float) -> bool:  # the value is the top part's front
        return abs(value - (d + a.near)) < 2e-3  # EGL's depth is up to ~1 mm off TinyRenderer's

    ok = np.array([right(float(d), v) for d, v in zip(ds, reading)])
    anywhere = np.array([r[2] for r in rows])
    # nearer than d* the value is too far; from d* on it is right until the ceiling (the band's top
    # row) is nearer than the object: bisect the first wrong / right pair
    lost = None
    if ok.any() and not ok[0]:
        k = int(np.flatnonzero(ok)[0])
        lost = bisect(lambda d: right(d, read(scene, a, d, n, depth_max)[0]), float(ds[k - 1]), float(ds[k]))
    gone = None
    if anywhere.any() and not anywhere.all():
        j = int(np.flatnonzero(~anywhere)[-1])
        gone = bisect(lambda d: read(scene, a, d, n, depth_max)[2], float(ds[j]), float(ds[j + 1]))
    d_star = lost_nearer_than(a.top, cam.height_m, tan)
    wall = scene.layout.wall_height
    return {"approach": a, "d": ds, "reading": reading, "central": np.array([r[1] for r in rows]), "ok": ok,
            "lost": lost, "gone": gone, "formula": d_star - a.near, "gone_formula": d_star - a.far,
            "wall_height": wall, "ceiling": (wall - cam.height_m) / up, "ceiling_measured": float(reading.max()),
            "floor": max(r[3] for r in rows)}


def measure(renderer: str, step: float) -> tuple[list, dict]:
    from semx.protocols import CameraIntrinsics, PluginContext
    from semx.scenes.rooms import RoomsParams, RoomsScene
    from semx.spec import EnvSettings

    e = EnvSettings()  # the env's defaults: the paper's camera and state
    cam = CameraIntrinsics(width=e.width, height=e.height, fov_deg=e.fov_deg, height_m=e.camera_height_m)
    scene = RoomsScene(RoomsParams(renderer=renderer), PluginContext(camera=cam))
    meta = {"camera": cam, "n": e.state_size, "depth_max": e.depth_max_m, "renderer": scene.renderer,
            "tan": lowest_ray_tan(cam.height, cam.fov_deg)}
    out = []
    try:
        for scene_id, label, color in TARGETS:
            scene.load(scene_id)
            a = find_approach(scene, label)
            hide_supported(scene, a.instance_id)
            out.append({**measure_one(scene, a, cam, e.state_size, e.depth_max_m, step), "color": color})
    finally:
        scene.close()
    meta["floor"] = max(r["floor"] for r in out)
    return out, meta


#: the rooms of tests/scenes/test_render_parity.py, for the ceiling check
CEILING_ROOMS = ("kitchen-01", "kitchen-06", "living_room-02", "living_room-05", "bedroom-03", "bedroom-07",
                 "bathroom-04", "bathroom-08", "kitchen-11", "living_room-12")


def ceiling_check(renderer: str, width: int, height: int, poses: int = 10) -> list[tuple]:
    """Per room: ``(id, ceiling height, its distance in the band's top row, the largest state value
    in metres over ``poses`` start frames, the share of values within 1 cm of that distance)``."""
    from semx.env import depth_state
    from semx.protocols import CameraIntrinsics, PluginContext
    from semx.scenes.rooms import RoomsParams, RoomsScene
    from semx.spec import EnvSettings

    e = EnvSettings(width=width, height=height)
    cam = CameraIntrinsics(width=e.width, height=e.height, fov_deg=e.fov_deg, height_m=e.camera_height_m)
    up = top_ray_tan(cam.height, cam.fov_deg)
    scene = RoomsScene(RoomsParams(renderer=renderer), PluginContext(camera=cam))
    rows = []
    try:
        for room in CEILING_ROOMS:
            scene.load(room)
            cap = (scene.layout.wall_height - cam.height_m) / up
            v = np.concatenate([depth_state(scene.reset(seed).depth, e.state_size, e.depth_max_m) * e.depth_max_m
                                for seed in range(poses)])
            rows.append((room, scene.layout.wall_height, cap, float(v.max()), float((v > cap - 0.01).mean())))
    finally:
        scene.close()
    return rows


# the figure ---------------------------------------------------------------------------------------

def draw(results: list, meta: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cam = meta["camera"]
    c = cam.height_m
    tan = meta["tan"]
    up = top_ray_tan(cam.height, cam.fov_deg)
    lo_ceil, hi_ceil = CEILINGS
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(16, 6.6), gridspec_kw={"width_ratios": [1.2, 1]})

    # panel 1: the side view
    xmax, ymax = 4.2, 2.95
    floor_hit = c / tan
    ax.fill_between([0, xmax], [c, c + up * xmax], [c, c - tan * xmax], color="tab:blue", alpha=0.09, lw=0)
    ax.fill_between([0, floor_hit], [c, 0], [0, 0], color="tab:red", alpha=0.09, lw=0)
    ax.axhspan(lo_ceil, ymax, color="0.85", lw=0)
    ax.text(0.08, hi_ceil + 0.03, f"ceiling of the built-in rooms: {lo_ceil:g}–{hi_ceil:g} m", fontsize=9,
            color="0.25", va="bottom")
    ax.plot([0, (hi_ceil - c) / up], [c, hi_ceil], color="tab:blue", lw=1.6)
    ax.plot([0, floor_hit], [c, 0], color="tab:blue", lw=1.6)
    ax.plot([0, xmax], [c, c], color="0.5", lw=0.8, ls=":")
    ax.axhline(0, color="k", lw=1.5)
    ax.plot([0], [c], marker=">", ms=12, color="k")
    ax.text(0.06, c + 0.06, f"camera, {c:g} m, level", fontsize=10)
    d_lo, d_hi = (lo_ceil - c) / up, (hi_ceil - c) / up
    ax.axvspan(d_lo, d_hi, ymin=0, ymax=(lo_ceil + 0.03) / (ymax + 0.03), color="0.6", alpha=0.18, lw=0)
    ax.text(0.35, c + up * 0.35 + 0.06, f"top row H/4: up {up:.3f} m per m", rotation=math.degrees(math.atan(up)),
            rotation_mode="anchor", fontsize=9, color="tab:blue")
    ax.text(d_hi + 0.05, 2.15, f"the top row meets the\nceiling at {d_lo:.2f}–{d_hi:.2f} m:\nno column reads farther",
            fontsize=9, color="tab:blue", ha="left", va="top")
    ax.text(xmax - 0.05, c - 0.1, "band: rows H/4 … 3H/4 − 1\n(the state is each column's nearest point in it)",
            fontsize=9.5, color="tab:blue", ha="right", va="top")
    slope = math.degrees(math.atan(tan))
    ax.text(0.25, c - tan * 0.25 + 0.04, f"lowest row: down {tan:g} m per m", rotation=-slope,
            rotation_mode="anchor", fontsize=8.5, color="tab:blue", va="bottom")
    ax.text(floor_hit + 0.05, 0.04, f"floor at {floor_hit:.2f} m", fontsize=9, color="tab:blue", va="bottom")
    ax.text(0.08, 0.1, "under the band:\nnot in the state", fontsize=9.5, color="darkred")
    for name, h, _ in EXAMPLES:
        d = lost_nearer_than(h, c, tan)
        ax.plot([0, d], [h, h], color="tab:red", lw=1.3, ls="--")
        ax.add_patch(plt.Rectangle((d, 0), 0.1, h, color="0.45", alpha=0.55, lw=0))
        ax.plot([d], [h], "o", color="tab:red", ms=6, zorder=5)
        ax.text(d + 0.16, h, f"{name} {h:.2f} m: lost nearer than {d:.2f} m", va="center", fontsize=9,
                color="darkred")
    ax.set_xlim(0, xmax)
    ax.set_ylim(-0.03, ymax)
    ax.set_xlabel("distance ahead of the camera (z-depth), m")
    ax.set_ylabel("height above the floor, m")
    ax.set_title(f"Side view ({cam.fov_deg:g}° vertical fov): a top at h m is under the band nearer than "
                 f"({c:g} − h)/{tan:g} = {c / tan:g} − {1 / tan:g}h m", fontsize=10.5)
    ax.set_aspect("equal")

    # panel 2: measured
    dm = meta["depth_max"]
    bx.plot([0, 3.6], [0, 3.6], color="0.55", lw=1, ls=":", label="true distance of the near face")
    for r in results:
        col = r["color"]
        a = r["approach"]
        label = a.label
        ds, rd = r["d"], r["reading"]
        lost = (f"{r['lost']:.2f} m" if r["lost"] is not None
                else f"never read: the ceiling, {r['ceiling']:.2f} m, is nearer")
        bx.plot(ds, rd, "-", color=col, lw=1.3,
                label=f"{label.replace('_', ' ')} {a.top:.2f} m ({a.scene_id}): {r['formula']:.2f} / {lost}")
        seen = r["central"]
        bx.plot(ds[seen], rd[seen], "o", color=col, ms=3.2)
        bx.plot(ds[~seen], rd[~seen], "o", mfc="white", mec=col, ms=3.2)
        bx.axvline(r["formula"], color=col, lw=0.8, ls="--")
    bx.plot([], [], "o", color="0.3", ms=4, label="filled: the object's pixels are in the band's central columns")
    bx.plot([], [], "o", mfc="white", mec="0.3", ms=4, label="hollow: they are not (the value is what lies behind)")
    bx.text(3.55, 2.58, "flat right ends: the band's top row meets\nthe ceiling (each room's own height)",
            fontsize=9, ha="right", va="bottom", color="0.25")
    bx.set_xlim(0, 3.6)
    bx.set_ylim(0, dm)
    bx.set_xlabel("agent's distance to the object's near face, m")
    bx.set_ylabel(f"state value in the object's columns × {dm:g} m")
    sec = bx.secondary_yaxis("right", functions=(lambda y: y / dm, lambda v: v * dm))
    sec.set_ylabel("state value")
    bx.set_title(f"Measured with the {meta['renderer']} renderer at {cam.width}×{cam.height}, {meta['n']}-value state "
                 f"(two central bins)\ndashed: where the formula says the near face leaves the band", fontsize=10.5)
    bx.legend(fontsize=8.5, loc="upper left", title="object, top (room): d* formula / measured",
              title_fontsize=8.5)
    bx.grid(alpha=0.3)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/figures/state_band.png"))
    ap.add_argument("--renderer", choices=("tiny", "egl"), default="tiny")
    ap.add_argument("--step", type=float, default=0.05, help="distance step of panel 2, metres")
    args = ap.parse_args()
    results, meta = measure(args.renderer, args.step)
    print(f"renderer {meta['renderer']}, {meta['camera'].width}x{meta['camera'].height}, lowest band row "
          f"tan {meta['tan']:.4f}; open floor in that row reads {meta['floor']:.3f} m")
    print("distances from the object's footprint edge; d*: value right from here on; gone: the object's "
          "pixels leave the band nearer than this; cap: the ceiling's distance in the top row")
    print(f"{'object':<14}{'scene':<16}{'top':>6}{'d* formula':>11}{'d* measured':>12}{'gone formula':>13}"
          f"{'gone measured':>14}{'ceiling':>8}{'cap formula':>12}{'cap measured':>13}")
    for r in results:
        a = r["approach"]
        label = a.label
        lost = f"{r['lost']:.3f}" if r["lost"] is not None else "never"
        gone = f"{r['gone']:.3f}" if r["gone"] is not None else "never"
        print(f"{label:<14}{a.scene_id:<16}{a.top:>6.3f}{r['formula']:>11.3f}{lost:>12}{r['gone_formula']:>13.3f}"
              f"{gone:>14}{r['wall_height']:>8.2f}{r['ceiling']:>12.3f}{r['ceiling_measured']:>13.3f}")
    for w, h in ((meta["camera"].width, meta["camera"].height), (128, 96)):
        rows = ceiling_check(args.renderer, w, h)
        print(f"ceiling check at {w}x{h}, {len(CEILING_ROOMS)} rooms x 10 start frames: largest state value "
              "(m) vs the ceiling's distance in the top row; share of values at it")
        for room, wall, cap, top, share in rows:
            print(f"  {room:<16}ceiling {wall:.2f} m  distance {cap:.3f}  largest value {top:.3f}  "
                  f"at it {100 * share:.0f} %")
    draw(results, meta, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
