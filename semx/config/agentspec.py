"""The learning parts of a run spec: the DDPG agent and its exploration noise, the curriculum
phases (the paper's three by default) and run control while training.

Part of :mod:`semx.config.schema`, which re-exports every name here.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field, field_validator, model_validator

from semx.config.base import (
    MAX_BUFFER,
    MAX_NAME,
    MAX_STEPS,
    MAX_WEIGHT,
    HiddenSizes,
    SceneSelector,
    StrictModel,
    Weight,
    assumed,
    paper,
    worker_count,
)

class NoiseSpec(StrictModel):
    """Exploration noise added to the actor's output while training."""

    kind: Literal["gaussian", "ou"] = Field(
        "gaussian", description="Gaussian or Ornstein–Uhlenbeck.",
        **assumed("The action is an argmax over 4 values: OU's temporal correlation (DDPG's choice for "
                  "physical control) buys nothing for discrete turns and moves."),
    )
    sigma: float = Field(
        0.3, ge=0.0, le=5.0, description="Initial noise scale.",
        **assumed("Large enough to flip the argmax of the actor's 4 outputs in [-1, 1] early on."),
    )
    sigma_final: float = Field(
        0.05, ge=0.0, le=5.0, description="Noise scale after decay.",
        **assumed("Small enough that the late policy acts mostly as learned."),
    )
    decay_steps: int = Field(
        20_000, ge=0, le=MAX_STEPS, description="Env steps over which sigma decays linearly (0 = no decay).",
        **assumed("Not stated; `examples/paper.yaml` decays over 100 000 steps, the quickstart over its "
                  "first phases.", unit="steps"),
    )
    theta: float = Field(
        0.15, gt=0.0, le=10.0, description="OU mean reversion rate.",
        **assumed("The OU θ of the DDPG paper (Lillicrap et al. 2015)."),
    )
    epsilon: float = Field(
        0.2, ge=0.0, le=1.0,
        description="Probability of a uniformly random action instead of the actor's noisy one "
        "(after `learning_starts`); added noise cannot change the argmax of a saturated actor, this can.",
        **assumed("Gaussian noise of σ ≤ 0.3 cannot change the argmax of a saturated actor, so ε-random "
                  "actions keep all four actions in the buffer (docs/training.md). Only the `Trainer` applies it."),
    )
    epsilon_final: float = Field(
        0.05, ge=0.0, le=1.0, description="Random-action probability after `decay_steps` (linear decay).",
        **assumed("A few random actions to the end, as ε-greedy schedules usually keep."),
    )
    schedule: Literal["run", "phase"] = Field(
        "run",
        description="`run`: sigma and epsilon decay over the run's env steps; `phase`: the decay "
        "restarts at every curriculum phase, so a later phase explores its new reward too.",
        **assumed("The noise decays over the run, as in DDPG; `phase` did not help the quickstart on the "
                  "val scenes (measured in docs/training.md)."),
    )


_HIDDEN = ("Not stated; two layers of 256 are the usual DDPG/TD3 size for low-dimensional states "
           "(the Pendulum benchmark uses SB3's [400, 300]).")


class PPOSpec(StrictModel):
    """PPO's settings (``agent.algo: ppo`` or ``maskable-ppo``): stable-baselines3's defaults,
    except the entropy bonus."""

    n_steps: int = Field(
        1024, ge=8, le=1_000_000, description="Env steps per rollout (one update of `n_epochs` passes after each).",
        **assumed("Half SB3's 2048: ten updates per 10 000-step quickstart phase rather than five.", unit="steps"),
    )
    batch_size: int = Field(64, ge=1, le=65536, description="Minibatch size of the update.",
                            **assumed("SB3's default.", unit="transitions"))
    n_epochs: int = Field(10, ge=1, le=100, description="Passes over each rollout.", **assumed("SB3's default."))
    lr: float = Field(3e-4, gt=0.0, le=1.0, description="Adam learning rate (constant).", **assumed("SB3's default."))
    gae_lambda: float = Field(0.95, ge=0.0, le=1.0, description="GAE λ.", **assumed("SB3's default."))
    clip_range: float = Field(0.2, gt=0.0, le=1.0, description="Clip range of the probability ratio.",
                              **assumed("SB3's default."))
    ent_coef: float = Field(
        0.01, ge=0.0, le=1.0, description="Entropy bonus coefficient.",
        **assumed("SB3's default is 0; 0.01 keeps the four-way policy from collapsing onto turning in the first "
                  "rollouts, as in the SB3 PPO runs on semx's env (docs/training.md)."),
    )
    vf_coef: float = Field(0.5, ge=0.0, le=10.0, description="Value loss coefficient.", **assumed("SB3's default."))
    max_grad_norm: float = Field(0.5, gt=0.0, le=100.0, description="Gradient norm clip.", **assumed("SB3's default."))
    hidden: HiddenSizes = Field([64, 64], description="Hidden sizes of the policy and the value MLPs (separate nets).",
                                **assumed("SB3's MlpPolicy default.", unit="units a layer"))


class ImitationSpec(StrictModel):
    """Learning from a classical planner before the curriculum (``agent.imitation``, PPO only):
    DAgger (Ross et al. 2011) with the planner as the teacher, then a value warm-up, then PPO.

    The teacher is built as ``env.observe_advice`` builds its planner: it reads the frames the env
    renders, on its own map (never ground truth), and labels every state the episodes visit with
    its next action. Round ``r`` of ``rounds`` lets the teacher drive with probability
    ``1 - r / rounds`` (the first round is plain behaviour cloning) and the learner, sampling its
    policy, drive otherwise; after each round the policy is fitted to every label so far by
    cross-entropy. Beyond the paper (docs/training.md)."""

    teacher: Literal["frontier", "nbv"] = Field(
        "nbv", description="The planner that labels the states: `nbv` (next-best-view) or `frontier` "
        "(the repaired frontier explorer), on the agent's own map.",
        **assumed("nbv is the strongest planner that reads no ground truth (docs/benchmarks.md).", added=True),
    )
    steps: int = Field(
        5000, ge=1, le=MAX_STEPS,
        description="Env steps of the imitation, over all rounds; extra to the curriculum's steps, in the first "
        "phase's scenes and episode length.",
        **assumed("Half the quickstart's curriculum: a few dozen episodes per round.", unit="steps", added=True),
    )
    rounds: int = Field(
        4, ge=1, le=100, description="DAgger rounds (1: behaviour cloning on the teacher's own episodes only).",
        **assumed("A few rounds move the labels onto the learner's own states, where plain cloning drifts.",
                  added=True),
    )
    epochs: int = Field(
        10, ge=1, le=1000, description="Passes over the labels gathered so far, after each round.",
        **assumed("Enough passes for a few thousand labels to be fitted.", added=True),
    )
    batch_size: int = Field(256, ge=1, le=65536, description="Minibatch size of the cross-entropy fit.",
                            **assumed("A common cloning batch; cheap on a CPU.", unit="labels", added=True))
    lr: float = Field(1e-3, gt=0.0, le=1.0, description="Adam learning rate of the fit (its own optimiser).",
                      **assumed("A usual rate for supervised fitting of a small MLP.", added=True))
    critic_warmup: int = Field(
        1, ge=0, le=10_000,
        description="PPO rollouts after the imitation that train only the value net (the cloned policy acts "
        "unchanged), so the first policy updates do not follow an untrained value's advantages.",
        **assumed("PIRLNav (Ramrakhya et al. 2023) found a value warm-up needed after cloning.", unit="rollouts",
                  added=True),
    )


class AgentSpec(StrictModel):
    """The learner's hyperparameters (DDPG's unless `algo` says otherwise)."""

    algo: Literal["ddpg", "dqn", "ppo", "maskable-ppo", "qrdqn"] = Field(
        "ddpg",
        description="The learning algorithm: `ddpg`, the paper's (actor and critic; the env executes the "
        "argmax of the actor's 4-vector); `dqn`, semx's double DQN over the four actions (a Q-network of "
        "`critic_hidden` at `critic_lr`, ε-greedy by `noise.epsilon`; `actor_*`, `action_l2` and "
        "`critic_action` are not read); `qrdqn`, the same with sb3-contrib's quantile network and loss; "
        "`ppo` or `maskable-ppo`, stable-baselines3's PPO or sb3-contrib's MaskablePPO (settings in "
        "`agent.ppo`; the replay buffer, `noise`, `learning_starts` and `n_step` are not read). Beyond the "
        "paper: semx/agent/dqn.py, qrdqn.py, ppo.py; `maskable-ppo` and `qrdqn` need `pip install 'semx[sb3]'`.",
        **paper("§3.2", "`dqn`, `qrdqn`, `ppo` and `maskable-ppo` are semx's options."),
    )
    actor_hidden: HiddenSizes = Field(
        [256, 256], description="Actor MLP hidden sizes.", **assumed(_HIDDEN, unit="units a layer")
    )
    critic_hidden: HiddenSizes = Field(
        [256, 256], description="Critic MLP hidden sizes.", **assumed(_HIDDEN, unit="units a layer")
    )
    actor_lr: float = Field(
        1e-4, gt=0.0, le=1.0, description="Actor Adam learning rate.",
        **assumed("The DDPG paper's (Lillicrap et al. 2015) Adam rate; slower than the critic's, so the actor does not chase "
                  "an untrained critic."),
    )
    critic_lr: float = Field(
        1e-3, gt=0.0, le=1.0, description="Critic Adam learning rate.", **assumed("The DDPG paper's (Lillicrap et al. 2015) Adam rate.")
    )
    gamma: float = Field(
        0.99, ge=0.0, le=1.0, description="Discount factor γ.",
        **assumed("Standard (eq. 5 has γ, the paper no value); with 200-step episodes it values rewards "
                  "about 100 steps ahead."),
    )
    tau: float = Field(
        0.005, gt=0.0, le=1.0, description="Polyak factor τ for target networks.",
        **assumed("CleanRL's and SB3's default; DDPG's original 0.001 learns slower on short budgets."),
    )
    batch_size: int = Field(
        128, ge=1, le=65536, description="Minibatch size.",
        **assumed("Between DDPG's 64 and SB3's 256; cheap on a CPU.", unit="transitions"),
    )
    buffer_size: int = Field(
        100_000, ge=1, le=MAX_BUFFER, description="Replay buffer capacity, transitions.",
        **assumed("Two thirds of the paper-size run (150 000 steps): older phases stay partly in memory, "
                  "re-weighted by `relabel`; about 60 MB (docs/training.md).", unit="transitions"),
    )
    buffer_obs_dtype: Literal["float32", "float16"] = Field(
        "float32", description="How the replay buffer stores observations (float16 halves their memory).",
        **assumed("Exact; `float16` halves observation memory (depth in [0, 1] keeps ~3 significant digits)."),
    )
    learning_starts: int = Field(
        1000, ge=0, le=MAX_STEPS, description="Env steps before the first update.",
        **assumed("Uniform random actions first, so the critic does not fit a handful of transitions from "
                  "one start pose.", unit="steps"),
    )
    action_l2: float = Field(
        0.0, ge=0.0, le=10.0,
        description="Actor-loss penalty on the mean square of the actor's pre-tanh output; keeps "
        "the tanh out of saturation (0 = plain DDPG; the example specs use 0.01).",
        **assumed("0 is plain DDPG, the one benchmarked against SB3 on Pendulum; without a penalty the "
                  "quickstart's actor saturated its tanh within two phases, 0.01 kept it out (measured in "
                  "docs/training.md)."),
    )
    updates_per_step: float = Field(
        1.0, gt=0.0, le=64.0, description="Gradient updates per env step (fractions allowed).",
        **assumed("One gradient step per env step, as in DDPG.", unit="updates a step"),
    )
    n_step: int = Field(
        1, ge=1, le=100,
        description="Steps summed into each critic target: the return r_t + γ r_{t+1} + … over up "
        "to n steps of the transition's episode, bootstrapped with γ^m Q'(s_{t+m}) (m ≤ n, fewer where "
        "the episode ends); summed from the stored rewards when sampled, so a phase's re-weighting "
        "(`relabel`) reaches them. 1: the one-step DDPG target.",
        **paper("eq. 5: the one-step target", "n > 1 is semx's option, beyond the paper (docs/training.md).",
                unit="steps", added=True),
    )
    critic_action: Literal["continuous", "onehot"] = Field(
        "continuous",
        description="What the critic sees of an action: the continuous 4-vector (the paper's "
        "DDPG), or the one-hot of its argmax, the action actually executed (actor trained "
        "through a straight-through softmax).",
        **paper("§3.2: DDPG's critic scores the actor's continuous output",
                "`onehot` is semx's option; docs/training.md says when it helped."),
    )
    actor_gradient: Literal["straight_through", "all_actions"] = Field(
        "straight_through",
        description="With `critic_action: onehot`: train the actor through a straight-through "
        "softmax of the taken action, or on the expected Q of all four actions under that softmax "
        "(`all_actions`, needs `critic_action: onehot`).",
        **assumed("`all_actions` matches the critic on the bandit test but did not beat the paper's "
                  "continuous critic on the quickstart's val scenes (measured in docs/training.md)."),
    )
    noise: NoiseSpec = Field(default_factory=NoiseSpec, description="Exploration noise.")
    ppo: PPOSpec = Field(
        default_factory=PPOSpec, description="PPO's settings (read by `algo: ppo` and `maskable-ppo` only).",
        **assumed("Stable-baselines3's PPO defaults, with the entropy bonus 0.01.", added=True),
    )
    quantiles: int = Field(
        50, ge=2, le=1000, description="Quantiles per action of `algo: qrdqn` (sb3-contrib's default).",
        **assumed("sb3-contrib's QR-DQN default.", added=True),
    )
    imitation: ImitationSpec | None = Field(
        None, description="Learn from a planner before the curriculum (DAgger, then PPO; needs `algo: ppo` or "
        "`maskable-ppo`); null: off.",
        **assumed("Off keeps the paper's learning (§3.2): the agent learns from the reward alone.", added=True),
    )
    relabel: Literal["relabel", "keep", "clear"] = Field(
        "relabel",
        description="At a phase change: re-weight stored raw reward terms with the new weights "
        "(`relabel`), keep old sums (`keep`), or empty the buffer (`clear`).",
        **assumed("The buffer stores raw per-layer terms, so replayed experience can agree with the reward "
                  "being optimised."),
    )
    device: Literal["cpu", "cuda", "auto"] = Field(
        "cpu", description="Torch device.",
        **assumed("Two small MLPs over a 128-value state: on a GPU an update waits on transfers longer than it "
                  "computes, and the env (rendering, VLM) is the bottleneck. `cuda` without CUDA is refused at start."),
    )
    torch_threads: int | None = Field(
        None, ge=1, le=256, description="torch.set_num_threads; null leaves torch's default.",
        **assumed("torch's default uses every core; set it (the tests use 1) when several runs or the "
                  "renderer share the cores. Restored by the `Trainer`'s `close()`."),
    )

    @model_validator(mode="after")
    def _actor_gradient_needs_onehot(self) -> AgentSpec:
        if self.actor_gradient == "all_actions" and self.critic_action != "onehot":
            raise ValueError("actor_gradient 'all_actions' needs critic_action 'onehot' (the critic must "
                             "score each discrete action)")
        return self

    @model_validator(mode="after")
    def _imitation_needs_ppo(self) -> AgentSpec:
        if self.imitation is not None and self.algo not in ("ppo", "maskable-ppo"):
            raise ValueError(f"imitation needs algo 'ppo' or 'maskable-ppo' (it fits a policy's action "
                             f"distribution), not {self.algo!r}")
        return self


class PhaseSpec(StrictModel):
    """One curriculum phase."""

    name: str = Field(
        ..., min_length=1, max_length=MAX_NAME, description="Phase name (shown in tables and logs).",
        **paper("§3.3: geometric, object-aware and semantic exploration", "The default curriculum's names."),
    )
    weights: dict[Annotated[str, Field(max_length=MAX_NAME)], Weight] = Field(
        default_factory=dict, description="Weight of each reward layer; missing layers weigh 0.",
        **paper("Table 2: α = 1; α = 0.25, β = 0.75; α = 0.25, β = 0.75, δ = 2.0",
                "The default curriculum's weights (α, β, δ of eq. 2)."),
    )
    steps: int = Field(
        ..., ge=1, le=MAX_STEPS, description="Env-step budget of the phase.",
        **assumed("Not stated; the default curriculum's 50 000 a phase (250 episodes of 200 steps) let DDPG "
                  "settle on each reward. The quickstart's 4 000 + 3 000 + 3 000 are measured in "
                  "docs/training.md.", unit="steps"),
    )
    scenes: SceneSelector | None = Field(
        None, description="Scene set of the phase; null uses `scene.scenes`.",
        **assumed("Every phase trains on the same scenes unless it names its own."),
    )
    max_steps: int | None = Field(
        None, ge=1, le=1_000_000, description="Episode length in this phase; null uses `env.max_steps`.",
        **assumed("Same episode length in every phase unless a phase sets its own.", unit="steps"),
    )
    collision_penalty: float | None = Field(
        None, ge=-MAX_WEIGHT, le=0.0,
        description="R_C in this phase; null uses `reward.collision_penalty`.",
        **assumed("The paper has one R_C. The quickstart sets −0.5 in phases 2–3, where α falls to 0.25 and "
                  "a collision at −1 taught the agent to stand still (measured in docs/training.md)."),
    )


def _paper_curriculum() -> list[PhaseSpec]:
    return [
        PhaseSpec(name="geometric", weights={"geometric": 1.0}, steps=50_000),
        PhaseSpec(name="object-aware", weights={"geometric": 0.25, "objects": 0.75}, steps=50_000),
        PhaseSpec(
            name="semantic",
            weights={"geometric": 0.25, "objects": 0.75, "semantic": 2.0},
            steps=50_000,
        ),
    ]


class TrainSpec(StrictModel):
    """Run control while training."""

    checkpoint_every: int = Field(
        5000, ge=1, le=MAX_STEPS, description="Write a checkpoint every N env steps.",
        **assumed("At ~100 steps/s a crash loses under a minute.", unit="steps"),
    )
    keep_checkpoints: int = Field(
        3, ge=1, le=1000, description="Periodic checkpoints kept (phase ends are kept).",
        **assumed("A damaged latest checkpoint can fall back to an older one; phase checkpoints are always kept."),
    )
    save_buffer: bool = Field(
        True, description="Include the replay buffer in checkpoints.",
        **assumed("A resume without the buffer restarts learning from an empty buffer and is not the same "
                  "run; about 55 MB per 100 000 transitions is cheap on disk."),
    )
    log_every: int = Field(
        500, ge=1, le=MAX_STEPS, description="Write scalars every N env steps.",
        **assumed("A few seconds at ~100 steps/s: smooth loss means, and 300 interval records in a "
                  "150 000-step run.", unit="steps"),
    )
    tensorboard: bool = Field(
        True, description="Write TensorBoard event files.",
        **assumed("The paper's curves, viewable without code; the same values are in `metrics.jsonl`."),
    )
    env_workers: int | Literal["auto"] = Field(
        0,
        description="Env worker processes that step while the learner updates: 0 steps the env "
        "in the training process (no overlap); N ≥ 1 overlaps env steps with updates, acting with "
        "a policy N env steps' updates old; `auto`: one per core and two more, at most 16 (docs/training.md).",
        **assumed("0 keeps every run reproducible as it was (with workers the policy acts staler: a different "
                  "run) and needs no `spawn` guard in user scripts; `auto` is the fast setting (cores + 2 "
                  "measured in docs/benchmarks.md).", unit="processes"),
    )

    val_every: int = Field(
        0, ge=0, le=MAX_STEPS,
        description="Evaluate the agent (greedy) on the `val` scenes every N env steps of each phase and "
        "at its end; log the results, keep each phase's best checkpoint by `val_measure` "
        "(checkpoints/best-phase-<k>.pt) and film one episode per evaluation (val/). 0: off.",
        **assumed("Off keeps a run's cost as it was; the evaluation runs on an env of its own and changes "
                  "nothing the training does (docs/training.md).", unit="steps", added=True),
    )
    val_episodes: int = Field(
        1, ge=1, le=100, description="Start poses per val scene in each periodic evaluation.",
        **assumed("One pose on each val room keeps an evaluation to a few seconds per room.", unit="poses",
                  added=True),
    )
    val_measure: Literal["coverage", "coverage_auc", "unique_instances", "instance_confidence"] = Field(
        "coverage", description="The measure (higher is better) that picks each phase's best checkpoint.",
        **assumed("Coverage is what exploration is judged by first; the rule is fixed before test is seen.",
                  added=True),
    )
    val_video: bool = Field(
        True, description="Film the first val episode of each periodic evaluation (RUN/val/phase-<k>-step-<N>.webm; with train.tensorboard, also a GIF under val/video).",
        **assumed("One short video per evaluation shows what the numbers measure.", added=True),
    )

    @field_validator("env_workers", mode="before")
    @classmethod
    def _workers_count_or_auto(cls, value: Any) -> Any:
        return worker_count(value)
