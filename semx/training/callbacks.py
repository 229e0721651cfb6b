"""The callbacks of a run: stopping on a signal, checkpoints, metrics, and the run's health.

:func:`run_callbacks` gives a run folder's own (metrics and TensorBoard, checkpoints, the verdict
on the run's health); :func:`semx.training.run_training.train` adds :class:`HealthWarning` and
:class:`StopOnSignal`. The hook interface they implement is :class:`semx.training.events.Callback`.
"""

from __future__ import annotations

import json
import math
import signal
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

from semx.training import checkpoints as ckpt
from semx.training.events import Callback, StepEvent, StopNow, TrainResult
from semx.training.health import degraded_reason, health_metadata, health_scalars, run_health, vlm_error_kinds
from semx.training.run_folder import DISK_ERRNOS, DiskError, RunFolder, disk_reason, vlm_stats

if TYPE_CHECKING:
    import numpy as np

    from semx.spec import RunSpec
    from semx.training.trainer import Trainer


class StopOnSignal(Callback):
    """SIGINT/SIGTERM ask the run to stop after the current step (a checkpoint is then written).

    The first signal also makes a VLM request that waits give up at once
    (:func:`semx.vlm.cancel_requests`), so the step ends within a fraction of a second. Each
    further signal raises :class:`StopNow` wherever the run is, and :func:`semx.training.run_training.train`
    stops at once; while :attr:`muted` (the last small writes) a signal is only counted. A
    signal that arrives ignored (``SIG_IGN``: a job started in the background of a
    non-interactive shell inherits SIGINT so) is left ignored, as the shell meant; SIGTERM then
    stops the run."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.count = 0
        self.muted = False
        self.previous: dict[int, Any] = {}
        self.ignored: list[int] = []

    def install(self) -> None:
        from semx.vlm import clear_cancel

        clear_cancel()
        for sig in (signal.SIGINT, signal.SIGTERM):
            if signal.getsignal(sig) is signal.SIG_IGN:
                self.ignored.append(sig)
                continue
            self.previous[sig] = signal.signal(sig, self._handle)

    def restore(self) -> None:
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
        self.previous = {}

    def _handle(self, signum: int, frame: Any) -> None:
        from semx.vlm import cancel_requests

        self.count += 1
        if self.signum is None:
            self.signum = signum
            cancel_requests()
            return
        if not self.muted:
            raise StopNow(signum)

    def on_step(self, trainer: Trainer, event: StepEvent) -> bool:
        return self.signum is None

    def on_imitation(self, trainer: Trainer, done: int, total: int) -> bool:
        return self.signum is None


class CheckpointCallback(Callback):
    """Step checkpoints every N env steps, at each phase end and on a stop; phase checkpoints."""

    def __init__(self, run: RunFolder, every: int, keep: int, save_buffer: bool = True):
        self.run, self.every, self.save_buffer = run, int(every), bool(save_buffer)
        self.manager = ckpt.CheckpointManager(run.checkpoints, keep=keep)
        self.last_saved = -1
        self.saved: list[Path] = []

    def _payload(self, trainer: Trainer, include_buffer: bool) -> dict[str, Any]:
        env = trainer.env
        head = ckpt.header(trainer.spec, env.observation_space.shape, env.action_space.shape, trainer.term_names)
        return {"header": head, **trainer.state_dict(include_buffer=include_buffer)}

    #: True while a checkpoint is being written (a second Ctrl-C then skips writing another)
    writing = False

    def _guarded(self, write: Any, what: str) -> Path:
        self.writing = True  # left True when a StopNow (a BaseException) cuts the write short
        try:
            path: Path = write()
        except OSError as err:
            self.writing = False
            if err.errno not in DISK_ERRNOS:
                raise
            kept = ckpt.step_checkpoints(self.run.checkpoints)
            last = f"the last one kept is {kept[-1].name}" if kept else "no step checkpoint was written before"
            raise DiskError(f"{self.run.checkpoints}: cannot write {what}: {disk_reason(err)} "
                            f"({err.strerror or err}); {last}") from None
        except Exception:
            self.writing = False
            raise
        self.writing = False
        return path

    def save(self, trainer: Trainer, include_buffer: bool | None = None) -> Path:
        buffer = self.save_buffer if include_buffer is None else include_buffer
        path = self._guarded(lambda: self.manager.save_step(self._payload(trainer, buffer), trainer.global_step),
                             f"the step-{trainer.global_step} checkpoint")
        self.last_saved = trainer.global_step
        self.saved.append(path)
        return path

    def on_step(self, trainer: Trainer, event: StepEvent) -> bool:
        # the last step of a phase is saved by on_phase_end, with the phase counted as done
        if event.global_step % self.every == 0 and event.phase_step < event.phase_steps:
            self.save(trainer)
        return True

    def on_imitation_end(self, trainer: Trainer, rounds: list[dict[str, Any]]) -> None:
        # a step-0 checkpoint that records the imitation done: a run stopped before its first
        # step checkpoint resumes from here instead of imitating again
        self.save(trainer)

    def on_phase_end(self, trainer: Trainer, phase_index: int) -> None:
        payload = self._payload(trainer, include_buffer=False)
        payload["phase"] = {"number": phase_index + 1, "name": trainer.spec.curriculum[phase_index].name}
        self.saved.append(self._guarded(lambda: self.manager.save_phase(payload, phase_index + 1),
                                        f"the phase-{phase_index + 1} checkpoint"))
        if self.last_saved != trainer.global_step:
            self.save(trainer)

    def on_train_end(self, trainer: Trainer, result: TrainResult) -> None:
        if result.imitation_stopped is not None:
            return  # a half-done imitation is not a state to resume from: the resume imitates again
        if self.last_saved != trainer.global_step:
            self.save(trainer)


def layer_scalars(layers: dict[str, dict[str, float]]) -> dict[str, float]:
    """TensorBoard tags of an episode's layer metrics: ``layers/<layer>/<metric>/sum`` and ``/mean``."""
    return {f"layers/{key}/{kind}": float(value) for key, stat in layers.items() for kind, value in stat.items()}


class MetricsLogger(Callback):
    """Episode and interval records in ``metrics.jsonl``; the same as TensorBoard scalars."""

    def __init__(self, run: RunFolder, log_every: int, tensorboard: bool = True, purge_step: int | None = None):
        self.run, self.log_every = run, int(log_every)
        self.file = open(run.metrics_path, "a", encoding="utf-8")
        self.writer = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter  # imported only when switched on

            self.writer = SummaryWriter(str(run.tensorboard), purge_step=purge_step)
        self._window_reset(time.perf_counter(), 0)

    def _window_reset(self, t: float, step: int) -> None:
        self.t0, self.step0 = t, step
        self.losses: dict[str, list[float]] = {}
        self.queries = self.collisions = 0

    def _record(self, record: dict[str, Any]) -> None:
        try:
            self.file.write(json.dumps(record) + "\n")
            self.file.flush()
        except OSError as err:
            if err.errno not in DISK_ERRNOS:
                raise
            raise DiskError(f"{self.run.metrics_path}: cannot write: {disk_reason(err)} "
                            f"({err.strerror or err})") from None

    def _scalars(self, step: int, values: dict[str, float]) -> None:
        if self.writer is not None:
            for key, value in values.items():
                self.writer.add_scalar(key, value, step)

    def record(self, record: dict[str, Any]) -> None:
        """Append ``record`` to ``metrics.jsonl`` (for other callbacks, e.g. the val evaluation)."""
        self._record(record)

    def scalars(self, step: int, values: dict[str, float]) -> None:
        """The same values as TensorBoard scalars at ``step``."""
        self._scalars(step, values)

    def video(self, tag: str, frames: Sequence[np.ndarray], step: int, fps: float = 5.0) -> None:
        """An episode's frames as an animated GIF in TensorBoard's image tab at ``step`` (the
        summary torch's ``add_video`` writes; that needs moviepy 1's ``moviepy.editor``, which
        moviepy 2 removed, so semx encodes the GIF itself)."""
        if self.writer is None or not frames:
            return
        from tensorboard.compat.proto.summary_pb2 import Summary

        from semx.video import gif_bytes

        gif = gif_bytes(frames, fps)
        h, w = _gif_size(gif)
        image = Summary.Image(height=h, width=w, colorspace=3, encoded_image_string=gif)
        writer: Any = self.writer  # add_video's own route: the file writer takes a ready summary
        writer._get_file_writer().add_summary(Summary(value=[Summary.Value(tag=tag, image=image)]), step)

    def on_train_start(self, trainer: Trainer) -> None:
        # a resumed run's first window starts at its checkpoint, not at step 0
        self._window_reset(time.perf_counter(), trainer.global_step)

    def on_phase_start(self, trainer: Trainer, phase_index: int) -> None:
        kind = "phase_start" if trainer.phase_step == 0 else "phase_resume"
        self._record({"type": kind, "step": trainer.global_step, "phase": phase_index,
                      "name": trainer.spec.curriculum[phase_index].name})

    def on_step(self, trainer: Trainer, event: StepEvent) -> bool:
        step, res = event.global_step, event.result
        self.queries += int(res.vlm_queried)
        self.collisions += int(res.collided)
        if event.losses:
            for k, v in event.losses.items():
                self.losses.setdefault(k, []).append(v)
        ep = res.episode
        if ep is not None:
            self._record({"type": "episode", "step": step, "phase": ep.phase, "episode": ep.index,
                          "return": ep.reward, "length": ep.length, "collisions": ep.collisions,
                          "vlm_queries": ep.vlm_queries, "vlm_failures": ep.vlm_failures,
                          "detector_calls": ep.detector_calls, "terms": ep.terms, "scene": ep.scene,
                          "layers": ep.layers})
            self._scalars(step, {"charts/episodic_return": ep.reward, "charts/episodic_length": ep.length,
                                 "charts/collisions": ep.collisions, "vlm/queries_per_episode": ep.vlm_queries,
                                 "vlm/failures_per_episode": ep.vlm_failures,
                                 **{f"reward_terms/{k}": v for k, v in ep.terms.items()},
                                 **layer_scalars(ep.layers)})
        if step % self.log_every == 0:
            now = time.perf_counter()
            n = max(step - self.step0, 1)
            values = {
                "charts/steps_per_second": n / max(now - self.t0, 1e-9),
                **({} if math.isnan(event.noise_scale) else {"charts/noise_sigma": event.noise_scale}),
                "charts/buffer_size": len(trainer.buffer),
                "charts/collision_rate": self.collisions / n,
                "vlm/query_rate": self.queries / n,
                **{f"losses/{k}": sum(v) / len(v) for k, v in self.losses.items()},
                **{f"vlm/{k}": v for k, v in vlm_stats(trainer).items()},
                **health_scalars(trainer),
            }
            self._record({"type": "scalars", "step": step, "phase": event.phase_index, **values})
            self._scalars(step, values)
            self._window_reset(now, step)
        return True

    def on_imitation_end(self, trainer: Trainer, rounds: list[dict[str, Any]]) -> None:
        for r in rounds:
            self._record({"type": "imitation", "step": trainer.global_step, **r})
            self._scalars(int(r["round"]), {f"imitation/{k}": float(r[k])
                                            for k in ("teacher_share", "agreement", "loss", "accuracy")})
        self._window_reset(time.perf_counter(), trainer.global_step)  # steps/s counts the curriculum's steps

    def on_phase_end(self, trainer: Trainer, phase_index: int) -> None:
        self._record({"type": "phase_end", "step": trainer.global_step, "phase": phase_index,
                      "name": trainer.spec.curriculum[phase_index].name})
        if self.writer is not None:
            self.writer.flush()

    def on_train_end(self, trainer: Trainer, result: TrainResult) -> None:
        self.close()

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None
        if not self.file.closed:
            self.file.close()


class HealthWarning(Callback):
    """Warns when the run's health is poor: once during the run when most VLM queries fail, and
    at the end (VLM failures, repaired frames).

    A failed query earns the semantic layer nothing, so a run whose every query fails (a bad
    key, a closed port, a backend that raises) would train a semantics-blind agent in silence.
    ``warn`` prints one line. The counts are the run's health (:mod:`semx.training.health`).
    """

    #: the mid-run warning needs this many queries this session, and this failure rate
    MIN_QUERIES = 10
    HIGH_RATE = 0.8
    #: the warning at the end needs this failure rate over the run (or any internal error)
    END_RATE = 0.5

    def __init__(self, warn: Any):
        self.warn = warn
        self.warned = False
        self.queries = self.failures = 0

    def on_step(self, trainer: Trainer, event: StepEvent) -> bool:
        res = event.result
        if res.vlm_queried:
            self.queries += 1
            self.failures += int(res.vlm_error is not None)
            if (not self.warned and self.queries >= self.MIN_QUERIES
                    and self.failures >= self.HIGH_RATE * self.queries):
                self.warned = True
                self.warn(f"warning: {self.failures} of the first {self.queries} VLM queries failed "
                          f"({vlm_error_kinds(trainer)}); a failed query earns the semantic layer nothing. "
                          "Training goes on; check vlm.plugin and vlm.params (key, base_url, server)")
        return True

    def on_train_end(self, trainer: Trainer, result: TrainResult) -> None:
        h = run_health(trainer)
        n, failed, internal = h.get("vlm_queries", 0), h.get("vlm_failures", 0), h.get("vlm_internal_errors", 0)
        if n and (failed >= self.END_RATE * n or internal):
            extra = f", {internal} of them raised inside the backend (vlm_internal_errors)" if internal else ""
            self.warn(f"warning: {failed} of {n} VLM queries of this run failed ({vlm_error_kinds(trainer)}){extra}; "
                      "counted in metadata.json (vlm_failures) and metrics.jsonl (vlm/results_failed)")
        bad = h.get("depth_nonfinite_frames", 0)
        seg = h.get("seg_replaced", 0)
        if bad or seg:
            self.warn(f"warning: the scene returned {bad} depth frames with NaN or infinite values "
                      f"({h.get('depth_nonfinite_pixels', 0)} pixels, repaired) and {seg} frames without a "
                      "usable segmentation (replaced by background); counted in metadata.json (observations)")


class HealthCheck(Callback):
    """Keeps the verdict on the run's health (:func:`~semx.training.health.degraded_reason`) current.

    At each phase end ``metadata.json`` gets the counters so far and ``degraded_reason`` where
    the health is beyond its limits (a run killed later still shows it); at the end the
    :class:`TrainResult` gets ``degraded_reason``, which makes its ``status`` ``degraded``."""

    def __init__(self, run: RunFolder):
        self.run = run

    def on_phase_end(self, trainer: Trainer, phase_index: int) -> None:
        try:
            self.run.write_metadata(trainer.spec, trainer, global_step=trainer.global_step,
                                    phases_completed=trainer.phase_index, **health_metadata(trainer))
        except OSError as err:
            if err.errno not in DISK_ERRNOS:
                raise
            raise DiskError(f"{self.run.metadata_path}: cannot write: {disk_reason(err)} "
                            f"({err.strerror or err})") from None

    def on_train_end(self, trainer: Trainer, result: TrainResult) -> None:
        result.degraded_reason = degraded_reason(trainer.spec, trainer)


def run_callbacks(run: RunFolder, spec: RunSpec, purge_step: int | None = None) -> list[Callback]:
    """The run folder's own callbacks: metrics/TensorBoard, checkpoints, then the verdict on its health."""
    t = spec.train
    metrics = MetricsLogger(run, t.log_every, tensorboard=t.tensorboard, purge_step=purge_step)
    checkpoints = CheckpointCallback(run, t.checkpoint_every, t.keep_checkpoints, save_buffer=t.save_buffer)
    out: list[Callback] = [metrics, checkpoints]
    if t.val_every:
        from semx.training.valeval import ValEvaluation

        out.append(ValEvaluation(run, spec, checkpoints, metrics))
    return out + [HealthCheck(run)]


def _gif_size(gif: bytes) -> tuple[int, int]:
    """(height, width) from a GIF's logical screen descriptor."""
    return int.from_bytes(gif[8:10], "little"), int.from_bytes(gif[6:8], "little")
