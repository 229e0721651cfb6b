"""When to ask: the levels a policy's queries earn, against other timings along its own path.

For one episode of a policy (normally a phase-3 agent), the frames it saw are kept, and the VLM
backend scores four *schedules* of queries along that same path, each from a fresh backend
(reset with the episode's VLM seed, as the env resets it), in time order:

* ``agent``: the steps where the policy chose VLM-Query (re-scored this way they give the very
  levels the episode's record holds, a check this module's test makes);
* ``random``: as many queries as the agent made, at steps drawn uniformly along its path
  (the mean over ``draws`` draws): the agent's rate without its timing;
* ``new-cell``: a query on each step that enters a floor cell (the semantic layer's
  ``view_cell_m``) the path had not entered before, however many that is;
* ``hindsight``: as many queries as the agent made, the best set found in hindsight: the ``k``
  views that score highest when each is scored alone, scored again in time order (the backend
  remembers what it reported), or the agent's own or a random draw where one of those does
  better. Not a proven optimum;
* ``bound``: the mean level of those ``k`` best views each scored alone. For a backend whose
  scores can only fall as it remembers more (``scene-oracle``: views of classes already
  reported and of floor already covered score lower), no schedule of ``k`` queries along the
  path averages more.

A query's *level* is its score discretised by the semantic layer's thresholds (-1, 0, +1),
before any repeat or consecutive-query penalty. The view of a query is the frame the policy saw
when it chose the action (a query does not move the agent).

This measures timing against the backend in use. With ``scene-oracle`` (a deterministic stand-in
built on the simulator's ground truth, docs/vlm.md) it is evidence about that stand-in only,
not about a real VLM; the backend is queried again for every schedule, so a paid backend would
be paid again, and :func:`when_to_ask` refuses any backend but ``scene-oracle``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from semx.errors import SemxError
from semx.protocols import Frame, PluginContext, VlmRequest
from semx.rewards.semantic import discretise
from semx.seeding import derive

SCHEDULES = ("agent", "random", "new-cell", "hindsight", "bound")


@dataclass
class QueryTiming:
    """One episode's schedules: each one's query count and mean level per query (None: no query)."""

    label: str
    scene_id: str
    episode: int
    seed: int
    training_seed: int | None
    steps: int
    counts: dict[str, int] = field(default_factory=dict)
    mean_level: dict[str, float | None] = field(default_factory=dict)
    agent_levels: list[int] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> QueryTiming:
        return cls(**{k: v for k, v in d.items() if k in cls.__dataclass_fields__})


class _Recorder:
    """Wraps a policy: keeps the frame the policy sees before each action."""

    def __init__(self, policy: Any):
        self.policy = policy
        self.frames: list[Frame] = []

    def reset(self, seed: int) -> None:
        self.frames = []
        reset = getattr(self.policy, "reset", None)
        if callable(reset):
            reset(seed)

    def __call__(self, obs: Any, env: Any) -> Any:
        self.frames.append(env.last_frame)
        return self.policy(obs, env)


def new_cell_steps(frames: Sequence[Frame], cell_m: float) -> list[int]:
    """Steps whose pose enters a floor cell of side ``cell_m`` not entered before on the path."""
    seen: set[tuple[int, int]] = set()
    out = []
    for t, f in enumerate(frames):
        cell = (int(math.floor(f.pose.x / cell_m)), int(math.floor(f.pose.y / cell_m)))
        if cell not in seen:
            seen.add(cell)
            out.append(t)
    return out


def _levels(backend: Any, vlm_seed: int, frames: Sequence[Frame], steps: Sequence[int], prompt: str,
            thresholds: tuple[float, float]) -> list[int]:
    """The level of each query at ``steps`` (in time order) from a freshly reset backend."""
    backend.reset(vlm_seed)
    out = []
    for t in sorted(steps):
        res = backend.query(VlmRequest(image=frames[t].rgb, prompt=prompt, frame=frames[t]))
        ok = res.ok and res.score is not None
        out.append(int(discretise(float(res.score), *thresholds)) if ok else 0)
    return out


def _mean(levels: Sequence[int]) -> float | None:
    return float(np.mean(levels)) if len(levels) else None


def schedules_for(backend: Any, vlm_seed: int, frames: Sequence[Frame], agent_steps: Sequence[int], prompt: str,
                  thresholds: tuple[float, float], cell_m: float, draws: int = 20, rng_seed: int = 0
                  ) -> tuple[dict[str, int], dict[str, float | None], list[int]]:
    """Counts and mean levels of the four schedules for one path; also the agent's own levels."""
    steps = len(frames)
    k = len(agent_steps)
    agent = _levels(backend, vlm_seed, frames, agent_steps, prompt, thresholds)
    rng = np.random.default_rng(rng_seed)
    random_totals = [sum(_levels(backend, vlm_seed, frames, rng.choice(steps, size=k, replace=False).tolist(),
                                 prompt, thresholds)) for _ in range(draws)] if 0 < k <= steps else []
    cells = new_cell_steps(frames, cell_m)
    counts = {"agent": k, "random": k, "new-cell": len(cells), "hindsight": k, "bound": k}
    means = {
        "agent": _mean(agent),
        "random": float(np.mean(random_totals)) / k if random_totals else None,
        "new-cell": _mean(_levels(backend, vlm_seed, frames, cells, prompt, thresholds)),
        "hindsight": None,
        "bound": None,
    }
    if k:
        alone = [_levels(backend, vlm_seed, frames, [t], prompt, thresholds)[0] for t in range(steps)]
        best = sorted(np.argsort(-np.asarray(alone), kind="stable")[:k].tolist())
        rescored = sum(_levels(backend, vlm_seed, frames, best, prompt, thresholds))
        means["hindsight"] = max(rescored, sum(agent), *random_totals) / k
        means["bound"] = float(np.mean([alone[t] for t in best]))
    return counts, means, agent


def _semantic_params(spec: Any) -> tuple[tuple[float, float], float]:
    for layer in spec.reward.layers:
        if layer.plugin_name == "semantic":
            p = layer.params
            return (float(p.get("low", -0.3)), float(p.get("high", 0.3))), float(p.get("view_cell_m", 0.5))
    return (-0.3, 0.3), 0.5


def when_to_ask(spec: Any, env: Any, policy: Any, label: str, plan: Any, *, phase: int | None = None,
                draws: int = 20, progress: Any = None) -> list[QueryTiming]:
    """Run ``policy`` over ``plan``'s episodes on ``env`` and score the four schedules of each."""
    from semx.evaluation.evaluator import record_context, run_episode
    from semx.registry import Registry

    if spec.vlm.plugin != "scene-oracle":
        raise SemxError(f"vlm.plugin: when-to-ask re-queries the backend for every schedule; it runs with "
                        f"scene-oracle only, not {spec.vlm.plugin!r}")
    backend = Registry().create("vlm_backend", spec.vlm.plugin, spec.vlm.params,
                                PluginContext(seed=derive(spec.seed, "vlm", 0), camera=getattr(env, "camera", None)),
                                path="vlm.params")
    thresholds, cell_m = _semantic_params(spec)
    prompt = env._prompt_text()
    context = record_context(spec)
    recorder = _Recorder(policy)
    out = []
    total = len(plan.scenes) * plan.episodes
    for si, scene_id in enumerate(plan.scenes):
        for ep in range(plan.episodes):
            rec, _ = run_episode(env, recorder, plan, scene_id, ep, label, phase=phase, **context)
            agent_steps = [i - 1 for i in rec.query_steps]  # a query's view: the frame before its trace pose
            vlm_seed = derive(env._episode_seed, "vlm")
            counts, means, agent = schedules_for(backend, vlm_seed, recorder.frames, agent_steps, prompt,
                                                 thresholds, cell_m, draws, derive(rec.seed, "when-to-ask"))
            out.append(QueryTiming(label, scene_id, ep, rec.seed, rec.training_seed, rec.steps, counts, means, agent))
            if progress is not None:
                progress(si * plan.episodes + ep + 1, total)
    return out


def timing_estimates(rows: Sequence[Mapping[str, Any]], name: str) -> tuple[Any, Any]:
    """Schedule ``name``'s mean level per query, and the agent's minus it paired by episode, as
    :class:`~semx.evaluation.stats.Estimate`: over training seeds (each seed's mean over its
    episodes) where there are two or more, else over the episodes."""
    from semx.evaluation.stats import estimate

    seeds = sorted({r["training_seed"] for r in rows})
    over = f"{len(seeds)} training seeds" if len(seeds) > 1 else "the episodes of one training seed"
    both = [r for r in rows if r["mean_level"][name] is not None and r["mean_level"]["agent"] is not None]
    if len(seeds) > 1:
        groups = [g for g in ([r for r in both if r["training_seed"] == s] for s in seeds) if g]
        return (estimate([np.mean([r["mean_level"][name] for r in g]) for g in groups], over=over),
                estimate([np.mean([r["mean_level"]["agent"] - r["mean_level"][name] for r in g]) for g in groups],
                         over=over))
    return (estimate([r["mean_level"][name] for r in both], over=over),
            estimate([r["mean_level"]["agent"] - r["mean_level"][name] for r in both], over=over))


def summarize_timings(rows: Sequence[Mapping[str, Any]]) -> tuple[str, list[tuple[str, str, str]]]:
    """Per schedule (rows: :meth:`QueryTiming.to_json`): the mean level per query and the agent
    minus it, paired by episode, as text (:func:`timing_estimates`). Returns (what the intervals
    are over, rows)."""
    seeds = {r["training_seed"] for r in rows}
    over = f"{len(seeds)} training seeds" if len(seeds) > 1 else "the episodes of one training seed"
    out = []
    for name in SCHEDULES:
        level, diff = timing_estimates(rows, name)
        out.append((name, f"{level.mean:+.3f} ± {level.half_width:.3f}",
                    "" if name == "agent" else f"{diff.mean:+.3f} ± {diff.half_width:.3f}"))
    return over, out
