"""Run folders and the callbacks that write into them.

``<output_dir>/<name>/`` holds::

    spec.yaml        the fully resolved spec, exactly (a spec holds no secrets, see below)
    metadata.json    versions, renderer, seed, spec hash, git revision, status (and
                     degraded_reason where the run's inputs were broken: degraded_reason())
    metrics.jsonl    one JSON record per episode, per log interval and per phase end
    tb/              TensorBoard events: charts/, losses/, reward_terms/, vlm/
    checkpoints/     step-<n>.pt (resume) and phase-<k>.pt (evaluation)

Nothing secret is written: a spec cannot hold a secret (validation refuses plugin params named
like one, :data:`semx.spec.SECRET_PARAM_NAMES`; keys come from environment variables named by
``*_env`` params), so ``spec.yaml`` is the resolved spec unchanged and loads back to the same
``spec_hash``. The command line is not recorded.
"""

from __future__ import annotations

import errno
import json
import os
import platform
import re
import subprocess
import time
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

from semx.errors import CheckpointError, RunError
from semx.spec import RunSpec, dump_spec, load_spec
from semx.training import checkpoints as ckpt
from semx.training.callbacks import Callback, StepEvent, TrainResult

if TYPE_CHECKING:
    from semx.training.trainer import Trainer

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


def plugin_versions(spec: RunSpec, registry: Any = None) -> dict[str, str]:
    """``{"kind/name": "dist version"}`` for every plugin the spec uses (looked up in the run's
    own registry when given)."""
    if registry is None:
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


class DiskError(RunError):
    """The run folder cannot be written (full, read-only, gone): what was being written, why,
    and which checkpoint is the last one kept."""

    exit_code = 1


#: errnos of a disk that refuses writes: full, read-only, over quota, a file over its size limit
DISK_ERRNOS = frozenset({errno.ENOSPC, errno.EROFS, errno.EDQUOT, errno.EFBIG, errno.EACCES, errno.EPERM, errno.EIO})


def disk_reason(err: OSError) -> str:
    return {errno.ENOSPC: "the disk is full", errno.EROFS: "the file system is read-only",
            errno.EDQUOT: "the disk quota is used up", errno.EFBIG: "the file size limit is reached",
            errno.EIO: "an I/O error"}.get(err.errno or 0, err.strerror or str(err))


def _write_json_atomic(path: Path, data: Any) -> None:
    text = json.dumps(data, indent=2, sort_keys=False) + "\n"
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except OSError as err:
        tmp.unlink(missing_ok=True)
        if err.errno != errno.ENOSPC or not path.is_file():
            raise
        # a full disk has no room for a second copy; the file is rewritten in place, in the
        # blocks its old content frees (a crash now could tear it: only done when nothing else can)
        with open(path, "r+", encoding="utf-8") as fh:
            fh.truncate(0)
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())


class RunFolder:
    """One run's folder on disk."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    spec_path = property(lambda self: self.path / SPEC_FILE)
    metadata_path = property(lambda self: self.path / METADATA_FILE)
    metrics_path = property(lambda self: self.path / METRICS_FILE)
    checkpoints = property(lambda self: self.path / "checkpoints")
    tensorboard = property(lambda self: self.path / "tb")

    @classmethod
    def new(cls, spec: RunSpec, name: str, output_dir: str | Path | None = None) -> RunFolder:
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
               checked: bool = False) -> RunFolder:
        """Make ``<output_dir>/<name>/`` and write the resolved spec; refuse an existing run.

        ``checked``: :meth:`new` already refused an existing run before the env was built (the
        env may have put its VLM cache file into the folder since)."""
        run = cls(Path(output_dir or spec.output_dir) / name) if checked else cls.new(spec, name, output_dir)
        run.checkpoints.mkdir(parents=True, exist_ok=True)
        dump_spec(spec, run.spec_path)
        return run

    @classmethod
    def find(cls, run: str | Path, output_dir: str | Path = "runs") -> RunFolder:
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
            "plugins": plugin_versions(spec, getattr(getattr(trainer.env, "unwrapped", trainer.env), "registry", None)),
            "renderer": str(getattr(trainer.env, "renderer", None) or spec.env.renderer),
            "renderer_reason": str(getattr(trainer.env, "renderer_reason", "") or ""),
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
        _apply_verdict(meta, degraded_reason(spec, trainer))
        _write_json_atomic(self.metadata_path, meta)
        return meta

    def read_metadata(self) -> dict[str, Any]:
        """``metadata.json`` as written last; ``{}`` when it is missing or unreadable."""
        try:
            data = json.loads(self.metadata_path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return {}
        return data if isinstance(data, dict) else {}

    @property
    def status(self) -> str | None:
        """``running``, ``completed``, ``degraded``, ``interrupted`` or ``failed``; None without metadata."""
        found = self.read_metadata().get("status")
        return str(found) if found is not None else None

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

    def on_phase_end(self, trainer: Trainer, phase_index: int) -> None:
        payload = self._payload(trainer, include_buffer=False)
        payload["phase"] = {"number": phase_index + 1, "name": trainer.spec.curriculum[phase_index].name}
        self.saved.append(self._guarded(lambda: self.manager.save_phase(payload, phase_index + 1),
                                        f"the phase-{phase_index + 1} checkpoint"))
        if self.last_saved != trainer.global_step:
            self.save(trainer)

    def on_train_end(self, trainer: Trainer, result: TrainResult) -> None:
        if self.last_saved != trainer.global_step:
            self.save(trainer)


def layer_scalars(layers: dict[str, dict[str, float]]) -> dict[str, float]:
    """TensorBoard tags of an episode's layer metrics: ``layers/<layer>/<metric>/sum`` and ``/mean``."""
    return {f"layers/{key}/{kind}": float(value) for key, stat in layers.items() for kind, value in stat.items()}


def health(trainer: Any) -> dict[str, Any]:
    """The run totals of VLM failures and repaired observations (:attr:`semx.training.trainer.Collector.health`)."""
    found = getattr(getattr(trainer, "collector", None), "health", None)
    return {k: (dict(v) if isinstance(v, dict) else v) for k, v in dict(found or {}).items()}


def health_scalars(trainer: Any) -> dict[str, float]:
    """``vlm/results_*`` and ``obs/*`` counters for a scalars record (run totals)."""
    h = health(trainer)
    if not h:
        return {}
    out = {"vlm/results_queries": float(h["vlm_queries"]), "vlm/results_failed": float(h["vlm_failures"]),
           "vlm/internal_errors": float(h["vlm_internal_errors"]),
           **{f"vlm/results_failed_{k}": float(v) for k, v in sorted(h["vlm_errors"].items())}}
    for key in ("depth_nonfinite_frames", "depth_nonfinite_pixels", "seg_replaced"):
        out[f"obs/{key}"] = float(h.get(key, 0))
    return out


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
                "charts/noise_sigma": event.noise_scale,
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


class VlmHealthWarning(Callback):
    """Warns when the VLM fails: once during the run when most queries fail, and at the end.

    A failed query earns the semantic layer nothing, so a run whose every query fails (a bad
    key, a closed port, a backend that raises) would train a semantics-blind agent in silence.
    ``warn`` prints one line. The counts are the collector's (:attr:`semx.training.trainer.Collector.health`).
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

    def _kinds(self, trainer: Trainer) -> str:
        errors = health(trainer).get("vlm_errors", {})
        return ", ".join(f"{k} {v}" for k, v in sorted(errors.items(), key=lambda kv: -kv[1])[:5])

    def on_step(self, trainer: Trainer, event: StepEvent) -> bool:
        res = event.result
        if res.vlm_queried:
            self.queries += 1
            self.failures += int(res.vlm_error is not None)
            if (not self.warned and self.queries >= self.MIN_QUERIES
                    and self.failures >= self.HIGH_RATE * self.queries):
                self.warned = True
                self.warn(f"warning: {self.failures} of the first {self.queries} VLM queries failed "
                          f"({self._kinds(trainer)}); a failed query earns the semantic layer nothing. "
                          "Training goes on; check vlm.plugin and vlm.params (key, base_url, server)")
        return True

    def on_train_end(self, trainer: Trainer, result: TrainResult) -> None:
        h = health(trainer)
        n, failed, internal = h.get("vlm_queries", 0), h.get("vlm_failures", 0), h.get("vlm_internal_errors", 0)
        if n and (failed >= self.END_RATE * n or internal):
            extra = f", {internal} of them raised inside the backend (vlm_internal_errors)" if internal else ""
            self.warn(f"warning: {failed} of {n} VLM queries of this run failed ({self._kinds(trainer)}){extra}; "
                      "counted in metadata.json (vlm_failures) and metrics.jsonl (vlm/results_failed)")
        bad = h.get("depth_nonfinite_frames", 0)
        seg = h.get("seg_replaced", 0)
        if bad or seg:
            self.warn(f"warning: the scene returned {bad} depth frames with NaN or infinite values "
                      f"({h.get('depth_nonfinite_pixels', 0)} pixels, repaired) and {seg} frames without a "
                      "usable segmentation (replaced by background); counted in metadata.json (observations)")


def health_metadata(trainer: Any) -> dict[str, Any]:
    """``vlm_failures``, ``vlm_internal_errors`` and ``observations`` for metadata.json."""
    h = health(trainer)
    if not h:
        return {}
    return {
        "vlm_failures": {"queries": h["vlm_queries"], "failed": h["vlm_failures"], "by_error": h["vlm_errors"]},
        "vlm_internal_errors": h["vlm_internal_errors"],
        "observations": {k: h.get(k, 0) for k in ("frames", "depth_nonfinite_frames", "depth_nonfinite_pixels",
                                                  "seg_replaced")},
    }


# --------------------------------------------------------------------------------------------
# A run whose inputs were broken: degraded, not completed
# --------------------------------------------------------------------------------------------

#: the frame repairs that ``scene.max_repaired_share`` limits, each on its own, and what they mean
REPAIRS = (("depth_nonfinite_frames", "had NaN or infinite depth"),
           ("seg_replaced", "had no usable segmentation"))


#: VLM failures that are no query asked: the run's own budget refused them, nothing was sent
NOT_ASKED = frozenset({"budget"})


def _percent(share: float) -> str:
    return f"{100 * share:.1f}".rstrip("0").rstrip(".") + " %"


def degraded_reason(spec: RunSpec, trainer: Any) -> str | None:
    """Why the run's inputs were broken beyond the spec's limits, or None when they were not.

    Over the run so far (the checkpointed totals of :func:`health`, so a resumed run is judged on
    all of its steps): more than ``vlm.max_failure_share`` of the VLM queries asked failed (a
    query the budget refused was never asked: :data:`NOT_ASKED`), or more
    than ``scene.max_repaired_share`` of the frames the scene rendered (resets and steps, not the
    query steps, which show the last frame again) had NaN/infinite depth, or had no usable
    segmentation. Each broken input is one part, ``"; "``-joined, e.g.
    ``vlm: 204 of 204 queries failed (100 %), above vlm.max_failure_share 0.5 (http_401 204)``.
    """
    h = health(trainer)
    if not h:
        return None
    parts = []
    errors = {k: int(v) for k, v in dict(h.get("vlm_errors") or {}).items() if k not in NOT_ASKED}
    unasked = int(h.get("vlm_failures", 0)) - sum(errors.values())
    n, failed, limit = int(h.get("vlm_queries", 0)) - unasked, sum(errors.values()), spec.vlm.max_failure_share
    if n > 0 and failed / n > limit:
        kinds = ", ".join(f"{k} {v}" for k, v in sorted(errors.items(), key=lambda kv: -kv[1])[:3])
        parts.append(f"vlm: {failed} of {n} queries failed ({_percent(failed / n)}), above "
                     f"vlm.max_failure_share {limit:g} ({kinds})")
    frames, limit = int(h.get("frames", 0)), spec.scene.max_repaired_share
    for key, what in REPAIRS:
        bad = int(h.get(key, 0))
        # more repairs than frames: a checkpoint from before frames were counted, no share to judge
        if 0 < frames and bad <= frames and bad / frames > limit:
            parts.append(f"scene: {bad} of {frames} frames {what} ({_percent(bad / frames)}), above "
                         f"scene.max_repaired_share {limit:g}")
    return "; ".join(parts) or None


def _apply_verdict(meta: dict[str, Any], reason: str | None) -> None:
    """``degraded_reason`` in ``meta`` while the inputs are broken (whatever the status, so an
    interrupted or killed run shows it too); a ``completed`` run becomes ``degraded``."""
    if reason is None:
        meta.pop("degraded_reason", None)
        return
    meta["degraded_reason"] = reason
    if meta.get("status") == "completed":
        meta["status"] = "degraded"


class InputHealthCheck(Callback):
    """Keeps the verdict on the run's inputs (:func:`degraded_reason`) current.

    At each phase end ``metadata.json`` gets the counters so far and ``degraded_reason`` where
    the inputs are broken (a run killed later still shows them); at the end the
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


def estimate_checkpoint_bytes(trainer: Any, at_end: bool = False) -> int:
    """About how large a step checkpoint of ``trainer`` is now (``at_end``: at the end of the run)."""
    params = sum(p.numel() for net in (trainer.agent.actor, trainer.agent.critic) for p in net.parameters())
    size = 4 * params * 4 + 64 * 1024  # networks, targets and two Adam moments; headers and RNGs
    if trainer.spec.train.save_buffer:
        filled = len(trainer.buffer)
        if at_end:
            filled = min(trainer.buffer.capacity, sum(p.steps for p in trainer.spec.curriculum))
        size += int(filled * trainer.buffer.bytes_per_transition())
    return int(size)


#: free space below this is refused before training, whatever the run's size
MIN_FREE_BYTES = 1 * 2**20


def check_disk_space(folder: str | Path, trainer: Any, source: str = "", warn: Any = None) -> None:
    """Refuse a run folder on a read-only disk, or one without room for the run's last checkpoint
    (:class:`RunError`, exit code 2: before anything is trained or written); ``warn`` when there is no room for the checkpoints kept at once."""
    target = Path(folder)
    while not target.exists() and target.parent != target:
        target = target.parent
    try:
        st = os.statvfs(target)
    except OSError:
        return
    if st.f_flag & os.ST_RDONLY or not os.access(target, os.W_OK):
        raise RunError(f"{folder}: cannot write the run folder: "
                        f"{'the file system is read-only' if st.f_flag & os.ST_RDONLY else 'no write permission'} "
                        f"({target})")
    free = st.f_bavail * st.f_frsize
    last = estimate_checkpoint_bytes(trainer, at_end=True)
    t = trainer.spec.train

    def mb(n: float) -> str:
        return f"{n / 2**20:.1f} MB"

    if free < last + MIN_FREE_BYTES:
        raise RunError(f"{folder}: only {mb(free)} free on {target}; this run's last checkpoint needs about "
                        f"{mb(last)} (free space, or a smaller agent.buffer_size or train.save_buffer: false)")
    need = (t.keep_checkpoints + 1) * last + len(trainer.spec.curriculum) * estimate_checkpoint_bytes(trainer)
    if warn is not None and free < need:
        warn(f"warning: {mb(free)} free on {target}; the checkpoints this run keeps at once need about "
             f"{mb(need)}; it will stop at the first one that does not fit, keeping the earlier ones")


#: the VLM backend's counters at the end of the last session, beside the checkpoints
VLM_STATE_FILE = "vlm_state.json"


def save_vlm_state(run: RunFolder, trainer: Any) -> Path | None:
    """Write the VLM backend's state (budget, cost, failures) as it is now into the run folder.

    Called whenever a session ends, also when the second Ctrl-C leaves no checkpoint: the
    requests made since the last checkpoint were sent (and may be billed), so the resume must
    not forget them (:func:`prepare_resume` merges this file with the checkpoint's state).
    """
    base = getattr(trainer.env, "unwrapped", trainer.env)
    get = getattr(base, "vlm_state_dict", None)
    if not callable(get) or getattr(base, "vlm", None) is None:
        return None
    try:
        state = get()
        if not state:
            return None
        path = run.path / VLM_STATE_FILE
        _write_json_atomic(path, {"global_step": int(trainer.global_step), "state": state})
        return path
    except (TypeError, ValueError, OSError):  # not JSON, or a disk that is full: the checkpoint's stands
        return None


def merge_counters(saved: Any, later: Any) -> Any:
    """Counters that only grow, merged: the larger of each number; anything else from ``saved``.

    ``saved`` comes from the checkpoint resumed from, ``later`` from :data:`VLM_STATE_FILE`;
    each is a count of requests really made up to a point, so the larger is the truer one."""
    if isinstance(saved, dict) and isinstance(later, dict):
        out = dict(saved)
        for key, value in later.items():
            out[key] = merge_counters(saved[key], value) if key in saved else value
        return out
    numbers = (int, float)
    if isinstance(saved, numbers) and isinstance(later, numbers) and not isinstance(saved, bool) \
            and not isinstance(later, bool):
        return max(saved, later)
    return saved


# --------------------------------------------------------------------------------------------
# Starting and resuming
# --------------------------------------------------------------------------------------------


def prepare_resume(run: RunFolder, trainer: Trainer, skipped: list[tuple[Path, str]] | None = None) -> Path | None:
    """Load the run's last good checkpoint into ``trainer``; ``None`` when it has none yet.

    Damaged newer checkpoints that were passed over are appended to ``skipped`` as ``(path, reason)``.
    """
    ckpt.remove_stale_temp_files(run.checkpoints)  # a write that kill -9 cut short
    found = ckpt.load_latest(run.checkpoints, skipped)
    if found is None:
        if ckpt.step_checkpoints(run.checkpoints):
            raise CheckpointError(f"{run.checkpoints}: no readable checkpoint to resume from")
        run.truncate_metrics(-1)  # stopped before its first checkpoint: start over, step-0 records too
        return None
    data, path = found
    env = trainer.env
    ckpt.check_fits(data, env.observation_space.shape, env.action_space.shape, source=str(path))
    if list(data["header"]["term_names"]) != list(trainer.term_names):
        raise CheckpointError(f"{path}: reward layers {data['header']['term_names']} differ "
                                   f"from the spec's {trainer.term_names}")
    later = _read_vlm_state(run)
    if later is not None and data.get("vlm"):
        data = {**data, "vlm": merge_counters(data["vlm"], later)}
    try:
        trainer.load_state_dict(data)  # all or nothing
    except CheckpointError as err:
        raise CheckpointError(f"{path}: {err}") from None
    run.truncate_metrics(trainer.global_step)
    return path


def _read_vlm_state(run: RunFolder) -> dict[str, Any] | None:
    path = run.path / VLM_STATE_FILE
    try:
        state = json.loads(path.read_text(encoding="utf-8")).get("state")
    except (OSError, ValueError, AttributeError):
        return None
    return state if isinstance(state, dict) else None


def run_callbacks(run: RunFolder, spec: RunSpec, purge_step: int | None = None) -> list[Callback]:
    """The run folder's own callbacks: metrics/TensorBoard, checkpoints, then the inputs' verdict."""
    t = spec.train
    return [
        MetricsLogger(run, t.log_every, tensorboard=t.tensorboard, purge_step=purge_step),
        CheckpointCallback(run, t.checkpoint_every, t.keep_checkpoints, save_buffer=t.save_buffer),
        InputHealthCheck(run),
    ]
