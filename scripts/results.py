"""Collect, tabulate and plot the published results (docs/results.md).

The raw records live in ``results/<config>/``; every table and figure in docs/results.md is
derived from them by this script, and ``tests/test_results.py`` re-derives the tables so the
document cannot drift from its data::

    # 1. train 3 seeds and evaluate them, with random and frontier, on the 32 test scenes
    python benchmarks/learning.py examples/paper-cpu.yaml --targets none --out runs/results/paper-cpu
    # 2. copy the per-episode records and training curves into results/paper-cpu/
    python scripts/results.py collect paper-cpu runs/results/paper-cpu
    # 3. the trajectory figure: seed 0's phases and the baselines on the four Table-2 scenes
    python scripts/results.py trajectories paper-cpu runs/results/paper-cpu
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
import hashlib
import json
import math
import re
import shutil
import subprocess
import sys
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
DOC = ROOT / "docs" / "results.md"
IMG = ROOT / "docs" / "img" / "results"
CONFIGS = ("paper-cpu", "explore-cpu")
BASELINES = ("random", "frontier")
#: the Table-2 scenes: the first test room of each type, fixed before any result was seen
TABLE2_SCENES = ("kitchen-23", "living_room-23", "bedroom-23", "bathroom-23")
EVAL_PROTOCOL = {"scenes": "test", "episodes": 1, "steps": 100, "seed": 1000}  # learning.py's defaults

EPISODE_FIELDS = (
    "policy", "phase", "train_seed", "scene_id", "episode", "steps", "path_length_m", "tdo", "tcs", "tdc",
    "detector_frames", "unique_instances", "unique_classes", "coverage", "collisions", "vlm_queries",
    "vlm_query_rate", "a_left", "a_forward", "a_right", "a_query",
)
TRAINING_FIELDS = ("train_seed", "step", "phase", "query_rate", "collision_rate", "steps_per_second")
INT_FIELDS = {"cell", "phase", "train_seed", "episode", "steps", "tdo", "tdc", "detector_frames", "unique_instances",
              "unique_classes", "collisions", "vlm_queries", "a_left", "a_forward", "a_right", "a_query", "step"}

#: Table 1's columns: key, title, and how a policy's value is formed from its episodes
TABLE1 = (
    ("max_pl", "Max PL (m)"),
    ("tdo", "TDO"),
    ("tcs", "TCS"),
    ("mc", "MC"),
    ("coverage", "coverage/ep (%)"),
    ("unique_instances", "instances/ep"),
    ("unique_classes", "classes/ep"),
    ("collisions", "collisions/ep"),
    ("vlm_query_rate", "query rate (%)"),
)
TABLE2 = (("pl", "PL (m)"), ("tdo", "TDO"), ("tcs", "TCS"), ("mc", "MC"))
PERCENT = {"coverage", "vlm_query_rate"}


# --------------------------------------------------------------------------------------------
# Statistics
# --------------------------------------------------------------------------------------------

_T975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228)


def estimate(values: Iterable[float]) -> dict[str, Any]:
    """Mean and the half-width of its 95 % Student-t interval (None with fewer than 2 values)."""
    x = [float(v) for v in values]
    n = len(x)
    if n == 0:
        return {"mean": None, "ci95": None, "n": 0}
    mean = sum(x) / n
    if n == 1:
        return {"mean": mean, "ci95": None, "n": 1}
    sd = math.sqrt(sum((v - mean) ** 2 for v in x) / (n - 1))
    t = _T975[n - 2] if n - 1 <= len(_T975) else 1.960
    return {"mean": mean, "ci95": t * sd / math.sqrt(n), "n": n}


def _by(rows: Iterable[dict[str, Any]], key: str) -> dict[Any, list[dict[str, Any]]]:
    out: dict[Any, list[dict[str, Any]]] = {}
    for r in rows:
        out.setdefault(r[key], []).append(r)
    return out


def _scene_means(rows: Sequence[dict[str, Any]], key: str) -> dict[str, float]:
    return {s: sum(r[key] for r in rs) / len(rs) for s, rs in _by(rows, "scene_id").items()}


def evaluation_values(rows: Sequence[dict[str, Any]]) -> dict[str, list[float]]:
    """One evaluation's (one seed's, or a baseline's) values of each Table-1 measure.

    Max PL is each scene's largest PL; TDO, TCS and TDC add up the per-scene episode means over
    the scenes (the paper's totals), and MC is TCS / TDO; the ``/ep`` measures are per episode.
    """
    best: dict[str, float] = {}
    for r in rows:
        best[r["scene_id"]] = max(best.get(r["scene_id"], 0.0), r["path_length_m"])
    tdo, tcs, tdc = (sum(_scene_means(rows, k).values()) for k in ("tdo", "tcs", "tdc"))
    out: dict[str, list[float]] = {"max_pl": list(best.values()), "tdo": [tdo], "tcs": [tcs],
                                   "mc": [tcs / tdo if tdo else 0.0], "tdc": [tdc]}
    for key in ("coverage", "unique_instances", "unique_classes", "collisions", "vlm_query_rate"):
        out[key] = [float(r[key]) * (100.0 if key in PERCENT else 1.0) for r in rows]
    return out


def policy_row(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """A policy's Table-1 row: over the training seeds' means for a phase (interval over
    seeds), or over the scenes / episodes of its one evaluation for a baseline."""
    seeds = sorted({r["train_seed"] for r in rows})
    per_seed = [evaluation_values(rs) for _, rs in sorted(_by(rows, "train_seed").items())]
    row: dict[str, Any] = {"seeds": seeds, "episodes": len(rows)}
    for key, _ in TABLE1:
        if len(per_seed) == 1:
            row[key] = estimate(per_seed[0][key])
        else:
            row[key] = estimate(sum(v[key]) / len(v[key]) for v in per_seed)
    return row


def policy_order(rows: Iterable[dict[str, Any]]) -> list[str]:
    names = {r["policy"]: (0, r["phase"]) if r["phase"] else (1, BASELINES.index(r["policy"])) for r in rows}
    return sorted(names, key=lambda k: names[k])


def table1(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    by_policy = _by(rows, "policy")
    return {p: policy_row(by_policy[p]) for p in policy_order(rows)}


def table2(rows: Sequence[dict[str, Any]], scenes: Sequence[str] = TABLE2_SCENES) -> dict[str, dict[str, Any]]:
    """``{scene: {policy: {pl, tdo, tcs, mc}}}``: a phase's value is the mean over its seeds."""
    out: dict[str, dict[str, Any]] = {}
    for scene in scenes:
        here = [r for r in rows if r["scene_id"] == scene]
        cells: dict[str, Any] = {}
        for policy in policy_order(here):
            per_seed = [rs for _, rs in sorted(_by([r for r in here if r["policy"] == policy], "train_seed").items())]
            pl = estimate(sum(r["path_length_m"] for r in rs) / len(rs) for rs in per_seed)
            tdo = estimate(sum(r["tdo"] for r in rs) / len(rs) for rs in per_seed)
            tcs = estimate(sum(r["tcs"] for r in rs) / len(rs) for rs in per_seed)
            mc = estimate((sum(r["tcs"] for r in rs) / max(1, sum(r["tdo"] for r in rs))) for rs in per_seed)
            cells[policy] = {"pl": pl, "tdo": tdo, "tcs": tcs, "mc": mc}
        out[scene] = cells
    return out


def query_curve(training: Sequence[dict[str, Any]], phase: int) -> list[tuple[int, dict[str, Any]]]:
    """The training query rate of one phase against the step, mean over seeds at each logged step."""
    at: dict[int, list[float]] = {}
    for r in training:
        if r["phase"] == phase and r["query_rate"] is not None:
            at.setdefault(r["step"], []).append(r["query_rate"])
    return [(s, estimate(v)) for s, v in sorted(at.items())]


# --------------------------------------------------------------------------------------------
# Records on disk
# --------------------------------------------------------------------------------------------


def _coerce(row: dict[str, str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in row.items():
        if v == "":
            out[k] = None
        elif k in INT_FIELDS:
            out[k] = int(v)
        elif k in ("policy", "scene_id"):
            out[k] = v
        else:
            out[k] = float(v)
    return out


def read_csv(path: Path) -> list[dict[str, Any]]:
    with path.open(encoding="utf-8", newline="") as f:
        return [_coerce(r) for r in csv.DictReader(f)]


def write_csv(path: Path, fields: Sequence[str], rows: Iterable[dict[str, Any]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    with tmp.open("w", encoding="utf-8", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(fields), lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r[k]) for k in fields})
    tmp.replace(path)


def _protocol_key() -> str:
    text = json.dumps(EVAL_PROTOCOL, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:10]


def _episode_row(rec: dict[str, Any], train_seed: int) -> dict[str, Any]:
    phase = rec.get("phase")
    acts = rec.get("actions") or [0, 0, 0, 0]
    row = {k: rec.get(k) for k in EPISODE_FIELDS if k in rec}
    row.update(policy=f"Phase {phase}" if phase else rec["label"], phase=phase or 0, train_seed=train_seed,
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
    """What a run folder says of how it was made, and its training time from learning.py's log."""
    meta = json.loads((run_dir / "metadata.json").read_text(encoding="utf-8"))
    keep = ("created", "versions", "python", "renderer", "seed", "spec_hash", "git_revision", "status",
            "global_step", "episodes", "buffer_bytes_per_transition", "vlm_stats")
    info = {k: meta[k] for k in keep if k in meta}
    log = run_dir.parent / f"train-{run_dir.name}.log"
    if log.is_file():
        m = re.findall(r"trained (\d+) steps in (\d+) s", log.read_text(encoding="utf-8"))
        if m:
            info["train_s"] = sum(int(t) for _, t in m)  # a resumed run logs one line per session
    return info


def collect(config: str, runs: Path, commit: str | None = None) -> Path:
    """Copy benchmarks/learning.py's per-episode records and training logs into results/<config>/."""
    key = _protocol_key()
    seeds = sorted(int(p.name.split("-")[1]) for p in runs.glob("seed-*") if p.is_dir())
    if not seeds:
        raise SystemExit(f"{runs}: no seed-<n> run folders (run benchmarks/learning.py first)")
    base = runs / f"bench-baselines-{key}.jsonl"
    missing = [p for p in [base, *(runs / f"seed-{s}" / f"bench-eval-{key}.jsonl" for s in seeds)] if not p.is_file()]
    if missing:
        raise SystemExit(f"{missing[0]}: missing; evaluate with benchmarks/learning.py's default protocol "
                         f"({EVAL_PROTOCOL})")
    episodes = [_episode_row(r, s) for s in seeds for r in _jsonl(runs / f"seed-{s}" / f"bench-eval-{key}.jsonl")]
    episodes += [_episode_row(r, -1) for r in _jsonl(base)]
    training = [row for s in seeds for row in _training_rows(runs / f"seed-{s}", s)]
    out = RESULTS / config
    write_csv(out / "episodes.csv", EPISODE_FIELDS, episodes)
    write_csv(out / "training.csv", TRAINING_FIELDS, training)
    shutil.copyfile(runs / f"seed-{seeds[0]}" / "spec.yaml", out / "spec.yaml")
    runs_info = {"protocol": EVAL_PROTOCOL, "commit": commit,
                 "seeds": {s: _run_info(runs / f"seed-{s}") for s in seeds}}
    (out / "runs.json").write_text(json.dumps(runs_info, indent=2) + "\n", encoding="utf-8")
    return out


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


TABLE3 = (("max_pl", "Max PL (m)"), ("tdo", "TDO"), ("tdc", "TDC"), ("coverage", "coverage/ep (%)"))


def table3(rows: Sequence[dict[str, Any]], grid: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per grid cell: each measure's mean over the cell's seeds ± the 95 % interval,
    where a seed's value is formed from its 32 test episodes as in Table 1."""
    by_cell = _by(rows, "cell")
    out = []
    for cell in grid["cells"]:
        per_seed = [evaluation_values(rs) for _, rs in sorted(_by(by_cell[cell["id"]], "train_seed").items())]
        row: dict[str, Any] = {"id": cell["id"], "input_shape": cell["input_shape"],
                               "reward_type": cell["reward_type"], "info": cell["info"], "seeds": len(per_seed)}
        for key, _ in TABLE3:
            row[key] = estimate(sum(v[key]) / len(v[key]) for v in per_seed)
        out.append(row)
    return out


def table3_markdown(t3: Sequence[dict[str, Any]]) -> str:
    head = ["ID", "Input Shape", "Reward Type", *(title for _, title in TABLE3), "Info", "Seeds"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in t3:
        vals = [fmt(r[key], 1 if key in PERCENT else 2) for key, _ in TABLE3]
        lines.append("| " + " | ".join([str(r["id"]), str(r["input_shape"]), r["reward_type"], *vals, r["info"],
                                         str(r["seeds"])]) + " |")
    return "\n".join(lines)


def trajectories(config: str, runs: Path, seed: int = 0) -> Path:
    """``semx eval`` of one seed's phases and the baselines on the Table-2 scenes, for its figure."""
    out = runs / f"seed-{seed}" / "eval-trajectories"
    scenes = ",".join(TABLE2_SCENES)
    cmd = [sys.executable, "-m", "semx.cli", "eval", str(runs / f"seed-{seed}"), "--scenes", scenes,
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


def fmt(e: dict[str, Any], digits: int = 2) -> str:
    m, c = e["mean"], e["ci95"]
    if m is None:
        return "–"
    d = 0 if abs(m) >= 100 else digits
    if c is None:
        return f"{m:.{d}f}"
    return f"{m:.{d}f} ± {c:.{d}f}"


def table1_markdown(t1: dict[str, dict[str, Any]]) -> str:
    head = ["policy", *(title for _, title in TABLE1)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for policy, row in t1.items():
        cells = [policy, *(fmt(row[key], 3 if key == "mc" else (1 if key in PERCENT else 2)) for key, _ in TABLE1)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def table2_markdown(t2: dict[str, dict[str, Any]]) -> str:
    policies = list(dict.fromkeys(p for cells in t2.values() for p in cells))
    head = ["scene", "measure", *policies]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for scene, cells in t2.items():
        for key, title in TABLE2:
            vals = [fmt(cells[p][key], 3 if key == "mc" else 2) if p in cells else "–" for p in policies]
            lines.append("| " + " | ".join([scene, title, *vals]) + " |")
    return "\n".join(lines)


def derive() -> tuple[dict[str, Any], dict[str, str]]:
    """The summary (results/summary.json) and the Markdown blocks of docs/results.md."""
    summary: dict[str, Any] = {}
    blocks: dict[str, str] = {}
    for config in CONFIGS:
        path = RESULTS / config / "episodes.csv"
        if not path.is_file():
            continue
        rows = read_csv(path)
        t1, t2 = table1(rows), table2(rows)
        summary[config] = {"table1": t1, "table2": t2}
        blocks[f"table1:{config}"] = table1_markdown(t1)
        blocks[f"table2:{config}"] = table2_markdown(t2)
    ablation = RESULTS / "ablation" / "episodes.csv"
    if ablation.is_file():
        grid = json.loads((RESULTS / "ablation" / "grid.json").read_text(encoding="utf-8"))
        t3 = table3(read_csv(ablation), grid)
        summary["ablation"] = {"table3": t3}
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
    for i, p in enumerate(names):
        if p.startswith("Phase"):
            seeds = _by(by_policy[p], "train_seed").values()
            vals = [sum(evaluation_values(rs)[key]) / len(evaluation_values(rs)[key]) for rs in seeds]
            ax.plot([i] * len(vals), vals, "o", ms=3, color="black", zorder=3)
    ax.set_xticks(range(len(names)), [p.replace("Phase ", "P") for p in names], fontsize=8)
    ax.set_title(title, fontsize=9)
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
    fig, ax = plt.subplots(figsize=(6.4, 3.2))
    for config in (c for c in CONFIGS if c in summary):
        training = read_csv(RESULTS / config / "training.csv")
        last = max(r["phase"] for r in training)
        curve = query_curve(training, last)
        start = curve[0][0] if curve else 0
        xs = [s - start for s, _ in curve]
        m = [100 * e["mean"] for _, e in curve]
        c = [100 * (e["ci95"] or 0.0) for _, e in curve]
        (line,) = ax.plot(xs, m, label=f"{config}, training (Phase {last})")
        ax.fill_between(xs, [max(0.0, a - b) for a, b in zip(m, c)], [a + b for a, b in zip(m, c)], alpha=0.2,
                        color=line.get_color())
        ev = summary[config]["table1"][f"Phase {last}"]["vlm_query_rate"]
        ax.axhline(ev["mean"], ls="--", color=line.get_color(), label=f"{config}, evaluation (test)")
    ax.set_xlabel("env steps into the semantic phase")
    ax.set_ylabel("VLM queries (% of steps)")
    ax.set_title("Phase-3 query rate: training (mean over seeds, 95 % band) and evaluation", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path = IMG / "query-rate.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("collect", help="copy a benchmarks/learning.py folder's records into results/<config>/")
    c.add_argument("config", choices=CONFIGS)
    c.add_argument("runs", type=Path, help="the --out folder of benchmarks/learning.py")
    c.add_argument("--commit", default=None, help="the semx commit the runs were trained with (recorded)")
    t = sub.add_parser("trajectories", help="the trajectory figure of one seed on the Table-2 scenes")
    t.add_argument("config", choices=CONFIGS)
    t.add_argument("runs", type=Path)
    t.add_argument("--seed", type=int, default=0, help="training seed whose phases are drawn")
    a = sub.add_parser("collect-ablation", help="copy a `semx ablate` output folder's Table 3 and trials")
    a.add_argument("grid_out", type=Path)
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
    elif args.cmd == "tables":
        return tables(args.write, args.check)
    else:
        for p in figures():
            print(p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
