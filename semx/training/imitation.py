"""Learning from a classical planner before the curriculum (``agent.imitation``): DAgger.

A teacher (``nbv`` or ``frontier``, built as ``env.observe_advice`` builds its planner: on the
agent's own map, never ground truth) reads every frame the env renders and labels each visited
state with its next action. Round ``r`` of ``rounds`` (Ross, Gordon and Bagnell 2011) lets the
teacher drive with probability ``β_r = 1 - r / rounds`` and the learner, sampling its own
policy, drive otherwise; the first round is plain behaviour cloning. After each round the
policy's action distribution is fitted to every label so far
(:meth:`~semx.agent.ppo.PPOAgent.fit_labels`). Then ``critic_warmup`` PPO rollouts train only
the value net, so the first policy updates do not follow an untrained value's advantages
(PIRLNav, Ramrakhya et al. 2023), and the curriculum runs as it would have.

The imitation runs once, at the start of the first phase, in that phase's scenes and episode
length, with its own episode seeds (``derive(seed, "imitation-episode", k)``) and its own
generator (``"imitation"``): the curriculum's episodes, counters and seeds are those of the same
run without it. Its steps are extra to the curriculum's. A run asked to stop during it (a
callback's ``on_imitation`` returns False: the first Ctrl-C) stops after the current step with
:class:`ImitationStopped` and writes no checkpoint, so ``--resume`` does it again from its first
step and the run ends as the uninterrupted one; when it ends the checkpoint callback writes a
step-0 checkpoint, and that one and every later one say it is done, so a resume never repeats it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from semx.env.wrappers import own_map_planner, tell_planner
from semx.protocols import Action
from semx.seeding import derive, generator

if TYPE_CHECKING:
    from semx.training.trainer import Trainer

#: progress(done steps, total steps) after each step; False stops the imitation (ImitationStopped)
ImitationProgress = Callable[[int, int], "bool | None"]


class ImitationStopped(Exception):
    """The imitation was asked to stop after ``done`` of its ``total`` steps; what it learned is
    dropped, as a resume does it again from its first step."""

    def __init__(self, done: int, total: int):
        super().__init__(f"stopped after {done} of {total} imitation steps")
        self.done, self.total = int(done), int(total)


def round_steps(steps: int, rounds: int) -> list[int]:
    """``steps`` split over ``rounds`` as evenly as whole steps allow (the first rounds one more)."""
    base, extra = divmod(int(steps), int(rounds))
    return [base + (1 if r < extra else 0) for r in range(int(rounds))]


def teacher_share(round_index: int, rounds: int) -> float:
    """β of DAgger round ``round_index``: the probability that the teacher drives a step."""
    return 1.0 - round_index / rounds


def imitate(trainer: Trainer, progress: ImitationProgress | None = None) -> list[dict[str, Any]]:
    """Run ``trainer.spec.agent.imitation`` on ``trainer.env`` and ``trainer.agent``; one stats dict
    per round (teacher share, the learner's agreement with the labels of the round before it was
    fitted on them, and the fit's loss and accuracy on all labels so far). Raises
    :class:`ImitationStopped` when ``progress`` returns False."""
    spec, agent = trainer.spec, trainer.agent
    im = spec.agent.imitation
    if im is None:
        raise ValueError("imitate() needs a spec with agent.imitation set")
    env = trainer.env
    base = env.unwrapped
    teacher = own_map_planner(env, im.teacher, "agent.imitation.teacher")
    rng = generator(spec.seed, "imitation")
    observations: list[np.ndarray] = []
    labels: list[int] = []
    stats: list[dict[str, Any]] = []
    total, done, episode = int(im.steps), 0, 0
    obs: np.ndarray | None = None
    for r, budget in enumerate(round_steps(im.steps, im.rounds)):
        beta = teacher_share(r, im.rounds)
        agreed = teacher_steps = 0
        for _ in range(budget):
            if obs is None:
                seed = derive(spec.seed, "imitation-episode", episode)
                obs, _ = env.reset(seed=seed)
                teacher.reset(seed)
                episode += 1
            advice = Action(int(teacher(None, base)))
            observations.append(np.asarray(obs, dtype=np.float32).copy())
            labels.append(int(advice))
            learner = int(np.argmax(agent.sample(obs, rng)))
            agreed += int(learner == int(advice))
            by_teacher = bool(rng.random() < beta)
            teacher_steps += int(by_teacher)
            index = int(advice) if by_teacher else learner
            obs, _, terminated, truncated, info = env.step(agent.action_vector(index))
            tell_planner(teacher, advice, Action(int(info["action"])))
            if terminated or truncated:
                obs = None
            done += 1
            if progress is not None and progress(done, total) is False:
                raise ImitationStopped(done, total)
        fit = agent.fit_labels(np.stack(observations), np.asarray(labels), epochs=im.epochs,
                               batch_size=im.batch_size, lr=im.lr, rng=rng)
        stats.append({"round": r + 1, "steps": budget, "teacher_share": teacher_steps / max(budget, 1),
                      "agreement": agreed / max(budget, 1), "labels": len(labels), **fit})
    agent.imitated = True
    agent.warmup_rollouts = int(im.critic_warmup)
    return stats
