"""Frontier exploration against the uniform random policy: floor coverage at equal steps.

Both baselines run through the evaluator on the same ``rooms`` scenes from the same start poses
(``derive(eval.seed, "eval", scene, episode)``), for the same number of steps. Coverage is the
share of a scene's reachable floor cells that came into view within ``eval.visibility_m``
(``docs/metrics.md``). It prints one line per scene, then the means with 95 % intervals, the
paired difference and in how many scenes frontier covered more.

    python benchmarks/frontier_vs_random.py [--scenes test] [--episodes 1] [--steps 200]
                                            [--width 96] [--height 72] [--seed 1000]
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="test")
    ap.add_argument("--episodes", type=int, default=1)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--width", type=int, default=96)
    ap.add_argument("--height", type=int, default=72)
    ap.add_argument("--seed", type=int, default=1000)
    args = ap.parse_args()

    from semx.evaluation.evaluator import evaluate
    from semx.evaluation.metrics import estimate, group
    from semx.spec import spec_from_mapping

    spec = spec_from_mapping({
        "scene": {"plugin": "rooms", "scenes": args.scenes},
        "env": {"width": args.width, "height": args.height, "state_size": 32, "renderer": "auto"},
        # coverage needs no detector or VLM: only the geometric layer, detections as the run made them
        "reward": {"layers": [{"name": "geometric"}]},
        "curriculum": [{"name": "baselines", "weights": {"geometric": 1.0}, "steps": 1}],
        "eval": {"visibility_m": 3.0, "detections": "as_run"},
    })
    t0 = time.perf_counter()
    result = evaluate(spec, baselines=["random", "frontier"], scenes=args.scenes, episodes=args.episodes,
                      steps=args.steps, seed=args.seed)
    wall = time.perf_counter() - t0
    cells = group(result.records, "scene_id", "label")
    print(f"{len(result.plan.scenes)} scenes × {args.episodes} episodes × {args.steps} steps at "
          f"{args.width}×{args.height}, seed {args.seed}; {platform.processor() or platform.machine()}, "
          f"{wall:.0f} s")
    print(f"{'scene':<16}{'random':>9}{'frontier':>10}")
    diffs, wins = [], 0
    for scene in result.plan.scenes:
        r = float(np.mean([x.coverage for x in cells[(scene, "random")]]))
        f = float(np.mean([x.coverage for x in cells[(scene, "frontier")]]))
        diffs.append(f - r)
        wins += f > r
        print(f"{scene:<16}{100 * r:>8.1f}%{100 * f:>9.1f}%")
    by = group(result.records, "label")
    for label in ("random", "frontier"):
        recs = by[(label,)]
        cov = estimate(100 * x.coverage for x in recs)
        m2 = estimate(x.explored_m2 for x in recs)
        coll = estimate(x.collisions for x in recs)
        pl = estimate(x.path_length_m for x in recs)
        print(f"{label:<9} coverage {cov.mean:5.1f} ± {cov.ci95:4.1f} %   explored {m2.mean:5.1f} ± {m2.ci95:4.1f} m²"
              f"   PL {pl.mean:5.2f} m   collisions {coll.mean:5.1f}/ep")
    d = estimate(100 * v for v in diffs)
    print(f"frontier − random: {d.mean:+.1f} ± {d.ci95:.1f} coverage points (paired over scenes); "
          f"frontier covers more in {wins}/{len(diffs)} scenes")


if __name__ == "__main__":
    main()
