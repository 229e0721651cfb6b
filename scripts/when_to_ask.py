"""When to ask: does a trained agent time its VLM queries better than chance?

For each run folder, its last phase's agent is evaluated on the spec's ``eval`` protocol (or
``--scenes`` / ``--episodes``), acting greedily, or sampled from its policy where the spec's
``eval.acting`` is ``sampled`` (or ``--acting``); along each episode's own path the VLM backend scores four
schedules of queries (``semx/evaluation/queries.py``): the agent's own, random timing at the
agent's rate, one query on entering each new floor cell, and the best set found in hindsight.
One JSON line per episode goes to ``--out``; the summary prints the mean level per query of
each schedule over training seeds, and the agent minus each other schedule paired by episode.

It runs with the ``scene-oracle`` backend only (a stand-in built on the simulator's ground
truth): what it shows is about timing against that stand-in, not against a real VLM.

    python scripts/when_to_ask.py runs/ablations/curriculum/runs/<key> ... --out results/when-to-ask/episodes.jsonl
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from rich.console import Console
from rich.progress import Progress


def _run(run_dir: Path, args: argparse.Namespace, progress: Progress) -> list[dict]:
    from semx.composition import run_detects_always
    from semx.env import make_env
    from semx.evaluation.episodes import agent_policy
    from semx.evaluation.evaluator import load_phase_agent, plan_from, run_phases_present
    from semx.evaluation.queries import when_to_ask
    from semx.spec import load_spec

    spec = load_spec(run_dir / "spec.yaml")
    phases = run_phases_present(run_dir)
    if not phases:
        raise SystemExit(f"{run_dir}: no phase checkpoints")
    phase = phases[-1]
    env = make_env(spec, run_dir, detect_always=run_detects_always(spec))
    try:
        env.set_phase(dict(spec.curriculum[phase - 1].weights))
        plan = plan_from(spec, env, args.scenes, args.episodes, args.steps)
        env.set_phase(dict(spec.curriculum[phase - 1].weights), scenes=plan.scenes, max_steps=plan.max_steps)
        learner = load_phase_agent(run_dir, phase, env, spec)
        sampled = (args.acting or ("sampled" if spec.eval.acting == "sampled" else "greedy")) == "sampled"
        agent = agent_policy(learner, phase, spec, sampled=sampled)
        task = progress.add_task(f"{run_dir.name} (seed {spec.seed})", total=len(plan.scenes) * plan.episodes)
        label = f"Phase {phase} ({spec.curriculum[phase - 1].name}{', sampled' if sampled else ''})"
        timings = when_to_ask(spec, env, agent, label, plan, phase=phase, draws=args.draws,
                              progress=lambda done, total: progress.update(task, completed=done))
    finally:
        env.close()
    return [dict(t.to_json(), run=run_dir.name) for t in timings]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="Run folders (their last phase's checkpoint is used).")
    ap.add_argument("--scenes", default=None, help="Scene set or ids (default: the spec's eval.scenes).")
    ap.add_argument("--episodes", type=int, default=None, help="Episodes per scene (default: eval.episodes).")
    ap.add_argument("--steps", type=int, default=None, help="Steps per episode (default: eval.max_steps).")
    ap.add_argument("--draws", type=int, default=20, help="Random-timing draws per episode.")
    ap.add_argument("--acting", choices=("greedy", "sampled"), default=None,
                    help="How the agent acts (default: sampled where the spec's eval.acting is, else greedy).")
    ap.add_argument("--out", type=Path, required=True, help="JSON-lines file of per-episode schedules (appended).")
    args = ap.parse_args(argv)
    console = Console()
    done = set()
    if args.out.is_file():  # resumable: runs already in the file are skipped
        done = {json.loads(line)["run"] for line in args.out.read_text(encoding="utf-8").splitlines() if line.strip()}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with Progress(console=console) as progress:
        for run in args.runs:
            if run.name in done:
                continue
            rows = _run(run, args, progress)
            with args.out.open("a", encoding="utf-8") as fh:
                fh.writelines(json.dumps(r) + "\n" for r in rows)
    rows = [json.loads(line) for line in args.out.read_text(encoding="utf-8").splitlines() if line.strip()]
    from semx.evaluation.queries import summarize_timings

    over, lines = summarize_timings(rows)
    console.print(f"mean level per query (± 95 % t interval over {over}); scene-oracle stand-in, not a real VLM")
    for name, level, diff in lines:
        console.print(f"  {name:10s} {level:>16s}   agent minus it: {diff}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
