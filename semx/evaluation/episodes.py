"""The evaluator's episode runner: one episode of a policy from a protocol's start pose.

:class:`EvalPlan` is the protocol every row shares: the same scene ids, the same number of
episodes per scene, the same episode length and the same start pose for a given (scene,
episode), drawn from ``derive(eval.seed, "eval", scene_id, episode)``. :func:`run_episode` runs
one of its episodes and measures it (:class:`~semx.evaluation.metrics.EpisodeMeter`), with the
evaluator's own instance of the spec's detector counting every new frame where the protocol asks
(:class:`MeasureDetector`), whatever the env detected for its reward. The agent acts
deterministically (:class:`AgentPolicy`), or sampled where ``eval.acting`` asks.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Sequence, cast

import numpy as np

from semx.composition import plugin_context
from semx.env import unwrap_env
from semx.errors import CheckpointError
from semx.evaluation.metrics import EpisodeMeter, EpisodeRecord
from semx.protocols import Action, TopDownMap
from semx.seeding import derive
from semx.spec import RunSpec

if TYPE_CHECKING:
    from semx.evaluation.parallel import PolicyJob

@dataclass(frozen=True)
class EvalPlan:
    """The protocol every row shares."""

    scenes: list[str]
    episodes: int
    max_steps: int
    seed: int
    visibility_m: float
    detections: str = "every_step"
    #: how ``every_step`` counts detections: 2, the evaluator's own detector on every new frame; 1 (in
    #: records made before it, whose protocol.json lacks the field) took the env's own where it ran one
    counting: int = 2

    def episode_seed(self, scene_id: str, episode: int) -> int:
        return derive(self.seed, "eval", scene_id, episode)

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class EvalProgress:
    """What the progress callback is told, once per step and at each episode's start."""

    label: str
    scene_id: str
    scene_index: int
    scenes: int
    episode: int
    episodes: int
    step: int
    max_steps: int
    done: int  # episodes finished so far, over every label
    total: int  # episodes to run, over every label
    video: tuple[int, int] | None = None  # (frames encoded, frames) while the episode's video is written


ProgressFn = Callable[[EvalProgress], None]
PolicyFn = Callable[[Any, Any], Any]


def load_phase_agent(run_dir: str | Path, phase: int, env: Any, spec: RunSpec) -> Any:
    """The agent (``agent.algo``) of ``<run>/checkpoints/phase-<phase>.pt``, checked against the env."""
    from semx.training import checkpoints as ckpt
    from semx.agent.algos import make_agent

    found = ckpt.phase_checkpoints(Path(run_dir) / "checkpoints")
    if phase not in found:
        have = ", ".join(str(k) for k in sorted(found)) or "none"
        raise CheckpointError(
            f"{run_dir}: no checkpoint for phase {phase} (phase checkpoints present: {have}); "
            "train the run to that phase's end first"
        )
    path = found[phase]
    data = ckpt.load(path)
    ckpt.check_fits(data, env.observation_space.shape, env.action_space.shape, source=str(path))
    agent = make_agent(env.observation_space, env.action_space, spec.agent, device="cpu")
    try:
        agent.load_state_dict(data["agent"], networks_only=True)
    except (KeyError, RuntimeError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise CheckpointError(
            f"{path}: its networks do not fit the spec's agent (agent.algo, actor_hidden or "
            f"critic_hidden changed?): {first}"
        ) from None
    for net in agent.networks():
        net.eval()
    return agent


class AgentPolicy:
    """The actor without noise. The env takes the continuous vector's argmax."""

    def __init__(self, agent: Any, name: str):
        self.agent = agent
        self.name = name

    def reset(self, seed: int) -> None:
        pass

    def __call__(self, obs: Any, env: Any) -> Any:
        return self.agent.act(obs, noise=None)


class SampledAgentPolicy(AgentPolicy):
    """The actor plus its own exploration noise at the end of its schedule (``agent.noise``'s
    kind at ``sigma_final``; OU's state reset each episode), drawn from a generator seeded by the
    episode's start-pose seed: a stochastic policy that gives the same episode every time. An
    agent with a policy distribution of its own (``sample``, PPO) draws from it instead."""

    sampled = True

    def __init__(self, agent: Any, name: str, noise: Any):
        super().__init__(agent, name)
        self.noise_spec = noise
        self.noise: Any = None

    def reset(self, seed: int) -> None:
        from semx.agent.noise import make_noise

        rng = np.random.default_rng(derive(seed, "eval-sampled"))
        self.noise = make_noise(self.noise_spec, len(Action), rng)
        self.noise.reset()
        self.rng = np.random.default_rng(derive(seed, "eval-sampled-policy"))

    def __call__(self, obs: Any, env: Any) -> Any:
        if self.noise is None:
            raise RuntimeError("SampledAgentPolicy: reset(seed) before acting")
        if hasattr(self.agent, "sample"):  # a stochastic policy (agent.algo: ppo) draws from itself
            return self.agent.sample(obs, self.rng)
        final = int(self.noise_spec.decay_steps)  # the schedule's end: sigma_final
        return self.agent.act(obs, noise=self.noise(final))


def agent_policy(agent: Any, phase: int, spec: RunSpec, *, sampled: bool = False) -> AgentPolicy:
    """Phase ``phase``'s agent as a policy: greedy, or ``sampled`` from its own distribution or with
    the spec's exploration noise (``eval.acting``; a :class:`~semx.evaluation.parallel.PolicyJob`
    says which)."""
    name = f"phase-{phase}"
    if sampled:
        return SampledAgentPolicy(agent, name, spec.agent.noise)
    return AgentPolicy(agent, name)


def to_env_action(env: Any, action: Any) -> Any:
    """An :class:`Action` (or int) in the env's own action format; vectors pass unchanged."""
    if isinstance(action, (Action, int, np.integer)):
        a = int(action)
        if type(env.action_space).__name__ == "Box":
            vec = np.full(env.action_space.shape, -1.0, dtype=np.float32)
            vec[a] = 1.0
            return vec
        return a
    return action


class MeasureDetector:
    """The spec's detector, run by the evaluator on every step (``eval.detections: every_step``),
    whatever the env ran for its reward: the env detects or not by the spec's layers and
    ``agent.relabel``, so its own detections would measure the same policy differently in two specs."""

    def __init__(self, env: Any, spec: RunSpec):
        base = unwrap_env(env)
        ctx = plugin_context(spec, "detector", purpose="eval")
        self.detector = base.registry.create("detector", spec.detector.plugin, spec.detector.params, ctx,
                                             path="detector.params")
        self.detector.set_vocabulary(base.scene.object_classes())

    def reset(self, seed: int) -> None:
        self.detector.reset(seed)

    def detect(self, frame: Any) -> list[Any]:
        return list(self.detector.detect(frame))


def measuring_detector(env: Any, spec: RunSpec, plan: EvalPlan) -> MeasureDetector | None:
    """The evaluator's detector where ``plan`` measures every step (the env's frames then carry the
    segmentation it reads: ``force_segmentation``), else None."""
    if plan.detections != "every_step":
        return None
    measure = MeasureDetector(env, spec)
    base = unwrap_env(env)
    if getattr(base, "force_segmentation", None) is not None:
        base.force_segmentation = True
    return measure


#: cell size of the top-down map used for coverage and the figure, when the scene offers a choice
MAP_CELL_M = 0.1


def scene_map(scene: Any) -> TopDownMap:
    """The loaded scene's top-down map at :data:`MAP_CELL_M` where the plugin takes a cell size
    (the built-in scenes do), else at the plugin's own resolution."""
    try:
        top = scene.top_down(cell_size=MAP_CELL_M)
    except TypeError:
        top = scene.top_down()
    return cast(TopDownMap, top)


def run_episode(
    env: Any,
    policy: PolicyFn,
    plan: EvalPlan,
    scene_id: str,
    episode: int,
    label: str,
    *,
    phase: int | None = None,
    measure: MeasureDetector | None = None,
    progress: Callable[[int], None] | None = None,
    training_seed: int | None = None,
    levels: tuple[float, float] = (-0.3, 0.3),
    video: str | None = None,
    video_fps: float = 5.0,
    video_progress: Callable[[int, int], None] | None = None,
    on_frames: Callable[[Sequence[np.ndarray], float], None] | None = None,
) -> tuple[EpisodeRecord, TopDownMap]:
    """One episode of ``policy`` from the plan's start pose for (scene, episode). An agent row
    carries its run's ``training_seed``; ``levels`` are the thresholds that discretise a query's
    VLM score (the semantic layer's). With ``video`` (a path stem) the episode is also filmed
    (:class:`semx.video.EpisodeRecorder`), which changes nothing it records; ``video_progress``
    is told (frames encoded, frames) while it is written, and ``on_frames`` is given the
    video's frames and rate once it is (TensorBoard's copy of it)."""
    seed, obs, base, top = _start(env, policy, plan, scene_id, episode, measure)
    meter = EpisodeMeter(label, scene_id, episode, seed, top, plan.visibility_m, phase=phase,
                         training_seed=training_seed if phase is not None else None, levels=levels)
    meter.start(base.last_frame)
    recorder = _recorder(env, f"{label} | {scene_id} | episode {episode + 1}", top) if video is not None else None
    for t in range(plan.max_steps):
        action = policy(obs, env)
        obs, reward, terminated, truncated, info = env.step(to_env_action(env, action))
        if measure is not None:  # every_step: the evaluator's detector, whatever the env ran for its reward
            info = _measured(info, measure, base.last_frame)
        meter.step(base.last_frame, info)
        if recorder is not None:
            recorder.step(info, float(reward))
        if progress is not None:
            progress(t + 1)
        if terminated or truncated:
            break
    if recorder is not None and video is not None:
        _write(recorder, video, video_fps, video_progress)
        if on_frames is not None:
            on_frames(recorder.frames, video_fps)
    record = meter.finish()
    record.privileged = bool(getattr(type(policy), "privileged", False))
    record.sampled = bool(getattr(type(policy), "sampled", False))
    return record, top


def _start(env: Any, policy: PolicyFn, plan: EvalPlan, scene_id: str, episode: int,
           measure: MeasureDetector | None) -> tuple[int, Any, Any, TopDownMap]:
    """Reset the env, the policy and the measuring detector for the episode: its seed, the first
    observation, the unwrapped env and the scene's map."""
    seed = plan.episode_seed(scene_id, episode)
    obs, _ = env.reset(seed=seed, options={"scene_id": scene_id})
    base = unwrap_env(env)
    top = scene_map(base.scene)
    reset = getattr(policy, "reset", None)
    if callable(reset):
        reset(seed)
    if measure is not None:
        measure.reset(derive(seed, "eval-detector"))
    return seed, obs, base, top


def _measured(info: dict[str, Any], measure: MeasureDetector, frame: Any) -> dict[str, Any]:
    """``info`` with the measuring detector's detections of ``frame``. A query or a blocked move
    shows the very frame of the step before: measuring it again would credit a policy for
    standing still and asking, so it detects nothing."""
    info = dict(info)
    unchanged = info.get("collided") or info.get("action") == int(Action.QUERY)
    info["detections"] = [] if unchanged else measure.detect(frame)
    return info


def _recorder(env: Any, title: str, top: TopDownMap) -> Any:
    from semx.video import EpisodeRecorder

    recorder = EpisodeRecorder(env, title=title, truth=top)
    recorder.reset()
    return recorder


def _write(recorder: Any, stem: str, fps: float, progress: Callable[[int, int], None] | None) -> None:
    total = len(recorder.frames)
    recorder.write(stem, fps=fps, on_frame=(lambda i: progress(i, total)) if progress is not None else None)


def record_context(spec: RunSpec) -> dict[str, Any]:
    """What each record takes from the spec: the training seed and the semantic layer's
    thresholds (``run_episode``'s ``training_seed`` and ``levels``)."""
    low, high = -0.3, 0.3
    for layer in spec.reward.layers:
        if layer.plugin_name == "semantic":
            low, high = float(layer.params.get("low", low)), float(layer.params.get("high", high))
    return {"training_seed": int(spec.seed), "levels": (low, high)}


def build_baseline(spec: RunSpec, env: Any, job: PolicyJob) -> Any:
    """The baseline of ``job``, built with the env's camera and motion and the coverage radius."""
    from semx.baselines import baseline_context, make_baseline

    ctx = baseline_context(getattr(env, "camera", None), step_size_m=spec.env.step_size_m,
                           rotation_deg=spec.env.rotation_deg, visibility_m=spec.eval.visibility_m,
                           max_steps=spec.eval.max_steps or spec.env.max_steps)
    return make_baseline(str(job.baseline), job.params, ctx, label=job.label, source="--policy", path=job.label)
