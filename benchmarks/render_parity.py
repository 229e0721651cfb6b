"""What the agent and the rewards read, TinyRenderer against EGL, on any rooms and poses.

Renders each room's reset frames for seeds 0..N-1 with both renderers and prints, per frame
that differs most and in total, what ``tests/scenes/test_render_parity.py`` bounds (ORB
keypoint counts, RGB, segmentation, depth; :mod:`semx.scenes.parity`), and the median time of a
reset with each renderer. ``--dr`` turns domain randomisation on (lights, textures, furniture
jitter, small objects), which rebuilds EGL's shell and furniture at each reset.

    python benchmarks/render_parity.py                      # the ten rooms outside the test's
    python benchmarks/render_parity.py --dr
    python benchmarks/render_parity.py --rooms kitchen-01,bedroom-07 --poses 10 --size 640x480
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

#: ten rooms none of which the parity test renders
HELD_OUT = ("kitchen-03", "kitchen-08", "kitchen-14", "living_room-04", "living_room-09", "living_room-15",
            "bedroom-01", "bedroom-05", "bathroom-02", "bathroom-06")
DR = {"lights": True, "textures": True, "furniture_jitter_m": 0.1, "small_objects": True}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rooms", default=",".join(HELD_OUT), help="comma-separated room ids")
    ap.add_argument("--poses", type=int, default=5, help="start poses (seeds 0..N-1) per room")
    ap.add_argument("--size", default="320x240", help="WxH")
    ap.add_argument("--dr", action="store_true", help="domain randomisation on (lights, textures, jitter, small objects)")
    ap.add_argument("--show", type=int, default=5, help="frames listed, those whose ORB counts differ most")
    args = ap.parse_args(argv)

    from semx.protocols import CameraIntrinsics
    from semx.scenes import rendering
    from semx.scenes.parity import compare, render_poses

    if rendering.egl_device() is None:
        print("pybullet's EGL plugin does not load here: nothing to compare", file=sys.stderr)
        return 2
    try:
        w, h = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        print(f"--size: expected WxH, not {args.size!r}", file=sys.stderr)
        return 2
    camera = CameraIntrinsics(width=w, height=h, fov_deg=90.0, height_m=1.5)
    rooms = [r for r in args.rooms.split(",") if r]
    dr = DR if args.dr else None
    tiny, t_tiny = render_poses("tiny", rooms, args.poses, camera, dr)
    egl, t_egl = render_poses("egl", rooms, args.poses, camera, dr)
    parity = compare(tiny, egl)
    rel = parity.orb_rel
    print(f"{args.size}, {len(rooms)} rooms x {args.poses} poses, domain randomisation {'on' if dr else 'off'}")
    print(f"{'scene':>16} pose  orb tiny  orb egl  rel diff  rgb diff")
    for i in np.argsort(-rel)[: args.show]:
        print(f"{parity.scene_ids[i]:>16} {i % args.poses:4d} {parity.orb_a[i]:9d} {parity.orb_b[i]:8d} "
              f"{100 * rel[i]:8.1f}% {parity.rgb_mad[i]:9.2f}")
    print(parity.summary())
    print(f"reset, median over frames: TinyRenderer {1000 * np.median(t_tiny):.0f} ms, EGL {1000 * np.median(t_egl):.0f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
