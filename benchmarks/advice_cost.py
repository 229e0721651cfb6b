"""What ``env.observe_advice`` costs per env step: the quickstart's env with and without a
planner's advice in the state, side by side in one run.

Each variant steps the same ``val`` episodes (reset seeds 0, 1, …) with the same random actions
(no queries, so every step renders); the figure is the median over episodes of the mean time
per step, and the ratio to the env without advice.

    python benchmarks/advice_cost.py [--episodes 6] [--steps 100] [--planners frontier,nbv]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from semx.env import make_env
from semx.config.loading import quickstart_path
from semx.spec import load_spec


def ms_per_step(overrides: list[str], episodes: int, steps: int) -> float:
    spec = load_spec(quickstart_path(), ["scene.scenes=val", *overrides])
    env = make_env(spec)
    rng = np.random.default_rng(0)
    per_episode = []
    try:
        for ep in range(episodes):
            env.reset(seed=ep)
            actions = rng.integers(0, 3, steps)  # turns and moves: every step renders
            t0 = time.perf_counter()
            for a in actions:
                env.step(np.where(np.arange(4) == a, 1.0, -1.0).astype(np.float32))
            per_episode.append(1000 * (time.perf_counter() - t0) / steps)
    finally:
        env.close()
    return statistics.median(per_episode)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=6, help="episodes per variant (the median is reported)")
    ap.add_argument("--steps", type=int, default=100, help="steps per episode")
    ap.add_argument("--planners", default="frontier,nbv", help="comma-separated: frontier, nbv")
    args = ap.parse_args()
    base = ms_per_step([], args.episodes, args.steps)
    print(f"the quickstart's env, no advice: {base:.1f} ms/step (median over {args.episodes} episodes)")
    for planner in [p.strip() for p in args.planners.split(",") if p.strip()]:
        ms = ms_per_step([f"env.observe_advice={planner}"], args.episodes, args.steps)
        print(f"with env.observe_advice={planner}: {ms:.1f} ms/step, {ms / base:.2f} × the env without "
              f"(+{ms - base:.1f} ms)")


if __name__ == "__main__":
    main()
