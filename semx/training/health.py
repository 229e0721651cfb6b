"""A run's health: what went wrong without stopping it, and the verdict on it.

The health of a run is its totals (checkpointed with the collector, so a resumed run counts
all of its steps): VLM queries and their failures by kind (``internal``: the backend raised),
the frames the scene rendered (resets and steps, not the query steps, which show the last
frame again) and the frames the env repaired (``info["repaired"]``: NaN or infinite depth,
no usable segmentation). :func:`degraded_reason` judges it against the spec's limits; a run
beyond them ends ``degraded``, not ``completed``. Nothing here imports torch.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from semx.protocols import Action

if TYPE_CHECKING:
    from semx.spec import RunSpec

#: the frame repairs that ``scene.max_repaired_share`` limits, each on its own, and what they mean
REPAIRS = (("depth_nonfinite_frames", "had NaN or infinite depth"),
           ("seg_replaced", "had no usable segmentation"))

#: the repair counters of metadata.json's ``observations`` and of the ``obs/*`` scalars
REPAIR_COUNTERS = ("depth_nonfinite_frames", "depth_nonfinite_pixels", "seg_replaced")

#: VLM failures that are no query asked: the run's own budget refused them, nothing was sent
NOT_ASKED = frozenset({"budget"})


def new_health() -> dict[str, Any]:
    """Zeroed health totals (:attr:`semx.training.collectors.Collector.health`)."""
    return {"vlm_queries": 0, "vlm_failures": 0, "vlm_internal_errors": 0, "vlm_errors": {},
            "frames": 0, "depth_nonfinite_frames": 0, "depth_nonfinite_pixels": 0, "seg_replaced": 0}


def copied(health: dict[str, Any]) -> dict[str, Any]:
    """The totals as a checkpoint holds them (a copy, its own ``vlm_errors``)."""
    return {**health, "vlm_errors": dict(health["vlm_errors"])}


def loaded(saved: Any) -> dict[str, Any]:
    """The totals of a checkpoint's collector state (zero where an older checkpoint has none)."""
    health = new_health()
    for key, value in dict(saved or {}).items():
        health[key] = {str(k): int(v) for k, v in dict(value).items()} if key == "vlm_errors" else int(value)
    return health


def count_frame(health: dict[str, Any], info: Any) -> dict[str, int]:
    """Count a reset's or a step's frame (a query step shows the last one again) and what the env
    repaired in it; the repairs, by kind."""
    if not isinstance(info, dict) or info.get("action") != Action.QUERY:
        health["frames"] = health.get("frames", 0) + 1
    repaired = info.get("repaired") if isinstance(info, dict) else None
    if not repaired:
        return {}
    for key, n in dict(repaired).items():
        health[key] = health.get(key, 0) + int(n)
    return dict(repaired)


def count_vlm(health: dict[str, Any], info: dict[str, Any]) -> str | None:
    """Count the step's VLM result; its error kind, if it failed (None: no query, or one that worked)."""
    result = info.get("vlm")
    if result is None:
        return None
    health["vlm_queries"] += 1
    if getattr(result, "ok", False):
        return None
    kind = str(getattr(result, "error", None) or "unknown")
    health["vlm_failures"] += 1
    health["vlm_internal_errors"] += int(kind == "internal")
    errors = health["vlm_errors"]
    errors[kind] = errors.get(kind, 0) + 1
    return kind


def run_health(trainer: Any) -> dict[str, Any]:
    """A trainer's health totals so far (a copy), or ``{}`` when its collector keeps none."""
    found = getattr(getattr(trainer, "collector", None), "health", None)
    return {k: (dict(v) if isinstance(v, dict) else v) for k, v in dict(found or {}).items()}


def health_scalars(trainer: Any) -> dict[str, float]:
    """``vlm/results_*`` and ``obs/*`` counters for a scalars record (run totals)."""
    h = run_health(trainer)
    if not h:
        return {}
    out = {"vlm/results_queries": float(h["vlm_queries"]), "vlm/results_failed": float(h["vlm_failures"]),
           "vlm/internal_errors": float(h["vlm_internal_errors"]),
           **{f"vlm/results_failed_{k}": float(v) for k, v in sorted(h["vlm_errors"].items())}}
    for key in REPAIR_COUNTERS:
        out[f"obs/{key}"] = float(h.get(key, 0))
    return out


def health_metadata(trainer: Any) -> dict[str, Any]:
    """``vlm_failures``, ``vlm_internal_errors`` and ``observations`` for metadata.json."""
    h = run_health(trainer)
    if not h:
        return {}
    return {
        "vlm_failures": {"queries": h["vlm_queries"], "failed": h["vlm_failures"], "by_error": h["vlm_errors"]},
        "vlm_internal_errors": h["vlm_internal_errors"],
        "observations": {k: h.get(k, 0) for k in ("frames", *REPAIR_COUNTERS)},
    }


def vlm_error_kinds(trainer: Any, top: int = 5) -> str:
    """The most frequent VLM error kinds of the run so far, ``"http_401 12, timeout 3"``."""
    errors = run_health(trainer).get("vlm_errors", {})
    return ", ".join(f"{k} {v}" for k, v in sorted(errors.items(), key=lambda kv: -kv[1])[:top])


def _percent(share: float) -> str:
    return f"{100 * share:.1f}".rstrip("0").rstrip(".") + " %"


def degraded_reason(spec: RunSpec, trainer: Any) -> str | None:
    """Why the run's health is beyond the spec's limits, or None when it is not.

    Over the run so far (the checkpointed totals of :func:`run_health`, so a resumed run is judged
    on all of its steps): more than ``vlm.max_failure_share`` of the VLM queries asked failed (a
    query the budget refused was never asked: :data:`NOT_ASKED`), or more
    than ``scene.max_repaired_share`` of the frames the scene rendered had NaN/infinite depth, or
    had no usable segmentation. Each broken input is one part, ``"; "``-joined, e.g.
    ``vlm: 204 of 204 queries failed (100 %), above vlm.max_failure_share 0.5 (http_401 204)``.
    """
    h = run_health(trainer)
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


def apply_verdict(meta: dict[str, Any], reason: str | None) -> None:
    """``degraded_reason`` in ``meta`` while the health is beyond its limits (whatever the status,
    so an interrupted or killed run shows it too); a ``completed`` run becomes ``degraded``."""
    if reason is None:
        meta.pop("degraded_reason", None)
        return
    meta["degraded_reason"] = reason
    if meta.get("status") == "completed":
        meta["status"] = "degraded"
