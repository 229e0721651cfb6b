"""Env step rate against raw ``getCameraImage``, and memory over many resets.

For each resolution (640×480, 320×240) on the same ``rooms`` scene it measures, as medians of
several timed blocks:

* semx env steps/s with no reward layers (rotations, so every step renders), target ≥ 0.9;
* semx env steps/s with the full reward stack (geometric, objects with the oracle detector,
  semantic with the scene-oracle VLM) on random moves and turns (no queries, so every step
  renders and the two rates count the same renders), target ≥ 0.85;
* the raw ``getCameraImage`` rate of the same client, camera and buffers on the very poses the
  env visited, and the ratio of the two.

Each row is measured for each renderer of ``--renderers`` (TinyRenderer and pybullet's EGL
plugin, where it loads: Mesa's llvmpipe on a CPU machine).

Then a soak of ``--resets`` resets cycling through different scenes (every reset switches
room) reports resident memory growth after a warm-up visit to every room (target < 5 %), for
each renderer. The last lines are the TinyRenderer full-stack ratio per resolution and
PASS/FAIL against 0.85, and the full-stack env step rate with EGL over TinyRenderer's at
640×480, PASS/FAIL against 1.8.

    python benchmarks/env_step.py [--resets 500] [--steps 40] [--blocks 5] [--renderers tiny,egl]
    python benchmarks/env_step.py --quick      # 320x240 only, 2 blocks of 20 steps, 20 resets
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


FULL_STACK = [{"name": "geometric"}, {"name": "objects"}, {"name": "semantic"}]
FULL_WEIGHTS = {"geometric": 0.25, "objects": 0.75, "semantic": 2.0}
TARGET_FULL = 0.85
TARGET_EGL = 1.8  # full-stack env steps/s with EGL over TinyRenderer's, at 640x480


def spec(width: int, height: int, scenes: str = "kitchen-01", full: bool = False, renderer: str = "tiny") -> dict:
    return {
        "seed": 0,
        "scene": {"plugin": "rooms", "scenes": scenes},
        "env": {"width": width, "height": height, "renderer": renderer, "max_steps": 10_000},
        "reward": {"layers": FULL_STACK if full else []},
        "detector": {"plugin": "oracle-seg"},
        "vlm": {"plugin": "scene-oracle"},
        "curriculum": [{"name": "bench", "weights": FULL_WEIGHTS if full else {}, "steps": 1}],
    }


def step_rate(width: int, height: int, steps: int, blocks: int, full: bool = False,
              renderer: str = "tiny") -> tuple[float, float, str]:
    from semx.env import ExploreEnv

    env = ExploreEnv(spec(width, height, full=full, renderer=renderer))
    env.reset(seed=0)
    world = env.scene.world
    rng = np.random.default_rng(0)
    env_rates, raw_rates = [], []
    for _ in range(blocks):
        if full:  # random turns and moves: every step renders, some collide
            acts = np.eye(4, dtype=np.float32)[rng.integers(0, 3, size=steps)]
        else:  # RotateLeft: renders, never collides
            acts = np.tile(np.array([1.0, -1.0, -1.0, -1.0], dtype=np.float32), (steps, 1))
        poses = []
        t = time.perf_counter()
        for act in acts:
            env.step(act)
            poses.append(env.scene.pose)
        env_rates.append(steps / (time.perf_counter() - t))
        views = [world.view_matrix(p) for p in poses]  # the very same views, rendered raw
        t = time.perf_counter()
        for view in views:
            world.render_raw(view)
        raw_rates.append(steps / (time.perf_counter() - t))
    renderer = env.renderer
    env.close()
    return statistics.median(env_rates), statistics.median(raw_rates), renderer


def soak(resets: int, renderer: str = "tiny") -> tuple[float, float, float, list[float]]:
    import psutil

    from semx.env import ExploreEnv

    env = ExploreEnv(spec(160, 120, scenes="all", renderer=renderer))
    proc = psutil.Process()
    ids = env.scene.resolve("all")
    warm = len(ids)  # one visit to every room first: textures and layouts are cached once
    for i, sid in enumerate(ids):
        env.reset(seed=i, options={"scene_id": sid})
    base = proc.memory_info().rss
    trace = []  # RSS after each tenth: the allocator swings it by several per cent either way
    for i in range(resets):
        env.reset(seed=warm + i)
        env.step(np.array([0.0, 1.0, 0.0, 0.0], dtype=np.float32))
        if (i + 1) % max(1, resets // 10) == 0:
            trace.append(proc.memory_info().rss / 2**20)
    end = proc.memory_info().rss
    env.close()
    return base / 2**20, end / 2**20, 100.0 * (end - base) / base, trace


def _renderers(text: str) -> list[str]:
    from semx.scenes import rendering

    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in ("tiny", "egl")]
    if bad or not names:
        raise SystemExit(f"--renderers: expected tiny and/or egl, not {text!r}")
    if "egl" in names and rendering.egl_device() is None:
        print("egl rows skipped: pybullet's EGL plugin does not load here")
        names.remove("egl")
    return names


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=40, help="steps per timed block")
    ap.add_argument("--blocks", type=int, default=5, help="timed blocks (the median is reported)")
    ap.add_argument("--resets", type=int, default=500, help="resets in the memory soak (per renderer)")
    ap.add_argument("--renderers", default="tiny,egl", help="comma-separated: tiny, egl (where it loads)")
    ap.add_argument("--quick", action="store_true", help="320x240 only, 2 blocks of 20 steps, 20 resets")
    args = ap.parse_args()
    sizes = ((640, 480), (320, 240))
    if args.quick:
        sizes, args.steps, args.blocks, args.resets = ((320, 240),), 20, 2, 20
    for name, value in (("--steps", args.steps), ("--blocks", args.blocks), ("--resets", args.resets)):
        if value < 1:
            raise SystemExit(f"{name}: must be at least 1, not {value}")
    renderers = _renderers(args.renderers)
    print(f"{'resolution':>10} {'layers':>6} {'renderer':>8} {'env steps/s':>12} {'raw renders/s':>14} {'ratio':>6}")
    full: dict[tuple[str, str], tuple[float, float]] = {}
    for w, h in sizes:
        for renderer in renderers:
            for stack in (False, True):
                env_rate, raw_rate, used = step_rate(w, h, args.steps, args.blocks, full=stack, renderer=renderer)
                print(f"{f'{w}x{h}':>10} {'full' if stack else 'none':>6} {used:>8} {env_rate:12.1f} "
                      f"{raw_rate:14.1f} {env_rate / raw_rate:6.3f}", flush=True)
                if stack:
                    full[(f"{w}x{h}", renderer)] = (env_rate, raw_rate)
    for renderer in renderers:
        base, end, growth, trace = soak(args.resets, renderer)
        print(f"soak ({renderer}): {args.resets} resets across scenes, RSS {base:.1f} MiB -> {end:.1f} MiB "
              f"({growth:+.2f} %); after each tenth: {' '.join(f'{m:.0f}' for m in trace)} MiB", flush=True)
    raise SystemExit(0 if _verdicts(full, renderers) else 1)


def _verdicts(full: dict[tuple[str, str], tuple[float, float]], renderers: list[str]) -> bool:
    ok = True
    if "tiny" in renderers:
        ratios = [(size, e / r) for (size, name), (e, r) in full.items() if name == "tiny"]
        passed = all(r >= TARGET_FULL for _, r in ratios)
        ok &= passed
        print("ratio full stack / raw render (tiny): " + ", ".join(f"{s} {r:.3f}" for s, r in ratios)
              + f"  {'PASS' if passed else 'FAIL'} (target >= {TARGET_FULL})")
    if "tiny" in renderers and "egl" in renderers:
        for size in sorted({s for s, _ in full}, reverse=True):
            speed = full[(size, "egl")][0] / full[(size, "tiny")][0]
            line = f"full-stack env steps/s, egl / tiny at {size}: {speed:.2f}"
            if size == "640x480":
                ok &= speed >= TARGET_EGL
                line += f"  {'PASS' if speed >= TARGET_EGL else 'FAIL'} (target >= {TARGET_EGL})"
            print(line)
    return ok


if __name__ == "__main__":
    main()
