"""Collectors: they step the envs with the agent's noisy policy and fill the replay buffer.

:class:`Collector` steps one env in this process. :class:`PipelinedCollector` has the same
interface (``step``, ``end_episode``, ``state_dict``) and steps the envs of an
:class:`~semx.envpool.EnvPool` in worker processes while the learner updates (the
``train.env_workers`` setting), so :class:`~semx.training.trainer.Trainer`'s loop is the same for
both. Each running episode's counters are an :class:`Episode`: one for the in-process
collector, one per worker for the pipelined one.

The pipelined collector, in detail:

**Steps.** With ``N`` env workers, global step ``k`` is played by worker ``k mod N``; when
step ``k`` returns, that worker is already sent step ``k + N`` (its action computed at once
in this process), so while the trainer runs the updates owed after step ``k`` the worker
renders. Every worker has at most one request in flight.

**Staleness.** The action of step ``k + N`` is computed before the updates after step ``k``.
The single-process path computes it after the updates of step ``k + N − 1``, so the acting
policy lags by ``N`` env steps' worth of updates (``N × updates_per_step`` gradient steps): one
step with one worker. The number of updates per env step is unchanged.

**Weights.** They never leave this process: the actor runs here (one forward pass per step)
and the workers only step their env. So there is no copying of weights and no version to track.

**Determinism.** Every action, noise draw, episode seed and buffer write happens in this
process in an order fixed by ``N`` and the step counter, not by timing: the same spec, seed
and ``N`` give the same run. Different ``N`` give different runs (the lag and, for ``N > 1``,
the interleaving of episodes differ), and ``N ≥ 1`` differs from the in-process path
(``train.env_workers: 0``).

**Episodes.** Each worker plays its own episodes; episode ``e`` (counted over all workers in
the order their resets are sent) starts with ``reset(seed=derive(seed, "episode", e))`` on
worker ``e``'s env. A reset is a request like a step, but the first action of the episode
needs its observation, so the step after a reset waits for one render (once per episode).
No request crosses a phase boundary (the trainer sets :attr:`Collector.phase_end`), so a phase
change finds every worker idle.

**Replay.** With one worker the transitions arrive in episode order, as in the single-process
path. With ``N > 1`` consecutive ring slots belong to different episodes, so every transition
stores its next observation in the buffer's final-observation store (the trainer sizes it to
the buffer's capacity): observations then take twice the memory.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from functools import partial
from typing import Any, Sequence

import numpy as np

from semx.agent.buffer import ReplayBuffer
from semx.agent.ddpg import DDPG
from semx.agent.noise import GaussianNoise, LinearSchedule, OUNoise
from semx.composition import run_detects_always
from semx.env.actions import executed_vector
from semx.envpool import EnvPool, RemoteEnv, default_env
from semx.seeding import derive, generator
from semx.training import health as run_health
from semx.training.events import EpisodeStats, StepResult


def _terms_vector(info: dict[str, Any], names: Sequence[str], reward: float) -> np.ndarray:
    raw = info.get("reward_terms")
    if raw is None:  # a plain gymnasium env: its reward is the one term
        return np.array([reward], dtype=np.float32)
    return np.array([float(raw.get(n, 0.0)) for n in names], dtype=np.float32)


@dataclass
class Episode:
    """The running episode: its observation and what it has added up so far."""

    terms: np.ndarray  # summed raw term per layer
    index: int = -1  # the episode's number over the run (-1: none started yet)
    scene: str = ""
    obs: np.ndarray | None = None  # None: no episode is running, the next step resets
    length: int = 0
    reward: float = 0.0
    collisions: int = 0
    queries: int = 0
    detector_calls: int = 0
    vlm_failures: int = 0
    layers: dict[str, list[float]] = field(default_factory=dict)  # "<layer>/<metric>" -> [sum, steps reporting it]

    @classmethod
    def blank(cls, n_terms: int, index: int = -1, scene: str = "", obs: np.ndarray | None = None) -> Episode:
        return cls(np.zeros(n_terms, dtype=np.float64), index, scene, obs)

    def add(self, reward: float, terms: np.ndarray, info: dict[str, Any], vlm_error: str | None) -> None:
        """One step of the episode."""
        self.length += 1
        self.reward += float(reward)
        self.terms += terms
        self.collisions += int(bool(info.get("collided", False)))
        self.queries += int(bool(info.get("vlm_queried", False)))
        self.detector_calls += int(bool(info.get("detector_called", False)))
        self.vlm_failures += int(vlm_error is not None)
        for key, value in dict(info.get("reward_metrics") or {}).items():
            acc = self.layers.setdefault(str(key), [0.0, 0])
            acc[0] += float(value)
            acc[1] += 1

    def stats(self, phase: int, term_names: Sequence[str], terminated: bool) -> EpisodeStats:
        return EpisodeStats(
            index=self.index, phase=phase, length=self.length, reward=self.reward,
            terms={n: float(v) for n, v in zip(term_names, self.terms)},
            collisions=self.collisions, vlm_queries=self.queries,
            detector_calls=self.detector_calls, terminated=bool(terminated), scene=self.scene,
            layers={k: {"sum": total, "mean": total / n} for k, (total, n) in sorted(self.layers.items())},
            vlm_failures=self.vlm_failures,
        )


def _scene_of(info: Any) -> str:
    return str(info.get("scene_id", "")) if isinstance(info, dict) else ""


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
        #: the global step at which the running phase ends (set by the trainer); a collector that
        #: works ahead must not start a step past it
        self.phase_end: int | None = None
        #: the run's health totals (checkpointed, :mod:`semx.training.health`): VLM queries and
        #: failures by kind, the frames the env rendered and those it repaired
        self.health: dict[str, Any] = run_health.new_health()
        #: the running episode (the pipelined collector keeps one per worker instead)
        self.episode = self._blank_episode()

    def _blank_episode(self, obs: np.ndarray | None = None, info: Any = None, index: int = -1) -> Episode:
        return Episode.blank(len(self.term_names), index, _scene_of(info), obs)

    def begin_episode(self) -> None:
        obs, info = self.env.reset(seed=derive(self.seed, "episode", self.episodes))
        self.episodes += 1
        self.noise.reset()
        self.episode = self._blank_episode(obs, info, self.episodes - 1)
        run_health.count_frame(self.health, info)

    def end_episode(self) -> None:
        """Cut the running episode (phase change, stop): its last transition bootstraps."""
        self.buffer.truncate_last()
        self.episode.obs = None

    def random_action(self) -> np.ndarray:
        space = self.env.action_space
        action: np.ndarray = self.rng.uniform(space.low, space.high).astype(np.float32)
        return action

    def _explore_at_random(self, global_step: int) -> bool:
        if self.epsilon is None:
            return False
        eps = self.epsilon(global_step)
        return eps > 0.0 and bool(self.rng.random() < eps)

    def _choose(self, episode: Episode, noise: GaussianNoise | OUNoise, global_step: int, at: int) -> np.ndarray:
        """The action for ``global_step``: at random (before ``learning_starts``, or by epsilon), else
        the actor's with ``noise`` at schedule step ``at``."""
        if global_step < self.learning_starts or self._explore_at_random(at):
            return self.random_action()
        assert episode.obs is not None, "an episode is running"
        return self.agent.act(episode.obs, noise(at))

    def step(self, global_step: int, schedule_step: int | None = None) -> StepResult:
        """One env step. ``schedule_step`` is where the noise and epsilon schedules stand
        (default ``global_step``; the step in the phase with ``agent.noise.schedule: phase``)."""
        if self.episode.obs is None:
            self.begin_episode()
        at = global_step if schedule_step is None else schedule_step
        action = self._choose(self.episode, self.noise, global_step, at)
        next_obs, reward, terminated, truncated, info = self.env.step(action)
        return self._account(self.episode, action, next_obs, float(reward), bool(terminated), bool(truncated),
                             info, stored_end=bool(truncated))

    def _account(self, episode: Episode, action: np.ndarray, next_obs: np.ndarray, reward: float, terminated: bool,
                 truncated: bool, info: dict[str, Any], *, stored_end: bool) -> StepResult:
        """Store one transition of ``episode`` (``stored_end``: its ``truncated`` flag in the buffer)
        and add it to the episode and to the run's health; the in-process and pipelined
        collectors share this."""
        assert episode.obs is not None, "an episode is running"
        terms = _terms_vector(info, self.term_names, float(reward))
        collided = bool(info.get("collided", False))
        if "action" in info and np.ndim(action) == 1 and len(action) == 4:
            action = executed_vector(action, int(info["action"]))  # a masked query: what the env ran
        self.buffer.add(episode.obs, action, float(reward), next_obs, terminated, stored_end, terms, collided)
        vlm_error = run_health.count_vlm(self.health, info)
        episode.add(reward, terms, info, vlm_error)
        repaired = run_health.count_frame(self.health, info)
        ended = None
        if terminated or truncated:
            ended = episode.stats(self.phase, self.term_names, terminated)
            episode.obs = None
        else:
            episode.obs = next_obs
        return StepResult(float(reward), collided, bool(info.get("vlm_queried", False)), ended, vlm_error, repaired)

    def state_dict(self) -> dict[str, Any]:
        return {"episodes": self.episodes, "rng": self.rng.bit_generator.state, "noise": self.noise.state_dict(),
                "health": run_health.copied(self.health)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.episodes = int(state["episodes"])
        self.rng.bit_generator.state = state["rng"]
        self.noise.load_state_dict(state["noise"])
        self.health = run_health.loaded(state.get("health"))  # absent in older checkpoints
        self.episode.obs = None  # an interrupted episode is not resumed: a new one starts


#: a request sent to a worker: ``(kind, global step, schedule step, action or the episode index of a reset)``
Request = tuple[str, int, int, Any]


class PipelinedCollector(Collector):
    """Steps the envs of an :class:`~semx.envpool.EnvPool` one step ahead (see the module doc)."""

    def __init__(self, pool: EnvPool, env: Any, agent: DDPG, buffer: ReplayBuffer, noise: GaussianNoise | OUNoise,
                 *, seed: int, learning_starts: int = 0, term_names: Sequence[str] | None = None,
                 epsilon: LinearSchedule | None = None):
        super().__init__(env, agent, buffer, noise, seed=seed, learning_starts=learning_starts,
                         term_names=term_names, epsilon=epsilon)
        self.pool = pool
        self.n = pool.n
        noises = [noise]
        for j in range(1, self.n):  # worker j's own noise process, from its own stream
            extra = copy.deepcopy(noise)
            extra.rng = generator(seed, "noise", j)
            noises.append(extra)
        self.noises = noises
        #: per worker: its running episode
        self.worker_episodes = [self._blank_episode() for _ in range(self.n)]
        #: per worker: the request in flight (:data:`Request`), or None
        self._sent: list[Request | None] = [None] * self.n

    # sending ------------------------------------------------------------------------------

    def _launch(self, j: int, global_step: int, at: int) -> None:
        """Send worker ``j`` its next request: a reset if its episode ended, else the step."""
        episode = self.worker_episodes[j]
        if episode.obs is None:
            self.pool.send_reset(j, derive(self.seed, "episode", self.episodes))
            self._sent[j] = ("reset", global_step, at, self.episodes)
            self.episodes += 1
        else:
            action = self._choose(episode, self.noises[j], global_step, at)
            self.pool.send_step(j, action)
            self._sent[j] = ("step", global_step, at, action)

    def _prime(self, global_step: int, at: int) -> None:
        """Send every idle worker the step it will play next, where that step is in the phase."""
        end = self.phase_end
        for i in range(self.n):
            g = global_step + i
            if end is not None and g >= end:
                break
            j = g % self.n
            if self._sent[j] is None:
                self._launch(j, g, at + i)

    # the Collector interface ----------------------------------------------------------------

    def begin_episode(self) -> None:  # resets are requests here (see _launch)
        raise NotImplementedError("PipelinedCollector starts episodes through its workers")

    def step(self, global_step: int, schedule_step: int | None = None) -> StepResult:
        at = global_step if schedule_step is None else schedule_step
        j = global_step % self.n
        self._prime(global_step, at)
        sent = self._sent[j]
        if sent is None or sent[1] != global_step:
            raise RuntimeError(f"PipelinedCollector: step {global_step} was not sent to worker {j} ({sent})")
        kind, value = self.pool.receive(j)
        if kind == "reset":
            obs, info = value
            self.noises[j].reset()
            self.worker_episodes[j] = self._blank_episode(obs, info, int(sent[3]))
            run_health.count_frame(self.health, info)
            action = self._choose(self.worker_episodes[j], self.noises[j], global_step, at)
            self.pool.send_step(j, action)
            kind, value = self.pool.receive(j)
        else:
            action = sent[3]
        self._sent[j] = None
        next_obs, reward, terminated, truncated, info = value
        # with several workers the next ring slot is another episode's: keep next_obs apart
        result = self._account(self.worker_episodes[j], action, next_obs, float(reward), bool(terminated),
                               bool(truncated), info, stored_end=bool(truncated) or self.n > 1)
        nxt = global_step + self.n
        if self.phase_end is None or nxt < self.phase_end:
            self._launch(j, nxt, at + self.n)
        return result

    def end_episode(self) -> None:
        """Cut every worker's running episode (phase change, stop); requests in flight are dropped."""
        self.pool.drain()
        self._sent = [None] * self.n
        if self.n == 1:
            self.buffer.truncate_last()
        for episode in self.worker_episodes:
            episode.obs = None

    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        state["worker_noise"] = [n.state_dict() for n in self.noises[1:]]
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        for extra, saved in zip(self.noises[1:], state.get("worker_noise") or []):
            extra.load_state_dict(saved)
        self._sent = [None] * self.n
        self.worker_episodes = [self._blank_episode() for _ in range(self.n)]


def start_pool(spec: Any, workers: int, env_factory: Any, run_dir: str | None) -> tuple[EnvPool, Any]:
    """Start ``workers`` env processes for ``spec``; ``(pool, the trainer's stand-in env)``.

    Worker ``i`` builds ``env_factory(spec)`` (it must then be picklable), or
    ``ExploreEnv(spec, run_dir=run_dir, env_index=i, env_count=workers)``."""
    if env_factory is not None:
        pool = EnvPool(env_factory, workers, lambda i: (spec,))
    else:
        pool = EnvPool(partial(default_env, detect_always=run_detects_always(spec)), workers,
                      lambda i: (spec, run_dir, i, workers))
    return pool, RemoteEnv(pool)
