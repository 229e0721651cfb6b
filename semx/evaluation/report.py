"""``semx report RUN``: one self-contained Markdown or HTML page about a run.

The page opens with what was trained and how well it explores (the Table-1 summary), then the
spec in brief, the run's metadata, training curves from ``metrics.jsonl``, the evaluation
tables, results per room type, the trajectory and coverage figures and the episode videos.
HTML embeds every image as base64; the videos stay beside the evaluation (``eval/videos/``)
and both formats link them by relative paths. Markdown links the PNGs, written next to it in
``report_files/``.
"""

from __future__ import annotations

import base64
import html
import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from semx.errors import RunError, SemxError
from semx.evaluation.metrics import EpisodeRecord
from semx.evaluation.tables import (TABLE1_PAPER, Table, evaluation_tables, read_records, room_type_table, table1,
                                    to_markdown)

EVAL_DIR = "eval"
FORMATS = ("md", "html")


@dataclass
class Block:
    kind: str  # "h1", "h2", "p", "table", "kv", "img", "video", "code"
    text: str = ""
    table: Table | None = None
    pairs: Sequence[tuple[str, str]] = ()
    image: Path | None = None
    mime: str = ""  # a video's: video/webm, or image/gif for the fall-back


def _load_json(path: Path) -> dict[str, Any]:
    try:
        data: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
        return data
    except (OSError, json.JSONDecodeError):
        return {}


def _metrics_rows(path: Path) -> list[dict[str, Any]]:
    rows: list[dict[str, Any]] = []
    if not path.is_file():
        return rows
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue  # a line cut short by an interrupted run
    return rows


def _spec_pairs(spec: Any) -> list[tuple[str, str]]:
    e, a = spec.env, spec.agent
    layers = ", ".join(layer.name + (f" ({layer.plugin})" if layer.plugin else "") for layer in spec.reward.layers)
    scenes = spec.scene.scenes if isinstance(spec.scene.scenes, str) else ", ".join(spec.scene.scenes)
    ev = spec.eval
    ev_scenes = ev.scenes if isinstance(ev.scenes, str) else ", ".join(ev.scenes)
    return [
        ("scenes", f"{spec.scene.plugin}: {scenes}"),
        ("camera", f"{e.width}×{e.height}, {e.fov_deg:g}° vertical FOV, {e.camera_height_m:g} m high"),
        ("motion", f"{e.step_size_m:g} m forward, {e.rotation_deg:g}° turns, {e.max_steps} steps per episode"),
        ("state / actions", f"{e.state_size}-value depth vector{' + last action and collision' if e.observe_last_action else ''}; "
                            f"{e.action_space} actions; query → {e.query_target}"),
        ("reward", f"collision {spec.reward.collision_penalty:g}; layers {layers}"),
        ("detector / VLM", f"{spec.detector.plugin} / {spec.vlm.plugin} (cache {spec.vlm.cache.mode})"),
        ("agent", _agent_line(a)),
        ("eval protocol", f"{ev_scenes}, {ev.episodes} episodes, seed {ev.seed}, visibility {ev.visibility_m:g} m, "
                          f"detections {ev.detections}"),
        ("seed / spec hash", f"{spec.seed} / {spec.spec_hash()}"),
    ]


def _agent_line(a: Any) -> str:
    """The learner and its settings, as the report's "agent" row says them."""
    if a.algo in ("ppo", "maskable-ppo"):
        p = a.ppo
        name = "stable-baselines3 PPO" if a.algo == "ppo" else "sb3-contrib MaskablePPO"
        return (f"{name}, nets {p.hidden}, lr {p.lr:g}, rollout {p.n_steps}, batch {p.batch_size}, "
                f"{p.n_epochs} epochs, γ {a.gamma:g}, GAE λ {p.gae_lambda:g}, clip {p.clip_range:g}, "
                f"entropy {p.ent_coef:g}")
    head = {"ddpg": f"DDPG, actor {a.actor_hidden}, critic {a.critic_hidden}, lr {a.actor_lr:g}/{a.critic_lr:g}, ",
            "dqn": f"double DQN, Q-network {a.critic_hidden}, lr {a.critic_lr:g}, ",
            "qrdqn": f"QR-DQN (sb3-contrib), {a.quantiles} quantiles, network {a.critic_hidden}, lr {a.critic_lr:g}, "}
    return (head[a.algo] + f"batch {a.batch_size}, buffer {a.buffer_size}, γ {a.gamma:g}, τ {a.tau:g}, "
            f"{a.n_step}-step targets, noise {a.noise.kind} σ {a.noise.sigma:g}→{a.noise.sigma_final:g}, "
            f"ε {a.noise.epsilon:g}→{a.noise.epsilon_final:g}")


def _curriculum_table(spec: Any) -> Table:
    from semx.evaluation.tables import Column

    names = [layer.name for layer in spec.reward.layers]
    cols = [Column("phase", "Phase"), Column("name", "Name"), Column("steps", "Steps")]
    cols += [Column(n, f"w {n}") for n in names]
    rows = []
    for i, p in enumerate(spec.curriculum):
        row: dict[str, Any] = {"phase": i + 1, "name": p.name, "steps": p.steps}
        row.update({n: float(p.weights.get(n, 0.0)) for n in names})
        rows.append(row)
    return Table("curriculum", "Curriculum", cols, rows)


def _meta_pairs(meta: dict[str, Any]) -> list[tuple[str, str]]:
    keys = ("name", "status", "degraded_reason", "created", "global_step", "phases_completed", "episodes", "renderer",
            "seed", "spec_hash", "git_revision", "python")
    pairs = [(k, str(meta[k])) for k in keys if k in meta]
    versions = meta.get("versions")
    if isinstance(versions, dict):
        pairs.append(("versions", ", ".join(f"{k} {v}" for k, v in versions.items() if v)))
    plugins = meta.get("plugins")
    if isinstance(plugins, dict):
        pairs.append(("plugins", ", ".join(f"{k}: {v}" for k, v in plugins.items())))
    return pairs


def build_blocks(run_dir: Path, assets: Path) -> list[Block]:
    """The report's content, independent of the output format."""
    from semx.evaluation.plots import training_curves
    from semx.spec import load_spec

    spec_path = run_dir / "spec.yaml"
    if not spec_path.is_file():
        raise RunError(f"{run_dir}: not a run folder (no spec.yaml)")
    spec = load_spec(spec_path)
    meta = _load_json(run_dir / "metadata.json")
    records: list[EpisodeRecord] = read_records(run_dir / EVAL_DIR / "episodes.jsonl")
    protocol = _load_json(run_dir / EVAL_DIR / "protocol.json")

    blocks = [Block("h1", f"semx report: {run_dir.name}")]
    blocks += _summary_blocks(run_dir, spec, meta, records, protocol)
    blocks.append(Block("h2", "Spec"))
    blocks.append(Block("kv", pairs=_spec_pairs(spec)))
    blocks.append(Block("table", table=_curriculum_table(spec)))
    blocks.append(Block("h2", "Run metadata"))
    pairs = _meta_pairs(meta)
    blocks.append(Block("kv", pairs=pairs) if pairs else Block("p", "No metadata.json in the run folder."))

    blocks.append(Block("h2", "Training curves"))
    rows = _metrics_rows(run_dir / "metrics.jsonl")
    curves = training_curves(assets / "training_curves.png", rows) if rows else None
    if curves is not None:
        blocks.append(Block("img", "Training curves from metrics.jsonl (dashed: phase ends).", image=curves))
    else:
        blocks.append(Block("p", "No training scalars (metrics.jsonl is missing or empty)."))

    if records:
        blocks += _evaluation_blocks(run_dir, assets, records)
    return blocks


def _summary_blocks(run_dir: Path, spec: Any, meta: dict[str, Any], records: list[EpisodeRecord],
                    protocol: dict[str, Any]) -> list[Block]:
    """What was trained (or that nothing was), then "At a glance": the paper's columns and the protocol."""
    blocks = []
    phases = " → ".join(p.name for p in spec.curriculum)
    status = meta.get("status", "no metadata")
    if meta.get("degraded_reason"):  # trained on broken inputs (docs/reliability.md)
        status = f"{status} ({meta['degraded_reason']})"
    trained = any((run_dir / "checkpoints").glob("phase-*.pt"))
    if trained or meta:
        blocks.append(Block("p", f"A {'DDPG' if spec.agent.algo == 'ddpg' else 'double-DQN'} agent trained through {len(spec.curriculum)} curriculum phases "
                                 f"({phases}) on {spec.scene.plugin} scenes, {spec.total_steps()} env steps "
                                 f"planned; status: {status}."))
    else:
        blocks.append(Block("p", f"No agent was trained in this folder: it holds baseline evaluations on "
                                 f"{spec.scene.plugin} scenes."))
    blocks.append(Block("h2", "At a glance"))
    if records:
        t1 = table1(records)
        glance = t1.subset(TABLE1_PAPER + ("mc", "coverage", "collisions", "vlm_queries"), title=t1.title)
        blocks.append(Block("table", table=glance))
        p = protocol
        if p:
            n = p.get("episodes")
            blocks.append(Block("p", f"Evaluated on {len(p.get('scenes', []))} scenes × {n} "
                                     f"episode{'' if n == 1 else 's'} × {p.get('max_steps')} steps, seed "
                                     f"{p.get('seed')}; the same "
                                     "start poses for every row."))
    else:
        blocks.append(Block("p", f"Not evaluated yet: run `semx eval {run_dir}` to add the tables and figure."))
    return blocks


def _evaluation_blocks(run_dir: Path, assets: Path, records: list[EpisodeRecord]) -> list[Block]:
    """Tables 1 and 2, the paired comparison (a phase and a baseline evaluated), the results per
    room type, the trajectories and coverage figures where the evaluation drew them, and the
    episode videos of ``semx eval --video``."""
    blocks = [Block("h2", "Evaluation")] + [Block("table", table=t) for t in evaluation_tables(records)]
    blocks.append(Block("table", table=room_type_table(records)))
    figures = (("trajectories.png", "Trajectories (Fig. 4 layout): one row per scene, one column per phase or "
                                    "baseline; orange rings: detections, purple stars: VLM queries."),
               ("coverage.png", "Coverage against steps: the mean curve per row over its episodes, ±1 s.e."))
    for name, caption in figures:
        fig = run_dir / EVAL_DIR / name
        if fig.is_file():
            shutil.copyfile(fig, assets / name)
            blocks.append(Block("img", caption, image=assets / name))
    return blocks + _video_blocks(run_dir)


def _video_blocks(run_dir: Path) -> list[Block]:
    """The videos listed in ``eval/videos/videos.json``, grouped by scene and start pose, so each
    group shows every policy from the same start (the files stay where they are, linked)."""
    from semx.evaluation.videos import read_index

    videos = [v for v in read_index(run_dir / EVAL_DIR) if (run_dir / EVAL_DIR / str(v.get("file", ""))).is_file()]
    if not videos:
        return []
    blocks = [Block("h2", "Episode videos"),
              Block("p", "Each frame: the RGB view with the step's detections, depth, the agent's own map (rebuilt "
                         "from depth and odometry) beside the ground truth, and the step's action, reward terms, "
                         "collision and VLM level.")]
    seen: list[tuple[str, int]] = []
    for v in videos:
        key = (str(v["scene_id"]), int(v["episode"]))
        if key not in seen:
            seen.append(key)
    for scene, episode in seen:
        blocks.append(Block("p", f"{scene}, episode {episode + 1} (the same start pose for every policy):"))
        for v in videos:
            if (v["scene_id"], v["episode"]) == (scene, episode):
                blocks.append(Block("video", str(v["policy"]), image=run_dir / EVAL_DIR / str(v["file"]),
                                    mime=str(v.get("mime", "video/webm"))))
    return blocks


# ---------------------------------------------------------------------------------------------
# Renderers
# ---------------------------------------------------------------------------------------------


def render_markdown(blocks: Sequence[Block], base: Path) -> str:
    out: list[str] = []
    for b in blocks:
        if b.kind == "h1":
            out += [f"# {b.text}", ""]
        elif b.kind == "h2":
            out += [f"## {b.text}", ""]
        elif b.kind == "p":
            out += [b.text, ""]
        elif b.kind == "kv":
            out += [f"- **{k}**: {v}" for k, v in b.pairs] + [""]
        elif b.kind == "table" and b.table is not None:
            out += [to_markdown(b.table), ""]
        elif b.kind == "img" and b.image is not None:
            rel = b.image.relative_to(base).as_posix()
            out += [f"![{b.text}]({rel})", "", f"*{b.text}*", ""]
        elif b.kind == "video" and b.image is not None:
            out += [f"- [{b.text}]({_relative(b.image, base)})"]
    return "\n".join(out)


def _relative(path: Path, base: Path) -> str:
    """``path`` relative to the report's folder ``base`` (a video stays beside the evaluation)."""
    return Path(os.path.relpath(path.resolve(), base.resolve())).as_posix()


def _html_table(t: Table) -> str:
    head = "".join(f"<th>{html.escape(c.header)}</th>" for c in t.columns)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(t.cell(r, c))}</td>" for c in t.columns) + "</tr>" for r in t.rows
    )
    note = f"<p class='note'>{html.escape(t.note)}</p>" if t.note else ""
    return f"<h3>{html.escape(t.title)}</h3><table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>{note}"


_CSS = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.5em 0;font-size:.9em}th,td{border:1px solid #ccc;padding:.25em .5em;
text-align:right}th:first-child,td:first-child{text-align:left}th{background:#f3f3f3}.note{color:#666;
font-size:.85em}img{max-width:100%}dt{font-weight:600}dd{margin:0 0 .4em 1em}
figure.video{display:inline-block;margin:.5em 1em .5em 0;vertical-align:top}video{max-width:520px}"""


def render_html(blocks: Sequence[Block], base: Path | None = None) -> str:
    parts = ["<!doctype html><html><head><meta charset='utf-8'>"]
    title = next((b.text for b in blocks if b.kind == "h1"), "semx report")
    parts.append(f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>")
    for b in blocks:
        if b.kind in ("h1", "h2"):
            parts.append(f"<{b.kind}>{html.escape(b.text)}</{b.kind}>")
        elif b.kind == "p":
            parts.append(f"<p>{html.escape(b.text)}</p>")
        elif b.kind == "kv":
            parts.append("<dl>" + "".join(f"<dt>{html.escape(k)}</dt><dd>{html.escape(v)}</dd>" for k, v in b.pairs)
                         + "</dl>")
        elif b.kind == "table" and b.table is not None:
            parts.append(_html_table(b.table))
        elif b.kind == "img" and b.image is not None:
            data = base64.b64encode(b.image.read_bytes()).decode("ascii")
            parts.append(f"<figure><img alt='{html.escape(b.text)}' src='data:image/png;base64,{data}'>"
                         f"<figcaption>{html.escape(b.text)}</figcaption></figure>")
        elif b.kind == "video" and b.image is not None:
            src = html.escape(_relative(b.image, base) if base is not None else b.image.as_posix())
            media = (f"<img alt='{html.escape(b.text)}' src='{src}'>" if b.mime == "image/gif" else
                     f"<video controls preload='auto' muted playsinline><source src='{src}' type='{b.mime}'></video>")
            parts.append(f"<figure class='video'>{media}<figcaption>{html.escape(b.text)}</figcaption></figure>")
    parts.append("</body></html>")
    return "\n".join(parts)


def write_report(run_dir: str | Path, fmt: str = "md", out: str | Path | None = None) -> Path:
    """Write the report of a run and return its path (default ``<run>/report.<fmt>``)."""
    if fmt not in FORMATS:
        raise SemxError(f"--format: {fmt!r} is not one of {', '.join(FORMATS)}")
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise RunError(f"{run_dir}: no such run folder")
    target = Path(out) if out is not None else run_dir / f"report.{fmt}"
    target.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "md":
        assets = target.parent / "report_files"
        assets.mkdir(parents=True, exist_ok=True)
        blocks = build_blocks(run_dir, assets)
        target.write_text(render_markdown(blocks, target.parent), encoding="utf-8")
    else:  # everything goes inside the page; a Markdown report's report_files/ stays untouched
        with tempfile.TemporaryDirectory(prefix="semx-report-") as tmp:
            blocks = build_blocks(run_dir, Path(tmp))
            target.write_text(render_html(blocks, target.parent), encoding="utf-8")
    return target
