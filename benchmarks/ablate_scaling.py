"""How `semx ablate --executor ray` scales: the same 4-cell grid with 1 and then 2 workers.

    python benchmarks/ablate_scaling.py                 # rooms at 128x96, 2 x 3000 steps a trial
    python benchmarks/ablate_scaling.py --steps 1500    # quicker (Ray's ~10 s start weighs more)
    python benchmarks/ablate_scaling.py --workers 1,2,4 --json out.json
    python benchmarks/ablate_scaling.py --repeat 3      # 1,2,1,2,1,2; the best wall of each

Each run starts its own local Ray cluster with ``workers`` CPUs (one thread per trial) and
trains the 4 trials into a fresh output folder, so nothing is cached between runs. The wall time
includes the cluster's start and stop. The speedup is wall(1 worker) / wall(N workers); on a
machine with N free cores the target is ≥ 1.7 for N = 2. A busy machine cannot show it: the
script prints the load average before and after each run, and the CPU seconds the trials
themselves took (wall and CPU), so a reader can tell a slow machine from a slow executor; a
trial whose wall time is well above its CPU time waited for a core. ``--repeat`` interleaves the
runs and takes each worker count's best wall time among the runs that were not contended (trials'
wall time within 15 % of their CPU time), the usual way to measure on a shared machine.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
CLEAN_RATIO = 1.15  # trials' wall time over their CPU time above which a run counts as contended


def grid(steps: int) -> dict:
    layers = [{"name": "geometric", "params": {"normalizer": 40}}, {"name": "objects"}]
    phases = [{"name": "geometric", "weights": {"geometric": 1.0}, "steps": steps},
              {"name": "object-aware", "weights": {"geometric": 0.25, "objects": 0.75}, "steps": steps}]
    acc_phases = [dict(phases[0]), {**phases[1], "weights": {**phases[1]["weights"], "accuracy": 0.75}}]
    return {
        "name": "ablate-scaling",
        "base": str(ROOT / "examples" / "quickstart-ddpg.yaml"),
        "set": {"env.query_target": "detector", "env.detector_runs": "on_query", "train.tensorboard": False,
                "scene.scenes": "*-0[1-2]"},
        "axes": {
            "input_shape": {"path": "env.state_size", "values": [37, 73]},
            "reward": {"geom+obj": {"reward.layers": layers, "curriculum": phases},
                       "geom+obj+acc": {"reward.layers": layers + [{"name": "accuracy"}], "curriculum": acc_phases}},
        },
        "seeds": 1,
        "eval": {"scenes": "kitchen-23,living_room-23,bedroom-23,bathroom-23", "episodes": 1, "max_steps": 100,
                 "detections": "as_run"},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000,
                    help="env steps per phase, 2 phases per trial (default: examples/ablation.yaml's)")
    ap.add_argument("--workers", default="1,2", help="comma-separated worker counts; the first is the baseline")
    ap.add_argument("--repeat", type=int, default=1, help="run the worker counts this many times, interleaved")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args()
    from semx.ablation import run_ablation

    counts = [int(w) for w in args.workers.split(",")]
    tmp = Path(tempfile.mkdtemp(prefix="ablate-scaling-"))
    path = tmp / "grid.yaml"
    path.write_text(yaml.safe_dump(grid(args.steps), sort_keys=False))
    print(f"4-cell grid (rooms 128x96, 2 x {args.steps} steps, eval 4 scenes x 100 steps), ray executor, "
          f"{os.cpu_count()} CPUs")
    rows = []
    summaries = None
    for n in counts * max(1, args.repeat):
        load0 = os.getloadavg()[0]
        t0 = time.perf_counter()
        result = run_ablation(path, executor="ray", workers=n, threads=1, output_dir=tmp / f"out-{len(rows)}")
        wall = time.perf_counter() - t0
        load1 = os.getloadavg()[0]
        trial_s = sum(r.get("train_s", 0) + r.get("eval_s", 0) for r in result.results.values())
        cpu_s = sum(r.get("cpu_s", 0) for r in result.results.values())
        failed = len(result.failed)
        these = {k: r.get("summary") for k, r in result.results.items()}
        same = summaries is None or these == summaries
        summaries = summaries or these
        # a trial that took much longer than its own CPU time waited for a core: another process had it
        clean = trial_s <= CLEAN_RATIO * cpu_s
        rows.append({"workers": n, "wall_s": round(wall, 1), "trial_s": round(trial_s, 1), "trial_cpu_s": round(cpu_s, 1),
                     "load_before": round(load0, 2), "load_after": round(load1, 2), "failed": failed,
                     "same_results": same, "clean": clean})
        print(f"workers {n}: wall {wall:6.1f} s   trials {trial_s:6.1f} s (CPU {cpu_s:6.1f} s, "
              f"{'clean' if clean else 'CONTENDED'})   load {load0:.2f} -> {load1:.2f}   "
              f"failed {failed}   same results as the first run: {same}", flush=True)
    runs = [r for r in rows if r["clean"]] if all(any(r["clean"] and r["workers"] == n for r in rows) for n in counts) \
        else rows
    if runs is rows:
        print("not every worker count had a clean run: the speedup below is not a measure of the executor")
    best = {n: min(r["wall_s"] for r in runs if r["workers"] == n) for n in counts}
    for n in counts[1:]:
        print(f"speedup {counts[0]} -> {n} workers: {best[counts[0]] / best[n]:.2f}x "
              f"(best wall {best[counts[0]]:.1f} s -> {best[n]:.1f} s)")
    rows.append({"best_wall_s": best, "speedup": {n: round(best[counts[0]] / best[n], 2) for n in counts[1:]}})
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
