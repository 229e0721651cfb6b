"""The curriculum loop: phases in order, one agent and one buffer carried through them.

Training is split behind two seams:

* a collector (:mod:`semx.training.collectors`) steps the envs with the agent's noisy policy and
  writes transitions (raw reward terms included) into the replay buffer: a
  :class:`~semx.training.collectors.Collector` in this process, or, with ``train.env_workers``,
  a :class:`~semx.training.collectors.PipelinedCollector` whose envs step in worker processes;
* a :class:`~semx.training.learner.Learner` samples the buffer and runs :meth:`semx.agent.DDPG.update`.

:class:`Trainer` only sequences them: for each phase it sets the env's weights, scenes and
episode length, re-weights the buffer, then alternates one collector step and the learner's
updates for that step. Its state (what a checkpoint holds, and loading it) is
:mod:`semx.training.state`.

Everything around the loop is a :class:`~semx.training.events.Callback`: logging, checkpointing, progress and
stopping on a signal. ``on_step`` returning ``False`` stops the run after that step.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any, Callable, Iterable

import numpy as np
import torch

from semx.agent.buffer import ReplayBuffer
from semx.agent.ddpg import NonFiniteLoss
from semx.agent.algos import is_on_policy, make_agent
from semx.agent.noise import LinearSchedule, make_noise
from semx.env import unwrap_env
from semx.envpool import resolve_workers
from semx.seeding import generator, seed_everything
from semx.training.collectors import Collector, PipelinedCollector, start_pool
from semx.training.events import Callback, StepEvent, TrainResult
from semx.training.learner import Learner, OnPolicyLearner
from semx.training.state import load_trainer_state, rng_states, set_rng_states, trainer_state

if TYPE_CHECKING:
    from semx.spec import RunSpec

#: the buffer of an on-policy learner: it only hands each stored step on (OnPolicyLearner)
ON_POLICY_BUFFER = 256


def _env_workers(spec: RunSpec) -> int:
    return resolve_workers(getattr(getattr(spec, "train", None), "env_workers", 0))


def _run_env(spec: RunSpec, run_dir: str | None, registry: Any) -> Any:
    from semx.composition import run_detects_always
    from semx.env import make_env  # here: the env imports the scene stack, the loop does not need it

    return make_env(spec, run_dir, registry, detect_always=run_detects_always(spec))


class Trainer:
    """Runs a spec's curriculum. Build it, optionally :meth:`load_state_dict`, then :meth:`run`."""

    def __init__(self, spec: RunSpec, callbacks: Iterable[Callback] = (),
                 env_factory: Callable[..., Any] | None = None, run_dir: str | None = None, registry: Any = None):
        self.spec = spec
        self.run_dir = run_dir  #: the run folder (None: a trainer without one, as in tests)
        #: the imitation steps done when a stop request ended the imitation (None: it was not stopped)
        self.imitation_stopped: int | None = None
        self.callbacks = list(callbacks)
        a = spec.agent
        # process-wide: torch's thread count and the global RNGs (network init draws from torch's);
        # held for this Trainer's life and put back by close()
        self._saved_globals: tuple[int, dict[str, Any]] | None = (torch.get_num_threads(), rng_states())
        if a.torch_threads:
            torch.set_num_threads(a.torch_threads)
        seed_everything(spec.seed)
        #: env worker processes (``train.env_workers`` ≥ 1, :class:`~semx.training.collectors.PipelinedCollector`), else None
        self.pool: Any = None
        workers = _env_workers(spec)
        if workers:
            self.pool, self.env = start_pool(spec, workers, env_factory, run_dir)
        else:
            self.env = env_factory(spec) if env_factory is not None else _run_env(spec, run_dir, registry)
        names = getattr(unwrap_env(self.env), "reward_names", None)
        # a plain gymnasium env has one reward term, its reward, and no phase weights to apply
        self.layered = names is not None
        self.term_names = list(names) if names is not None else ["reward"]
        try:
            self.agent = make_agent(self.env.observation_space, self.env.action_space, a)
        except BaseException:  # e.g. agent.device: cuda without CUDA
            self.close()
            raise
        self.on_policy = is_on_policy(a)
        if self.on_policy:  # it learns from its rollout; the buffer only hands it each step
            self.agent.seed_sampling(generator(spec.seed, "policy-sampling"))
        self.buffer = ReplayBuffer(
            ON_POLICY_BUFFER if self.on_policy else a.buffer_size, self.env.observation_space.shape,
            self.env.action_space.shape[0], self.term_names,
            final_capacity=self._final_capacity(), obs_dtype=getattr(a, "buffer_obs_dtype", "float32"),
            rng=generator(spec.seed, "buffer"),
        )
        self.collector = self._collector()
        self.learner: Learner | OnPolicyLearner = (
            OnPolicyLearner(self.agent, self.buffer) if self.on_policy else
            Learner(self.agent, self.buffer, batch_size=a.batch_size, learning_starts=a.learning_starts,
                    updates_per_step=a.updates_per_step, n_step=a.n_step))
        self.phase_index = 0  # the phase running now (= phases completed)
        self.phase_step = 0  # env steps done in that phase
        self.global_step = 0
        self.stopped = False
        #: True while no step, phase change or relabelling is half done: what a checkpoint written
        #: after a :class:`~semx.training.events.StopNow` may hold (the loop sets it; see :meth:`run`)
        self.between_steps = True

    def _collector(self) -> Collector:
        """The in-process collector, or the pipelined one over the env workers."""
        spec, a = self.spec, self.spec.agent
        noise = make_noise(a.noise, self.env.action_space.shape[0], generator(spec.seed, "noise"))
        epsilon = LinearSchedule(a.noise.epsilon, a.noise.epsilon_final, a.noise.decay_steps)
        randomised = (a.noise.epsilon > 0 or a.noise.epsilon_final > 0) and not self.on_policy
        collect: dict[str, Any] = dict(  # an on-policy learner explores by sampling its own policy
            seed=spec.seed, learning_starts=0 if self.on_policy else a.learning_starts, term_names=self.term_names,
            epsilon=epsilon if randomised else None)
        if self.pool is not None:
            return PipelinedCollector(self.pool, self.env, self.agent, self.buffer, noise, **collect)
        return Collector(self.env, self.agent, self.buffer, noise, **collect)

    def _final_capacity(self) -> int:
        """Enough final-observation slots for every episode end alive in the ring."""
        n = int(self.spec.agent.buffer_size)
        if self.pool is not None and self.pool.n > 1:
            return n  # interleaved episodes: every transition keeps its next obs apart (semx.training.collectors)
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
        base = unwrap_env(self.env)
        if hasattr(base, "set_phase"):
            masked = base.set_phase(dict(phase.weights), scenes=spec.phase_scenes(index),
                                    max_steps=spec.phase_max_steps(index),
                                    collision_penalty=spec.phase_collision_penalty(index))
            # the learner acts and learns as the env executes (env.mask_query)
            self.agent.query_masked = bool(masked)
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
            interrupted, error = self._run_phase(index)
            if interrupted:
                break
            self.between_steps = False
            self.collector.end_episode()
            self.learner.end_phase()  # before the phase's checkpoint (on_phase_end) is written
            self.phase_index, self.phase_step = index + 1, 0
            self.between_steps = True
            for cb in self.callbacks:
                cb.on_phase_end(self, index)
        self.stopped = interrupted
        outcome = TrainResult(self.global_step, self.phase_index, self.completed, interrupted,
                              self.collector.episodes, time.perf_counter() - t0, error,
                              imitation_stopped=self.imitation_stopped)
        for cb in self.callbacks:
            cb.on_train_end(self, outcome)
        return outcome

    def _run_phase(self, index: int) -> tuple[bool, str | None]:
        """Phase ``index`` from where it stands to its last step; ``(interrupted, error)``."""
        budget = self.spec.curriculum[index].steps
        self.between_steps = False  # set_phase and the buffer's relabelling are under way
        self._start_phase(index, fresh=self.phase_step == 0)
        if index == 0 and self.phase_step == 0 and getattr(self.agent, "imitation", None) is not None \
                and not self.agent.imitated:
            from semx.training.imitation import ImitationStopped

            try:
                self._imitate()
            except ImitationStopped as stop:  # nothing to keep: a resume imitates from the start
                self.imitation_stopped = stop.done
                return True, None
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
                return True, f"{err} at step {self.global_step}"
            self.between_steps = True
            event = StepEvent(self.global_step, index, self.phase_step, budget, result, losses,
                              math.nan if self.on_policy else self.collector.noise.sigma(self.schedule_step))
            keep_going = True
            for cb in self.callbacks:
                keep_going = (cb.on_step(self, event) is not False) and keep_going
            if not keep_going:
                return True, None
        return False, None

    def _imitate(self) -> None:
        """``agent.imitation`` (:mod:`semx.training.imitation`), before the first phase's first step."""
        from semx.training.imitation import imitate

        def progress(done: int, total: int) -> bool:
            keep_going = True
            for cb in self.callbacks:
                keep_going = (cb.on_imitation(self, done, total) is not False) and keep_going
            return keep_going

        imitation = self.spec.agent.imitation
        progress(0, int(imitation.steps) if imitation is not None else 0)
        stats = imitate(self, progress)
        for cb in self.callbacks:
            cb.on_imitation_end(self, stats)

    def close(self) -> None:
        close = getattr(self.env, "close", None)
        if close:
            close()
        if self._saved_globals is not None:
            threads, states = self._saved_globals
            self._saved_globals = None
            torch.set_num_threads(threads)
            set_rng_states(states)

    # -- checkpointing (semx.training.state) ------------------------------------------------

    def state_dict(self, include_buffer: bool = True) -> dict[str, Any]:
        """Everything a resume needs, as tensors and primitive containers."""
        return trainer_state(self, include_buffer)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Load :meth:`state_dict`, all of it or nothing (:func:`semx.training.state.load_trainer_state`)."""
        load_trainer_state(self, state)
