"""The periodic evaluation on ``val`` while a run trains (``train.val_every``).

Every ``val_every`` env steps of a phase, and at its end, the current agent acts greedily on
the ``val`` scenes (``train.val_episodes`` start poses each, the spec's ``eval`` steps and
detections) in an env of the evaluation's own: the training env, its episodes, the replay
buffer and the global RNGs are not touched, so the training run is the same with it as without
(``tests/training/test_valeval.py``). Each evaluation:

* appends a ``{"type": "val", ...}`` record to ``metrics.jsonl`` (coverage, instances, the
  query rate, the chosen measure) and the same as TensorBoard scalars under ``val/``;
* keeps the phase's best checkpoint by ``train.val_measure`` (higher is better) as
  ``checkpoints/best-phase-<k>.pt``, with what it scored in ``checkpoints/best.json``; the rule
  is fixed in the spec before any test room is seen;
* films its first episode (``train.val_video``) into ``val/phase-<k>-step-<N>.webm`` and, with
  ``train.tensorboard``, into TensorBoard's image tab as an animated GIF (``val/video``, scaled
  to 480 pixels across, at most 50 frames).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from semx.training import checkpoints as ckpt
from semx.training.events import Callback, StepEvent

if TYPE_CHECKING:
    from semx.spec import RunSpec
    from semx.training.callbacks import CheckpointCallback, MetricsLogger
    from semx.training.run_folder import RunFolder
    from semx.training.trainer import Trainer

BEST = "best.json"


class ValEvaluation(Callback):
    """See the module doc."""

    def __init__(self, run: RunFolder, spec: RunSpec, checkpoints: CheckpointCallback,
                 metrics: MetricsLogger | None = None):
        self.run, self.spec, self.checkpoints, self.metrics = run, spec, checkpoints, metrics
        t = spec.train
        self.every, self.measure, self.video = int(t.val_every), t.val_measure, bool(t.val_video)
        self.env: Any = None
        self.plan: Any = None
        self.detector: Any = None
        self.best: dict[str, dict[str, Any]] = _read_best(run.checkpoints / BEST)

    def on_train_start(self, trainer: Trainer) -> None:
        from semx.composition import run_detects_always
        from semx.env import make_env, unwrap_env
        from semx.evaluation.episodes import EvalPlan, measuring_detector

        spec = self.spec
        self.env = make_env(spec, str(self.run.path), detect_always=run_detects_always(spec))
        e = spec.eval
        self.plan = EvalPlan(list(unwrap_env(self.env).scene.resolve("val")), spec.train.val_episodes,
                             int(e.max_steps or spec.env.max_steps), int(e.seed), float(e.visibility_m), e.detections)
        self.detector = measuring_detector(self.env, spec, self.plan)

    def on_step(self, trainer: Trainer, event: StepEvent) -> bool:
        if self.every and event.phase_step % self.every == 0 and event.phase_step < event.phase_steps:
            self.evaluate(trainer, event.phase_index)
        return True

    def on_phase_end(self, trainer: Trainer, phase_index: int) -> None:
        self.evaluate(trainer, phase_index)

    def on_train_end(self, trainer: Trainer, result: Any) -> None:
        if self.env is not None:
            self.env.close()
            self.env = None

    def evaluate(self, trainer: Trainer, phase_index: int) -> dict[str, float]:
        """One evaluation of the agent as it is now; its values (also logged)."""
        from semx.env import unwrap_env
        from semx.evaluation.episodes import AgentPolicy, record_context, run_episode

        spec, plan = self.spec, self.plan
        weights = dict(spec.curriculum[phase_index].weights)
        unwrap_env(self.env).set_phase(weights, scenes=plan.scenes, max_steps=plan.max_steps)
        policy = AgentPolicy(trainer.agent, f"phase-{phase_index + 1}")
        step = trainer.global_step
        records: list[Any] = []
        for scene_id in plan.scenes:
            for ep in range(plan.episodes):
                stem = None
                if self.video and not records:
                    stem = str(self.run.path / "val" / f"phase-{phase_index + 1}-step-{step:09d}")
                rec, _ = run_episode(self.env, policy, plan, scene_id, ep, f"Phase {phase_index + 1}",
                                     phase=phase_index + 1, measure=self.detector, video=stem,
                                     on_frames=self._to_tensorboard(step), **record_context(spec))
                records.append(rec)
        n = len(records)
        values = {key: sum(float(getattr(r, key)) for r in records) / n
                  for key in ("coverage", "unique_instances", "vlm_query_rate", self.measure)}
        if self.metrics is not None:
            self.metrics.record({"type": "val", "step": step, "phase": phase_index, "episodes": n,
                                 "measure": self.measure, **values})
            self.metrics.scalars(step, {f"val/{k}": v for k, v in values.items()})
        self._keep_best(trainer, phase_index, step, values[self.measure])
        return values

    def _to_tensorboard(self, step: int) -> Any:
        """What hands the filmed episode to TensorBoard (``val/video``), where it is switched on."""
        metrics = self.metrics
        if metrics is None or metrics.writer is None:
            return None
        return lambda frames, fps: metrics.video("val/video", frames, step, fps)

    def _keep_best(self, trainer: Trainer, phase_index: int, step: int, value: float) -> None:
        key = str(phase_index + 1)
        if key in self.best and value <= float(self.best[key]["value"]):
            return
        payload = self.checkpoints._payload(trainer, include_buffer=False)
        payload["phase"] = {"number": phase_index + 1, "name": self.spec.curriculum[phase_index].name,
                            "best_of": self.measure, "value": value, "step": step}
        ckpt.save_atomic(payload, self.run.checkpoints / f"best-phase-{key}.pt")
        self.best[key] = {"step": step, "value": value, "measure": self.measure}
        _write_best(self.run.checkpoints / BEST, self.best)


def _read_best(path: Path) -> dict[str, dict[str, Any]]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return {}
    return data if isinstance(data, dict) else {}


def _write_best(path: Path, best: dict[str, dict[str, Any]]) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(best, indent=1) + "\n", encoding="utf-8")
    os.replace(tmp, path)
