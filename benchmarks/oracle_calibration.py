"""Calibrate ``scene-oracle``: the raw desirability of the views an agent meets, and its score.

A uniformly random policy walks the ``rooms`` scenes; on a share of its steps (``--query-rate``)
it asks the oracle, whose per-episode memory then evolves as it does in training. The script
prints percentiles of the raw value, the ``raw_low``, ``center`` and ``raw_high`` (10th, 50th and
90th percentiles) that map those views onto −1…+1, the share of each discretised level
(−1/0/+1 at ±0.3) under the current params, and writes a histogram (``--figure``).

    python benchmarks/oracle_calibration.py [--scenes train] [--episodes 40] [--steps 100]
                                            [--query-rate 0.15] [--figure docs/img/oracle_calibration.png]
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="train", help="scene set to walk")
    ap.add_argument("--episodes", type=int, default=40, help="episodes (scenes drawn at random)")
    ap.add_argument("--steps", type=int, default=100, help="steps per episode")
    ap.add_argument("--query-rate", type=float, default=0.15, help="share of steps that query")
    ap.add_argument("--width", type=int, default=128)
    ap.add_argument("--height", type=int, default=96)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--figure", default=None, help="write the histogram PNG here")
    args = ap.parse_args()

    from semx.env import ExploreEnv
    from semx.protocols import Action
    from semx.rewards.semantic import discretise
    from semx.spec import spec_from_mapping
    from semx.vlm.scene_oracle import SceneOracleBackend

    spec = spec_from_mapping({
        "scene": {"plugin": "rooms", "scenes": args.scenes},
        "env": {"width": args.width, "height": args.height, "state_size": 32},
        "reward": {"layers": [{"name": "geometric"}]},
        "curriculum": [{"name": "walk", "weights": {"geometric": 1.0}, "steps": 1}],
    })
    env = ExploreEnv(spec)
    oracle = SceneOracleBackend(SceneOracleBackend.Params())
    rng = np.random.default_rng(args.seed)
    raws, scores = [], []
    t0 = time.perf_counter()
    for ep in range(args.episodes):
        env.reset(seed=int(rng.integers(2**31 - 1)))
        oracle.reset(ep)
        for _ in range(args.steps):
            if rng.random() < args.query_rate:
                raw, _ = oracle.raw_score(env.last_frame)
                raws.append(raw)
                scores.append(oracle.calibrate(raw))
                continue
            a = Action(int(rng.integers(3)))  # the query is the oracle call above
            vec = np.full(4, -1.0, dtype=np.float32)
            vec[int(a)] = 1.0
            env.step(vec)
    env.close()
    raws_a, scores_a = np.asarray(raws), np.asarray(scores)
    q = np.percentile(raws_a, [10, 25, 50, 75, 90])
    levels = np.array([discretise(s) for s in scores_a])
    print(f"{len(raws_a)} queried views over {args.episodes} episodes on {args.scenes} "
          f"({time.perf_counter() - t0:.0f} s)")
    print("raw percentiles 10/25/50/75/90: " + " / ".join(f"{v:.3f}" for v in q))
    print(f"suggested raw_low {q[0]:.3f}, center {q[2]:.3f}, raw_high {q[4]:.3f}")
    p = oracle.params
    print(f"with raw_low {p.raw_low:.3f}, center {p.center:.3f}, raw_high {p.raw_high:.3f}: levels -1/0/+1 = "
          + " / ".join(f"{100 * np.mean(levels == v):.0f} %" for v in (-1.0, 0.0, 1.0)))
    if args.figure:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
        axes[0].hist(raws_a, bins=30, color="#4c72b0")
        axes[0].axvline(p.center, color="k", lw=1)
        axes[0].set(title="raw desirability of queried views", xlabel="raw", ylabel="views")
        axes[1].hist(scores_a, bins=np.linspace(-1, 1, 21), color="#dd8452")
        for x in (-0.3, 0.3):
            axes[1].axvline(x, color="k", lw=1, ls="--")
        axes[1].set(title=f"calibrated SC ({p.raw_low:.2f} / {p.center:.2f} / {p.raw_high:.2f} → -1 / 0 / +1)",
                    xlabel="SC")
        fig.tight_layout()
        fig.savefig(args.figure, dpi=110)
        print(f"figure: {args.figure}")


if __name__ == "__main__":
    main()
