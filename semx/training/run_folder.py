"""A run's folder: its layout, its metadata (provenance and status), atomic writes, and the
checks of its disk. Torch-free (``semx validate`` checks an output folder with it).

``<output_dir>/<name>/`` holds::

    spec.yaml        the fully resolved spec, exactly (a spec holds no secrets, see below)
    metadata.json    versions, renderer, seed, spec hash, git revision, status (and
                     degraded_reason where the run's health is beyond its limits:
                     :func:`semx.training.health.degraded_reason`)
    metrics.jsonl    one JSON record per episode, per log interval and per phase end
    vlm_state.json   the VLM backend's counters when the last session ended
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

from semx.env import unwrap_env
from semx.errors import MAX_PATH_CHARS, Problem, RunError, SpecError, shorten
from semx.spec import RunSpec, dump_spec, load_spec
from semx.training.health import apply_verdict, degraded_reason

if TYPE_CHECKING:
    from semx.training.trainer import Trainer

SPEC_FILE = "spec.yaml"
METADATA_FILE = "metadata.json"
METRICS_FILE = "metrics.jsonl"
#: the VLM backend's counters at the end of the last session, beside the checkpoints
VLM_STATE_FILE = "vlm_state.json"


def vlm_backend(trainer: Any) -> Any:
    """The env's VLM backend once built, else None (plain gymnasium envs have none)."""
    return getattr(unwrap_env(trainer.env), "vlm", None)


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
    root = Path(__file__).resolve().parents[2]  # the folder above the semx package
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


# --------------------------------------------------------------------------------------------
# Disk errors and atomic writes
# --------------------------------------------------------------------------------------------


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


def write_json_atomic(path: Path, data: Any) -> None:
    """Write ``data`` as JSON through a temp file and a rename (in place only on a full disk)."""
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


# --------------------------------------------------------------------------------------------
# The folder
# --------------------------------------------------------------------------------------------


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
            "plugins": plugin_versions(spec, getattr(unwrap_env(trainer.env), "registry", None)),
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
        apply_verdict(meta, degraded_reason(spec, trainer))
        write_json_atomic(self.metadata_path, meta)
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
# Before a run: where its folder goes, and whether the disk has room
# --------------------------------------------------------------------------------------------


def check_output_dir(path: str | os.PathLike[str], source: str, field: str) -> None:
    """Refuse an output folder that cannot be one (a file, or below a file; a name too long;
    a folder that cannot be searched), as ``source: field: message``. Writes nothing."""
    target = Path(path)
    shown = shorten(str(path), MAX_PATH_CHARS, middle=True)
    try:
        current = target
        while not current.exists():
            if current.parent == current:
                return
            current = current.parent
        if not current.is_dir():
            what = "is a file" if current == target else f"is inside {shorten(str(current), MAX_PATH_CHARS, middle=True)!r}, a file"
            raise SpecError([Problem(source, field, f"{shown!r} {what}, not a folder")])
    except OSError as err:
        reason = "file name too long" if err.errno == errno.ENAMETOOLONG else (err.strerror or str(err))
        raise SpecError([Problem(source, field, f"{shown!r}: {reason}")]) from None


def default_run_name(spec_name: str | None, source: str | None) -> str:
    """The run name when no ``--name`` is given: the spec's ``name``, else the spec file's stem
    made safe for a folder name (``my run.yaml`` -> ``my-run-<time>``), then the time."""
    if spec_name:
        return spec_name
    stem = Path(source).stem if source else "quickstart"
    stem = re.sub(r"[^A-Za-z0-9_.\-]+", "-", stem).strip("-.")[:80] or "spec"
    return f"{stem}-{time.strftime('%Y%m%d-%H%M%S')}"


def estimate_checkpoint_bytes(trainer: Any, at_end: bool = False) -> int:
    """About how large a step checkpoint of ``trainer`` is now (``at_end``: at the end of the run)."""
    params = sum(p.numel() for net in trainer.agent.networks() for p in net.parameters())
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
