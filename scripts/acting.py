"""Sampled minus greedy acting (``eval.acting: both``), paired on (training seed, room, pose).

Each input is the ``episodes.jsonl`` of one ``semx eval`` with ``--set eval.acting=both`` (one
training run each, any phases); the script pairs every phase's sampled row with its greedy row
on the same start poses and prints the paired differences over training seeds, with the power
lines, as ``semx eval``'s own paired table::

    semx eval RUN --phases 3 --policy agent --scenes val --episodes 4 --set eval.acting=both \\
        --out OUT/seed-0 --workers 0
    python scripts/acting.py OUT/seed-*/episodes.jsonl [--records results/acting/val.jsonl]

``--records`` also writes the records it read (without their traces) to one JSON-lines file,
which the script reads again in place of the inputs when given alone.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from semx.evaluation.measures import compare
from semx.evaluation.metrics import EpisodeRecord
from semx.evaluation.tables import paired_table, read_records, to_markdown


def comparisons(records: Sequence[EpisodeRecord]) -> list:
    """Per phase: its sampled records minus its greedy ones."""
    out = []
    for phase in sorted({r.phase for r in records if r.phase is not None}):
        greedy = [r for r in records if r.phase == phase and not r.sampled]
        sampled = [r for r in records if r.phase == phase and r.sampled]
        if greedy and sampled:
            out.append(compare(sampled[0].label, sampled, greedy[0].label, greedy))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("inputs", nargs="+", type=Path, help="episodes.jsonl files of `semx eval --set eval.acting=both`")
    ap.add_argument("--records", type=Path, default=None, help="also write the records read (no traces) here")
    args = ap.parse_args(argv)
    records: list[EpisodeRecord] = []
    for path in args.inputs:
        if not path.is_file():
            print(f"{path}: missing", file=sys.stderr)
            return 2
        records += read_records(path)
    comps = comparisons(records)
    if not comps:
        print("no phase has both a greedy and a sampled row (evaluate with --set eval.acting=both)", file=sys.stderr)
        return 2
    if args.records is not None:
        args.records.parent.mkdir(parents=True, exist_ok=True)
        args.records.write_text("".join(json.dumps(r.to_json(with_trace=False)) + "\n" for r in records),
                                encoding="utf-8")
    seeds = sorted({r.training_seed for r in records if r.training_seed is not None})
    print(f"{len(records)} records, training seeds {seeds}")
    print(to_markdown(paired_table(records, comps)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
