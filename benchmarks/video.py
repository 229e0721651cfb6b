"""What an episode video costs beyond running the episode, at the run's resolution.

Runs one 100-step episode of a random policy on a test room twice with the same seed: bare,
then with :class:`semx.video.EpisodeRecorder` composing each step's panels; then encodes the
recorded frames with each codec semx writes (VP9 through PyAV where installed, VP8 through
OpenCV's FFmpeg, GIF). Prints the seconds of each part and one PASS/FAIL line: panels plus the
first available WebM encoder under 10 s for a 100-step episode at 320×240. The two runs'
rewards are compared too: recording must not change the episode.

    python benchmarks/video.py                 # 320x240, 100 steps
    python benchmarks/video.py --size 128x96 --steps 50
    python benchmarks/video.py --quick         # 128x96, 20 steps: checks the script
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TARGET_S = 10.0


def _episode(spec, steps: int, record: bool):
    from semx.composition import run_detects_always
    from semx.env import make_env
    from semx.video import EpisodeRecorder

    env = make_env(spec, detect_always=run_detects_always(spec))
    rng = np.random.default_rng(0)
    env.reset(seed=7)
    rec = EpisodeRecorder(env, title="random") if record else None
    if rec is not None:
        rec.reset()
    rewards = []
    start = time.perf_counter()
    for _ in range(steps):
        a = np.full(4, -1.0, dtype=np.float32)
        a[int(rng.choice(4, p=[0.2, 0.55, 0.15, 0.1]))] = 1.0
        _, reward, terminated, truncated, info = env.step(a)
        rewards.append(reward)
        if rec is not None:
            rec.step(info, reward)
        if terminated or truncated:
            break
    seconds = time.perf_counter() - start
    env.close()
    return rewards, seconds, rec


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default="examples/explore-cpu.yaml", help="run spec (its env, reward and plugins)")
    ap.add_argument("--size", default="320x240", help="WxH of the run's frames")
    ap.add_argument("--steps", type=int, default=100, help="steps of the episode")
    ap.add_argument("--scene", default="kitchen-01", help="room")
    ap.add_argument("--quick", action="store_true", help="128x96, 20 steps")
    args = ap.parse_args(argv)
    if args.quick:
        args.size, args.steps = "128x96", 20

    from semx.spec import load_spec
    from semx.video import encode
    from semx.video.encode import FORMATS

    w, h = (int(v) for v in args.size.lower().split("x"))
    spec = load_spec(args.spec)
    spec = spec.model_copy(update={
        "env": spec.env.model_copy(update={"width": w, "height": h, "max_steps": max(args.steps, 1)}),
        "scene": spec.scene.model_copy(update={"scenes": args.scene}),
    })
    bare_rewards, bare_s, _ = _episode(spec, args.steps, record=False)
    rec_rewards, rec_s, rec = _episode(spec, args.steps, record=True)
    assert rec is not None
    same = bare_rewards == rec_rewards
    frame = rec.frames[0].shape
    print(f"{args.size}, {len(rec.frames)} frames of {frame[1]}x{frame[0]}: episode {bare_s:.2f} s bare, "
          f"{rec_s:.2f} s recording (panels {rec_s - bare_s:+.2f} s); same rewards: {same}")
    first_webm = None
    with tempfile.TemporaryDirectory() as tmp:
        for codec in FORMATS:
            start = time.perf_counter()
            try:
                out = encode(rec.frames, Path(tmp) / codec, fps=5, formats=(codec,))
            except RuntimeError:
                print(f"  {codec}: not available here")
                continue
            seconds = time.perf_counter() - start
            size_kb = out.path.stat().st_size / 1024
            print(f"  {codec}: {seconds:.2f} s to encode, {size_kb:.0f} KiB")
            if codec != "gif" and first_webm is None:
                first_webm = (codec, seconds)
    if first_webm is None:
        print("FAIL  no WebM encoder available")
        return 1
    total = max(0.0, rec_s - bare_s) + first_webm[1]
    ok = total < TARGET_S * args.steps / 100 and same
    print(f"{'PASS' if ok else 'FAIL'}  panels + {first_webm[0]} encoding: {total:.2f} s for {args.steps} steps "
          f"(target < {TARGET_S * args.steps / 100:.1f} s); the recorded episode's rewards "
          f"{'equal' if same else 'DIFFER from'} the bare run's")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
