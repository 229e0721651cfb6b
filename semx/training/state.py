"""A trainer's state: what a checkpoint holds, the checks before it is loaded, the rollback of a
load that fails part-way, the global RNGs, and resuming a run folder from its last good
checkpoint (with the VLM backend's counters of the session that ended after it).

:meth:`Trainer.state_dict <semx.training.trainer.Trainer.state_dict>` and
:meth:`~semx.training.trainer.Trainer.load_state_dict` are :func:`trainer_state` and
:func:`load_trainer_state`.
"""

from __future__ import annotations

import json
import random
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from semx.agent.buffer import ReplayBuffer
from semx.env import unwrap_env
from semx.errors import CheckpointError
from semx.training import checkpoints as ckpt
from semx.training.run_folder import VLM_STATE_FILE, write_json_atomic

if TYPE_CHECKING:
    from semx.training.run_folder import RunFolder
    from semx.training.trainer import Trainer

# --------------------------------------------------------------------------------------------
# The global generators
# --------------------------------------------------------------------------------------------


def rng_states() -> dict[str, Any]:
    """The global generators' states as primitives and tensors (``weights_only``-loadable)."""
    legacy = np.random.get_state(legacy=False)
    numpy_state = {"bit_generator": legacy["bit_generator"], "key": [int(k) for k in legacy["state"]["key"]],
                   "pos": int(legacy["state"]["pos"]), "has_gauss": int(legacy["has_gauss"]),
                   "gauss": float(legacy["gauss"])}
    return {"python": random.getstate(), "numpy": numpy_state, "torch": torch.get_rng_state()}


def set_rng_states(state: dict[str, Any]) -> None:
    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))
    n = state["numpy"]
    np.random.set_state({"bit_generator": n["bit_generator"], "has_gauss": n["has_gauss"], "gauss": n["gauss"],
                         "state": {"key": np.asarray(n["key"], dtype=np.uint32), "pos": n["pos"]}})
    torch.set_rng_state(state["torch"])


# --------------------------------------------------------------------------------------------
# The trainer's state dict, loaded all or nothing
# --------------------------------------------------------------------------------------------


def trainer_state(trainer: Trainer, include_buffer: bool = True) -> dict[str, Any]:
    """Everything a resume needs, as tensors and primitive containers."""
    state: dict[str, Any] = {
        "counters": {"phase_index": trainer.phase_index, "phase_step": trainer.phase_step,
                     "global_step": trainer.global_step, "episodes": trainer.collector.episodes},
        "agent": trainer.agent.state_dict(),
        "collector": trainer.collector.state_dict(),
        "learner": trainer.learner.state_dict(),
        "rng": rng_states(),
        "term_names": list(trainer.term_names),
    }
    vlm_state = getattr(unwrap_env(trainer.env), "vlm_state_dict", None)
    if callable(vlm_state):
        state["vlm"] = vlm_state()  # per-run budget counters of the VLM backend
    if include_buffer:
        state["buffer"] = trainer.buffer.state_dict()
    return state


def load_trainer_state(trainer: Trainer, state: dict[str, Any]) -> None:
    """Load :func:`trainer_state` into ``trainer``, all of it or nothing.

    Every tensor is checked against the trainer's own shapes first, and a load that fails
    part-way puts the state from before back, so a checkpoint of the wrong shape or a damaged
    one is refused (:class:`~semx.errors.CheckpointError`) and never half-loaded."""
    try:
        check_state_shapes(state, trainer_state(trainer, include_buffer=False), trainer.buffer)
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as err:
        raise CheckpointError(f"checkpoint does not fit this run: {describe(err)}") from None
    # a copy: module and optimiser state dicts share their tensors with the live ones
    before = _cloned(trainer_state(trainer, include_buffer="buffer" in state))
    try:
        _load(trainer, state)
    except Exception as err:  # noqa: BLE001 - anything half-loaded is put back, then refused
        _load(trainer, before)
        raise CheckpointError(f"checkpoint could not be loaded, nothing was kept: {describe(err)}") from None


def _load(trainer: Trainer, state: dict[str, Any]) -> None:
    c = state["counters"]
    counters = int(c["phase_index"]), int(c["phase_step"]), int(c["global_step"])
    trainer.agent.load_state_dict(state["agent"])
    trainer.collector.load_state_dict(state["collector"])
    trainer.learner.load_state_dict(state["learner"])
    if "buffer" in state:
        trainer.buffer.load_state_dict(state["buffer"])
        trainer.buffer.truncate_last()  # the interrupted episode ends where the checkpoint is
    set_rng_states(state["rng"])
    load_vlm = getattr(unwrap_env(trainer.env), "load_vlm_state", None)
    if callable(load_vlm) and state.get("vlm"):
        load_vlm(state["vlm"])
    trainer.phase_index, trainer.phase_step, trainer.global_step = counters


def _cloned(value: Any) -> Any:
    if isinstance(value, torch.Tensor):
        return value.detach().clone()
    if isinstance(value, dict):
        return {k: _cloned(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_cloned(v) for v in value]
    if isinstance(value, tuple):
        return tuple(_cloned(v) for v in value)
    return value


def describe(err: BaseException) -> str:
    text = str(err).splitlines()[0] if str(err) else ""
    return f"{type(err).__name__}: {text[:300]}"


# --------------------------------------------------------------------------------------------
# Shape checks: a checkpoint against this trainer
# --------------------------------------------------------------------------------------------


def check_state_shapes(state: Any, mine: Any, buffer: ReplayBuffer, path: str = "") -> None:
    """Raise ValueError where ``state`` (a checkpoint) differs from ``mine`` (this trainer's
    :func:`trainer_state`) in its keys, tensor shapes or dtypes; the buffer's arrays are
    checked against the buffer's own columns (their length is what was filled)."""
    if path == "":
        _check_sections(state)
        check_state_shapes(state["agent"], mine["agent"], buffer, "agent")
        if "buffer" in state:
            _check_buffer(state["buffer"], buffer)
        return
    if isinstance(mine, torch.Tensor):
        if not isinstance(state, torch.Tensor):
            raise ValueError(f"{path} is {type(state).__name__}, not a tensor")
        # an on-policy rollout (semx.agent.ppo) holds as many rows as it has steps so far
        rows = 1 if path.startswith("agent.rollout.") else 0
        if tuple(state.shape[rows:]) != tuple(mine.shape[rows:]) or state.dtype != mine.dtype:
            raise ValueError(f"{path} has shape {tuple(state.shape)} {state.dtype}, this run's is "
                             f"{tuple(mine.shape)} {mine.dtype}")
    elif isinstance(mine, dict):
        if not isinstance(state, dict):
            raise ValueError(f"{path} is {type(state).__name__}, not a mapping")
        for key, value in mine.items():
            if key not in state:
                if path.endswith("_opt.state") or path.endswith("_opt"):
                    continue  # an optimiser before its first step has no per-parameter state
                raise ValueError(f"{path}.{key} is missing")
            check_state_shapes(state[key], value, buffer, f"{path}.{key}")


def _check_sections(state: Any) -> None:
    if not isinstance(state, dict):
        raise ValueError("not a mapping")
    for key in ("counters", "agent", "collector", "learner", "rng"):
        if key not in state:
            raise ValueError(f"no {key!r} section")
    for key in ("phase_index", "phase_step", "global_step", "episodes"):
        value = state["counters"][key]
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ValueError(f"counters.{key} is {value!r}, not a count")


def _check_buffer(saved: Any, buffer: ReplayBuffer) -> None:
    for name in buffer._ARRAYS:
        arr, col = saved[name], getattr(buffer, name)
        if not isinstance(arr, torch.Tensor):
            raise ValueError(f"buffer.{name} is not a tensor")
        if tuple(arr.shape[1:]) != tuple(col.shape[1:]) or arr.shape[0] > col.shape[0]:
            raise ValueError(f"buffer.{name} has shape {tuple(arr.shape)}, the buffer holds "
                             f"{tuple(col.shape)}")
    size = saved["size"]
    if not isinstance(size, int) or not 0 <= size <= buffer.capacity:
        raise ValueError(f"buffer.size is {size!r}")


# --------------------------------------------------------------------------------------------
# Resuming a run folder, with the VLM counters of the session that ended after its checkpoint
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


def save_vlm_state(run: RunFolder, trainer: Any) -> Path | None:
    """Write the VLM backend's state (budget, cost, failures) as it is now into the run folder.

    Called whenever a session ends, also when the second Ctrl-C leaves no checkpoint: the
    requests made since the last checkpoint were sent (and may be billed), so the resume must
    not forget them (:func:`prepare_resume` merges this file with the checkpoint's state).
    """
    base = unwrap_env(trainer.env)
    get = getattr(base, "vlm_state_dict", None)
    if not callable(get) or getattr(base, "vlm", None) is None:
        return None
    try:
        state = get()
        if not state:
            return None
        path = run.path / VLM_STATE_FILE
        write_json_atomic(path, {"global_step": int(trainer.global_step), "state": state})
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


def _read_vlm_state(run: RunFolder) -> dict[str, Any] | None:
    path = run.path / VLM_STATE_FILE
    try:
        state = json.loads(path.read_text(encoding="utf-8")).get("state")
    except (OSError, ValueError, AttributeError):
        return None
    return state if isinstance(state, dict) else None
