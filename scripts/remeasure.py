"""Two measurements of the same episodes, side by side: the same policies on the same start poses,
evaluated by two versions of semx (``semx eval`` records, ``episodes.jsonl``).

It checks that each episode's trajectory is the same in both (path, coverage, collisions, actions:
a change of measurement must not change what the policy did) and prints, per row label, the
measures that depend on the detections counted: TDO and TCS (the sum over scenes of each scene's
per-episode mean, as Table 1 adds them, averaged over training seeds where a file holds several),
instances and instance confidence per episode::

    python scripts/remeasure.py results/baselines/test-4ep/episodes.jsonl \\
        results/baselines/test-4ep-new-frames/episodes.jsonl

Either file may be a ``results/<config>/episodes.csv`` instead (an earlier commit's, say, through
``git show``), whose policy column is the label and whose training seed −1 is a baseline's.

Exit 1 when a trajectory differs or an episode of the second file is missing from the first.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

SAME = ("path_length_m", "coverage", "collisions", "actions", "steps")


def _csv_rows(path: Path) -> list[dict[str, Any]]:
    """A ``results/<config>/episodes.csv`` as records: its policy the label, −1 no training seed,
    its four action columns the action counts."""
    from semx.evaluation.episodes_csv import read_csv

    return [{**r, "label": r["policy"], "training_seed": None if r["train_seed"] == -1 else r["train_seed"],
             "actions": [r[f"a_{a}"] for a in ("left", "forward", "right", "query")]} for r in read_csv(path)]


def _records(path: Path) -> dict[tuple[str, str, int, Any], dict[str, Any]]:
    """An episode's records by (row label, room, pose, training seed): several seeds may share a file."""
    if path.suffix == ".csv":
        rows = _csv_rows(path)
    else:
        rows = [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]
    return {(r["label"], r["scene_id"], int(r["episode"]), r.get("training_seed")): r for r in rows}


def _total(rows: list[dict[str, Any]], field: str) -> float:
    """Table 1's total: per training seed, the sum over scenes of each scene's mean; then the mean over seeds."""
    seeds: dict[Any, dict[str, list[float]]] = {}
    for r in rows:
        seeds.setdefault(r.get("training_seed"), {}).setdefault(r["scene_id"], []).append(float(r[field]))
    return statistics.mean(sum(statistics.mean(v) for v in scenes.values()) for scenes in seeds.values())


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("before", type=Path, help="episodes.jsonl (or a results/ episodes.csv) of the first measurement")
    ap.add_argument("after", type=Path, help="the same of the second, the same episodes (or some of them)")
    args = ap.parse_args(argv)
    before, after = _records(args.before), _records(args.after)
    missing = sorted(set(after) - set(before))
    if missing:
        print(f"{args.before}: no record of {missing[0]} (and {len(missing) - 1} more)", file=sys.stderr)
        return 1
    moved = [k for k in after if any(before[k].get(f) != after[k].get(f) for f in SAME)]
    print("| label | episodes | TDO before | TDO after | TCS before | TCS after | instances before | after "
          "| episodes whose instances changed | instance confidence before | after |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for label in dict.fromkeys(k[0] for k in after):
        keys = [k for k in after if k[0] == label]
        b, a = [before[k] for k in keys], [after[k] for k in keys]
        changed = sum(x["unique_instances"] != y["unique_instances"] for x, y in zip(b, a))
        print(f"| {label} | {len(keys)} | {_total(b, 'tdo'):.0f} | {_total(a, 'tdo'):.0f} | {_total(b, 'tcs'):.0f} "
              f"| {_total(a, 'tcs'):.0f} | {statistics.mean(x['unique_instances'] for x in b):.2f} "
              f"| {statistics.mean(x['unique_instances'] for x in a):.2f} | {changed} "
              f"| {statistics.mean(x['instance_confidence'] for x in b):.2f} "
              f"| {statistics.mean(x['instance_confidence'] for x in a):.2f} |")
    if moved:
        print(f"{len(moved)} episodes took another path, e.g. {moved[0]}: not a change of measurement alone",
              file=sys.stderr)
        return 1
    print(f"all {len(after)} episodes took the same path in both", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
