"""Collect, tabulate and plot the published results (docs/results.md).

The raw records live in ``results/<config>/``; every table and figure in docs/results.md is
derived from them by this script, and ``tests/project/test_results.py`` re-derives the tables so the
document cannot drift from its data::

    # 1. train a configuration's seeds and evaluate them on the 32 test scenes: a one-cell
    #    `semx ablate` grid of its seeds, or benchmarks/learning.py (with random and frontier)
    semx ablate examples/paper-cpu-seeds.yaml
    python benchmarks/learning.py examples/explore-cpu.yaml --targets none --out runs/results/explore-cpu
    # 2. copy the per-episode records and training curves into results/<config>/ (added to the
    #    seeds already there for the same protocol, so seeds can be trained in several sessions)
    python scripts/results.py collect paper-cpu runs/ablations/paper-cpu
    python scripts/results.py collect explore-cpu runs/results/explore-cpu
    # 3. the trajectory figure: seed 0's phases and the baselines on the four Table-2 scenes
    python scripts/results.py trajectories paper-cpu runs/ablations/paper-cpu
    # 4. the ablation grid's trials and Table 3
    python scripts/results.py collect-ablation runs/ablations/paper-table3
    # 5. tables into docs/results.md and results/summary.json, figures into docs/img/results/
    python scripts/results.py tables --write
    python scripts/results.py figures

``tables --check`` exits 1 when docs/results.md or results/summary.json differ from what the
records give.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import shutil
import subprocess
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from semx.evaluation import stats
from semx.evaluation import tables as evaluation_tables
from semx.evaluation.measures import MEASURES, Comparison, compare, interval_text, seed_groups
from semx.evaluation.episodes_csv import EPISODE_FIELDS, read_csv, to_records
from semx.evaluation.metrics import EpisodeRecord
from semx.evaluation.stats import Estimate
from semx.spec import PROTOCOL

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
DOC = ROOT / "docs" / "results.md"
IMG = ROOT / "docs" / "img" / "results"
CONFIGS = ("paper-cpu", "explore-cpu", "explore-ppo", "explore-imitate", "explore-imitate-10k", "quickstart")
#: configurations whose last phases are compared, paired on (training seed, room, pose)
#: (``config/cell`` names one cell of a grid's records, ``results/quickstart-ppo/``'s ``ppo`` say)
CONFIG_PAIRS = (("explore-ppo", "explore-cpu"), ("explore-imitate", "explore-ppo"),
                ("explore-imitate-10k", "explore-imitate"), ("quickstart", "explore-imitate"),
                ("quickstart", "quickstart-ppo/ppo"), ("quickstart", "quickstart-ppo/ppo-15k"))
BASELINES = ("random", "frontier")
#: the Table-2 scenes: the first test room of each type, fixed before any result was seen
TABLE2_SCENES = ("kitchen-23", "living_room-23", "bedroom-23", "bathroom-23")
#: the protocol the records of ``collect`` come from: benchmarks/learning.py's defaults
EVAL_PROTOCOL = {"scenes": PROTOCOL.scenes, "episodes": PROTOCOL.episodes, "steps": PROTOCOL.steps, "seed": PROTOCOL.seed}

TRAINING_FIELDS = ("train_seed", "step", "phase", "query_rate", "collision_rate", "steps_per_second")

#: Table 1's measures (semx.evaluation.measures), each shown where the records hold its fields
TABLE1 = ("max_pl", "tdo_total", "tcs_total", "mc", "coverage", "coverage_auc", "unique_instances", "unique_classes",
          "instance_confidence", "collisions", "stuck_share", "vlm_query_rate", "query_level")
#: Table 2's per-scene measures: (key, measure key)
TABLE2 = (("pl", "path_length_m"), ("tdo", "tdo"), ("tcs", "tcs"), ("mc", "mc"))


# --------------------------------------------------------------------------------------------
# Records and their statistics (semx.evaluation.stats, on the measures' declarations)
# --------------------------------------------------------------------------------------------


def _fields(rows: Sequence[dict[str, Any]]) -> set[str]:
    """The record fields the rows carry (a column that is empty throughout was not measured)."""
    return {k for k in (rows[0] if rows else {}) if any(r[k] is not None for r in rows)}


def _by(rows: Iterable[dict[str, Any]], key: str) -> dict[Any, list[dict[str, Any]]]:
    out: dict[Any, list[dict[str, Any]]] = {}
    for r in rows:
        out.setdefault(r[key], []).append(r)
    return out


def _cell(key: str, records: Sequence[EpisodeRecord]) -> Any:
    """A measure over a policy's records in display units (over seeds for a phase, over episodes
    or rooms for a baseline evaluated once), '/' where no detector ran."""
    m = MEASURES[key]
    return m.scaled(m.summarize(records)) if m.measured(records) else "/"


def policy_row(records: Sequence[EpisodeRecord], keys: Sequence[str]) -> dict[str, Any]:
    """A policy's Table-1 row: over the training seeds' values for a phase (interval over
    seeds), or over the rooms / episodes of its one evaluation for a baseline."""
    row: dict[str, Any] = {"seeds": [s for s in seed_groups(records) if s is not None], "episodes": len(records),
                           "over": interval_text(records)}
    for key in keys:
        row[key] = _cell(key, records)
    return row


def policy_order(records: Iterable[EpisodeRecord]) -> list[str]:
    names = {r.label: (0, r.phase) if r.phase else (1, BASELINES.index(r.label)) for r in records}
    return sorted(names, key=lambda k: names[k])


def table1_keys(fields: set[str]) -> list[str]:
    return [k for k in TABLE1 if MEASURES[k].available(fields)]


def table1(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    records = to_records(rows)
    keys = table1_keys(_fields(rows))
    by_policy: dict[str, list[EpisodeRecord]] = {}
    for r in records:
        by_policy.setdefault(r.label, []).append(r)
    return {p: policy_row(by_policy[p], keys) for p in policy_order(records)}


def table2(rows: Sequence[dict[str, Any]], scenes: Sequence[str] = TABLE2_SCENES) -> dict[str, dict[str, Any]]:
    """``{scene: {policy: {pl, tdo, tcs, mc, over}}}``: a phase's value is the mean over its seeds."""
    records = to_records(rows)
    out: dict[str, dict[str, Any]] = {}
    for scene in scenes:
        here = [r for r in records if r.scene_id == scene]
        cells: dict[str, Any] = {}
        for policy in policy_order(here):
            mine = [r for r in here if r.label == policy]
            cells[policy] = {key: _cell(mkey, mine) for key, mkey in TABLE2}
            cells[policy]["over"] = interval_text(mine, keys=())
        out[scene] = cells
    return out


def comparisons(rows: Sequence[dict[str, Any]]) -> list[Comparison]:
    """Each phase against each baseline on the same start poses (semx.evaluation.measures.compare)."""
    records = to_records(rows)
    fields = _fields(rows)
    by_policy: dict[str, list[EpisodeRecord]] = {}
    for r in records:
        by_policy.setdefault(r.label, []).append(r)
    order = policy_order(records)
    phases = [p for p in order if by_policy[p][0].phase]
    bases = [p for p in order if not by_policy[p][0].phase]
    return [compare(p, by_policy[p], b, by_policy[b], fields=fields) for p in phases for b in bases]


def last_phase(rows: Sequence[dict[str, Any]], config: str) -> list[EpisodeRecord]:
    """A configuration's last phase's records (greedy or sampled, as it was evaluated), each
    labelled ``<config> <phase>``. ``config`` ``name/cell`` takes the rows of one cell of a grid's
    records (``collect-grid``: their policy is the cell's, ``ppo (sampled)``), labelled
    ``name/cell Phase k (sampled)``."""
    cell = config.partition("/")[2]
    if cell:
        rows = [r for r in rows if str(r["policy"]).removesuffix(" (sampled)") == cell]
        if not rows:
            raise SystemExit(f"{config}: no rows of cell {cell!r} in its records")
    last = max(int(r["phase"] or 0) for r in rows)
    out = [r for r in to_records(rows) if r.phase == last]
    for r in out:
        sampled = " (sampled)" if r.label.endswith(" (sampled)") else ""
        r.label = f"{config} Phase {r.phase}{sampled}" if cell else f"{config} {r.label}"
    return out


def config_comparisons() -> list[Comparison]:
    """:data:`CONFIG_PAIRS`' last phases, each pair on the same training seeds and start poses."""
    comps = []
    for a, b in CONFIG_PAIRS:
        pa, pb = (RESULTS / c.partition("/")[0] / "episodes.csv" for c in (a, b))
        if not (pa.is_file() and pb.is_file()):
            continue
        ra, rb = read_csv(pa), read_csv(pb)
        la, lb = last_phase(ra, a), last_phase(rb, b)
        comps.append(compare(la[0].label, la, lb[0].label, lb, fields=_fields(ra) & _fields(rb)))
    return comps


def query_curve(training: Sequence[dict[str, Any]], phase: int) -> list[tuple[int, Estimate]]:
    """The training query rate of one phase against the step, mean over seeds at each logged step."""
    at: dict[int, list[float]] = {}
    for r in training:
        if r["phase"] == phase and r["query_rate"] is not None:
            at.setdefault(r["step"], []).append(r["query_rate"])
    return [(s, stats.estimate(v, "training seeds")) for s, v in sorted(at.items())]


# --------------------------------------------------------------------------------------------
# Records on disk
# --------------------------------------------------------------------------------------------


def write_csv(path: Path, fields: Sequence[str], rows: Iterable[dict[str, Any]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    with tmp.open("w", encoding="utf-8", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(fields), lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r[k]) for k in fields})
    tmp.replace(path)


def _baseline_records(runs: Path, key: str) -> Path:
    """benchmarks/learning.py's baseline records of the protocol ``key``: one file per set of
    baseline rows (``bench-baselines-<key>-<rows>.jsonl``), the newest when the spec's rows changed."""
    found = sorted(runs.glob(f"bench-baselines-{key}*.jsonl"), key=lambda p: p.stat().st_mtime)
    return found[-1] if found else runs / f"bench-baselines-{key}.jsonl"


def _episode_row(rec: dict[str, Any], train_seed: int) -> dict[str, Any]:
    phase = rec.get("phase")
    acts = rec.get("actions") or [0, 0, 0, 0]
    row = {k: rec.get(k) for k in EPISODE_FIELDS if k in rec}
    if "query_levels" in rec:  # a list: space-separated in the CSV
        row["query_levels"] = " ".join(str(int(v)) for v in rec["query_levels"])
    sampled = " (sampled)" if rec.get("sampled") else ""  # eval.acting: its own row, never the greedy one's
    row.update(policy=f"Phase {phase}{sampled}" if phase else rec["label"], phase=phase or 0, train_seed=train_seed,
               a_left=acts[0], a_forward=acts[1], a_right=acts[2], a_query=acts[3])
    return row


def _jsonl(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]


def _training_rows(run_dir: Path, seed: int) -> list[dict[str, Any]]:
    rows = []
    for r in _jsonl(run_dir / "metrics.jsonl"):
        if r.get("type") == "scalars" and "charts/steps_per_second" in r:
            rows.append({"train_seed": seed, "step": r["step"], "phase": r["phase"] + 1,
                         "query_rate": r.get("vlm/query_rate"), "collision_rate": r.get("charts/collision_rate"),
                         "steps_per_second": r["charts/steps_per_second"]})
    return rows


def _run_info(run_dir: Path) -> dict[str, Any]:
    """What a run folder says of how it was made, and its training time (from learning.py's log, or
    a grid trial's result.json)."""
    meta = json.loads((run_dir / "metadata.json").read_text(encoding="utf-8"))
    keep = ("created", "versions", "python", "renderer", "seed", "spec_hash", "git_revision", "status",
            "global_step", "episodes", "buffer_bytes_per_transition", "vlm_stats")
    info = {k: meta[k] for k in keep if k in meta}
    log = run_dir.parent / f"train-{run_dir.name}.log"
    if log.is_file():
        m = re.findall(r"trained (\d+) steps in (\d+) s", log.read_text(encoding="utf-8"))
        if m:
            info["train_s"] = sum(int(t) for _, t in m)  # a resumed run logs one line per session
    result = run_dir / "result.json"  # a `semx ablate` trial's
    if result.is_file():
        info["train_s"] = round(json.loads(result.read_text(encoding="utf-8")).get("train_s", 0))
    return info


def _previous(out: Path) -> tuple[dict[str, Any], list[dict[str, Any]], list[dict[str, Any]]]:
    """An earlier collection of the same protocol in ``out``: runs.json, episodes and training rows
    (nothing when there is none, or it is of another protocol)."""
    try:
        info = json.loads((out / "runs.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}, [], []
    if info.get("protocol") != EVAL_PROTOCOL:
        return {}, [], []
    training = read_csv(out / "training.csv") if (out / "training.csv").is_file() else []
    return info, [_csv_row(r) for r in read_csv(out / "episodes.csv")], training


def _learning_runs(runs: Path, key: str) -> dict[int, tuple[Path, Path]]:
    """benchmarks/learning.py's evaluated seeds in ``runs``: seed → (run folder, its records)."""
    found = sorted(int(p.name.split("-")[1]) for p in runs.glob("seed-*") if p.is_dir())
    done = {s: (runs / f"seed-{s}", runs / f"seed-{s}" / f"bench-eval-{key}.jsonl") for s in found}
    done = {s: v for s, v in done.items() if v[1].is_file()}
    if len(done) < len(found):
        print(f"not evaluated yet, left out: seeds {sorted(set(found) - set(done))}", file=sys.stderr)
    return done


def _grid_runs(grid_out: Path) -> dict[int, tuple[Path, Path]]:
    """A one-cell ``semx ablate`` grid's completed trials: seed → (run folder, its records), each
    trial's evaluation checked to be the protocol's (its last phase, or every phase where the grid
    sets ``eval.phases: all``)."""
    grid = json.loads((grid_out / "grid.json").read_text(encoding="utf-8"))
    if len(grid["cells"]) != 1:
        raise SystemExit(f"{grid_out}: a grid of {len(grid['cells'])} cells; collect takes one configuration "
                         "(collect-grid takes a grid of several)")
    done, waiting = {}, []
    for trial in grid["cells"][0]["trials"]:
        run = grid_out / "runs" / trial["key"]
        result = json.loads((run / "result.json").read_text(encoding="utf-8")) if (run / "result.json").is_file() else {}
        if result.get("status") != "completed":
            waiting.append(trial["seed"])
            continue
        if not (run / "eval" / "protocol.json").is_file():
            raise SystemExit(f"{run}/eval/protocol.json: missing, though the trial is completed (run the grid again)")
        plan = json.loads((run / "eval" / "protocol.json").read_text(encoding="utf-8"))
        got = {"episodes": plan["episodes"], "steps": plan["max_steps"], "seed": plan["seed"]}
        if got != {k: EVAL_PROTOCOL[k] for k in got}:
            raise SystemExit(f"{run}/eval/protocol.json: {got}, not the protocol's {EVAL_PROTOCOL} "
                             "(set the grid's eval section to it)")
        done[int(trial["seed"])] = (run, run / "eval" / "episodes.jsonl")
    if waiting:
        print(f"not completed yet, left out: seeds {sorted(waiting)}", file=sys.stderr)
    return done


def collect(config: str, runs: Path, commit: str | None = None) -> Path:
    """Copy the per-episode records and training logs of a configuration's seeds into
    results/<config>/: benchmarks/learning.py's ``seed-<n>`` folders (every phase evaluated), or
    a one-cell ``semx ablate`` grid of the configuration's seeds (its last phase evaluated, or
    every phase with ``eval.phases: all``).

    Seeds are added to what an earlier collection of the same protocol holds: a seed collected
    before whose run folder is not here (run folders are not committed; another machine, another
    session) is kept as it was, a seed evaluated here replaces its rows, and the baselines' rows
    are kept where their records are not here. A seed without its evaluation (still training) is
    left out and named. A grid's scenes must be those of the baselines' rows."""
    key = PROTOCOL.key()
    out = RESULTS / config
    info, old_rows, old_training = _previous(out)
    sources = _grid_runs(runs) if (runs / "grid.json").is_file() else _learning_runs(runs, key)
    seeds = sorted(sources)
    kept = sorted(int(s) for s in info.get("seeds", {}) if int(s) not in seeds)
    base = _baseline_records(runs, key)
    if not seeds and not kept:
        raise SystemExit(f"{runs}: no evaluated seed-<n> run folders and no completed grid trials "
                         "(run benchmarks/learning.py or semx ablate first)")
    if not base.is_file() and not any(r["train_seed"] == -1 for r in old_rows):
        raise SystemExit(f"{base}: missing; evaluate with benchmarks/learning.py's default protocol "
                         f"({EVAL_PROTOCOL})")
    episodes = [r for r in old_rows if r["train_seed"] in kept]
    episodes += [_episode_row(r, s) for s in seeds for r in _jsonl(sources[s][1])]
    episodes += ([_episode_row(r, -1) for r in _jsonl(base)] if base.is_file()
                 else [r for r in old_rows if r["train_seed"] == -1])
    _check_scenes(episodes, runs)
    training = [r for r in old_training if r["train_seed"] in kept]
    training += [row for s in seeds for row in _training_rows(sources[s][0], s)]
    order = {s: i for i, s in enumerate(sorted([*kept, *seeds]))}
    episodes.sort(key=lambda r: (r["train_seed"] == -1, order.get(r["train_seed"], 0)))  # stable within a seed
    training.sort(key=lambda r: order[r["train_seed"]])
    write_csv(out / "episodes.csv", EPISODE_FIELDS, episodes)
    write_csv(out / "training.csv", TRAINING_FIELDS, training)
    if seeds and (not kept or seeds[0] < kept[0]):  # the spec of the configuration's first seed
        shutil.copyfile(sources[seeds[0]][0] / "spec.yaml", out / "spec.yaml")
    by_seed = {int(s): v for s, v in info.get("seeds", {}).items() if int(s) in kept}
    by_seed.update({s: {**_run_info(sources[s][0]), "commit": commit} for s in seeds})
    runs_info = {"protocol": EVAL_PROTOCOL, "commit": commit if seeds else info.get("commit"),
                 "seeds": {s: by_seed[s] for s in sorted(by_seed)}}
    (out / "runs.json").write_text(json.dumps(runs_info, indent=2) + "\n", encoding="utf-8")
    return out


def _check_scenes(episodes: Sequence[dict[str, Any]], runs: Path) -> None:
    """Every seed's episodes on the baselines' scenes: paired comparisons need the same rooms."""
    base = {r["scene_id"] for r in episodes if r["train_seed"] == -1}
    for seed in sorted({r["train_seed"] for r in episodes} - {-1}):
        mine = {r["scene_id"] for r in episodes if r["train_seed"] == seed}
        if base and mine != base:
            raise SystemExit(f"{runs}: seed {seed} was evaluated on {len(mine)} scenes, not the baselines' "
                             f"{len(base)} ({', '.join(sorted(mine ^ base)[:3])} differ)")


def collect_ablation(grid_out: Path) -> Path:
    """Copy a ``semx ablate`` output folder's per-episode records (every trial's evaluation),
    its grid, its own Table 3 and the per-trial summaries into results/ablation/."""
    out = RESULTS / "ablation"
    out.mkdir(parents=True, exist_ok=True)
    grid = json.loads((grid_out / "grid.json").read_text(encoding="utf-8"))
    episodes, trials = [], {}
    for cell in grid["cells"]:
        for trial in cell["trials"]:
            run = grid_out / "runs" / trial["key"]
            result = json.loads((run / "result.json").read_text(encoding="utf-8"))
            if result.get("status") != "completed":
                raise SystemExit(f"{run}: trial not completed ({result.get('status')}); run semx ablate again")
            trials[trial["key"]] = result
            for rec in _jsonl(run / "eval" / "episodes.jsonl"):
                episodes.append({"cell": cell["id"], **_episode_row(rec, trial["seed"])})
    write_csv(out / "episodes.csv", ("cell", *EPISODE_FIELDS), episodes)
    for name in ("table3.csv", "table3.json", "table3.md", "grid.json"):
        shutil.copyfile(grid_out / name, out / name)
    (out / "trials.json").write_text(json.dumps(trials, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    IMG.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(grid_out / "fig5.png", IMG / "ablation-fig5.png")
    return out


def _merged_grid(previous: dict[str, Any] | None, grid: dict[str, Any]) -> dict[str, Any]:
    """``grid`` with the trials of an earlier collection's cells that it does not list (a grid run
    again for some of its seeds, with the same cells: the same trial keys)."""
    if previous is None:
        return grid
    cells = {c["id"]: {**c, "trials": list(c["trials"])} for c in previous["cells"]}
    for cell in grid["cells"]:
        old = cells.get(cell["id"])
        if old is None or old["choices"] != cell["choices"]:
            cells[cell["id"]] = cell
            continue
        keys = {t["key"] for t in cell["trials"]}
        trials = [t for t in old["trials"] if t["key"] not in keys] + list(cell["trials"])
        cells[cell["id"]] = {**cell, "trials": sorted(trials, key=lambda t: t["seed"])}
    return {**previous, "cells": [cells[k] for k in sorted(cells)]}


def _csv_row(row: dict[str, Any]) -> dict[str, Any]:
    """A row of :func:`read_csv` as :func:`write_csv` writes it (query levels space-separated)."""
    levels = row.get("query_levels")
    return {**row, "query_levels": " ".join(str(v) for v in levels)} if isinstance(levels, list) else row


def collect_grid(name: str, grid_out: Path) -> Path:
    """Copy the completed trials of a ``semx ablate`` grid into results/<name>/ (episodes.csv,
    trials.json, grid.json), as far as it has run: a grid that spans sessions is collected after
    each, and the tables say how many seeds each cell has. A record's policy is its cell's axis
    value(s), e.g. ``curriculum``.

    Run folders are not committed and need not survive from one machine to the next, so the
    trials an earlier collection holds as completed are kept when their folder is not here
    (the grid run again elsewhere for its remaining seeds, say ``seeds: [8, 9]``): a trial's key
    is the hash of everything that defines it, so the same key is the same trial."""
    out = RESULTS / name
    out.mkdir(parents=True, exist_ok=True)
    previous = json.loads((out / "grid.json").read_text(encoding="utf-8")) if (out / "grid.json").is_file() else None
    old_trials = json.loads((out / "trials.json").read_text(encoding="utf-8")) if (out / "trials.json").is_file() else {}
    old_rows = _by(read_csv(out / "episodes.csv"), "train_seed") if (out / "episodes.csv").is_file() else {}
    grid = _merged_grid(previous, json.loads((grid_out / "grid.json").read_text(encoding="utf-8")))
    episodes, trials = [], {}
    for cell in grid["cells"]:
        policy = ",".join(str(v) for v in cell["choices"].values())
        for trial in cell["trials"]:
            run = grid_out / "runs" / trial["key"]
            result_path = run / "result.json"
            result = json.loads(result_path.read_text(encoding="utf-8")) if result_path.is_file() else {}
            kept = old_trials.get(trial["key"], {})
            if result.get("status") != "completed" and kept.get("status") == "completed":
                trials[trial["key"]] = kept  # collected before, its folder not on this machine
                episodes += [_csv_row(r) for r in old_rows.get(trial["seed"], []) if r.get("cell") == cell["id"]]
                continue
            trials[trial["key"]] = {"cell": cell["id"], "policy": policy, "seed": trial["seed"],
                                    "status": result.get("status", "pending"),
                                    **{k: result[k] for k in ("train_s", "eval_s", "global_step") if k in result}}
            if result.get("status") != "completed":
                continue
            recs = _jsonl(run / "eval" / "episodes.jsonl")
            last = max((r["phase"] for r in recs if r.get("phase") is not None), default=None)
            for rec in recs:
                if rec.get("phase") != last:  # `eval.phases: all`: a cell is read by its last phase
                    continue
                row = _episode_row(rec, trial["seed"])
                row["policy"] = policy + (" (sampled)" if rec.get("sampled") else "")  # never pooled with greedy
                episodes.append({"cell": cell["id"], **row})
    write_csv(out / "episodes.csv", ("cell", *EPISODE_FIELDS), episodes)
    (out / "grid.json").write_text(json.dumps(grid, indent=2) + "\n", encoding="utf-8")
    (out / "trials.json").write_text(json.dumps(trials, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    done = sum(t["status"] == "completed" for t in trials.values())
    print(f"{done} of {len(trials)} trials completed", file=sys.stderr)
    return out


#: the curriculum experiment's arms (examples/curriculum.yaml), the claimed one first
CURRICULUM_ARMS = ("curriculum", "geometric-only", "all-layers")
#: its measures: the claim is about the first two (docs/results.md)
CURRICULUM_MEASURES = ("unique_instances", "instance_confidence", "coverage")


def curriculum_comparisons(rows: Sequence[dict[str, Any]]) -> tuple[dict[str, dict[str, Any]], list[Comparison]]:
    """Per arm its row (over its seeds), and the curriculum minus each other arm paired by
    (training seed, scene, start pose)."""
    records = to_records(rows)
    by_arm: dict[str, list[EpisodeRecord]] = {}
    for r in records:
        by_arm.setdefault(r.label, []).append(r)
    arms = [a for a in CURRICULUM_ARMS if a in by_arm]
    table = {a: policy_row(by_arm[a], CURRICULUM_MEASURES) for a in arms}
    comps = [compare("curriculum", by_arm["curriculum"], other, by_arm[other], keys=CURRICULUM_MEASURES,
                     fields=_fields(rows))
             for other in arms[1:] if "curriculum" in by_arm]
    return table, comps


def curriculum_markdown(table: dict[str, dict[str, Any]], comps: Sequence[Comparison]) -> str:
    head = ["arm", "seeds", *(MEASURES[k].header for k in CURRICULUM_MEASURES), "± over"]
    lines = _md_table(head, ([arm, str(len(row["seeds"])), *(fmt(k, row[k]) for k in CURRICULUM_MEASURES),
                              row["over"]] for arm, row in table.items()))
    lines += ["", paired_markdown(comps, "arm − arm"), ""]
    for c in comps:
        for key in CURRICULUM_MEASURES[:2]:
            d = c.differences.get(key)
            if d is None:
                continue
            iv = d.over_seeds
            verdict = ("not testable yet: an interval over seeds needs two seeds or more" if d.seeds < 2 else
                       "holds: the interval over seeds lies above 0" if iv.low > 0 else
                       "does not hold: the interval over seeds lies below 0" if iv.high < 0 else
                       "not shown: the interval over seeds includes 0")
            lines.append(f"- curriculum − {c.baseline}, {MEASURES[key].header}: {verdict} "
                         f"({d.seeds} seed{'s' if d.seeds != 1 else ''}).")
    return "\n".join(lines)


#: the baselines' table: the measures, and the pairs compared on the same start poses (better − reference)
BASELINE_MEASURES = ("coverage", "coverage_auc", "unique_instances", "instance_confidence", "stuck_share")
BASELINE_PAIRS = (("frontier", "frontier(legacy=true)"), ("nbv", "frontier"), ("nbv-objects", "nbv"),
                  ("privileged-tour", "nbv"))


def baselines_block(records: Sequence[EpisodeRecord]) -> tuple[dict[str, Any], str]:
    """The classical baselines on the protocol: a row each (± over its episodes: a baseline is
    evaluated once), and the paired differences of :data:`BASELINE_PAIRS` over episodes."""
    by: dict[str, list[EpisodeRecord]] = {}
    for r in records:
        by.setdefault(r.label, []).append(r)
    shown = {b: evaluation_tables.shown_label(b, by[b]) for b in by}
    table = {shown[b]: policy_row(by[b], BASELINE_MEASURES) for b in by}
    comps = [compare(shown[a], by[a], shown[b], by[b], keys=BASELINE_MEASURES[:4], effects=())
             for a, b in BASELINE_PAIRS if a in by and b in by]
    head = ["baseline", *(MEASURES[k].header for k in BASELINE_MEASURES), "± over"]
    lines = _md_table(head, ([name, *(fmt(k, row[k]) for k in BASELINE_MEASURES), f"its {row['episodes']} episodes"]
                             for name, row in table.items()))
    lines += ["", paired_markdown(comps, "baseline − baseline")]
    return _jsonable({"rows": table, "paired": _comparisons_json(comps)}), "\n".join(lines)


#: Table 3's measures, as semx ablate's Table 3 has them
TABLE3 = ("max_pl", "tdo_total", "tdc_total", "coverage")


def table3(rows: Sequence[dict[str, Any]], grid: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per grid cell: each measure's mean over the cell's seeds ± the 95 % interval,
    where a seed's value is formed from its 32 test episodes as in Table 1."""
    by_cell = _by(rows, "cell")
    out = []
    for cell in grid["cells"]:
        records = to_records(by_cell[cell["id"]])
        row: dict[str, Any] = {"id": cell["id"], "input_shape": cell["input_shape"],
                               "reward_type": cell["reward_type"], "info": cell["info"],
                               "seeds": len(seed_groups(records)), "over": interval_text(records)}
        for key in TABLE3:
            row[key] = _cell(key, records)
        out.append(row)
    return out


def table3_markdown(t3: Sequence[dict[str, Any]]) -> str:
    head = ["ID", "Input Shape", "Reward Type", *(MEASURES[k].header for k in TABLE3), "Info", "Seeds"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in t3:
        vals = [fmt(key, r[key]) for key in TABLE3]
        lines.append("| " + " | ".join([str(r["id"]), str(r["input_shape"]), r["reward_type"], *vals, r["info"],
                                         str(r["seeds"])]) + " |")
    return "\n".join(lines)


def trajectories(config: str, runs: Path, seed: int = 0) -> Path:
    """``semx eval`` of one seed's phases and the baselines on the Table-2 scenes, for its figure:
    the seed's ``seed-<n>`` folder of benchmarks/learning.py, or its trial of a one-cell grid."""
    if (runs / "grid.json").is_file():
        trials = _grid_runs(runs)
        if seed not in trials:
            raise SystemExit(f"{runs}: seed {seed}'s trial is not completed yet (run the grid again)")
        run = trials[seed][0]
    else:
        run = runs / f"seed-{seed}"
    out = run / "eval-trajectories"
    scenes = ",".join(TABLE2_SCENES)
    cmd = [sys.executable, "-m", "semx.cli", "eval", str(run), "--phases", "all", "--scenes", scenes,
           "--episodes", "1", "--steps", str(EVAL_PROTOCOL["steps"]), "--seed", str(EVAL_PROTOCOL["seed"]),
           "--policy", "agent,random,frontier", "--figure-scenes", scenes, "--out", str(out), "--quiet"]
    subprocess.run(cmd, check=True)
    IMG.mkdir(parents=True, exist_ok=True)
    dest = IMG / f"{config}-trajectories.png"
    shutil.copyfile(out / "trajectories.png", dest)
    return dest


# --------------------------------------------------------------------------------------------
# Markdown
# --------------------------------------------------------------------------------------------


def fmt(key: str, v: Any) -> str:
    """A value in display units as the page shows it: the measure's digits, none from 100 up."""
    return MEASURES[key].format(v, compact=True, display=True)


def _md_table(head: Sequence[str], rows: Iterable[Sequence[str]]) -> list[str]:
    return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head), *("| " + " | ".join(r) + " |" for r in rows)]


def table1_markdown(t1: dict[str, dict[str, Any]]) -> str:
    keys = [k for k in TABLE1 if any(k in row for row in t1.values())]
    head = ["policy", *(MEASURES[k].header for k in keys), "± over"]
    return "\n".join(_md_table(head, ([policy, *(fmt(k, row[k]) for k in keys), row["over"]]
                                      for policy, row in t1.items())))


def table2_markdown(t2: dict[str, dict[str, Any]]) -> str:
    policies = list(dict.fromkeys(p for cells in t2.values() for p in cells))
    over = {p: next(cells[p]["over"] for cells in t2.values() if p in cells) for p in policies}
    rows = [["all", "± over", *(over[p] for p in policies)]]
    for scene, cells in t2.items():
        for key, mkey in TABLE2:
            m = MEASURES[mkey]
            title = f"{m.symbol} ({m.unit})" if m.unit else m.symbol
            rows.append([scene, title, *(fmt(mkey, cells[p][key]) if p in cells else "–" for p in policies)])
    return "\n".join(_md_table(["scene", "measure", *policies], rows))


def paired_markdown(comps: Sequence[Comparison], what: str = "phase − baseline") -> str:
    """Each phase minus each baseline (or arm minus arm) on the same start poses, and the power lines."""
    head = [what, *evaluation_tables.PAIRED_HEAD, f"P({what.split(' ')[0]} better)"]
    lines = _md_table(head, [evaluation_tables.paired_cells(r) for r in evaluation_tables.paired_rows(comps)])
    powers = [f"- {line}" for line in evaluation_tables.power_lines(comps, sep=" − ")]
    if powers:
        lines += ["", "Seeds needed (paired t-test, two-sided α = 0.05, 80 % power), from the spread of the "
                      "per-seed differences:", "", *powers]
    return "\n".join(lines)


def _jsonable(v: Any) -> Any:
    if hasattr(v, "to_json"):
        return v.to_json()
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, float) and math.isnan(v):
        return None
    return v


def _comparisons_json(comps: Sequence[Comparison]) -> list[dict[str, Any]]:
    return [{"phase": c.label, "baseline": c.baseline,
             "differences": {k: d.scaled(MEASURES[k].scale) for k, d in c.differences.items()},
             "better": c.better,
             "power": [_power_json(p) for p in c.powers]}
            for c in comps]


def _power_json(p: Any) -> dict[str, Any]:
    """A power line with its effect and spread in display units (coverage in points)."""
    k = MEASURES[p.effect.key].scale
    line = p.line.to_json()
    line.update(effect=p.line.effect * k, sd=None if line["sd"] is None else line["sd"] * k)
    return {"measure": p.effect.key, "planned": p.effect.text, **line, "text": p.text}


def derive() -> tuple[dict[str, Any], dict[str, str]]:
    """The summary (results/summary.json) and the Markdown blocks of docs/results.md."""
    summary: dict[str, Any] = {}
    blocks: dict[str, str] = {}
    for config in CONFIGS:
        path = RESULTS / config / "episodes.csv"
        if not path.is_file():
            continue
        rows = read_csv(path)
        t1, t2, comps = table1(rows), table2(rows), comparisons(rows)
        summary[config] = _jsonable({"table1": t1, "table2": t2, "paired": _comparisons_json(comps)})
        blocks[f"table1:{config}"] = table1_markdown(t1) + "\n\n" + paired_markdown(comps)
        blocks[f"table2:{config}"] = table2_markdown(t2)
    comps = config_comparisons()
    if comps:
        summary["configurations"] = _jsonable({"paired": _comparisons_json(comps)})
        blocks["configurations"] = paired_markdown(comps, what="configuration − configuration")
    curriculum = RESULTS / "curriculum" / "episodes.csv"
    if curriculum.is_file():
        table, comps = curriculum_comparisons(read_csv(curriculum))
        summary["curriculum"] = _jsonable({"arms": table, "paired": _comparisons_json(comps)})
        blocks["curriculum"] = curriculum_markdown(table, comps)
    for asked in sorted((RESULTS / "when-to-ask").glob("*.jsonl")):
        # episodes.jsonl: the curriculum arm's; <config>.jsonl: a configuration's seeds
        from semx.evaluation.queries import summarize_timings

        which = "" if asked.stem == "episodes" else asked.stem
        over, lines = summarize_timings(_jsonl(asked))
        summary["when_to_ask" + (f":{which}" if which else "")] = {"over": over,
                                                                   "schedules": [list(line) for line in lines]}
        blocks["when-to-ask" + (f":{which}" if which else "")] = "\n".join(
            _md_table(["schedule", f"mean level per query (± over {over})", "agent minus it"],
                      ([name, level, diff or "—"] for name, level, diff in lines)))
    baselines = RESULTS / "baselines" / "test-4ep" / "episodes.jsonl"
    if baselines.is_file():
        summary["baselines"], blocks["baselines"] = baselines_block(
            [EpisodeRecord.from_json(r) for r in _jsonl(baselines)])
    ablation = RESULTS / "ablation" / "episodes.csv"
    if ablation.is_file():
        grid = json.loads((RESULTS / "ablation" / "grid.json").read_text(encoding="utf-8"))
        t3 = table3(read_csv(ablation), grid)
        summary["ablation"] = _jsonable({"table3": t3})
        blocks["table3:ablation"] = table3_markdown(t3)
    return summary, blocks


BLOCK = re.compile(r"(<!-- results:(?P<name>[\w:-]+) -->\n)(?P<body>.*?)(<!-- /results -->)", re.S)


def fill_blocks(doc: str, blocks: dict[str, str]) -> tuple[str, list[str], list[str]]:
    """The document with each ``<!-- results:NAME -->`` block replaced by ``blocks[NAME]``; the
    names of ``blocks`` it has no place for; and the names of its blocks with nothing to fill."""
    seen: list[str] = []

    def sub(m: re.Match[str]) -> str:
        name = m.group("name")
        seen.append(name)
        body = blocks.get(name)
        return m.group(0) if body is None else m.group(1) + body + "\n" + m.group(4)

    new = BLOCK.sub(sub, doc)
    return new, [n for n in blocks if n not in seen], [n for n in seen if n not in blocks]


def _summary_text(summary: dict[str, Any]) -> str:
    return json.dumps(summary, indent=1, sort_keys=True) + "\n"


def tables(write: bool, check: bool) -> int:
    summary, blocks = derive()
    doc = DOC.read_text(encoding="utf-8")
    new_doc, missing, empty = fill_blocks(doc, blocks)
    summary_path = RESULTS / "summary.json"
    if check:
        problems = [f"{DOC}: no block for {n}" for n in missing]
        problems += [f"{DOC}: block {n} has no records in results/" for n in empty]
        if new_doc != doc:
            problems.append(f"{DOC}: a table differs from what results/*/episodes.csv gives")
        if not summary_path.is_file() or summary_path.read_text(encoding="utf-8") != _summary_text(summary):
            problems.append(f"{summary_path}: differs from what results/*/episodes.csv gives")
        for p in problems:
            print(p, file=sys.stderr)
        return 1 if problems else 0
    if write:
        DOC.write_text(new_doc, encoding="utf-8")
        summary_path.write_text(_summary_text(summary), encoding="utf-8")
    for name, body in blocks.items():
        print(f"## {name}\n\n{body}\n")
    return 0


# --------------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------------


def _bars(ax: Any, rows: Sequence[dict[str, Any]], t1: dict[str, dict[str, Any]], key: str, title: str) -> None:
    """Bars of a Table-1 measure with their 95 % intervals (drawn within the measure's range,
    >= 0), and a dot per training seed for the phases."""
    names = list(t1)
    means = [t1[p][key]["mean"] for p in names]
    lo = [min(m, t1[p][key]["ci95"] or 0.0) for p, m in zip(names, means)]
    hi = [t1[p][key]["ci95"] or 0.0 for p in names]
    colours = ["#4c72b0" if p.startswith("Phase") else "#999999" for p in names]
    ax.bar(range(len(names)), means, yerr=[lo, hi], capsize=3, color=colours)
    by_policy = _by(rows, "policy")
    m = MEASURES[key]
    for i, p in enumerate(names):
        if p.startswith("Phase"):
            vals = [m.scaled(v) for v in m.per_seed(to_records(by_policy[p])).values()]
            ax.plot([i] * len(vals), vals, "o", ms=3, color="black", zorder=3)
    crowded = len(names) > 6  # greedy and sampled phases beside the baselines: turned, or the names run together
    ax.set_xticks(range(len(names)), [p.replace("Phase ", "P").replace(" (sampled)", " s" if crowded else "\nsampled")
                                      for p in names], fontsize=8, rotation=40 if crowded else 0,
                  ha="right" if crowded else "center")
    ax.set_title(title, fontsize=9 if len(title) <= 48 else 8)
    ax.grid(axis="y", alpha=0.3)


def figures() -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    summary, _ = derive()
    IMG.mkdir(parents=True, exist_ok=True)
    written = []
    panels = (("coverage", "coverage per 100-step episode (%)"), ("unique_instances", "unique objects per episode"),
              ("collisions", "collisions per episode"))
    configs = [c for c in CONFIGS if c in summary]
    fig, axes = plt.subplots(len(configs), len(panels), figsize=(3.4 * len(panels), 2.7 * len(configs)), squeeze=False)
    for i, config in enumerate(configs):
        rows = read_csv(RESULTS / config / "episodes.csv")
        for j, (key, title) in enumerate(panels):
            _bars(axes[i][j], rows, summary[config]["table1"], key, f"{config}: {title}")
    fig.tight_layout()
    written.append(IMG / "coverage-objects.png")
    fig.savefig(written[-1], dpi=110)
    plt.close(fig)
    written.append(_query_figure(plt, summary))
    return written


def _query_figure(plt: Any, summary: dict[str, Any]) -> Path:
    fig, ax = plt.subplots(figsize=(9.6, 3.4))
    for config in (c for c in CONFIGS if c in summary):
        training = read_csv(RESULTS / config / "training.csv")
        last = max(r["phase"] for r in training)
        curve = query_curve(training, last)
        start = curve[0][0] if curve else 0
        xs = [s - start for s, _ in curve]
        m = [100 * e.mean for _, e in curve]
        c = [0.0 if math.isnan(e.ci95) else 100 * e.ci95 for _, e in curve]
        (line,) = ax.plot(xs, m, label=f"{config}, training (Phase {last})")
        ax.fill_between(xs, [max(0.0, a - b) for a, b in zip(m, c)], [a + b for a, b in zip(m, c)], alpha=0.2,
                        color=line.get_color())
        rows = [k for k in summary[config]["table1"] if k.split(" (")[0] == f"Phase {last}"]
        for row in rows:
            ev = summary[config]["table1"][row]["vlm_query_rate"]  # greedy, or sampled: the row says
            dotted = len(rows) > 1 and "sampled" in row  # evaluated both ways: the sampled line apart
            ax.axhline(ev["mean"], ls=":" if dotted else "--", color=line.get_color(),
                       label=f"{config}, evaluation (test{', sampled' if 'sampled' in row else ''})")
    ax.set_xlabel("env steps into the semantic phase")
    ax.set_ylabel("VLM queries (% of steps)")
    ax.set_title("Phase-3 query rate: training (mean over seeds, 95 % band) and evaluation", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # beside, not over, the curves
    fig.tight_layout()
    path = IMG / "query-rate.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("collect", help="copy a configuration's records (a benchmarks/learning.py folder, or a "
                       "one-cell `semx ablate` grid of its seeds) into results/<config>/")
    c.add_argument("config", choices=CONFIGS)
    c.add_argument("runs", type=Path, help="the --out folder of benchmarks/learning.py, or the output folder of "
                   "a one-cell `semx ablate` grid")
    c.add_argument("--commit", default=None, help="the semx commit the runs were trained with (recorded)")
    t = sub.add_parser("trajectories", help="the trajectory figure of one seed on the Table-2 scenes")
    t.add_argument("config", choices=CONFIGS)
    t.add_argument("runs", type=Path)
    t.add_argument("--seed", type=int, default=0, help="training seed whose phases are drawn")
    a = sub.add_parser("collect-ablation", help="copy a `semx ablate` output folder's Table 3 and trials")
    a.add_argument("grid_out", type=Path)
    g = sub.add_parser("collect-grid", help="copy a `semx ablate` grid's completed trials into results/<name>/")
    g.add_argument("name", help="the folder under results/, e.g. curriculum")
    g.add_argument("grid_out", type=Path, help="the grid's output folder, e.g. runs/ablations/curriculum")
    tb = sub.add_parser("tables", help="derive the tables from results/ (print, --write or --check)")
    tb.add_argument("--write", action="store_true", help="update docs/results.md and results/summary.json")
    tb.add_argument("--check", action="store_true", help="exit 1 if they differ from the records")
    sub.add_parser("figures", help="draw docs/img/results/*.png from results/")
    args = ap.parse_args(argv)
    try:
        return _run(args)
    except FileNotFoundError as err:
        print(f"{err.filename}: missing", file=sys.stderr)
    except (OSError, json.JSONDecodeError, KeyError) as err:
        print(f"error: {err}", file=sys.stderr)
    except subprocess.CalledProcessError as err:
        print(f"error: {' '.join(err.cmd[2:4])} exited with {err.returncode}", file=sys.stderr)
    return 1


def _run(args: argparse.Namespace) -> int:
    if args.cmd == "collect":
        print(collect(args.config, args.runs, args.commit))
    elif args.cmd == "trajectories":
        print(trajectories(args.config, args.runs, args.seed))
    elif args.cmd == "collect-ablation":
        print(collect_ablation(args.grid_out))
    elif args.cmd == "collect-grid":
        print(collect_grid(args.name, args.grid_out))
    elif args.cmd == "tables":
        return tables(args.write, args.check)
    else:
        for p in figures():
            print(p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
