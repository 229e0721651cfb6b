"""Every measure the tables show, declared once.

A :class:`Measure` names the record field it reads (or the computation that derives its
per-episode value), its title and unit, which direction is better, how one evaluation's
episodes are aggregated, and the digits it is shown with. Table 1 and Table 2
(:mod:`semx.evaluation.tables`), ``scripts/results.py`` and ``benchmarks/learning.py`` read
these declarations; none of them has per-measure code of its own. Adding a measure means one
:class:`Measure` in :data:`MEASURES` (and, if it needs a new per-episode quantity, its
computation in :class:`~semx.evaluation.metrics.EpisodeMeter`).

Aggregations, for the episodes of one evaluation (one training seed's, or a baseline's):

* :data:`MEAN`: the mean over episodes; the spread is over episodes;
* :data:`SHARE`: the share of episodes for which a condition holds (a mean of 0/1), likewise;
* :data:`ROOM_MAX`: each room's largest value, averaged over rooms (Max PL); spread over rooms;
* :data:`ROOM_SUM`: each room's mean over its episodes, summed over rooms (the paper's TDO and
  TCS totals); one number, no spread;
* :data:`RATIO`: one total over another (MC = TCS / TDO), a ratio of sums; no spread;
* :data:`PER_EVENT`: the mean over every event of every episode pooled (a query's level); no
  spread.

Records of several training seeds are summarised seed by seed: each seed's value, then the mean
over seeds with its interval over seeds (:func:`summarize`); records of one evaluation get the
interval over the units their aggregation spreads over (episodes or rooms), or none.
Computations run in the record's units; ``scale`` is the factor for display (100: a fraction
shown in %), and an :class:`Effect` is given in display units.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from semx.evaluation import stats
from semx.evaluation.stats import Estimate, Interval, Key, PairedDifference, PowerLine

MEAN = "mean over episodes"
SHARE = "share of episodes"
ROOM_MAX = "mean over rooms of each room's largest"
ROOM_SUM = "sum over rooms of each room's mean"
RATIO = "ratio of two totals"
PER_EVENT = "mean over events"

#: the aggregations whose one-evaluation value is the mean of per-episode values (they pair by episode)
PER_EPISODE = (MEAN, SHARE)


@dataclass(frozen=True)
class Measure:
    """One measure: where its per-episode value comes from, and how it is aggregated and shown."""

    key: str
    title: str
    unit: str = ""
    field: str | None = None  # the record field read; None when ``compute``/``events``/``parts`` derive it
    aggregation: str = MEAN
    higher_is_better: bool | None = True  # None: neither direction is better (a rate, a count of calls)
    digits: int = 2
    scale: float = 1.0  # display factor: 100 shows a fraction in %
    symbol: str = ""  # the paper's short name, used by Table 2's per-scene rows
    detector: bool = False  # measured only where a detector ran (else the paper's '/')
    compute: Callable[[Any], float] | None = None  # a derived per-episode value
    events: Callable[[Any], Sequence[float]] | None = None  # PER_EVENT: the episode's event values
    parts: tuple[str, str] | None = None  # RATIO: the numerator and denominator measure keys
    reads: tuple[str, ...] = ()  # the record fields a computation reads
    doc: str = ""

    @property
    def header(self) -> str:
        return f"{self.title} ({self.unit})" if self.unit else self.title

    @property
    def fields(self) -> tuple[str, ...]:
        """The record fields this measure needs."""
        if self.parts:
            return tuple(dict.fromkeys(f for p in self.parts for f in MEASURES[p].fields))
        return self.reads or ((self.field,) if self.field else ())

    @property
    def per_episode(self) -> bool:
        return self.aggregation in PER_EPISODE

    # -- one evaluation ----------------------------------------------------------------------

    def episode_value(self, r: Any) -> float:
        if self.compute is not None:
            return float(self.compute(r))
        if self.field is None:
            raise ValueError(f"{self.key}: {self.aggregation} has no per-episode value")
        return float(getattr(r, self.field))

    def value(self, records: Sequence[Any]) -> float:
        """One evaluation's value (NaN without records), in record units."""
        if not records:
            return math.nan
        agg = self.aggregation
        if agg in PER_EPISODE:
            return float(np.mean([self.episode_value(r) for r in records]))
        if agg == ROOM_MAX:
            return float(np.mean(list(_room_max(self, records).values())))
        if agg == ROOM_SUM:
            return float(sum(np.mean(v) for v in _by_room(self, records).values()))
        if agg == RATIO and self.parts:
            num, den = (MEASURES[p].value(records) for p in self.parts)
            return num / den if den else 0.0
        if agg == PER_EVENT and self.events is not None:
            ev = [float(e) for r in records for e in self.events(r)]
            return float(np.mean(ev)) if ev else math.nan
        raise ValueError(f"{self.key}: unknown aggregation {agg!r}")

    def spread(self, records: Sequence[Any]) -> tuple[list[float], str] | None:
        """The values whose mean is :meth:`value` and whose spread is one evaluation's interval,
        with what they are ("episodes", "rooms"); None for a single total."""
        if self.aggregation in PER_EPISODE:
            return [self.episode_value(r) for r in records], "episodes"
        if self.aggregation == ROOM_MAX:
            return list(_room_max(self, records).values()), "rooms"
        return None

    def measured(self, records: Iterable[Any]) -> bool:
        """False where the measure needs a detector and none ran (the tables' '/')."""
        return not self.detector or any(getattr(r, "detector_frames", 0) for r in records)

    def available(self, fields: Iterable[str]) -> bool:
        """Whether records with these fields (a CSV's header) can give this measure."""
        have = set(fields)
        return all(f in have for f in self.fields)

    # -- several training seeds --------------------------------------------------------------

    def per_seed(self, records: Sequence[Any]) -> dict[Any, float]:
        """``{training_seed: value}`` (a baseline: the one seed None)."""
        return {s: self.value(rs) for s, rs in seed_groups(records).items()}

    def summarize(self, records: Sequence[Any]) -> Estimate | float:
        """The measure over records of one or several training seeds, in record units: with
        several seeds the mean of the per-seed values and its interval over seeds; with one, the
        value and its interval over episodes or rooms (:meth:`spread`), or the bare number."""
        groups = seed_groups(records)
        if len(groups) > 1:
            vals = [v for v in (self.value(rs) for rs in groups.values()) if not math.isnan(v)]
            return stats.estimate(vals, "training seeds")
        sp = self.spread(records)
        if sp is None:
            return self.value(records)
        return stats.estimate(sp[0], sp[1])

    def episode_values(self, records: Sequence[Any]) -> dict[Key, float]:
        """``{(training_seed, scene_id, episode): value}`` of a per-episode measure."""
        if not self.per_episode:
            raise ValueError(f"{self.key} is a {self.aggregation}, not a per-episode measure")
        return {episode_key(r): self.episode_value(r) for r in records}

    # -- display -----------------------------------------------------------------------------

    def scaled(self, v: Any) -> Any:
        """A value (number, :class:`Estimate`, :class:`Interval`, paired difference) in display units."""
        if self.scale == 1.0 or isinstance(v, (str, bool)) or v is None:
            return v
        if isinstance(v, (int, float)):
            return v * self.scale
        return v.scaled(self.scale)

    def format(self, v: Any, compact: bool = False, sign: bool = False, display: bool = False) -> str:
        """A value in record units (``display``: already in display units), shown in display units
        with this measure's digits; ``compact``: no decimals from 100 up; ``sign``: a leading +."""
        v = v if display else self.scaled(v)
        if isinstance(v, Estimate):
            return stats.format_estimate(v, self.digits, compact, sign)
        if isinstance(v, Interval):
            return stats.format_interval(v, self.digits, compact, sign)
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            if math.isnan(v):
                return "–"
            d = 0 if compact and abs(v) >= 100 else self.digits
            return f"{v:{'+' if sign else ''}.{d}f}"
        return "–" if v is None else str(v)


def _by_room(m: Measure, records: Iterable[Any]) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {}
    for r in records:
        out.setdefault(r.scene_id, []).append(m.episode_value(r))
    return out


def _room_max(m: Measure, records: Iterable[Any]) -> dict[str, float]:
    return {k: max(v) for k, v in _by_room(m, records).items()}


def episode_key(r: Any) -> Key:
    """Where a record was measured: ``(training_seed, scene_id, episode)``."""
    return (getattr(r, "training_seed", None), r.scene_id, int(r.episode))


def seed_groups(records: Iterable[Any]) -> dict[Any, list[Any]]:
    """Records by training seed (None: evaluated once), seeds in order."""
    out: dict[Any, list[Any]] = {}
    for r in records:
        out.setdefault(getattr(r, "training_seed", None), []).append(r)
    return dict(sorted(out.items(), key=lambda kv: (kv[0] is not None, -1 if kv[0] is None else kv[0])))


def _stuck(r: Any) -> float:
    return float(r.stuck)


def _query_levels(r: Any) -> Sequence[float]:
    return [float(v) for v in r.query_levels]


MEASURES: dict[str, Measure] = {m.key: m for m in (
    Measure("max_pl", "Max PL", "m", "path_length_m", ROOM_MAX, symbol="Max PL",
            doc="per room, the longest path over its episodes; the mean over rooms"),
    Measure("tdo_total", "TDO", "", "tdo", ROOM_SUM, digits=1, symbol="TDO", detector=True,
            doc="detections, each room's mean per episode summed over rooms (the paper's Table 1)"),
    Measure("tcs_total", "TCS", "", "tcs", ROOM_SUM, symbol="TCS", detector=True,
            doc="the detections' confidences, summed as TDO"),
    Measure("tdc_total", "TDC", "", "tdc", ROOM_SUM, higher_is_better=None, digits=1, symbol="TDC",
            doc="detector calls of the query action, summed as TDO (the paper's Table 3)"),
    Measure("mc", "MC", "", None, RATIO, digits=3, symbol="MC", detector=True, parts=("tcs_total", "tdo_total"),
            doc="TCS / TDO, a ratio of sums"),
    Measure("path_length_m", "PL/ep", "m", "path_length_m", symbol="PL", doc="path length per episode"),
    Measure("tdo", "TDO/ep", "", "tdo", digits=1, symbol="TDO", detector=True, doc="detections per episode"),
    Measure("tcs", "TCS/ep", "", "tcs", symbol="TCS", detector=True, doc="confidence summed per episode"),
    Measure("tdc", "TDC/ep", "", "tdc", higher_is_better=None, digits=1, symbol="TDC",
            doc="detector calls per episode"),
    Measure("unique_instances", "Instances/ep", "", "unique_instances", detector=True,
            doc="distinct object instances detected per episode"),
    Measure("unique_classes", "Classes/ep", "", "unique_classes", detector=True,
            doc="distinct classes detected per episode"),
    Measure("instance_confidence", "Instance confidence/ep", "", "instance_confidence", detector=True,
            doc="per episode, the sum over distinct instances of each one's best confidence"),
    Measure("coverage", "Coverage", "%", "coverage", digits=1, scale=100.0,
            doc="share of the reachable floor seen by the episode's end"),
    Measure("coverage_auc", "Coverage AUC", "%", "coverage_auc", digits=1, scale=100.0,
            doc="mean coverage after steps 1..T: how early the floor was seen"),
    Measure("explored_m2", "Explored", "m²", "explored_m2", digits=1, doc="floor seen per episode"),
    Measure("collisions", "Collisions/ep", "", "collisions", higher_is_better=False,
            doc="blocked moves per episode"),
    Measure("stuck_share", "Stuck episodes", "%", None, SHARE, higher_is_better=False, digits=1, scale=100.0,
            compute=_stuck, reads=("stuck_steps",),
            doc="share of episodes with STUCK_STEPS steps in a row without moving or new coverage"),
    Measure("vlm_queries", "VLM q/ep", "", "vlm_queries", higher_is_better=None, digits=1,
            doc="VLM queries per episode"),
    Measure("vlm_query_rate", "Query rate", "% of steps", "vlm_query_rate", higher_is_better=None, digits=1,
            scale=100.0, doc="share of an episode's steps that queried the VLM"),
    Measure("query_level", "Query level", "", None, PER_EVENT, events=_query_levels, reads=("query_levels",),
            doc="mean over all queries of the VLM score's level (-1, 0, +1; a failed query 0)"),
    Measure("vlm_failed", "VLM failed/ep", "", "vlm_failed", higher_is_better=False, digits=1,
            doc="failed VLM queries per episode"),
    Measure("vlm_cost_usd", "VLM cost/ep", "USD", "vlm_cost_usd", higher_is_better=False, digits=4,
            doc="the backend's reported cost per episode"),
    Measure("steps_per_s", "Steps/s", "", "steps_per_s", digits=0, doc="env steps per wall-clock second"),
)}


def measure(key: str) -> Measure:
    try:
        return MEASURES[key]
    except KeyError:
        raise KeyError(f"no measure {key!r}; known: {', '.join(MEASURES)}") from None


# ---------------------------------------------------------------------------------------------
# Rows and comparisons
# ---------------------------------------------------------------------------------------------


def interval_text(records: Sequence[Any], keys: Iterable[str] = ("max_pl",)) -> str:
    """What a row's intervals are over: "3 training seeds", or for one evaluation "32 episodes",
    adding the measures of ``keys`` whose spread is over rooms ("32 episodes; Max PL: 32 rooms")."""
    groups = seed_groups(records)
    if len(groups) > 1:
        return f"{len(groups)} training seeds"
    parts = [f"{len(records)} episode{'' if len(records) == 1 else 's'}"]
    for k in keys:
        sp = MEASURES[k].spread(records)
        if sp and sp[1] != "episodes":
            parts.append(f"{MEASURES[k].title}: {len(sp[0])} {sp[1]}")
    return "; ".join(parts)


def paired(m: Measure | str, a: Sequence[Any], b: Sequence[Any], **kw: Any) -> PairedDifference:
    """``a − b`` of a per-episode measure on matched start poses (:func:`stats.paired_difference`)."""
    m = measure(m) if isinstance(m, str) else m
    return stats.paired_difference(m.episode_values(a), m.episode_values(b), **kw)


def improvement(m: Measure | str, a: Sequence[Any], b: Sequence[Any], **kw: Any) -> Interval:
    """P(a better than b) (:func:`stats.probability_of_improvement_interval`): a task is a start
    pose ``(scene_id, episode)``, its runs the training seeds' values there; better is the
    measure's direction (higher when it has none)."""
    m = measure(m) if isinstance(m, str) else m
    sign = -1.0 if m.higher_is_better is False else 1.0

    def runs(records: Sequence[Any]) -> dict[tuple[str, int], list[float]]:
        out: dict[tuple[str, int], list[float]] = {}
        for r in records:
            out.setdefault((r.scene_id, int(r.episode)), []).append(sign * m.episode_value(r))
        return out

    return stats.probability_of_improvement_interval(runs(a), runs(b), **kw)


@dataclass(frozen=True)
class Effect:
    """An effect size to plan for: ``size`` in the measure's display units (5: five coverage
    points), or with ``relative`` a fraction of the baseline's mean (0.1: +10 %)."""

    key: str
    size: float
    relative: bool = False

    def raw(self, baseline_mean: float) -> float:
        """The effect in record units."""
        if self.relative:
            return self.size * baseline_mean
        return self.size / MEASURES[self.key].scale

    @property
    def text(self) -> str:
        m = MEASURES[self.key]
        if self.relative:
            return f"+{100 * self.size:g} % {m.title.lower()}"
        unit = "points" if m.unit == "%" else m.unit
        return f"+{self.size:g} {m.title.lower()} {unit}".rstrip()


#: the measures compared pair by pair, phase against baseline
PAIRED_MEASURES = ("coverage", "unique_instances", "coverage_auc", "instance_confidence")
#: the effects the power lines plan for
POWER_EFFECTS = (Effect("coverage", 5.0), Effect("unique_instances", 0.10, relative=True))


@dataclass(frozen=True)
class Power:
    """The power line of one effect: :class:`stats.PowerLine` in record units, and the effect."""

    effect: Effect
    line: PowerLine
    baseline_mean: float

    @property
    def text(self) -> str:
        m, ln = MEASURES[self.effect.key], self.line
        what = self.effect.text
        if self.effect.relative:
            what += f" ({m.format(self.effect.raw(self.baseline_mean), sign=True)}{' ' + m.unit if m.unit else ''})"
        if ln.seeds < 2 or math.isnan(ln.sd):
            return f"{what}: n/a ({ln.seeds} training seed{'' if ln.seeds == 1 else 's'}, no spread between seeds)"
        needed = "more than 100 000" if ln.needed is None else str(ln.needed)
        unit = "points" if m.unit == "%" else m.unit
        return (f"{what}: {needed} seeds (sd of the per-seed differences {m.format(ln.sd)}{' ' + unit if unit else ''} "
                f"over {ln.seeds} seeds; {ln.seeds} seeds have {100 * ln.power_now:.0f} % power)")


def power(effect: Effect, a: Sequence[Any], b: Sequence[Any], power: float = 0.8, alpha: float = 0.05,
          difference: PairedDifference | None = None) -> Power:
    """Seeds needed for ``effect`` at ``power`` (two-sided ``alpha``), from the observed spread of
    the per-seed paired differences ``a − b`` (:func:`stats.power_line`); ``difference``: that
    paired difference, when already computed."""
    m = MEASURES[effect.key]
    d = difference if difference is not None else paired(m, a, b)
    base = m.value(b)
    return Power(effect, stats.power_line(d.per_seed.values(), effect.raw(base), power, alpha), base)


@dataclass
class Comparison:
    """One phase against one baseline: a paired difference per measure, P(better), the power lines."""

    label: str
    baseline: str
    differences: dict[str, PairedDifference] = field(default_factory=dict)
    better: dict[str, Interval] = field(default_factory=dict)
    powers: list[Power] = field(default_factory=list)


def compare(label: str, a: Sequence[Any], baseline: str, b: Sequence[Any],
            keys: Iterable[str] = PAIRED_MEASURES, effects: Iterable[Effect] = POWER_EFFECTS,
            fields: Iterable[str] | None = None) -> Comparison:
    """The paired comparison of ``a`` (a phase's records, any number of seeds) with ``b`` (a
    baseline's) on the measures ``keys`` both measured (and, with ``fields``, that records with
    those fields can give)."""
    have = None if fields is None else set(fields)
    ok = [k for k in keys if MEASURES[k].measured(a) and MEASURES[k].measured(b)
          and (have is None or MEASURES[k].available(have))]
    c = Comparison(label, baseline)
    for k in ok:
        c.differences[k] = paired(k, a, b)
        c.better[k] = improvement(k, a, b)
    c.powers = [power(e, a, b, difference=c.differences[e.key]) for e in effects if e.key in ok]
    return c
