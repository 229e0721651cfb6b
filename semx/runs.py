"""Run folders and the callbacks that write into them.

``<output_dir>/<name>/`` holds::

    spec.yaml        the fully resolved spec, exactly (a spec holds no secrets, see below)
    metadata.json    versions, renderer, seed, spec hash, git revision, status
    metrics.jsonl    one JSON record per episode, per log interval and per phase end
    tb/              TensorBoard events: charts/, losses/, reward_terms/, vlm/
    checkpoints/     step-<n>.pt (resume) and phase-<k>.pt (evaluation)

Nothing secret is written: a spec cannot hold a secret (validation refuses plugin params named
like one, :data:`semx.spec.SECRET_PARAM_NAMES`; keys come from environment variables named by
``*_env`` params), so ``spec.yaml`` is the resolved spec unchanged and loads back to the same
``spec_hash``. The command line is not recorded.
"""

from __future__ import annotations

import json
import os
import platform
import re
import subprocess
import time
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

from semx import checkpoint as ckpt
from semx.errors import RunError
from semx.spec import RunSpec, dump_spec, load_spec
from semx.train import Callback, StepEvent, Trainer, TrainResult

SPEC_FILE = "spec.yaml"
METADATA_FILE = "metadata.json"
METRICS_FILE = "metrics.jsonl"


def vlm_backend(trainer: Any) -> Any:
    """The env's VLM backend once built, else None (plain gymnasium envs have none)."""
    base = getattr(trainer.env, "unwrapped", trainer.env)
    return getattr(base, "vlm", None)


def vlm_stats(trainer: Any) -> dict[str, float]:
    """The VLM backend's ``stats()`` (cost, failures, retries, latency, cache hits/misses), or ``{}``."""
    backend = vlm_backend(trainer)
    stats = getattr(backend, "stats", None)
    if not callable(stats):
        return {}
    out: dict[str, float] = {}
    for k, v in dict(stats()).items():
        try:
            out[str(k)] = float(v)
        except (TypeError, ValueError):
            continue
    return out


def _version(dist: str) -> str | None:
    try:
        return importlib_metadata.version(dist)
    except importlib_metadata.PackageNotFoundError:
        return None


def git_revision() -> str | None:
    """The git commit of the semx source tree, when it is a checkout."""
    root = Path(__file__).resolve().parents[1]
    if not (root / ".git").exists():
        return None
    try:
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=5, check=False)
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    rev = out.stdout.strip()
    if not rev:
        return None
    return rev + ("-dirty" if dirty.stdout.strip() else "")


def plugin_versions(spec: RunSpec) -> dict[str, str]:
    """``{"kind/name": "dist version"}`` for every plugin the spec uses."""
    from semx.registry import Registry

    registry = Registry()
    used = [("scene", spec.scene.plugin), ("detector", spec.detector.plugin), ("vlm_backend", spec.vlm.plugin)]
    used += [("reward_layer", layer.plugin_name) for layer in spec.reward.layers]
    out: dict[str, str] = {}
    for kind, name in used:
        try:
            info = registry.info(kind, name)
            out[f"{kind}/{name}"] = f"{info.dist} {info.version}"
        except Exception:  # an unknown plugin was reported by validation already
            out[f"{kind}/{name}"] = "unknown"
    return out


def _write_json_atomic(path: Path, data: Any) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n", encoding="utf-8")
    os.replace(tmp, path)


class RunFolder:
    """One run's folder on disk."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    spec_path = property(lambda self: self.path / SPEC_FILE)
    metadata_path = property(lambda self: self.path / METADATA_FILE)
    metrics_path = property(lambda self: self.path / METRICS_FILE)
    checkpoints = property(lambda self: self.path / "checkpoints")
    tensorboard = property(lambda self: self.path / "tb")

    @staticmethod
    def default_name(spec: RunSpec, source: str | None) -> str:
        stem = Path(source).stem if source else "quickstart"
        return spec.name or f"{stem}-{time.strftime('%Y%m%d-%H%M%S')}"

    @classmethod
    def new(cls, spec: RunSpec, name: str, output_dir: str | Path | None = None) -> "RunFolder":
        """The folder a new run would get; refuses a bad name or an existing run. Writes nothing."""
        if not re.fullmatch(r"[A-Za-z0-9_.\-]+", name):
            raise RunError(f"--name {name!r}: use letters, digits, '.', '_' or '-' only")
        run = cls(Path(output_dir or spec.output_dir) / name)
        if run.path.exists() and any(run.path.iterdir()):
            raise RunError(f"{run.path}: a run folder already exists; continue it with "
                           f"`semx train --resume {run.path}` or pick another --name")
        return run

    @classmethod
    def create(cls, spec: RunSpec, name: str, output_dir: str | Path | None = None,
               checked: bool = False) -> "RunFolder":
        """Make ``<output_dir>/<name>/`` and write the resolved spec; refuse an existing run.

        ``checked``: :meth:`new` already refused an existing run before the env was built (the
        env may have put its VLM cache file into the folder since)."""
        run = cls(Path(output_dir or spec.output_dir) / name) if checked else cls.new(spec, name, output_dir)
        run.checkpoints.mkdir(parents=True, exist_ok=True)
        dump_spec(spec, run.spec_path)
        return run

    @classmethod
    def find(cls, run: str | Path, output_dir: str | Path = "runs") -> "RunFolder":
        """A run given as a folder, or as a name under ``output_dir``."""
        for candidate in (Path(run), Path(output_dir) / str(run)):
            if (candidate / SPEC_FILE).is_file():
                return cls(candidate)
        raise RunError(f"{run}: not a run folder (no {SPEC_FILE} in it, nor under {output_dir}/)")

    def load_spec(self) -> RunSpec:
        return load_spec(self.spec_path)

    def write_metadata(self, spec: RunSpec, trainer: Trainer, **extra: Any) -> dict[str, Any]:
        meta: dict[str, Any] = {}
        if self.metadata_path.is_file():
            meta = json.loads(self.metadata_path.read_text(encoding="utf-8"))
        meta.update({
            "name": self.path.name,
            "created": meta.get("created", time.strftime("%Y-%m-%dT%H:%M:%S%z")),
            "versions": {d: _version(d) for d in ("semx", "torch", "pybullet", "numpy", "gymnasium")},
            "python": platform.python_version(),
            "plugins": plugin_versions(spec),
            "renderer": str(getattr(trainer.env, "renderer", None) or spec.env.renderer),
            "seed": spec.seed,
            "spec_hash": spec.spec_hash(),
            "git_revision": git_revision(),
            "obs_shape": list(trainer.env.observation_space.shape),
            "action_shape": list(trainer.env.action_space.shape),
            "reward_terms": list(trainer.term_names),
            "phases": [{"name": p.name, "steps": p.steps, "weights": dict(p.weights)} for p in spec.curriculum],
            "buffer_bytes_per_transition": round(trainer.buffer.bytes_per_transition(), 1),
        })
        meta.update(extra)
        _write_json_atomic(self.metadata_path, meta)
        return meta

    def truncate_metrics(self, after_step: int) -> None:
        """Drop metric records past ``after_step`` (what a crashed run logged after its checkpoint)."""
        if not self.metrics_path.is_file():
            return
        keep = []
        for line in self.metrics_path.read_text(encoding="utf-8").splitlines():
            try:
                if int(json.loads(line).get("step", 0)) <= after_step:
                    keep.append(line)
            except (ValueError, AttributeError):
                continue
        tmp = self.metrics_path.with_name(".metrics.tmp")
        tmp.write_text("".join(k + "\n" for k in keep), encoding="utf-8")
        os.replace(tmp, self.metrics_path)


# --------------------------------------------------------------------------------------------
# Callbacks that write into the run folder
# --------------------------------------------------------------------------------------------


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

    def save(self, trainer: Trainer) -> Path:
        path = self.manager.save_step(self._payload(trainer, self.save_buffer), trainer.global_step)
        self.last_saved = trainer.global_step
        self.saved.append(path)
        return path

    def on_step(self, trainer: Trainer, event: StepEvent) -> bool:
        # the last step of a phase is saved by on_phase_end, with the phase counted as done
        if event.global_step % self.every == 0 and event.phase_step < event.phase_steps:
            self.save(trainer)
        return True

    def on_phase_end(self, trainer: Trainer, phase_index: int) -> None:
        payload = self._payload(trainer, include_buffer=False)
        payload["phase"] = {"number": phase_index + 1, "name": trainer.spec.curriculum[phase_index].name}
        self.saved.append(self.manager.save_phase(payload, phase_index + 1))
        if self.last_saved != trainer.global_step:
            self.save(trainer)

    def on_train_end(self, trainer: Trainer, result: TrainResult) -> None:
        if self.last_saved != trainer.global_step:
            self.save(trainer)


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
        self.file.write(json.dumps(record) + "\n")
        self.file.flush()

    def _scalars(self, step: int, values: dict[str, float]) -> None:
        if self.writer is not None:
            for key, value in values.items():
                self.writer.add_scalar(key, value, step)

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
                          "vlm_queries": ep.vlm_queries, "detector_calls": ep.detector_calls,
                          "terms": ep.terms, "scene": ep.scene})
            self._scalars(step, {"charts/episodic_return": ep.reward, "charts/episodic_length": ep.length,
                                 "charts/collisions": ep.collisions, "vlm/queries_per_episode": ep.vlm_queries,
                                 **{f"reward_terms/{k}": v for k, v in ep.terms.items()}})
        if step % self.log_every == 0:
            now = time.perf_counter()
            n = max(step - self.step0, 1)
            values = {
                "charts/steps_per_second": n / max(now - self.t0, 1e-9),
                "charts/noise_sigma": event.noise_scale,
                "charts/buffer_size": len(trainer.buffer),
                "charts/collision_rate": self.collisions / n,
                "vlm/query_rate": self.queries / n,
                **{f"losses/{k}": sum(v) / len(v) for k, v in self.losses.items()},
                **{f"vlm/{k}": v for k, v in vlm_stats(trainer).items()},
            }
            self._record({"type": "scalars", "step": step, "phase": event.phase_index, **values})
            self._scalars(step, values)
            self._window_reset(now, step)
        return True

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


# --------------------------------------------------------------------------------------------
# Starting and resuming
# --------------------------------------------------------------------------------------------


def prepare_resume(run: RunFolder, trainer: Trainer, skipped: list[tuple[Path, str]] | None = None) -> Path | None:
    """Load the run's last good checkpoint into ``trainer``; ``None`` when it has none yet.

    Damaged newer checkpoints that were passed over are appended to ``skipped`` as ``(path, reason)``.
    """
    found = ckpt.load_latest(run.checkpoints, skipped)
    if found is None:
        if ckpt.step_checkpoints(run.checkpoints):
            raise ckpt.CheckpointError(f"{run.checkpoints}: no readable checkpoint to resume from")
        run.truncate_metrics(0)  # stopped before its first checkpoint: start over
        return None
    data, path = found
    env = trainer.env
    ckpt.check_fits(data, env.observation_space.shape, env.action_space.shape, source=str(path))
    if list(data["header"]["term_names"]) != list(trainer.term_names):
        raise ckpt.CheckpointError(f"{path}: reward layers {data['header']['term_names']} differ "
                                   f"from the spec's {trainer.term_names}")
    trainer.load_state_dict(data)
    run.truncate_metrics(trainer.global_step)
    return path


def run_callbacks(run: RunFolder, spec: RunSpec, purge_step: int | None = None) -> list[Callback]:
    """The run folder's own callbacks: metrics/TensorBoard, then checkpoints."""
    t = spec.train
    return [
        MetricsLogger(run, t.log_every, tensorboard=t.tensorboard, purge_step=purge_step),
        CheckpointCallback(run, t.checkpoint_every, t.keep_checkpoints, save_buffer=t.save_buffer),
    ]
