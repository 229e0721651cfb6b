"""The per-episode records of ``results/<config>/episodes.csv``: its columns, and reading it back
as evaluation records (``scripts/results.py`` writes it; ``benchmarks/learning.py --records`` and
``scripts/screen.py`` read it)."""

from __future__ import annotations

import csv
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from semx.evaluation.metrics import EpisodeRecord
from semx.spec import PROTOCOL

#: the columns, in order: a policy (``Phase k``, ``Phase k (sampled)`` or a baseline's label), its
#: phase (0 for a baseline), its training seed (−1 for a baseline), then the episode's measures
EPISODE_FIELDS = (
    "policy", "phase", "train_seed", "scene_id", "episode", "steps", "path_length_m", "tdo", "tcs", "tdc",
    "detector_frames", "unique_instances", "unique_classes", "instance_confidence", "coverage", "coverage_auc",
    "collisions", "stuck_steps", "vlm_queries", "vlm_query_rate", "query_levels", "a_left", "a_forward", "a_right",
    "a_query",
)
INT_FIELDS = {"cell", "phase", "train_seed", "episode", "steps", "tdo", "tdc", "detector_frames", "unique_instances",
              "unique_classes", "collisions", "stuck_steps", "vlm_queries", "a_left", "a_forward", "a_right", "a_query",
              "step"}


def to_records(rows: Iterable[dict[str, Any]]) -> list[EpisodeRecord]:
    """episodes.csv rows as evaluation records: a policy's name is its label, a baseline's
    training seed (−1 in the file) is None, so that it pairs with every seed's episodes."""
    known = set(EpisodeRecord.__dataclass_fields__)
    out = []
    for r in rows:
        data = {k: v for k, v in r.items() if k in known and v is not None}
        data.update(label=r["policy"], seed=PROTOCOL.seed, phase=r["phase"] or None,
                    training_seed=None if r["train_seed"] == -1 else r["train_seed"],
                    actions=[r.get(f"a_{a}") or 0 for a in ("left", "forward", "right", "query")])
        out.append(EpisodeRecord(**data))
    return out


def coerce(row: dict[str, str]) -> dict[str, Any]:
    """A CSV row with its values typed: empty is None, counts are ints, ``query_levels`` a list."""
    out: dict[str, Any] = {}
    for k, v in row.items():
        if v == "":
            out[k] = None
        elif k in INT_FIELDS:
            out[k] = int(v)
        elif k in ("policy", "scene_id"):
            out[k] = v
        elif k == "query_levels":
            out[k] = [int(x) for x in v.split()]
        else:
            out[k] = float(v)
    return out


def read_csv(path: Path) -> list[dict[str, Any]]:
    """The typed rows of a CSV file that ``scripts/results.py`` wrote (episodes.csv, training.csv)."""
    with path.open(encoding="utf-8", newline="") as f:
        return [coerce(r) for r in csv.DictReader(f)]
