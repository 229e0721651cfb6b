"""A collector whose envs step in worker processes while the learner updates.

:class:`PipelinedCollector` has the :class:`~semx.training.trainer.Collector` interface (``step``,
``end_episode``, ``state_dict``), so :class:`~semx.training.trainer.Trainer`'s loop is unchanged: it
alternates one collector step and the learner's updates for that step. The difference is when
the env work happens. With ``N`` env workers, global step ``k`` is played by worker
``k mod N``; when step ``k`` returns, that worker is already sent step ``k + N`` (its action
computed at once in this process), so while the trainer runs the updates owed after step
``k`` the worker renders. Every worker has at most one request in flight.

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
No request crosses a phase boundary (the trainer sets :attr:`phase_end`), so a phase change
finds every worker idle.

**Replay.** With one worker the transitions arrive in episode order, as in the single-process
path. With ``N > 1`` consecutive ring slots belong to different episodes, so every transition
stores its next observation in the buffer's final-observation store (the trainer sizes it to
the buffer's capacity): observations then take twice the memory.
"""

from __future__ import annotations

import copy
from typing import Any, Sequence

import numpy as np

from semx.agent.buffer import ReplayBuffer
from semx.agent.ddpg import DDPG
from semx.agent.noise import GaussianNoise, LinearSchedule, OUNoise
from semx.envpool import EnvPool
from semx.seeding import derive, generator
from semx.training.callbacks import StepResult
from semx.training.trainer import Collector

#: the per-episode counters of :class:`~semx.training.trainer.Collector`, kept once per worker here
_EPISODE_FIELDS = ("obs", "ep_index", "ep_len", "ep_reward", "ep_terms", "ep_collisions", "ep_queries", "ep_detector",
                   "ep_vlm_failures", "ep_scene", "ep_layers")


class PipelinedCollector(Collector):
    """Steps the envs of an :class:`~semx.envpool.EnvPool` one step ahead (see the module doc)."""

    def __init__(self, pool: EnvPool, env: Any, agent: DDPG, buffer: ReplayBuffer, noise: GaussianNoise | OUNoise,
                 *, seed: int, learning_starts: int = 0, term_names: Sequence[str] | None = None,
                 epsilon: LinearSchedule | None = None):
        super().__init__(env, agent, buffer, noise, seed=seed, learning_starts=learning_starts,
                         term_names=term_names, epsilon=epsilon)
        self.pool = pool
        self.n = pool.n
        #: the global step at which the running phase ends; no request is sent for it or later
        self.phase_end: int | None = None
        noises = [noise]
        for j in range(1, self.n):  # worker j's own noise process, from its own stream
            extra = copy.deepcopy(noise)
            extra.rng = generator(seed, "noise", j)
            noises.append(extra)
        self.noises = noises
        self._slots = [self._blank_slot() for _ in range(self.n)]
        #: per worker: the request in flight, ``(kind, global step, schedule step, action or
        #: the episode index of a reset)``, or None
        self._sent: list[tuple[str, int, int, Any] | None] = [None] * self.n

    # per-worker episode state ---------------------------------------------------------------

    def _blank_slot(self) -> dict[str, Any]:
        self.obs = None
        self.ep_index = -1
        self._reset_episode_stats()
        return {k: getattr(self, k) for k in _EPISODE_FIELDS}

    def _use(self, j: int) -> None:
        for k, v in self._slots[j].items():
            setattr(self, k, v)
        self.noise = self.noises[j]

    def _keep(self, j: int) -> None:
        self._slots[j] = {k: getattr(self, k) for k in _EPISODE_FIELDS}
        self.noise = self.noises[0]

    # sending ------------------------------------------------------------------------------

    def _choose(self, global_step: int, at: int) -> np.ndarray:
        if global_step < self.learning_starts or self._explore_at_random(at):
            return self.random_action()
        assert self.obs is not None, "an episode is running"
        return self.agent.act(self.obs, self.noise(at))

    def _launch(self, j: int, global_step: int, at: int) -> None:
        """Send worker ``j`` its next request: a reset if its episode ended, else the step."""
        self._use(j)
        try:
            if self.obs is None:
                self.pool.send_reset(j, derive(self.seed, "episode", self.episodes))
                self._sent[j] = ("reset", global_step, at, self.episodes)
                self.episodes += 1
            else:
                action = self._choose(global_step, at)
                self.pool.send_step(j, action)
                self._sent[j] = ("step", global_step, at, action)
        finally:
            self._keep(j)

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
        self._use(j)
        try:
            kind, value = self.pool.receive(j)
            if kind == "reset":
                self.obs, info = value
                self.noise.reset()
                self._reset_episode_stats()
                self.ep_index = int(sent[3])
                self.ep_scene = str(info.get("scene_id", ""))
                self._count_sanitised(info)
                action = self._choose(global_step, at)
                self.pool.send_step(j, action)
                kind, value = self.pool.receive(j)
            else:
                action = sent[3]
            self._sent[j] = None
            result = self._record(action, *value)
        finally:
            self._keep(j)
        nxt = global_step + self.n
        if self.phase_end is None or nxt < self.phase_end:
            self._launch(j, nxt, at + self.n)
        return result

    def _record(self, action: np.ndarray, next_obs: np.ndarray, reward: float, terminated: bool,
                truncated: bool, info: dict[str, Any]) -> StepResult:
        """Account one step of the current slot, as :meth:`Collector.step` does after ``env.step``."""
        # with several workers the next ring slot is another episode's: keep next_obs apart
        return self._account(action, next_obs, float(reward), bool(terminated), bool(truncated), info,
                             stored_end=bool(truncated) or self.n > 1, episode_index=self.ep_index)

    def end_episode(self) -> None:
        """Cut every worker's running episode (phase change, stop); requests in flight are dropped."""
        self.pool.drain()
        self._sent = [None] * self.n
        if self.n == 1:
            self.buffer.truncate_last()
        for j in range(self.n):
            self._slots[j]["obs"] = None
        self.obs = None

    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        state["worker_noise"] = [n.state_dict() for n in self.noises[1:]]
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        for extra, saved in zip(self.noises[1:], state.get("worker_noise") or []):
            extra.load_state_dict(saved)
        self._sent = [None] * self.n
        self._slots = [self._blank_slot() for _ in range(self.n)]


def start_pool(spec: Any, workers: int, env_factory: Any, run_dir: str | None) -> tuple[EnvPool, Any]:
    """Start ``workers`` env processes for ``spec``; ``(pool, the trainer's stand-in env)``.

    Worker ``i`` builds ``env_factory(spec)`` (it must then be picklable), or
    ``ExploreEnv(spec, run_dir=run_dir, env_index=i, env_count=workers)``."""
    from semx.envpool import RemoteEnv, default_env

    if env_factory is not None:
        pool = EnvPool(env_factory, workers, lambda i: (spec,))
    else:
        pool = EnvPool(default_env, workers, lambda i: (spec, run_dir, i, workers))
    return pool, RemoteEnv(pool)
