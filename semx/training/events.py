"""What flows out of the training loop, and the hook interface around it: torch-free, so that
a command line tool can subclass :class:`Callback` (a progress display) without importing
torch. The callbacks themselves are in :mod:`semx.training.callbacks`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from semx.training.trainer import Trainer


@dataclass
class EpisodeStats:
    """One finished episode, as the collector saw it."""

    index: int
    phase: int
    length: int
    reward: float  # summed reward under the phase's weights
    terms: dict[str, float]  # summed raw term per layer
    collisions: int
    vlm_queries: int
    detector_calls: int
    terminated: bool
    scene: str = ""
    #: each layer metric of the episode, ``{"<layer>/<metric>": {"sum": s, "mean": m}}``; the mean
    #: is over the steps that reported the metric (some report only on a query)
    layers: dict[str, dict[str, float]] = field(default_factory=dict)
    vlm_failures: int = 0  # queries of the episode whose VlmResult was not ok


@dataclass
class StepResult:
    """What one collector step did."""

    reward: float
    collided: bool
    vlm_queried: bool
    episode: EpisodeStats | None  # set when this step ended an episode
    vlm_error: str | None = None  # the failed query's error kind ("internal", "http_401", ...)
    repaired: dict[str, int] = field(default_factory=dict)  # what the env repaired this step, by kind


class StopNow(BaseException):
    """Raised by a signal handler to stop at once, wherever the run is (a second Ctrl-C).

    A ``BaseException`` like ``KeyboardInterrupt``, so that no ``except Exception`` of a plugin or
    library swallows it. :attr:`Trainer.between_steps` says whether the state it leaves behind is
    one a checkpoint may hold."""

    def __init__(self, signum: int):
        self.signum = int(signum)
        super().__init__(f"signal {signum}")


@dataclass
class StepEvent:
    """What ``Callback.on_step`` sees after each env step (and the learner's updates)."""

    global_step: int
    phase_index: int
    phase_step: int
    phase_steps: int
    result: StepResult
    losses: dict[str, float] | None  # the last update's losses, None if no update ran
    noise_scale: float  # the exploration noise's sigma; NaN for a learner without one (PPO samples)


@dataclass
class TrainResult:
    """How a :meth:`Trainer.run` ended."""

    global_step: int
    phase_index: int  # phases completed
    completed: bool
    interrupted: bool
    episodes: int
    wall_s: float
    error: str | None = None  # why training stopped by itself (a non-finite loss), else None
    #: why the run's inputs were broken beyond the spec's limits (``vlm.max_failure_share``,
    #: ``scene.max_repaired_share``), set at the end by the run folder's checks; else None
    degraded_reason: str | None = None
    #: the imitation steps done when a stop ended the run during ``agent.imitation`` (no
    #: checkpoint is written then: a resume imitates again from its first step); else None
    imitation_stopped: int | None = None

    @property
    def status(self) -> str:
        """How ``metadata.json`` records this end: ``failed`` (:attr:`error`), ``interrupted``,
        ``degraded`` (completed, but :attr:`degraded_reason`) or ``completed``."""
        if self.error:
            return "failed"
        if not self.completed:
            return "interrupted"
        return "degraded" if self.degraded_reason else "completed"


class Callback:
    """Hooks around the curriculum loop. Override what you need."""

    def on_train_start(self, trainer: Trainer) -> None: ...

    def on_phase_start(self, trainer: Trainer, phase_index: int) -> None: ...

    def on_step(self, trainer: Trainer, event: StepEvent) -> bool:
        return True

    def on_phase_end(self, trainer: Trainer, phase_index: int) -> None: ...

    def on_imitation(self, trainer: Trainer, done: int, total: int) -> bool | None:
        """``agent.imitation`` has run ``done`` of its ``total`` env steps (before the first
        phase). Return False to stop the run: the imitation is dropped and no checkpoint is
        written, so a resume imitates again from its first step."""
        return None

    def on_imitation_end(self, trainer: Trainer, rounds: list[dict[str, Any]]) -> None:
        """``agent.imitation`` is done: one stats dict per DAgger round."""

    def on_train_end(self, trainer: Trainer, result: TrainResult) -> None: ...
