"""The curriculum runner: phases in order, one agent and one buffer carried through them.

Training is split behind two seams:

* a :class:`Collector` steps an environment with the agent's noisy policy and writes
  transitions (raw reward terms included) into the replay buffer;
* a :class:`Learner` samples the buffer and runs :meth:`semx.agent.DDPG.update`.

:class:`Trainer` only sequences them: for each phase it sets the env's weights, scenes and
episode length, re-weights the buffer, then alternates one collector step and the learner's
updates for that step. A multi-process collector can replace :class:`Collector` (same
``step()``/``end_episode()``/``state_dict()``) without touching the algorithm.

Everything around the loop is a :class:`~semx.training.callbacks.Callback`: logging, checkpointing, progress and
stopping on a signal. ``on_step`` returning ``False`` stops the run after that step.
"""

from __future__ import annotations

import random
import time
from typing import Any, Callable, Iterable, Sequence

import numpy as np
import torch

from semx.agent.buffer import ReplayBuffer
from semx.agent.ddpg import DDPG, NonFiniteLoss
from semx.agent.noise import GaussianNoise, LinearSchedule, OUNoise, make_noise
from semx.protocols import Action
from semx.seeding import derive, generator, seed_everything
from semx.training.callbacks import Callback, EpisodeStats, StepEvent, StepResult, TrainResult



# --------------------------------------------------------------------------------------------
# The two seams
# --------------------------------------------------------------------------------------------


def _terms_vector(info: dict[str, Any], names: Sequence[str], reward: float) -> np.ndarray:
    raw = info.get("reward_terms")
    if raw is None:  # a plain gymnasium env: its reward is the one term
        return np.array([reward], dtype=np.float32)
    return np.array([float(raw.get(n, 0.0)) for n in names], dtype=np.float32)


def new_health() -> dict[str, Any]:
    """Zeroed run totals of :attr:`Collector.health`."""
    return {"vlm_queries": 0, "vlm_failures": 0, "vlm_internal_errors": 0, "vlm_errors": {},
            "frames": 0, "depth_nonfinite_frames": 0, "depth_nonfinite_pixels": 0, "seg_replaced": 0}


class Collector:
    """Steps one env with the agent's policy plus exploration noise and fills the buffer.

    Before ``learning_starts`` env steps it acts uniformly at random; after that, with
    probability ``epsilon(step)`` (a schedule, none = never) it still takes a uniformly random
    action instead of the actor's noisy one. Each episode starts with
    ``reset(seed=derive(root, "episode", k))``, so episode ``k``'s scene and start pose depend
    only on the root seed and ``k`` (which makes resume exact without the env's internals).
    """

    def __init__(
        self,
        env: Any,
        agent: DDPG,
        buffer: ReplayBuffer,
        noise: GaussianNoise | OUNoise,
        *,
        seed: int,
        learning_starts: int = 0,
        term_names: Sequence[str] | None = None,
        epsilon: LinearSchedule | None = None,
    ):
        self.env, self.agent, self.buffer, self.noise = env, agent, buffer, noise
        self.epsilon = epsilon
        self.seed = int(seed)
        self.learning_starts = int(learning_starts)
        self.term_names = list(term_names) if term_names is not None else ["reward"]
        self.rng = generator(seed, "collector")
        self.env.action_space.seed(derive(seed, "action_space"))
        self.episodes = 0  # episodes started
        self.phase = 0
        self.obs: np.ndarray | None = None
        #: the global step at which the running phase ends (set by the trainer); a collector that
        #: works ahead must not start a step past it
        self.phase_end: int | None = None
        #: run totals of what went wrong without stopping the run (checkpointed): VLM queries and
        #: failures by kind (``internal``: the backend raised), observations the env repaired,
        #: and the frames it checked (resets and steps but queries, which show the last frame again)
        self.health: dict[str, Any] = new_health()
        self._reset_episode_stats()

    def _reset_episode_stats(self) -> None:
        self.ep_len = 0
        self.ep_reward = 0.0
        self.ep_terms = np.zeros(len(self.term_names), dtype=np.float64)
        self.ep_collisions = self.ep_queries = self.ep_detector = self.ep_vlm_failures = 0
        self.ep_scene = ""
        self.ep_layers: dict[str, list[float]] = {}  # "<layer>/<metric>" -> [sum, steps reporting it]

    def _count_sanitised(self, info: Any) -> dict[str, int]:
        """Count a reset's or a step's frame (a query step shows the last one again) and its repairs."""
        if not isinstance(info, dict) or info.get("action") != Action.QUERY:
            self.health["frames"] = self.health.get("frames", 0) + 1
        fixed = info.get("sanitised") if isinstance(info, dict) else None
        if not fixed:
            return {}
        for key, n in dict(fixed).items():
            self.health[key] = self.health.get(key, 0) + int(n)
        return dict(fixed)

    def _count_vlm(self, info: dict[str, Any]) -> str | None:
        """Count the step's VLM result (run totals in :attr:`health`); its error kind, if it failed."""
        result = info.get("vlm")
        if result is None:
            return None
        self.health["vlm_queries"] += 1
        if getattr(result, "ok", False):
            return None
        kind = str(getattr(result, "error", None) or "unknown")
        self.health["vlm_failures"] += 1
        self.ep_vlm_failures += 1
        self.health["vlm_internal_errors"] += int(kind == "internal")
        errors = self.health["vlm_errors"]
        errors[kind] = errors.get(kind, 0) + 1
        return kind

    def begin_episode(self) -> None:
        self.obs, info = self.env.reset(seed=derive(self.seed, "episode", self.episodes))
        self.episodes += 1
        self.noise.reset()
        self._reset_episode_stats()
        self.ep_scene = str(info.get("scene_id", "")) if isinstance(info, dict) else ""
        self._count_sanitised(info)

    def end_episode(self) -> None:
        """Cut the running episode (phase change, stop): its last transition bootstraps."""
        self.buffer.truncate_last()
        self.obs = None

    def random_action(self) -> np.ndarray:
        space = self.env.action_space
        action: np.ndarray = self.rng.uniform(space.low, space.high).astype(np.float32)
        return action

    def _explore_at_random(self, global_step: int) -> bool:
        if self.epsilon is None:
            return False
        eps = self.epsilon(global_step)
        return eps > 0.0 and bool(self.rng.random() < eps)

    def step(self, global_step: int, schedule_step: int | None = None) -> StepResult:
        """One env step. ``schedule_step`` is where the noise and epsilon schedules stand
        (default ``global_step``; the step in the phase with ``agent.noise.schedule: phase``)."""
        if self.obs is None:
            self.begin_episode()
        at = global_step if schedule_step is None else schedule_step
        if global_step < self.learning_starts or self._explore_at_random(at):
            action = self.random_action()
        else:
            assert self.obs is not None, "begin_episode() set it"
            action = self.agent.act(self.obs, self.noise(at))
        next_obs, reward, terminated, truncated, info = self.env.step(action)
        return self._account(action, next_obs, float(reward), bool(terminated), bool(truncated), info,
                             stored_end=bool(truncated), episode_index=self.episodes - 1)

    def _account(self, action: np.ndarray, next_obs: np.ndarray, reward: float, terminated: bool, truncated: bool,
                 info: dict[str, Any], *, stored_end: bool, episode_index: int) -> StepResult:
        """Store one transition (``stored_end``: its ``truncated`` flag in the buffer) and add it
        to the running episode's counters; the in-process and worker collectors share this."""
        assert self.obs is not None, "an episode is running"
        terms = _terms_vector(info, self.term_names, float(reward))
        collided = bool(info.get("collided", False))
        queried = bool(info.get("vlm_queried", False))
        self.buffer.add(self.obs, action, float(reward), next_obs, terminated, stored_end, terms, collided)
        self.ep_len += 1
        self.ep_reward += float(reward)
        self.ep_terms += terms
        self.ep_collisions += int(collided)
        self.ep_queries += int(queried)
        self.ep_detector += int(bool(info.get("detector_called", False)))
        vlm_error = self._count_vlm(info)
        sanitised = self._count_sanitised(info)
        for key, value in dict(info.get("reward_metrics") or {}).items():
            acc = self.ep_layers.setdefault(str(key), [0.0, 0])
            acc[0] += float(value)
            acc[1] += 1
        episode = None
        if terminated or truncated:
            episode = EpisodeStats(
                index=episode_index, phase=self.phase, length=self.ep_len, reward=self.ep_reward,
                terms={n: float(v) for n, v in zip(self.term_names, self.ep_terms)},
                collisions=self.ep_collisions, vlm_queries=self.ep_queries,
                detector_calls=self.ep_detector, terminated=bool(terminated), scene=self.ep_scene,
                layers={k: {"sum": total, "mean": total / n} for k, (total, n) in sorted(self.ep_layers.items())},
                vlm_failures=self.ep_vlm_failures,
            )
            self.obs = None
        else:
            self.obs = next_obs
        return StepResult(float(reward), collided, queried, episode, vlm_error, sanitised)

    def state_dict(self) -> dict[str, Any]:
        return {"episodes": self.episodes, "rng": self.rng.bit_generator.state, "noise": self.noise.state_dict(),
                "health": {**self.health, "vlm_errors": dict(self.health["vlm_errors"])}}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.episodes = int(state["episodes"])
        self.rng.bit_generator.state = state["rng"]
        self.noise.load_state_dict(state["noise"])
        health = new_health()
        for key, value in dict(state.get("health") or {}).items():  # absent in older checkpoints
            health[key] = {str(k): int(v) for k, v in dict(value).items()} if key == "vlm_errors" else int(value)
        self.health = health
        self.obs = None  # an interrupted episode is not resumed: a new one starts


class Learner:
    """Samples the buffer and updates the agent, ``updates_per_step`` times per env step."""

    def __init__(self, agent: DDPG, buffer: ReplayBuffer, *, batch_size: int, learning_starts: int,
                 updates_per_step: float = 1.0):
        self.agent, self.buffer = agent, buffer
        self.batch_size, self.learning_starts = int(batch_size), int(learning_starts)
        self.updates_per_step = float(updates_per_step)
        self.credit = 0.0  # fractional updates owed (e.g. 0.5 per step = one update every 2 steps)

    def after_env_step(self, global_step: int) -> dict[str, float] | None:
        """Run the updates owed after ``global_step`` env steps; return the last losses."""
        if global_step < self.learning_starts or self.buffer.sampleable < 1:
            return None
        self.credit += self.updates_per_step
        losses = None
        while self.credit >= 1.0 - 1e-9:
            self.credit -= 1.0
            losses = self.agent.update(self.buffer.sample(self.batch_size, self.agent.device))
        return losses

    def state_dict(self) -> dict[str, Any]:
        return {"credit": self.credit}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.credit = float(state["credit"])


# --------------------------------------------------------------------------------------------
# The curriculum
# --------------------------------------------------------------------------------------------


def rng_states() -> dict[str, Any]:
    """The global generators' states as primitives and tensors (``weights_only``-loadable)."""
    legacy = np.random.get_state(legacy=False)
    numpy_state = {"bit_generator": legacy["bit_generator"], "key": [int(k) for k in legacy["state"]["key"]],
                   "pos": int(legacy["state"]["pos"]), "has_gauss": int(legacy["has_gauss"]),
                   "gauss": float(legacy["gauss"])}
    return {"python": random.getstate(), "numpy": numpy_state, "torch": torch.get_rng_state()}


def set_rng_states(state: dict[str, Any]) -> None:
    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))
    n = state["numpy"]
    np.random.set_state({"bit_generator": n["bit_generator"], "has_gauss": n["has_gauss"], "gauss": n["gauss"],
                         "state": {"key": np.asarray(n["key"], dtype=np.uint32), "pos": n["pos"]}})
    torch.set_rng_state(state["torch"])


def _env_workers(spec: Any) -> int:
    from semx.envpool import resolve_workers

    return resolve_workers(getattr(getattr(spec, "train", None), "env_workers", 0))


def _run_env(spec: Any, run_dir: str | None, registry: Any) -> Any:
    from semx.env import make_env  # here: the env imports the scene stack, the loop does not need it

    return make_env(spec, run_dir, registry)


class Trainer:
    """Runs a spec's curriculum. Build it, optionally :meth:`load_state_dict`, then :meth:`run`."""

    def __init__(self, spec: Any, callbacks: Iterable[Callback] = (), env_factory: Callable[..., Any] | None = None,
                 run_dir: str | None = None, registry: Any = None):
        self.spec = spec
        self.callbacks = list(callbacks)
        a = spec.agent
        # process-wide: torch's thread count and the global RNGs (network init draws from torch's);
        # held for this Trainer's life and put back by close()
        self._saved_globals: tuple[int, dict[str, Any]] | None = (torch.get_num_threads(), rng_states())
        if a.torch_threads:
            torch.set_num_threads(a.torch_threads)
        seed_everything(spec.seed)
        #: env worker processes (``train.env_workers`` ≥ 1, :mod:`semx.training.workers`), else None
        self.pool: Any = None
        workers = _env_workers(spec)
        if workers:
            from semx.training.workers import start_pool

            self.pool, self.env = start_pool(spec, workers, env_factory, run_dir)
        else:
            self.env = env_factory(spec) if env_factory is not None else _run_env(spec, run_dir, registry)
        base = getattr(self.env, "unwrapped", self.env)
        names = getattr(base, "reward_names", None)
        # a plain gymnasium env has one reward term, its reward, and no phase weights to apply
        self.layered = names is not None
        self.term_names = list(names) if names is not None else ["reward"]
        obs_space, act_space = self.env.observation_space, self.env.action_space
        try:
            self.agent = DDPG.from_spaces(obs_space, act_space, a)
        except BaseException:  # e.g. agent.device: cuda without CUDA
            self.close()
            raise
        self.buffer = ReplayBuffer(
            a.buffer_size, obs_space.shape, act_space.shape[0], self.term_names,
            final_capacity=self._final_capacity(), obs_dtype=getattr(a, "buffer_obs_dtype", "float32"),
            rng=generator(spec.seed, "buffer"),
        )
        noise = make_noise(a.noise, act_space.shape[0], generator(spec.seed, "noise"))
        epsilon = LinearSchedule(a.noise.epsilon, a.noise.epsilon_final, a.noise.decay_steps)
        collect = dict(seed=spec.seed, learning_starts=a.learning_starts, term_names=self.term_names,
                       epsilon=epsilon if a.noise.epsilon > 0 or a.noise.epsilon_final > 0 else None)
        if self.pool is not None:
            from semx.training.workers import PipelinedCollector

            self.collector: Collector = PipelinedCollector(self.pool, self.env, self.agent, self.buffer, noise,
                                                           **collect)
        else:
            self.collector = Collector(self.env, self.agent, self.buffer, noise, **collect)
        self.learner = Learner(self.agent, self.buffer, batch_size=a.batch_size,
                               learning_starts=a.learning_starts, updates_per_step=a.updates_per_step)
        self.phase_index = 0  # the phase running now (= phases completed)
        self.phase_step = 0  # env steps done in that phase
        self.global_step = 0
        self.stopped = False
        #: True while no step, phase change or relabelling is half done: what a checkpoint written
        #: after a :class:`StopNow` may hold (the loop sets it; see :meth:`run`)
        self.between_steps = True

    def _final_capacity(self) -> int:
        """Enough final-observation slots for every episode end alive in the ring."""
        n = int(self.spec.agent.buffer_size)
        if self.pool is not None and self.pool.n > 1:
            return n  # interleaved episodes: every transition keeps its next obs apart (semx.training.workers)
        if self.spec.env.terminate_on_collision:
            return max(16, n // 4)
        shortest = min(int(self.spec.phase_max_steps(i)) for i in range(len(self.spec.curriculum)))
        return min(n, -(-n // shortest) + len(self.spec.curriculum) + 16)

    @property
    def schedule_step(self) -> int:
        """Where the exploration schedules stand: the run's step, or the phase's (``noise.schedule``)."""
        return self.phase_step if self.spec.agent.noise.schedule == "phase" else self.global_step

    @property
    def phases(self) -> list[Any]:
        return list(self.spec.curriculum)

    @property
    def completed(self) -> bool:
        return self.phase_index >= len(self.spec.curriculum)

    def phase_weights(self, index: int) -> np.ndarray:
        w = self.spec.curriculum[index].weights
        return np.array([float(w.get(n, 0.0)) for n in self.term_names], dtype=np.float64)

    def _start_phase(self, index: int, fresh: bool) -> None:
        spec, phase = self.spec, self.spec.curriculum[index]
        base = getattr(self.env, "unwrapped", self.env)
        if hasattr(base, "set_phase"):
            base.set_phase(dict(phase.weights), scenes=spec.phase_scenes(index),
                           max_steps=spec.phase_max_steps(index),
                           collision_penalty=spec.phase_collision_penalty(index))
        if fresh and index > 0 and self.layered:
            self.buffer.apply_phase_change(spec.agent.relabel, self.phase_weights(index),
                                           spec.phase_collision_penalty(index))
        self.collector.phase = index
        self.collector.end_episode()
        for cb in self.callbacks:
            cb.on_phase_start(self, index)

    def run(self) -> TrainResult:
        """Train from the current counters to the end of the curriculum, or until stopped."""
        t0 = time.perf_counter()
        for cb in self.callbacks:
            cb.on_train_start(self)
        interrupted = False
        error: str | None = None
        while not self.completed:
            index = self.phase_index
            budget = self.spec.curriculum[index].steps
            self.between_steps = False  # set_phase and the buffer's relabelling are under way
            self._start_phase(index, fresh=self.phase_step == 0)
            self.between_steps = True
            self.collector.phase_end = self.global_step + budget - self.phase_step  # no prefetch past it
            while self.phase_step < budget:
                self.between_steps = False  # a StopNow from here to the flag leaves a torn step
                result = self.collector.step(self.global_step, self.schedule_step)
                self.global_step += 1
                self.phase_step += 1
                try:
                    losses = self.learner.after_env_step(self.global_step)
                except NonFiniteLoss as err:
                    # the guard raised before any optimiser step used the bad loss: the networks,
                    # the buffer (this step's transition included) and the counters are the last
                    # good state, and the callbacks' on_train_end writes it as a checkpoint
                    self.between_steps = True
                    error = f"{err} at step {self.global_step}"
                    interrupted = True
                    break
                self.between_steps = True
                event = StepEvent(self.global_step, index, self.phase_step, budget, result, losses,
                                  self.collector.noise.sigma(self.schedule_step))
                keep_going = True
                for cb in self.callbacks:
                    keep_going = (cb.on_step(self, event) is not False) and keep_going
                if not keep_going:
                    interrupted = True
                    break
            if interrupted:
                break
            self.between_steps = False
            self.collector.end_episode()
            self.phase_index, self.phase_step = index + 1, 0
            self.between_steps = True
            for cb in self.callbacks:
                cb.on_phase_end(self, index)
        self.stopped = interrupted
        outcome = TrainResult(self.global_step, self.phase_index, self.completed, interrupted,
                              self.collector.episodes, time.perf_counter() - t0, error)
        for cb in self.callbacks:
            cb.on_train_end(self, outcome)
        return outcome

    def close(self) -> None:
        close = getattr(self.env, "close", None)
        if close:
            close()
        if self._saved_globals is not None:
            threads, states = self._saved_globals
            self._saved_globals = None
            torch.set_num_threads(threads)
            set_rng_states(states)

    # -- checkpointing --------------------------------------------------------------------

    def state_dict(self, include_buffer: bool = True) -> dict[str, Any]:
        """Everything a resume needs, as tensors and primitive containers."""
        state: dict[str, Any] = {
            "counters": {"phase_index": self.phase_index, "phase_step": self.phase_step,
                         "global_step": self.global_step, "episodes": self.collector.episodes},
            "agent": self.agent.state_dict(),
            "collector": self.collector.state_dict(),
            "learner": self.learner.state_dict(),
            "rng": rng_states(),
            "term_names": list(self.term_names),
        }
        vlm_state = getattr(getattr(self.env, "unwrapped", self.env), "vlm_state_dict", None)
        if callable(vlm_state):
            state["vlm"] = vlm_state()  # per-run budget counters of the VLM backend
        if include_buffer:
            state["buffer"] = self.buffer.state_dict()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Load :meth:`state_dict`, all of it or nothing.

        Every tensor is checked against this trainer's own shapes first, and a load that fails
        part-way puts the state from before back, so a checkpoint of the wrong shape or a damaged
        one is refused (:class:`~semx.errors.CheckpointError`) and never half-loaded."""
        from semx.errors import CheckpointError

        try:
            check_state_shapes(state, self.state_dict(include_buffer=False), self.buffer)
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as err:
            raise CheckpointError(f"checkpoint does not fit this run: {describe(err)}") from None
        # a copy: module and optimiser state dicts share their tensors with the live ones
        before = _cloned(self.state_dict(include_buffer="buffer" in state))
        try:
            self._load_state(state)
        except Exception as err:  # noqa: BLE001 - anything half-loaded is put back, then refused
            self._load_state(before)
            raise CheckpointError(f"checkpoint could not be loaded, nothing was kept: {describe(err)}") from None

    def _load_state(self, state: dict[str, Any]) -> None:
        c = state["counters"]
        counters = int(c["phase_index"]), int(c["phase_step"]), int(c["global_step"])
        self.agent.load_state_dict(state["agent"])
        self.collector.load_state_dict(state["collector"])
        self.learner.load_state_dict(state["learner"])
        if "buffer" in state:
            self.buffer.load_state_dict(state["buffer"])
            self.buffer.truncate_last()  # the interrupted episode ends where the checkpoint is
        set_rng_states(state["rng"])
        load_vlm = getattr(getattr(self.env, "unwrapped", self.env), "load_vlm_state", None)
        if callable(load_vlm) and state.get("vlm"):
            load_vlm(state["vlm"])
        self.phase_index, self.phase_step, self.global_step = counters


def _cloned(value: Any) -> Any:
    if isinstance(value, torch.Tensor):
        return value.detach().clone()
    if isinstance(value, dict):
        return {k: _cloned(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_cloned(v) for v in value]
    if isinstance(value, tuple):
        return tuple(_cloned(v) for v in value)
    return value


def describe(err: BaseException) -> str:
    text = str(err).splitlines()[0] if str(err) else ""
    return f"{type(err).__name__}: {text[:300]}"


def check_state_shapes(state: Any, mine: Any, buffer: ReplayBuffer, path: str = "") -> None:  # noqa: C901 - one refusal per kind of mismatch, each with its message
    """Raise ValueError where ``state`` (a checkpoint) differs from ``mine`` (this trainer's
    :meth:`Trainer.state_dict`) in its keys, tensor shapes or dtypes; the buffer's arrays are
    checked against the buffer's own columns (their length is what was filled)."""
    if path == "":
        if not isinstance(state, dict):
            raise ValueError("not a mapping")
        for key in ("counters", "agent", "collector", "learner", "rng"):
            if key not in state:
                raise ValueError(f"no {key!r} section")
        for key in ("phase_index", "phase_step", "global_step", "episodes"):
            value = state["counters"][key]
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"counters.{key} is {value!r}, not a count")
        check_state_shapes(state["agent"], mine["agent"], buffer, "agent")
        if "buffer" in state:
            saved = state["buffer"]
            for name in buffer._ARRAYS:
                arr, col = saved[name], getattr(buffer, name)
                if not isinstance(arr, torch.Tensor):
                    raise ValueError(f"buffer.{name} is not a tensor")
                if tuple(arr.shape[1:]) != tuple(col.shape[1:]) or arr.shape[0] > col.shape[0]:
                    raise ValueError(f"buffer.{name} has shape {tuple(arr.shape)}, the buffer holds "
                                     f"{tuple(col.shape)}")
            size = saved["size"]
            if not isinstance(size, int) or not 0 <= size <= buffer.capacity:
                raise ValueError(f"buffer.size is {size!r}")
        return
    if isinstance(mine, torch.Tensor):
        if not isinstance(state, torch.Tensor):
            raise ValueError(f"{path} is {type(state).__name__}, not a tensor")
        if tuple(state.shape) != tuple(mine.shape) or state.dtype != mine.dtype:
            raise ValueError(f"{path} has shape {tuple(state.shape)} {state.dtype}, this run's is "
                             f"{tuple(mine.shape)} {mine.dtype}")
    elif isinstance(mine, dict):
        if not isinstance(state, dict):
            raise ValueError(f"{path} is {type(state).__name__}, not a mapping")
        for key, value in mine.items():
            if key not in state:
                if path.endswith("_opt.state") or path.endswith("_opt"):
                    continue  # an optimiser before its first step has no per-parameter state
                raise ValueError(f"{path}.{key} is missing")
            check_state_shapes(state[key], value, buffer, f"{path}.{key}")
