"""Per-episode exploration measures, and their aggregation.

:class:`EpisodeMeter` watches one episode step by step (the frame and the env's ``info``) and
produces an :class:`EpisodeRecord`. Every measure, its unit and where the paper is ambiguous
are defined in ``docs/metrics.md``; the short version:

=====================  ======  ==================================================================
field                  unit    meaning
=====================  ======  ==================================================================
``path_length_m``      m       PL: sum of the distances between consecutive poses
``tdo``                count   TDO: detections summed over every detector call (repeats count)
``tcs``                —       TCS: sum of those detections' confidences
``mc``                 —       MC = TCS / TDO (0 when TDO = 0)
``tdc``                count   TDC: detector calls
``unique_instances``   count   distinct object instances detected (instance id, else label)
``unique_classes``     count   distinct labels detected
``coverage``           0–1     share of reachable floor cells that came into view within
                               ``eval.visibility_m`` (depth back-projected; :mod:`semx.perception.mapping`)
``explored_m2``        m²      those cells times the cell area
``collisions``         count   steps whose move was blocked
``vlm_queries``        count   steps on which the VLM was asked
``vlm_query_rate``     1/step  ``vlm_queries / steps``
``vlm_failed``         count   queries whose result was not ``ok``
``vlm_cost_usd``       USD     summed cost the backend reported
``steps_per_s``        1/s     env steps per wall-clock second, policy included
=====================  ======  ==================================================================

Max PL is a per-scene aggregate (the largest PL over a scene's episodes), see :func:`scene_rows`.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from semx.evaluation.measures import MEASURES
from semx.evaluation.stats import Estimate as Estimate, estimate as estimate, format_estimate as format_estimate
from semx.perception.mapping import column_rays, seen_floor_points
from semx.protocols import Action, CameraIntrinsics, Detection, Frame, Pose, TopDownMap, VlmResult
from semx.rewards.semantic import discretise

# ---------------------------------------------------------------------------------------------
# One episode
# ---------------------------------------------------------------------------------------------


#: an episode is stuck after this many steps in a row without moving or new coverage while
#: reachable floor stays unseen
STUCK_STEPS = 20


@dataclass
class EpisodeRecord:
    """Everything measured in one evaluation episode. ``trace`` holds the poses (x, y, yaw) from
    the reset pose on, one per step; ``detect_steps`` and ``query_steps`` index into it."""

    label: str
    scene_id: str
    episode: int
    seed: int
    steps: int = 0
    path_length_m: float = 0.0
    tdo: int = 0
    tcs: float = 0.0
    mc: float = 0.0
    tdc: int = 0
    detector_frames: int = 0  # steps whose detections were counted (0: TDO not measured)
    unique_instances: int = 0
    unique_classes: int = 0
    coverage: float = 0.0
    explored_m2: float = 0.0
    reachable_m2: float = 0.0
    collisions: int = 0
    vlm_queries: int = 0
    vlm_query_rate: float = 0.0
    vlm_failed: int = 0
    vlm_cost_usd: float = 0.0
    wall_s: float = 0.0
    steps_per_s: float = 0.0
    phase: int | None = None  # 1-based phase index for agent rows, None for baselines
    training_seed: int | None = None  # the run's seed for agent rows (records of runs join on it), None for baselines
    instance_confidence: float = 0.0  # sum over distinct instances of each one's best confidence
    coverage_auc: float = 0.0  # mean coverage after steps 1..T: the area under coverage-vs-step over T
    privileged: bool = False  # the policy read the scene's ground truth (a privileged reference baseline)
    sampled: bool = False  # the agent acted with its exploration noise (eval.acting), not greedily
    stuck_steps: int = 0  # longest run of steps without moving or new coverage while reachable floor stayed unseen
    actions: list[int] = field(default_factory=lambda: [0, 0, 0, 0])  # steps per Action, in Action order
    trace: list[tuple[float, float, float]] = field(default_factory=list)
    detect_steps: list[tuple[int, int]] = field(default_factory=list)  # (trace index, count)
    query_steps: list[int] = field(default_factory=list)
    query_scores: list[float | None] = field(default_factory=list)  # each query's VLM score (None: failed)
    query_levels: list[int] = field(default_factory=list)  # each query's discretised level, -1 / 0 / +1
    coverage_curve: list[float] = field(default_factory=list)  # coverage after the reset and after each step

    #: the per-step lists, left out of a record written without its trace (``query_levels``
    #: stays: the query-level measure reads it)
    TRACE_FIELDS = ("trace", "detect_steps", "query_steps", "query_scores", "coverage_curve")

    @property
    def stuck(self) -> bool:
        """Stuck: :data:`STUCK_STEPS` steps in a row without moving or new coverage while
        reachable floor stayed unseen."""
        return self.stuck_steps >= STUCK_STEPS

    def to_json(self, with_trace: bool = True) -> dict[str, Any]:
        d = asdict(self)
        if not with_trace:
            for k in self.TRACE_FIELDS:
                d.pop(k)
        return d

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> EpisodeRecord:
        known = {f for f in cls.__dataclass_fields__}
        data = {k: v for k, v in d.items() if k in known}
        data["trace"] = [tuple(p) for p in data.get("trace", [])]
        data["detect_steps"] = [tuple(p) for p in data.get("detect_steps", [])]
        return cls(**data)


def path_length(trace: Sequence[Sequence[float]]) -> float:
    """Sum of the straight-line distances between consecutive (x, y, ...) points, metres."""
    if len(trace) < 2:
        return 0.0
    xy = np.asarray([(p[0], p[1]) for p in trace], dtype=np.float64)
    return float(np.hypot(*np.diff(xy, axis=0).T).sum())


class CoverageGrid:
    """The reachable floor cells of a scene's top-down map, and which of them were seen."""

    def __init__(self, top_down: TopDownMap, visibility_m: float):
        self.map = top_down
        self.visibility_m = float(visibility_m)
        self.reachable = np.asarray(top_down.reachable, dtype=bool)
        self.seen = np.zeros_like(self.reachable)

    @property
    def cell_area(self) -> float:
        return self.map.cell_size**2

    def observe(self, frame: Frame, camera: CameraIntrinsics) -> None:
        """Mark the floor cells this frame's depth shows (see :mod:`semx.perception.mapping`)."""
        rays = column_rays(frame.depth, frame.pose, camera)
        pts = seen_floor_points(rays, self.visibility_m, step=self.map.cell_size * 0.5)
        if not len(pts):
            return
        cs = self.map.cell_size
        rows = np.floor((pts[:, 1] - self.map.origin[1]) / cs).astype(int)
        cols = np.floor((pts[:, 0] - self.map.origin[0]) / cs).astype(int)
        h, w = self.seen.shape
        ok = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        self.seen[rows[ok], cols[ok]] = True

    def coverage(self) -> float:
        n = int(self.reachable.sum())
        return float((self.seen & self.reachable).sum() / n) if n else 0.0

    def explored_m2(self) -> float:
        return float((self.seen & self.reachable).sum() * self.cell_area)


class EpisodeMeter:
    """Accumulates one episode's measures from the reset frame and each step's ``info``.

    ``info`` keys read (all optional): ``collided``, ``pose`` (a Pose or ``(x, y, yaw)``),
    ``detector_called``,
    ``detections`` (list of :class:`~semx.protocols.Detection`), ``vlm_queried``, ``vlm``
    (:class:`~semx.protocols.VlmResult`).
    """

    def __init__(
        self,
        label: str,
        scene_id: str,
        episode: int,
        seed: int,
        top_down: TopDownMap | None,
        visibility_m: float,
        phase: int | None = None,
        training_seed: int | None = None,
        levels: tuple[float, float] = (-0.3, 0.3),
    ):
        self.record = EpisodeRecord(label=label, scene_id=scene_id, episode=episode, seed=seed, phase=phase,
                                    training_seed=training_seed)
        self.grid = CoverageGrid(top_down, visibility_m) if top_down is not None else None
        self.levels = levels
        self._instances: dict[Any, float] = {}
        self._classes: set[str] = set()
        self._still = 0  # steps in a row without moving or new coverage
        self._t0 = time.perf_counter()

    def start(self, frame: Frame) -> None:
        p = frame.pose
        self.record.trace = [(float(p.x), float(p.y), float(p.yaw))]
        self._observe(frame)
        self.record.coverage_curve = [self._coverage()]
        self._t0 = time.perf_counter()

    def _observe(self, frame: Frame) -> None:
        if self.grid is not None and frame.camera is not None and frame.depth is not None:
            self.grid.observe(frame, frame.camera)

    def _coverage(self) -> float:
        return round(self.grid.coverage(), 5) if self.grid is not None else 0.0

    def _track_stuck(self) -> None:
        r = self.record
        (x0, y0, _), (x1, y1, _) = r.trace[-2], r.trace[-1]
        moved = abs(x1 - x0) + abs(y1 - y0) > 1e-6
        gained = len(r.coverage_curve) >= 2 and r.coverage_curve[-1] > r.coverage_curve[-2]
        unseen_left = self.grid is not None and bool((self.grid.reachable & ~self.grid.seen).any())
        self._still = 0 if (moved or gained or not unseen_left) else self._still + 1
        r.stuck_steps = max(r.stuck_steps, self._still)

    def step(self, frame: Frame, info: Mapping[str, Any], action: Action | int | None = None) -> None:
        r = self.record
        r.steps += 1
        pose = info.get("pose") or frame.pose
        if isinstance(pose, Pose):
            pose = (pose.x, pose.y, pose.yaw)
        r.trace.append((float(pose[0]), float(pose[1]), float(pose[2])))
        taken = action if action is not None else info.get("action")
        if taken is not None and 0 <= int(taken) < len(r.actions):
            r.actions[int(taken)] += 1
        if info.get("collided", frame.collided):
            r.collisions += 1
        dets: list[Detection] | None = info.get("detections")
        if info.get("detector_called", dets is not None):
            r.tdc += 1
        if dets is not None:
            r.detector_frames += 1
        if dets:
            r.tdo += len(dets)
            r.tcs += float(sum(d.confidence for d in dets))
            r.detect_steps.append((len(r.trace) - 1, len(dets)))
            for d in dets:
                key = d.instance_id if d.instance_id >= 0 else ("label", d.label)
                self._instances[key] = max(self._instances.get(key, 0.0), float(d.confidence))
                self._classes.add(d.label)
        vlm: VlmResult | None = info.get("vlm")
        if info.get("vlm_queried", vlm is not None):
            r.vlm_queries += 1
            r.query_steps.append(len(r.trace) - 1)
            ok = vlm is not None and vlm.ok and vlm.score is not None
            if not ok:
                r.vlm_failed += 1
            if vlm is not None:
                r.vlm_cost_usd += float(vlm.cost_usd)
            score = float(vlm.score) if ok and vlm is not None and vlm.score is not None else None
            r.query_scores.append(None if score is None else round(score, 4))
            r.query_levels.append(0 if score is None else int(discretise(score, *self.levels)))
        self._observe(frame)
        r.coverage_curve.append(self._coverage())
        self._track_stuck()

    def finish(self) -> EpisodeRecord:
        r = self.record
        r.wall_s = time.perf_counter() - self._t0
        r.steps_per_s = r.steps / r.wall_s if r.wall_s > 0 else 0.0
        r.path_length_m = path_length(r.trace)
        r.mc = r.tcs / r.tdo if r.tdo else 0.0
        r.unique_instances = len(self._instances)
        r.instance_confidence = float(sum(self._instances.values()))
        r.unique_classes = len(self._classes)
        r.vlm_query_rate = r.vlm_queries / r.steps if r.steps else 0.0
        r.coverage_auc = float(np.mean(r.coverage_curve[1:])) if len(r.coverage_curve) > 1 else 0.0
        if self.grid is not None:
            r.coverage = self.grid.coverage()
            r.explored_m2 = self.grid.explored_m2()
            r.reachable_m2 = float(self.grid.reachable.sum() * self.grid.cell_area)
        return r


# ---------------------------------------------------------------------------------------------
# Aggregation
# ---------------------------------------------------------------------------------------------

# The intervals come from semx.evaluation.stats (Estimate, estimate and format_estimate are
# re-exported by the imports at the top, for the callers that import them from this module), and
# every measure's field, unit and aggregation is declared once in semx.evaluation.measures.


def group(records: Iterable[EpisodeRecord], *keys: str) -> dict[tuple[Any, ...], list[EpisodeRecord]]:
    """Records grouped by the given attributes, in first-seen order."""
    out: dict[tuple[Any, ...], list[EpisodeRecord]] = {}
    for r in records:
        out.setdefault(tuple(getattr(r, k) for k in keys), []).append(r)
    return out


def scene_summary(records: Sequence[EpisodeRecord]) -> dict[str, Any]:
    """One (label, scene) cell of Table 2: PL, Max PL, TDO and TCS per episode, MC, coverage.

    MC is ``TCS / TDO`` of the scene's summed detections (the ratio of the means), so the
    table's MC always equals its TCS divided by its TDO. Values are in record units, each as
    :meth:`semx.evaluation.measures.Measure.summarize` gives it (over seeds when the records
    hold several training seeds).
    """
    return {
        "pl": MEASURES["path_length_m"].summarize(records),
        "max_pl": max(r.path_length_m for r in records),
        "tdo": MEASURES["tdo"].summarize(records),
        "tcs": MEASURES["tcs"].summarize(records),
        "mc": MEASURES["mc"].summarize(records),
        "coverage": MEASURES["coverage"].summarize(records),
        "episodes": len(records),
    }


def overall_summary(records: Sequence[EpisodeRecord]) -> dict[str, Any]:
    """One row of Table 1 for one label (a phase or a baseline), in record units: ``scenes``,
    ``episodes``, and every measure of :data:`semx.evaluation.measures.MEASURES` by its key
    (``max_pl``: the mean over scenes of each scene's Max PL, with an interval across scenes;
    ``tdo_total``/``tcs_total``: the sum over scenes of each scene's per-episode mean, as the
    paper's Table 1 adds up; ``mc`` = ``tcs_total / tdo_total``; the per-episode measures as a
    mean over episodes with an interval, or over training seeds when there are several).
    """
    out: dict[str, Any] = {"scenes": len({r.scene_id for r in records}), "episodes": len(records)}
    for key, m in MEASURES.items():
        out[key] = m.summarize(records)
    return out
