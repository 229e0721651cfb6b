"""Does training work? Train a spec for several seeds, evaluate every phase beside the baselines.

For each seed the spec is trained into ``<out>/seed-<s>`` with ``semx train`` (seeds run
side by side, ``--jobs``; a seed whose run folder exists is resumed, or skipped when all its
phases are trained). Every phase checkpoint of every seed, and the ``random`` and ``frontier``
baselines, are then evaluated on the same scenes from the same start poses
(``derive(eval_seed, "eval", scene, episode)``). One table follows: for each policy the mean over
seeds of the per-seed values, with a 95 % Student-t interval over seeds (baselines do not
depend on the training seed; their interval is over episodes, Max PL's over rooms; the ``± over``
column says which), every measure as declared in ``semx/evaluation/measures.py``. Then each phase
minus each baseline on the same start poses (intervals over seeds, over episodes, bootstrap;
P(better)), the seeds a paired t-test would need for +5 coverage points and +10 % instances at
80 % power, one PASS/FAIL line per target, and the summary last.

    python benchmarks/learning.py                                    # the quickstart, 3 seeds, test
    python benchmarks/learning.py examples/explore-cpu.yaml --targets explore-cpu
    python benchmarks/learning.py --scenes val --set agent.critic_action=onehot --out /tmp/b1

Choose settings with ``--scenes val``; report with ``--scenes test``. ``--json`` writes the
table and the target results to a file. ``--records`` skips training and evaluation and reads
committed records instead (``results/<config>/episodes.csv``, a baseline's ``episodes.jsonl``),
so the PASS/FAIL lines of results trained over several sessions can be re-derived::

    python benchmarks/learning.py examples/explore-cpu.yaml --targets planners \
        --records results/explore-cpu/episodes.csv --records results/baselines/test-4ep/episodes.jsonl

``--phase K`` judges phase K against the planners instead of the last, a phase picked on val
(``--scenes val``) before test is read; the query-rate line stays the last phase's, the one that
queries.

``--reference FILE`` adds another trained configuration's records (stable-baselines3's PPO on the
same env, say) as rows of their own, paired by training seed and start pose, and the targets
"judged phase − reference: lower 95 % bound over seeds ≥ −2 coverage points and ≥ −0.3
instances", sampling compared with sampling::

    python benchmarks/learning.py examples/quickstart.yaml --targets planners \
        --records results/quickstart/episodes.csv --reference results/quickstart-ppo/episodes.csv

``--when-to-ask FILE`` adds the query-timing target, read from ``scripts/when_to_ask.py``'s records
for the same runs (the agent's mean level per query above the "query on entering a new floor
cell" rule's). Evaluations are cached per seed in
``<out>/seed-<s>/bench-eval-<protocol>.jsonl``, so a re-run only evaluates what changed.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import platform
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, Sequence

ACTION_NAMES = ("left", "fwd", "right", "query")
BASELINE_NAMES = ("random", "frontier")
#: an evaluation episode whose path is shorter than this (metres) loops on the spot
LOOP_M = 0.5
#: record units -> the units a target line prints (coverage in points)
MEASURE_SCALE = {"coverage": 100.0, "unique_instances": 1.0}


def _phase_checkpoints(run_dir: Path) -> list[int]:
    from semx.training import checkpoints as ckpt

    return sorted(ckpt.phase_checkpoints(run_dir / "checkpoints"))


def _train_command(args: argparse.Namespace, seed: int, run_dir: Path) -> list[str] | None:
    """The ``semx train`` command that brings ``run_dir`` to the end of its curriculum, or None."""
    from semx.spec import load_spec

    exe = [sys.executable, "-m", "semx.cli"]
    if run_dir.is_dir() and (run_dir / "spec.yaml").is_file():
        n = len(load_spec(run_dir / "spec.yaml").curriculum)
        if len(_phase_checkpoints(run_dir)) >= n:
            return None
        return exe + ["train", "--resume", str(run_dir), "--quiet"]
    sets = [f"seed={seed}", *args.set]
    cmd = exe + ["train", str(args.spec), "--name", run_dir.name, "--output-dir", str(run_dir.parent), "--quiet"]
    for s in sets:
        cmd += ["--set", s]
    return cmd


def train_all(args: argparse.Namespace, out: Path, seeds: list[int]) -> None:
    """Train (or resume) every seed, ``args.jobs`` at a time, each on one torch thread."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    pending = []
    for s in seeds:
        cmd = _train_command(args, s, out / f"seed-{s}")
        if cmd is None:
            print(f"seed {s}: all phases trained, skipping", flush=True)
        else:
            pending.append((s, cmd))
    running: list[tuple[int, subprocess.Popen, float, Any]] = []
    failed = []
    while pending or running:
        while pending and len(running) < args.jobs:
            s, cmd = pending.pop(0)
            log = open(out / f"train-seed-{s}.log", "a", encoding="utf-8")
            print(f"seed {s}: {' '.join(cmd[2:])}", flush=True)
            running.append((s, subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env),
                            time.perf_counter(), log))
        time.sleep(1.0)
        for item in list(running):
            s, proc, t0, log = item
            if proc.poll() is not None:
                running.remove(item)
                log.close()
                took = time.perf_counter() - t0
                if proc.returncode != 0:
                    failed.append(s)
                    print(f"seed {s}: training failed (exit {proc.returncode}); see {out}/train-seed-{s}.log",
                          flush=True)
                else:
                    print(f"seed {s}: trained in {took:.0f} s", flush=True)
    if failed:
        raise SystemExit(f"training failed for seeds {failed}")


def _protocol_key(args: argparse.Namespace) -> str:
    from semx.spec import Protocol

    return Protocol(args.scenes, args.episodes, args.steps, args.eval_seed).key()


def _evaluate_job(job: dict[str, Any]) -> list[dict[str, Any]]:
    """One evaluation (a run's phases, or the baselines) in a worker process; cached as JSONL."""
    import torch

    torch.set_num_threads(1)
    from semx.evaluation.evaluator import evaluate
    from semx.spec import load_spec

    cache = Path(job["cache"])
    if cache.is_file():
        return [json.loads(line) for line in cache.read_text(encoding="utf-8").splitlines() if line.strip()]
    spec = load_spec(job["spec"])
    run_dir = job.get("run_dir")
    phases = _phase_checkpoints(Path(run_dir)) if run_dir else []
    from semx.spec import BaselineSpec

    baselines = [BaselineSpec.model_validate(b) for b in job.get("baselines", ())]
    result = evaluate(spec, run_dir=run_dir, phases=phases, baselines=baselines,
                      scenes=job["scenes"], episodes=job["episodes"], steps=job["steps"], seed=job["seed"])
    rows = [r.to_json(with_trace=False) for r in result.records]
    tmp = cache.with_suffix(".tmp")
    tmp.write_text("".join(json.dumps(r) + "\n" for r in rows), encoding="utf-8")
    tmp.replace(cache)
    return rows


def evaluate_all(args: argparse.Namespace, out: Path, seeds: list[int]) -> dict[str, dict[int, list[dict]]]:
    """``{policy label: {seed: [episode records]}}``; baselines under seed -1."""
    key = _protocol_key(args)
    common = {"scenes": args.scenes, "episodes": args.episodes, "steps": args.steps, "seed": args.eval_seed}
    jobs = []
    for s in seeds:
        run_dir = out / f"seed-{s}"
        jobs.append({**common, "spec": str(run_dir / "spec.yaml"), "run_dir": str(run_dir),
                     "cache": str(run_dir / f"bench-eval-{key}.jsonl"), "owner": s})
    if not args.no_baselines:
        from semx.spec import load_spec

        spec = load_spec(out / f"seed-{seeds[0]}" / "spec.yaml")
        rows = [b.model_dump(mode="json") for b in spec.eval.baselines]
        which = hashlib.sha256(json.dumps(rows, sort_keys=True).encode()).hexdigest()[:8]  # new rows: a new cache
        jobs.append({**common, "spec": str(out / f"seed-{seeds[0]}" / "spec.yaml"), "baselines": rows,
                     "cache": str(out / f"bench-baselines-{key}-{which}.jsonl"), "owner": -1})
    t0 = time.perf_counter()
    print(f"evaluating {len(jobs)} jobs ({args.jobs} at a time) on {args.scenes}: "
          f"{args.episodes} episode(s) × {args.steps} steps per scene", flush=True)
    by_label: dict[str, dict[int, list[dict]]] = {}
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for job, rows in zip(jobs, pool.map(_evaluate_job, jobs)):
            for r in rows:
                sampled = " (sampled)" if r.get("sampled") else ""  # eval.acting: a row of its own
                label = r["label"] if job["owner"] == -1 else f"Phase {r['phase']}{sampled}"
                by_label.setdefault(label, {}).setdefault(job["owner"], []).append(r)
    print(f"evaluated in {time.perf_counter() - t0:.0f} s", flush=True)
    return by_label


def read_committed(paths: list[Path]) -> dict[str, dict[int, list[dict]]]:
    """``{policy label: {seed: [record rows]}}`` (baselines under -1) from committed records: a
    ``results/<config>/episodes.csv`` (:mod:`semx.evaluation.episodes_csv`) or an ``episodes.jsonl``.
    A baseline's rows come from the first file that has them."""
    from semx.evaluation.episodes_csv import read_csv, to_records
    from semx.evaluation.tables import read_records

    by_label: dict[str, dict[int, list[dict]]] = {}
    for path in paths:
        if not path.is_file():
            raise SystemExit(f"{path}: no such records file")
        recs = to_records(read_csv(path)) if path.suffix == ".csv" else read_records(path)
        mine: dict[str, dict[int, list[dict]]] = {}
        for r in recs:  # the CSV's policy column is already "Phase k" or "Phase k (sampled)"
            label = r.label if r.phase is None or path.suffix == ".csv" else \
                f"Phase {r.phase}{' (sampled)' if r.sampled else ''}"
            owner = -1 if r.training_seed is None else int(r.training_seed)
            mine.setdefault(label, {}).setdefault(owner, []).append(r.to_json(with_trace=False))
        for label, per in mine.items():
            if label not in by_label:
                by_label[label] = per
    return by_label


def read_references(paths: list[Path]) -> dict[str, dict[int, list[dict]]]:
    """``--reference FILE``: another trained configuration's committed records, each policy a row
    of its own, paired with this configuration's phases by training seed and start pose. A label
    that names a phase ("Phase 3 (sampled)") is prefixed with the records' folder name
    ("explore-ppo Phase 3 (sampled)"); a grid's cells keep theirs ("ppo (sampled)"). Baseline rows
    (no training seed) are left to ``--records``."""
    out: dict[str, dict[int, list[dict]]] = {}
    for path in paths:
        trained = {label: per for label, per in read_committed([path]).items() if -1 not in per}
        if not trained:
            raise SystemExit(f"{path}: no trained policy's records (--reference takes a configuration's "
                             "episodes.csv, e.g. results/quickstart-ppo/episodes.csv)")
        for label, per in trained.items():
            out[f"{path.parent.name} {label}" if label.startswith("Phase") else label] = per
    return out


#: semx's configuration against a reference learner on the same env (``--reference``): the lower
#: end of the paired 95 % interval over seeds of configuration minus reference, in record units
REFERENCE_FLOORS = {"coverage": -0.02, "unique_instances": -0.3}


def reference_targets(comps: list[Any], judged: str, references: list[str]) -> list[tuple[str, bool, str]]:
    """``judged − reference`` for each reference row that acts as ``judged`` does (sampled with
    sampled, greedy with greedy) and, where the reference names its phases, is of the same phase:
    the lower 95 % bound over seeds at or above :data:`REFERENCE_FLOORS` (−2 coverage points,
    −0.3 unique instances)."""
    acting = judged.endswith("(sampled)")

    def phase(label: str) -> str | None:
        return label.split("Phase ", 1)[1].split()[0] if "Phase " in label else None

    matched = [r for r in references if r.endswith("(sampled)") == acting and phase(r) in (None, phase(judged))]
    if references and not matched:
        raise SystemExit(f"--reference: none of its rows ({', '.join(references)}) acts as {judged} does "
                         f"({'sampled' if acting else 'greedy'}); sampling is compared with sampling only")
    out: list[tuple[str, bool, str]] = []
    for ref in matched:
        for key, floor in REFERENCE_FLOORS.items():
            d = _paired(comps, judged, ref, key)
            if d is None or d.over_seeds.n == 0:
                raise SystemExit(f"--reference: {ref} and {judged} share no training seed and start pose")
            k, unit = MEASURE_SCALE[key], " points" if key == "coverage" else ""
            out.append((f"{judged} − {ref} {key.replace('_', ' ')}: lower 95 % bound over seeds ≥ {k * floor:+.2f}{unit}",
                        d.over_seeds.low >= floor, _paired_text(d, k, unit)))
    return out


# --------------------------------------------------------------------------------------------
# Aggregation and targets
# --------------------------------------------------------------------------------------------

#: the summary's columns: its key -> the measure declared in semx.evaluation.measures ("tdo" and "tcs"
#: are Table 1's totals, as in earlier summaries)
COLUMNS = {
    "max_pl": "max_pl",
    "coverage": "coverage",
    "coverage_auc": "coverage_auc",
    "unique_instances": "unique_instances",
    "unique_classes": "unique_classes",
    "instance_confidence": "instance_confidence",
    "tdo": "tdo_total",
    "tcs": "tcs_total",
    "collisions": "collisions",
    "stuck_share": "stuck_share",
    "vlm_query_rate": "vlm_query_rate",
    "query_level": "query_level",
}


def _records(label: str, seed: int, rows: list[dict]) -> list[Any]:
    """A job's JSON rows as evaluation records, tagged with their training seed (None for the
    baselines, evaluated once, so that they pair with every seed's episodes)."""
    from semx.evaluation.metrics import EpisodeRecord

    out = []
    for i, r in enumerate(rows):
        data = {"episode": i, "seed": 0, **r, "label": label, "training_seed": None if seed == -1 else seed}
        out.append(EpisodeRecord.from_json(data))
    return out


def _fields(per_seed: dict[int, list[dict]]) -> set[str]:
    """The fields every record of a policy carries (older caches lack the newer measures)."""
    rows = [r for rows in per_seed.values() for r in rows]
    return set.intersection(*(set(r) for r in rows)) if rows else set()


def _actions(rows: list[dict]) -> list[float]:
    tot = [0, 0, 0, 0]
    for r in rows:
        for i, n in enumerate(r.get("actions", [0, 0, 0, 0])):
            tot[i] += n
    s = sum(tot) or 1
    return [t / s for t in tot]


def summarise(by_label: dict[str, dict[int, list[dict]]]) -> dict[str, dict[str, Any]]:
    """Each measure of :data:`COLUMNS` in record units (coverage a fraction): the mean over seeds of
    the per-seed values with its 95 % interval over seeds for the phases, the value over scenes or
    episodes for a baseline (``over`` says which); and the action shares."""
    from semx.evaluation.measures import MEASURES, interval_text

    out: dict[str, dict[str, Any]] = {}
    for label, per_seed in by_label.items():
        records = [rec for s, rows in per_seed.items() for rec in _records(label, s, rows)]
        have = _fields(per_seed)
        row: dict[str, Any] = {"seeds": sorted(per_seed), "over": interval_text(records)}
        for col, key in COLUMNS.items():
            m = MEASURES[key]
            if not m.available(have):
                continue
            v = m.summarize(records)
            row[col] = v.to_json() if hasattr(v, "to_json") else {"mean": v, "ci95": None, "n": 1, "over": ""}
        acts = [_actions(rows) for rows in per_seed.values()]
        row["actions"] = [sum(a[i] for a in acts) / len(acts) for i in range(4)]
        paths = [r.get("path_length_m") for rows in per_seed.values() for r in rows]
        row["episodes"] = len(paths)
        if paths and None not in paths:  # an episode whose path stays under LOOP_M loops on the spot
            row["loop_share"] = sum(p < LOOP_M for p in paths) / len(paths)
        out[label] = row
    return out


def _ordered(labels: Any) -> list[str]:
    """Phases by number, then the baselines as they come (random and frontier first)."""
    phases = sorted((k for k in labels if k.startswith("Phase")), key=lambda k: int(k.split()[1]))
    rest = [k for k in labels if k not in phases]
    return phases + sorted(rest, key=lambda k: (BASELINE_NAMES.index(k) if k in BASELINE_NAMES else len(BASELINE_NAMES)))


def compare_all(by_label: dict[str, dict[int, list[dict]]]) -> list[Any]:
    """Each phase against each baseline on the same start poses (semx.evaluation.measures.compare)."""
    from semx.evaluation.measures import compare

    records = {label: [rec for s, rows in per_seed.items() for rec in _records(label, s, rows)]
               for label, per_seed in by_label.items()}
    labels = _ordered(by_label)
    phases = [k for k in labels if k.startswith("Phase")]
    bases = [k for k in labels if not k.startswith("Phase")]
    return [compare(p, records[p], b, records[b], fields=_fields(by_label[p]) & _fields(by_label[b]))
            for p in phases for b in bases]


def _cell(col: str, v: dict[str, Any] | None) -> str:
    from semx.evaluation.measures import MEASURES
    from semx.evaluation.stats import Estimate

    if v is None:
        return "–"
    mean = math.nan if v["mean"] is None else v["mean"]
    ci = math.nan if v["ci95"] is None else v["ci95"]
    return MEASURES[COLUMNS[col]].format(Estimate(mean, ci, v["n"]), compact=True)


def print_table(summary: dict[str, dict[str, Any]]) -> None:
    from semx.evaluation.measures import MEASURES

    labels = _ordered(summary)
    cols = [c for c in COLUMNS if any(c in summary[k] for k in labels)]
    head = ["policy", *(MEASURES[COLUMNS[c]].header for c in cols), "actions L/F/R/Q %", "± over"]
    rows = []
    for label in labels:
        r = summary[label]
        cells = [label, *(_cell(c, r.get(c)) for c in cols)]
        cells.append("/".join(f"{100 * a:.0f}" for a in r["actions"]))
        cells.append(r["over"])
        rows.append(cells)
    _print_rows(head, rows)


def _print_rows(head: list[str], rows: list[list[str]]) -> None:
    widths = [max(len(str(x)) for x in col) for col in zip(head, *rows)]
    print("| " + " | ".join(h.ljust(w) for h, w in zip(head, widths)) + " |")
    print("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    for cells in rows:
        print("| " + " | ".join(str(c).ljust(w) for c, w in zip(cells, widths)) + " |")


def print_comparisons(comps: list[Any]) -> None:
    """The paired differences (phase − baseline, on the same start poses) and the power lines."""
    from semx.evaluation.tables import PAIRED_HEAD, paired_cells, paired_rows, power_lines

    rows = [paired_cells(r) for r in paired_rows(comps)]
    if rows:
        _print_rows(["phase − baseline", *PAIRED_HEAD, "P(phase better)"], rows)
    lines = power_lines(comps, sep=" − ")
    if lines:
        print("\nseeds needed for 80 % power (paired t-test, two-sided α = 0.05), from the spread of the "
              "per-seed differences:")
        for line in lines:
            print(f"  {line}")


def comparisons_json(comps: list[Any]) -> list[dict[str, Any]]:
    from semx.evaluation.measures import MEASURES

    out = []
    for c in comps:
        out.append({"phase": c.label, "baseline": c.baseline,
                    "differences": {k: d.scaled(MEASURES[k].scale).to_json() for k, d in c.differences.items()},
                    "better": {k: v.to_json() for k, v in c.better.items()},
                    "power": [{"measure": p.effect.key, "planned": p.effect.text, "needed": p.line.needed,
                               "seeds": p.line.seeds, "text": p.text} for p in c.powers]})
    return out


def _paired(comps: list[Any], phase: str, baseline: str, key: str) -> Any:
    """The paired difference ``phase − baseline`` on ``key`` (record units), or None."""
    for c in comps:
        if c.label == phase and c.baseline == baseline and key in c.differences:
            return c.differences[key]
    return None


def _paired_text(d: Any, scale: float, unit: str) -> str:
    e = d.over_seeds
    return (f"{scale * e.mean:+.2f}{unit} [{scale * e.low:+.2f}, {scale * e.high:+.2f}] "
            f"(95 % over {e.n} training seeds)")


def planner_targets(summary: dict[str, dict[str, Any]], comps: list[Any], judged: str,
                    last: str) -> list[tuple[str, bool, str]]:
    """The learned agent against the planners: the phase ``judged`` (the last, or one picked on
    val) minus the repaired frontier (+5 coverage points and +10 % unique instances, each with its
    interval over seeds above 0; where the privileged tour leaves less room than that above
    frontier, half of that room), minus next-best-view (above 0), its collisions and loops; and
    the query rate of the ``last`` phase, the one that queries."""
    def mean(label: str, key: str) -> float:
        return float(summary[label][key]["mean"])

    out: list[tuple[str, bool, str]] = []
    goals: list[tuple[str, str, float, str]] = []  # baseline, measure, goal (record units), why it shrank
    if "frontier" in summary:
        for key, goal in (("coverage", 0.05), ("unique_instances", 0.10 * mean("frontier", "unique_instances"))):
            why = ""
            if "privileged-tour" in summary:
                room = mean("privileged-tour", key) - mean("frontier", key)
                if room < goal:
                    goal, why = room / 2, f" (half the privileged tour's room of {room * MEASURE_SCALE[key]:+.2f})"
            goals.append(("frontier", key, goal, why))
    if "nbv" in summary:
        goals += [("nbv", "coverage", 0.0, ""), ("nbv", "unique_instances", 0.0, "")]
    for base, key, goal, why in goals:
        d = _paired(comps, judged, base, key)
        if d is None:
            continue
        k = MEASURE_SCALE[key]
        unit = " points" if key == "coverage" else ""
        wanted = f" ≥ {k * goal:+.2f}{unit}{why}," if goal > 0 else ":"
        out.append((f"{judged} − {base} {key.replace('_', ' ')}{wanted} interval over seeds above 0",
                    d.mean >= goal and d.over_seeds.low > 0, _paired_text(d, k, unit)))
    if "frontier" in summary:
        c, fc = mean(judged, "collisions"), mean("frontier", "collisions")
        out.append((f"{judged} collisions/episode ≤ 3 × frontier's", c <= 3 * fc, f"{c:.2f} vs 3 × {fc:.2f}"))
    loops = summary[judged].get("loop_share")
    if loops is not None:
        out.append((f"{judged} loops (path under {LOOP_M} m) in at most 2 % of episodes", loops <= 0.02,
                    f"{100 * loops:.1f} % of {summary[judged]['episodes']} episodes"))
    q = mean(last, "vlm_query_rate") if "vlm_query_rate" in summary[last] else math.nan
    out.append((f"{last} queries on 2–30 % of steps", 0.02 <= q <= 0.30, f"{100 * q:.1f} %"))
    return out


def query_timing_target(path: Path) -> tuple[str, bool, str]:
    """The agent's mean discretised level per query above the rule "query on entering a new floor
    cell", on the records of ``scripts/when_to_ask.py`` (paired by episode; interval over seeds)."""
    from semx.evaluation.queries import timing_estimates

    if not path.is_file():
        raise SystemExit(f"{path}: no such file (--when-to-ask takes scripts/when_to_ask.py's --out)")
    rows = [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]
    (agent, _), (rule, diff) = timing_estimates(rows, "agent"), timing_estimates(rows, "new-cell")
    label = rows[0].get("label", "the agent") if rows else "the agent"
    return (f"{label} mean level per query above the new-cell rule's", diff.mean > 0,
            f"{agent.mean:+.3f} vs {rule.mean:+.3f}, agent minus rule {diff.mean:+.3f} ± {diff.ci95:.3f} "
            f"(95 % over {diff.over})")


def _paired_note(comps: list[Any] | None, label: str, base: str, key: str) -> str:
    """``"; paired: <difference and its interval over seeds>"`` where ``comps`` pair ``label`` with
    ``base`` on ``key``, else nothing."""
    d = _paired(comps or [], label, base, key)
    if d is None:
        return ""
    k = MEASURE_SCALE[key]
    return "; paired: " + _paired_text(d, k, " points" if key == "coverage" else "")


def _phase_label(phases: list[str], phase: int) -> str:
    """The label of phase ``phase`` among ``phases`` (as the last phase's is chosen: the last of them)."""
    found = [p for p in phases if int(p.split()[1]) == phase]
    if not found:
        raise SystemExit(f"--phase {phase}: the records hold {', '.join(phases) or 'no phase'}")
    return found[-1]


def targets(summary: dict[str, dict[str, Any]], which: str, comps: list[Any] | None = None,
            phase: int | None = None, references: Sequence[str] = ()) -> list[tuple[str, bool, str]]:
    """``(name, passed, measured)`` for the targets (means compared; the paired ones on
    ``comps``, :func:`compare_all`). ``phase``: the phase the planner targets judge, picked on val
    before test is read (default: the last). ``references``: the rows of :func:`read_references`,
    each judged by :func:`reference_targets` against that phase."""
    def m(label: str, key: str) -> float:
        return float(summary[label][key]["mean"])

    phases = sorted((k for k in summary if k.startswith("Phase")), key=lambda k: int(k.split()[1]))
    if not phases:
        raise SystemExit("the records hold no phase rows (labels 'Phase k …'): the targets judge a trained "
                         "agent's phases; a screen's relabelled records (scripts/screen.py --records) are read "
                         "by scripts/screen.py")
    last = phases[-1]
    judged = last if phase is None else _phase_label(phases, phase)
    out: list[tuple[str, bool, str]] = []
    if which == "quickstart" and "random" in summary:
        p1 = phases[0]
        cov, rcov = m(p1, "coverage"), m("random", "coverage")
        out.append((f"{p1} coverage ≥ random + 10 points", cov >= rcov + 0.10,
                    f"{100 * cov:.1f} % vs {100 * rcov:.1f} % + 10"))
        pl, rpl = m(p1, "max_pl"), m("random", "max_pl")
        out.append((f"{p1} Max PL ≥ random's", pl >= rpl, f"{pl:.2f} m vs {rpl:.2f} m"))
        rc = m("random", "collisions")
        for p in phases:
            c = m(p, "collisions")
            out.append((f"{p} collisions/ep < random's", c < rc, f"{c:.1f} vs {rc:.1f}"))
        lcov = m(last, "coverage")
        out.append((f"{last} coverage ≥ random + 10 points", lcov >= rcov + 0.10,
                    f"{100 * lcov:.1f} % vs {100 * rcov:.1f} % + 10" + _paired_note(comps, last, "random", "coverage")))
        ui, ri, p1i = m(last, "unique_instances"), m("random", "unique_instances"), m(p1, "unique_instances")
        if "frontier" in summary:
            fi = m("frontier", "unique_instances")
            out.append((f"{last} unique instances ≥ the repaired frontier's", ui >= fi,
                        f"{ui:.2f} vs {fi:.2f}" + _paired_note(comps, last, "frontier", "unique_instances")))
        out.append((f"{last} unique instances ≥ 1.15 × random's", ui >= 1.15 * ri,
                    f"{ui:.2f} vs 1.15 × {ri:.2f} = {1.15 * ri:.2f}"))
        out.append((f"{last} unique instances ≥ {p1}'s", ui >= p1i, f"{ui:.3f} vs {p1i:.3f}"))
        q = m(last, "vlm_query_rate")
        out.append((f"{last} queries on 2–30 % of steps", 0.02 <= q <= 0.30, f"{100 * q:.1f} %"))
    if which == "planners":
        out += planner_targets(summary, comps or [], judged, last)
    if which == "paper-cpu" and "random" in summary:
        # each Phase 1 row on its own: greedy, and sampled where eval.acting made one too
        for p1 in (p for p in phases if int(p.split()[1]) == 1):
            pl, rpl = m(p1, "max_pl"), m("random", "max_pl")
            out.append((f"{p1} Max PL ≥ random's", pl >= rpl, f"{pl:.2f} m vs {rpl:.2f} m"))
            d = _paired(comps or [], p1, "random", "coverage")
            if d is not None:
                out.append((f"{p1} coverage ≥ random + 5 points, interval over seeds above 0",
                            100 * d.mean >= 5 and d.over_seeds.low > 0, _paired_text(d, 100, " points")))
    out += reference_targets(comps or [], judged, list(references))
    if which == "explore-cpu" and "frontier" in summary:
        cov, fcov = m(last, "coverage"), m("frontier", "coverage")
        out.append((f"{last} coverage within 5 points of frontier", cov >= fcov - 0.05,
                    f"{100 * cov:.1f} % vs {100 * fcov:.1f} % − 5"))
        ui, fi = m(last, "unique_instances"), m("frontier", "unique_instances")
        out.append((f"{last} unique instances ≥ frontier's", ui >= fi, f"{ui:.2f} vs {fi:.2f}"))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("spec", nargs="?", default="examples/quickstart.yaml", help="run spec to train")
    from semx.spec import PROTOCOL

    ap.add_argument("--seeds", type=int, default=PROTOCOL.min_seeds,
                    help=f"number of training seeds (0, 1, ...; default {PROTOCOL.min_seeds}, the protocol's least)")
    ap.add_argument("--first-seed", type=int, default=0, help="first seed")
    ap.add_argument("--scenes", default=PROTOCOL.scenes, help="evaluation scenes (choose settings on val)")
    ap.add_argument("--episodes", type=int, default=PROTOCOL.episodes, help="start poses per scene")
    ap.add_argument("--steps", type=int, default=PROTOCOL.steps, help="steps per evaluation episode")
    ap.add_argument("--eval-seed", type=int, default=PROTOCOL.seed, help="seed of the evaluation start poses")
    ap.add_argument("--jobs", type=int, default=2, help="trainings / evaluations run side by side")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="spec override (repeatable)")
    ap.add_argument("--out", default=None, help="folder for the runs (default: runs/bench-learning-<spec>)")
    ap.add_argument("--targets", choices=("auto", "quickstart", "explore-cpu", "planners", "paper-cpu", "none"),
                    default="auto", help="which targets to check (auto: by the spec's file name; planners: "
                    "the learned agent against frontier and next-best-view)")
    ap.add_argument("--records", action="append", default=[], type=Path, metavar="FILE",
                    help="read these records (an episodes.csv of results/, or an episodes.jsonl) instead of "
                    "training and evaluating (repeatable)")
    ap.add_argument("--when-to-ask", type=Path, default=None, metavar="FILE",
                    help="with --targets planners: the records of scripts/when_to_ask.py for the same runs; adds "
                    "the target 'mean level per query above the new-cell rule's'")
    ap.add_argument("--phase", type=int, default=None, metavar="K",
                    help="with --targets planners: the phase judged against the planners, picked on val "
                    "before test is read (default: the last); the query-rate line stays the last phase's")
    ap.add_argument("--reference", action="append", default=[], type=Path, metavar="FILE",
                    help="another trained configuration's records on the same protocol (an episodes.csv of "
                    "results/, e.g. stable-baselines3's PPO on the same env: results/quickstart-ppo/episodes.csv); "
                    "each of its policies becomes a row, paired by training seed and start pose, and adds the "
                    "targets 'judged phase − reference: lower 95 %% bound ≥ −2 coverage points and ≥ −0.3 "
                    "instances', sampling compared with sampling, greedy with greedy (repeatable)")
    ap.add_argument("--no-baselines", action="store_true", help="skip the baseline rows (the spec's eval.baselines)")
    ap.add_argument("--json", default=None, help="also write the summary and targets to this JSON file")
    args = ap.parse_args()
    args.spec = Path(args.spec)
    if not args.spec.is_file():
        raise SystemExit(f"{args.spec}: no such spec file")
    from semx.errors import SemxError
    from semx.spec import load_spec

    try:  # a bad spec or --set fails here, in one line per problem, not inside a training log
        load_spec(args.spec, [f"seed={args.first_seed}", *args.set])
    except SemxError as err:
        lines = err.lines() if hasattr(err, "lines") else [str(err)]
        print("\n".join(lines), file=sys.stderr)
        raise SystemExit(2) from None
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    which = args.targets
    if which == "auto":
        which = "explore-cpu" if "explore" in args.spec.stem else "paper-cpu" if "paper" in args.spec.stem else "quickstart"

    t0 = time.perf_counter()
    if args.records:
        by_label = read_committed(args.records)
        seeds = sorted({s for per in by_label.values() for s in per if s != -1})
        print(f"learning benchmark: {args.spec}'s records in {', '.join(map(str, args.records))}; seeds {seeds}")
    else:
        out = Path(args.out or f"runs/bench-learning-{args.spec.stem}")
        out.mkdir(parents=True, exist_ok=True)
        print(f"learning benchmark: {args.spec} × seeds {seeds} {' '.join('--set ' + s for s in args.set)}; "
              f"{platform.machine()}, {os.cpu_count()} cores; runs in {out}", flush=True)
        train_all(args, out, seeds)
        by_label = evaluate_all(args, out, seeds)
    references = read_references(args.reference)
    by_label.update(references)
    summary = summarise(by_label)
    comps = compare_all(by_label)
    print()
    print(f"{args.scenes} scenes, {args.episodes} episode(s) × {args.steps} steps, eval seed {args.eval_seed}; "
          f"± is the 95 % interval over what '± over' says (phases: their {len(seeds)} training seeds; "
          "baselines, evaluated once: their episodes, Max PL its rooms)")
    print_table(summary)
    print()
    print_comparisons(comps)
    results = targets(summary, which, comps, phase=args.phase, references=list(references))
    if args.when_to_ask is not None:
        results.append(query_timing_target(args.when_to_ask))
    print()
    for name, ok, measured in results:
        print(f"{'PASS' if ok else 'FAIL'}  {name}: {measured}")
    passed = sum(ok for _, ok, _ in results)
    print(f"summary: {passed}/{len(results)} targets passed ({which}), {time.perf_counter() - t0:.0f} s in all")
    if args.json:
        Path(args.json).write_text(json.dumps({"args": {k: str(v) for k, v in vars(args).items()},
                                               "summary": summary, "paired": comparisons_json(comps),
                                               "targets": [{"name": n, "pass": ok, "measured": m}
                                                           for n, ok, m in results]}, indent=1) + "\n")


if __name__ == "__main__":
    main()
