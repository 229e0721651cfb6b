"""Env step rate against raw ``getCameraImage``, and memory over many resets.

For each resolution (640×480, 320×240) on the same ``rooms`` scene it measures, as medians of
several timed blocks:

* semx env steps/s with no reward layers (rotations, so every step renders);
* the raw ``getCameraImage`` rate of the same client, camera and buffers;
* their ratio (target ≥ 0.9).

Then a soak of ``--resets`` resets cycling through different scenes (every reset switches
room) reports resident memory growth after a warm-up visit to every room (target < 5 %).

    python benchmarks/env_step.py [--resets 500] [--steps 40] [--blocks 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def spec(width: int, height: int, scenes: str = "kitchen-01") -> dict:
    return {
        "seed": 0,
        "scene": {"plugin": "rooms", "scenes": scenes},
        "env": {"width": width, "height": height, "renderer": "auto", "max_steps": 10_000},
        "reward": {"layers": []},
        "curriculum": [{"name": "bench", "weights": {}, "steps": 1}],
    }


def step_rate(width: int, height: int, steps: int, blocks: int) -> tuple[float, float, str]:
    from semx.env import ExploreEnv

    env = ExploreEnv(spec(width, height))
    env.reset(seed=0)
    world = env.scene.world
    act = np.array([1.0, -1.0, -1.0, -1.0], dtype=np.float32)  # RotateLeft: renders, never collides
    env_rates, raw_rates = [], []
    for _ in range(blocks):
        poses = []
        t = time.perf_counter()
        for _ in range(steps):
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


def soak(resets: int) -> tuple[float, float, float]:
    import psutil

    from semx.env import ExploreEnv

    env = ExploreEnv(spec(160, 120, scenes="all"))
    proc = psutil.Process()
    ids = env.scene.resolve("all")
    warm = len(ids)  # one visit to every room first: textures and layouts are cached once
    for i, sid in enumerate(ids):
        env.reset(seed=i, options={"scene_id": sid})
    base = proc.memory_info().rss
    for i in range(resets):
        env.reset(seed=warm + i)
        env.step(np.array([0.0, 1.0, 0.0, 0.0], dtype=np.float32))
    end = proc.memory_info().rss
    env.close()
    return base / 2**20, end / 2**20, 100.0 * (end - base) / base


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=40, help="steps per timed block")
    ap.add_argument("--blocks", type=int, default=5, help="timed blocks (the median is reported)")
    ap.add_argument("--resets", type=int, default=500, help="resets in the memory soak")
    args = ap.parse_args()
    print(f"{'resolution':>10} {'renderer':>8} {'env steps/s':>12} {'raw renders/s':>14} {'ratio':>6}")
    for w, h in ((640, 480), (320, 240)):
        env_rate, raw_rate, renderer = step_rate(w, h, args.steps, args.blocks)
        print(f"{w}x{h:>6} {renderer:>8} {env_rate:12.1f} {raw_rate:14.1f} {env_rate / raw_rate:6.3f}")
    base, end, growth = soak(args.resets)
    print(f"soak: {args.resets} resets across scenes, RSS {base:.1f} MiB -> {end:.1f} MiB ({growth:+.2f} %)")


if __name__ == "__main__":
    main()
