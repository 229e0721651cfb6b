"""A screen's paired differences: every cell of a ``semx ablate`` grid minus its first cell.

A screen (``examples/screens/*.yaml``) varies one option; its first cell is the reference (the
option off). Each trial's final policy was evaluated on the same start poses, so a cell and the
reference pair on (training seed, room, pose)::

    semx ablate examples/screens/mask-query.yaml
    python scripts/screen.py runs/ablations/screen-mask-query [--records results/screens/mask-query.jsonl]
    python scripts/screen.py results/screens/quickstart-options.jsonl runs/ablations/screen-quickstart-finalists

``--records`` writes the records it paired (without traces, labelled by cell) to one JSON-lines
file; given that file instead of a grid folder, the script reads it again. ``--against`` adds a
baseline's records (``semx eval --policy random --scenes val ...``, same start poses): every
cell minus that baseline, paired on (room, pose), beside the cell-minus-reference table; with
``--records`` its records join the file, so one file holds what the tables came from. Several
sources join into one screen: a grid that gives an earlier screen's cells more seeds is read
beside that screen's records (a cell's label and seed may come from one source only).
``--cells`` keeps only the cells whose label matches one of its patterns (``fnmatch``, e.g.
``'* (sampled)'``), and ``--reference`` names the cell the others are compared with, for a screen
built on an earlier screen's leader::

    python scripts/screen.py results/screens/imitation.jsonl runs/ablations/screen-imitate-options \
        --cells '* (sampled)' --reference 'learner=ppo-grid-imitate-nbv (sampled)'

A configuration's ``episodes.csv`` (``scripts/results.py``; a policy per phase) is a source too:
its phases are the cells, e.g. every phase against the last on ``val``::

    python scripts/screen.py results/explore-imitate/val-episodes.csv --reference 'Phase 3 (sampled)'
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from semx.evaluation.measures import compare
from semx.evaluation.metrics import EpisodeRecord
from semx.evaluation.tables import paired_table, read_records, to_markdown


def grid_records(grid_out: Path) -> list[EpisodeRecord]:
    """The completed trials' last-phase records, each labelled with its cell (``mask_query=true``; a
    sampled evaluation's as ``mask_query=true (sampled)``), in cell order."""
    grid = json.loads((grid_out / "grid.json").read_text(encoding="utf-8"))
    out: list[EpisodeRecord] = []
    for cell in grid["cells"]:
        for trial in cell["trials"]:
            path = grid_out / "runs" / trial["key"] / "eval" / "episodes.jsonl"
            if not path.is_file():
                continue
            records = read_records(path)
            last = max((r.phase for r in records if r.phase is not None), default=None)
            for r in records:
                if r.phase != last:  # `eval.phases: all`: a cell is read by its last phase, as Table 3
                    continue
                # a sampled evaluation (eval.acting) is its own row, never pooled with the greedy one
                r.label, r.phase = cell["label"] + (" (sampled)" if r.sampled else ""), None
                out.append(r)
    return out


def csv_records(path: Path) -> list[EpisodeRecord]:
    """A configuration's ``episodes.csv`` as records, read by ``scripts/results.py`` (a phase's
    label is its ``policy``, e.g. ``Phase 1 (sampled)``)."""
    from semx.evaluation.episodes_csv import read_csv, to_records

    return list(to_records(read_csv(path)))


def read_source(source: Path) -> tuple[list[EpisodeRecord], dict[str, list[EpisodeRecord]], str]:
    """A grid folder's or a --records file's cell records, its baselines, and a problem ("" if none)."""
    if source.is_dir():
        if not (source / "grid.json").is_file():
            return [], {}, f"{source}/grid.json: missing (run semx ablate first)"
        return grid_records(source), {}, ""
    if source.is_file():
        records, kept = split(csv_records(source) if source.suffix == ".csv" else read_records(source))
        return records, kept, ""
    return [], {}, f"{source}: missing"


def select(records: Sequence[EpisodeRecord], patterns: Sequence[str],
           reference: str | None) -> tuple[list[EpisodeRecord], str]:
    """The records of the cells that match ``patterns`` (all if none), ``reference``'s first; and
    a problem ("" if none)."""
    labels = list(dict.fromkeys(r.label for r in records))
    kept = [lb for lb in labels if not patterns or any(fnmatch.fnmatchcase(lb, p) for p in patterns)]
    if not kept:
        return [], f"--cells: no cell matches {', '.join(patterns)} (cells: {', '.join(labels)})"
    if reference is not None:
        if reference not in kept:
            return [], f"--reference: no cell {reference!r} among {', '.join(kept)}"
        kept = [reference, *(lb for lb in kept if lb != reference)]
    rank = {lb: i for i, lb in enumerate(kept)}
    return sorted((r for r in records if r.label in rank), key=lambda r: rank[r.label]), ""


def comparisons(records: Sequence[EpisodeRecord]) -> list[Any]:
    labels = list(dict.fromkeys(r.label for r in records))
    ref = [r for r in records if r.label == labels[0]]
    return [compare(lb, [r for r in records if r.label == lb], labels[0], ref) for lb in labels[1:]]


def against(records: Sequence[EpisodeRecord], baseline: Sequence[EpisodeRecord]) -> list[Any]:
    """Every cell of ``records`` minus the ``baseline`` records (one policy, evaluated once)."""
    name = baseline[0].label
    return [compare(lb, [r for r in records if r.label == lb], name, baseline)
            for lb in dict.fromkeys(r.label for r in records)]


def split(records: Sequence[EpisodeRecord]) -> tuple[list[EpisodeRecord], dict[str, list[EpisodeRecord]]]:
    """A --records file read back: the cells' records, and each baseline's (no training seed)."""
    cells = [r for r in records if r.training_seed is not None]
    base: dict[str, list[EpisodeRecord]] = {}
    for r in records:
        if r.training_seed is None:
            base.setdefault(r.label, []).append(r)
    return cells, base


#: the per-cell table's measures (semx.evaluation.measures), each the mean ± 95 % interval over seeds
#: (a baseline's over its episodes; Max PL's over its rooms)
CELL_MEASURES = ("coverage", "unique_instances", "path_length_m", "max_pl", "collisions", "vlm_query_rate")


def cell_table(records: Sequence[EpisodeRecord], baselines: dict[str, list[EpisodeRecord]] | None = None) -> str:
    """Each cell's measures over its seeds, and the share of its steps that moved forward; then
    each baseline's row (``seeds`` –), evaluated once on the same start poses."""
    from semx.evaluation.measures import MEASURES

    head = ["cell", "seeds", *(MEASURES[k].header for k in CELL_MEASURES), "forward (% of steps)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    rows = [(label, [r for r in records if r.label == label]) for label in dict.fromkeys(r.label for r in records)]
    for label, mine in rows + list((baselines or {}).items()):
        cells = [MEASURES[k].format(MEASURES[k].summarize(mine), compact=True) for k in CELL_MEASURES]
        steps = sum(sum(r.actions) for r in mine) or 1
        forward = 100 * sum(r.actions[1] for r in mine) / steps
        seeds = len({r.training_seed for r in mine}) if mine[0].training_seed is not None else "–"
        lines.append("| " + " | ".join([label, str(seeds), *cells, f"{forward:.0f}"]) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("source", type=Path, nargs="+",
                    help="`semx ablate` output folders or --records files; several join into one screen (a "
                    "grid that adds seeds to an earlier one's cells), each (cell, training seed) from one source")
    ap.add_argument("--records", type=Path, default=None, help="also write the paired records (no traces) here")
    ap.add_argument("--against", type=Path, action="append", default=[], metavar="EPISODES_JSONL",
                    help="a baseline's episode records on the same start poses: each cell minus it (repeatable)")
    ap.add_argument("--cells", action="append", default=[], metavar="PATTERN",
                    help="keep only the cells whose label matches this fnmatch pattern (repeatable; default: all)")
    ap.add_argument("--reference", default=None, metavar="LABEL",
                    help="the cell every other is compared with (default: the first cell read)")
    args = ap.parse_args(argv)
    baselines: dict[str, list[EpisodeRecord]] = {}
    for path in args.against:
        if not path.is_file():
            print(f"{path}: missing (semx eval --policy random --scenes val ... writes it)", file=sys.stderr)
            return 2
        for r in read_records(path):
            if r.training_seed is None:
                baselines.setdefault(r.label, []).append(r)
        if not baselines:
            print(f"{path}: holds no baseline records", file=sys.stderr)
            return 2
    records: list[EpisodeRecord] = []
    seen: dict[tuple[str, int | None], Path] = {}
    for source in args.source:
        got, kept, problem = read_source(source)
        if problem:
            print(problem, file=sys.stderr)
            return 2
        for key in dict.fromkeys((r.label, r.training_seed) for r in got):
            if key in seen:
                print(f"{source}: {key[0]} seed {key[1]} is in {seen[key]} too", file=sys.stderr)
                return 2
            seen[key] = source
        records += got
        baselines = {**kept, **baselines}
    # each cell's records together, the reference's first, then in first-seen order
    records, problem = select(records, args.cells, args.reference)
    if problem:
        print(problem, file=sys.stderr)
        return 2
    args.source = args.source[0] if len(args.source) == 1 else " + ".join(map(str, args.source))
    if len({r.label for r in records}) < 2:
        print(f"{args.source}: fewer than two cells have evaluated trials", file=sys.stderr)
        return 2
    if args.records is not None:
        args.records.parent.mkdir(parents=True, exist_ok=True)
        every = [*records, *(r for rs in baselines.values() for r in rs)]
        args.records.write_text("".join(json.dumps(r.to_json(with_trace=False)) + "\n" for r in every),
                                encoding="utf-8")
    comps = comparisons(records)
    for label in dict.fromkeys(r.label for r in records):
        seeds = sorted({r.training_seed for r in records if r.label == label}, key=lambda s: -1 if s is None else s)
        print(f"{label}: training seeds {seeds}")
    print(cell_table(records, baselines))
    print()
    # the table's rows read "cell minus reference"; the power lines come with it
    print(to_markdown(paired_table(records, comps)))
    for name, recs in baselines.items():
        print(f"\neach cell minus {name} ({len(recs)} episodes, evaluated once):")
        print(to_markdown(paired_table([*records, *recs], against(records, recs))))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
