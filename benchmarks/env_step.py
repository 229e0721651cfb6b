"""Env step rate against raw ``getCameraImage``, and memory over many resets.

For each resolution (640×480, 320×240) on the same ``rooms`` scene it measures, as medians of
several timed blocks:

* semx env steps/s with no reward layers (rotations, so every step renders), target ≥ 0.9;
* semx env steps/s with the full reward stack (geometric, objects with the oracle detector,
  semantic with the scene-oracle VLM) on random moves and turns (no queries, so every step
  renders and the two rates count the same renders), target ≥ 0.85;
* the raw ``getCameraImage`` rate of the same client, camera and buffers on the very poses the
  env visited, and the ratio of the two.

Then a soak of ``--resets`` resets cycling through different scenes (every reset switches
room) reports resident memory growth after a warm-up visit to every room (target < 5 %).
The last line is the full-stack ratio per resolution and PASS/FAIL against 0.85.

    python benchmarks/env_step.py [--resets 500] [--steps 40] [--blocks 5]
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


def spec(width: int, height: int, scenes: str = "kitchen-01", full: bool = False) -> dict:
    return {
        "seed": 0,
        "scene": {"plugin": "rooms", "scenes": scenes},
        "env": {"width": width, "height": height, "renderer": "auto", "max_steps": 10_000},
        "reward": {"layers": FULL_STACK if full else []},
        "detector": {"plugin": "oracle-seg"},
        "vlm": {"plugin": "scene-oracle"},
        "curriculum": [{"name": "bench", "weights": FULL_WEIGHTS if full else {}, "steps": 1}],
    }


def step_rate(width: int, height: int, steps: int, blocks: int, full: bool = False) -> tuple[float, float, str]:
    from semx.env import ExploreEnv

    env = ExploreEnv(spec(width, height, full=full))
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


def soak(resets: int) -> tuple[float, float, float, list[float]]:
    import psutil

    from semx.env import ExploreEnv

    env = ExploreEnv(spec(160, 120, scenes="all"))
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=40, help="steps per timed block")
    ap.add_argument("--blocks", type=int, default=5, help="timed blocks (the median is reported)")
    ap.add_argument("--resets", type=int, default=500, help="resets in the memory soak")
    ap.add_argument("--quick", action="store_true", help="320x240 only, 2 blocks of 20 steps, 20 resets")
    args = ap.parse_args()
    sizes = ((640, 480), (320, 240))
    if args.quick:
        sizes, args.steps, args.blocks, args.resets = ((320, 240),), 20, 2, 20
    for name, value in (("--steps", args.steps), ("--blocks", args.blocks), ("--resets", args.resets)):
        if value < 1:
            raise SystemExit(f"{name}: must be at least 1, not {value}")
    print(f"{'resolution':>10} {'layers':>6} {'renderer':>8} {'env steps/s':>12} {'raw renders/s':>14} {'ratio':>6}")
    full_ratios = []
    for w, h in sizes:
        for full in (False, True):
            env_rate, raw_rate, renderer = step_rate(w, h, args.steps, args.blocks, full=full)
            print(f"{f'{w}x{h}':>10} {'full' if full else 'none':>6} {renderer:>8} {env_rate:12.1f} "
                  f"{raw_rate:14.1f} {env_rate / raw_rate:6.3f}")
            if full:
                full_ratios.append((f"{w}x{h}", env_rate / raw_rate))
    base, end, growth, trace = soak(args.resets)
    print(f"soak: {args.resets} resets across scenes, RSS {base:.1f} MiB -> {end:.1f} MiB ({growth:+.2f} %); "
          f"after each tenth: {' '.join(f'{m:.0f}' for m in trace)} MiB")
    ok = all(r >= TARGET_FULL for _, r in full_ratios)
    print("ratio full stack / raw render: " + ", ".join(f"{s} {r:.3f}" for s, r in full_ratios)
          + f"  {'PASS' if ok else 'FAIL'} (target >= {TARGET_FULL})")
    raise SystemExit(0 if ok else 1)


if __name__ == "__main__":
    main()
