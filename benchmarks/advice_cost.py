"""What ``env.observe_advice`` (and ``env.observe_grid``) cost per env step: the quickstart's env
with and without a planner's advice (or the own map's image) in the state, side by side in one run.

Each variant steps the same ``val`` episodes (reset seeds 0, 1, …) with the same random actions
(no queries, so every step renders), the variants taking turns episode by episode; the figures
are the median over episodes of the mean time per step, and the median of the per-episode ratios
to the env without extras.

    python benchmarks/advice_cost.py [--episodes 6] [--steps 100] [--planners frontier,nbv] [--grid]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from semx.env import make_env
from semx.config.loading import quickstart_path
from semx.spec import load_spec


def ms_per_step(variants: dict[str, list[str]], episodes: int, steps: int) -> dict[str, list[float]]:
    """Mean ms per step of each episode for each variant (a list of overrides). The variants take
    turns episode by episode, so a change in the machine's load reaches them all alike."""
    envs = {name: make_env(load_spec(quickstart_path(), ["scene.scenes=val", *o])) for name, o in variants.items()}
    rng = np.random.default_rng(0)
    out: dict[str, list[float]] = {name: [] for name in variants}
    try:
        for ep in range(episodes):
            actions = rng.integers(0, 3, steps)  # turns and moves: every step renders
            for name, env in envs.items():
                env.reset(seed=ep)
                t0 = time.perf_counter()
                for a in actions:
                    env.step(np.where(np.arange(4) == a, 1.0, -1.0).astype(np.float32))
                out[name].append(1000 * (time.perf_counter() - t0) / steps)
    finally:
        for env in envs.values():
            env.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=6, help="episodes per variant (the median is reported)")
    ap.add_argument("--steps", type=int, default=100, help="steps per episode")
    ap.add_argument("--planners", default="frontier,nbv", help="comma-separated: frontier, nbv (empty: none)")
    ap.add_argument("--grid", action="store_true", help="also the env with env.observe_grid (the own map's image)")
    args = ap.parse_args()
    variants = {"none": []}
    variants.update({f"env.observe_advice={p.strip()}": [f"env.observe_advice={p.strip()}"]
                     for p in args.planners.split(",") if p.strip()})
    if args.grid:
        variants["env.observe_grid=true"] = ["env.observe_grid=true"]
    times = ms_per_step(variants, args.episodes, args.steps)
    base = statistics.median(times["none"])
    print(f"the quickstart's env, no extra: {base:.1f} ms/step (median over {args.episodes} episodes)")
    for name in list(variants)[1:]:
        ms = statistics.median(times[name])
        ratio = statistics.median(t / b for t, b in zip(times[name], times["none"]))
        print(f"with {name}: {ms:.1f} ms/step, {ratio:.2f} × the env without (median of the per-episode "
              f"ratios; +{ms - base:.1f} ms)")


if __name__ == "__main__":
    main()
