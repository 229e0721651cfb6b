"""The statistics of evaluation results, in one place, on :mod:`scipy.stats`.

Every interval semx prints comes from here, and every interval says what it is over: an
:class:`Estimate` or :class:`Interval` carries ``n`` and ``over`` ("training seeds",
"episodes", "rooms"), and :attr:`Estimate.label` reads "over 3 training seeds".

* :func:`estimate`: a mean and its 95 % Student-t interval, ``t_{0.975, n−1} · s / √n``;
* :func:`per_seed_means`, :func:`pair`, :func:`paired_difference`: two policies compared on the
  same start poses, keyed by ``(training_seed, scene_id, episode)``; a policy evaluated once
  (training seed ``None``, a baseline) pairs with every seed's record of the same
  ``(scene_id, episode)``. The difference gets a t interval over training seeds (of the per-seed
  mean differences), one over episodes (of the per-episode differences, averaged over seeds)
  and a stratified bootstrap interval over both;
* :func:`stratified_bootstrap`: resample seeds, then episodes within each drawn seed;
* :func:`iqm`, :func:`iqm_interval`: the interquartile mean (``trim_mean(x, 0.25)``);
* :func:`probability_of_improvement`: P(X > Y) as rliable defines it (Agarwal et al. 2021), the
  mean over tasks of the Mann–Whitney U statistic over ``n·m`` (ties count 1/2), and
  :func:`probability_of_improvement_interval`;
* :func:`paired_t_power`, :func:`seeds_needed`, :func:`power_line`: how many training seeds a
  paired t-test needs to detect an effect with 80 % power at two-sided α = 0.05, from the
  noncentral t distribution.

Resampling uses a :class:`numpy.random.Generator` with a fixed seed (``seed=0`` unless told), so
the same records give the same intervals.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats as sps

#: the confidence level of every interval
LEVEL = 0.95
#: bootstrap resamples unless told
RESAMPLES = 2000

#: ``(training_seed, scene_id, episode)``: where a per-episode value was measured
Key = tuple[Any, str, int]


# ---------------------------------------------------------------------------------------------
# Intervals
# ---------------------------------------------------------------------------------------------


def _over(n: int, over: str) -> str:
    if not over:
        return ""
    unit = over[:-1] if n == 1 and over.endswith("s") else over
    return f"over {n} {unit}"


@dataclass(frozen=True)
class Estimate:
    """A mean and the half-width of its symmetric 95 % interval (NaN with fewer than 2 values),
    over ``n`` values that are ``over`` ("training seeds", "episodes", "rooms")."""

    mean: float
    ci95: float
    n: int
    over: str = ""

    @property
    def low(self) -> float:
        return self.mean - self.ci95

    @property
    def high(self) -> float:
        return self.mean + self.ci95

    @property
    def half_width(self) -> float:
        return self.ci95

    @property
    def label(self) -> str:
        """What the interval is over: "over 3 training seeds" ("" when not said)."""
        return _over(self.n, self.over)

    def scaled(self, k: float) -> Estimate:
        return Estimate(self.mean * k, self.ci95 * k, self.n, self.over)

    def to_json(self) -> dict[str, Any]:
        return {"mean": _num(self.mean), "ci95": _num(self.ci95), "n": self.n, "over": self.over}

    def __str__(self) -> str:
        return format_estimate(self)


@dataclass(frozen=True)
class Interval:
    """A point value and an interval that need not be symmetric (a bootstrap's percentiles),
    from ``n`` units that are ``over``, made by ``method``."""

    value: float
    low: float
    high: float
    n: int
    over: str = ""
    method: str = ""

    @property
    def label(self) -> str:
        return _over(self.n, self.over)

    def scaled(self, k: float) -> Interval:
        lo, hi = sorted((self.low * k, self.high * k))
        return Interval(self.value * k, lo, hi, self.n, self.over, self.method)

    def to_json(self) -> dict[str, Any]:
        return {"value": _num(self.value), "low": _num(self.low), "high": _num(self.high), "n": self.n,
                "over": self.over, "method": self.method}

    def __str__(self) -> str:
        return format_interval(self)


def _num(v: float) -> float | None:
    return None if v is None or math.isnan(v) else float(v)


def t_quantile(dof: float, level: float = LEVEL) -> float:
    """The two-sided Student-t quantile ``t_{(1+level)/2, dof}`` (NaN for fewer than 1 degree)."""
    if not dof >= 1:
        return math.nan
    return float(sps.t.ppf(0.5 + level / 2, dof))


def estimate(values: Iterable[float], over: str = "", level: float = LEVEL) -> Estimate:
    """The mean of a sample and the half-width of its Student-t interval, ``t · sem``."""
    x = np.asarray(list(values), dtype=np.float64)
    n = len(x)
    if n == 0:
        return Estimate(math.nan, math.nan, 0, over)
    if n == 1:
        return Estimate(float(x[0]), math.nan, 1, over)
    return Estimate(float(x.mean()), t_quantile(n - 1, level) * float(sps.sem(x)), n, over)


def mean_interval(values: Iterable[float], over: str = "", level: float = LEVEL) -> Estimate:
    """:func:`estimate` by another name: the mean and its Student-t interval (``.half_width``)."""
    return estimate(values, over, level)


def _digits(v: float, digits: int, compact: bool) -> int:
    return 0 if compact and abs(v) >= 100 else digits


def format_estimate(e: Estimate, digits: int = 2, compact: bool = False, sign: bool = False) -> str:
    """``mean ± half-width`` (the mean alone without an interval, "–" without a mean).
    ``compact``: no decimals from 100 up; ``sign``: a leading + on positive values."""
    if math.isnan(e.mean):
        return "–"
    d = _digits(e.mean, digits, compact)
    s = "+" if sign else ""
    if math.isnan(e.ci95):
        return f"{e.mean:{s}.{d}f}"
    return f"{e.mean:{s}.{d}f} ± {e.ci95:.{d}f}"


def format_interval(i: Interval, digits: int = 2, compact: bool = False, sign: bool = False) -> str:
    """``value [low, high]``."""
    if math.isnan(i.value):
        return "–"
    d = _digits(i.value, digits, compact)
    s = "+" if sign else ""
    if math.isnan(i.low) or math.isnan(i.high):
        return f"{i.value:{s}.{d}f}"
    return f"{i.value:{s}.{d}f} [{i.low:{s}.{d}f}, {i.high:{s}.{d}f}]"


# ---------------------------------------------------------------------------------------------
# Seeds, pairs, paired differences
# ---------------------------------------------------------------------------------------------


def by_seed(values: Mapping[Key, float]) -> dict[Any, list[float]]:
    """Per-episode values grouped by training seed (the key's first part), in key order."""
    out: dict[Any, list[float]] = {}
    for key in sorted(values, key=_key_order):
        out.setdefault(key[0], []).append(float(values[key]))
    return out


def _key_order(key: Key) -> tuple[Any, ...]:
    return (key[0] is not None, -1 if key[0] is None else key[0], str(key[1]), key[2])


def per_seed_means(values: Mapping[Key, float]) -> dict[Any, float]:
    """The mean of each training seed's per-episode values."""
    return {s: float(np.mean(v)) for s, v in by_seed(values).items()}


def _seeds(values: Mapping[Key, float]) -> set[Any]:
    return {k[0] for k in values}


def pair(a: Mapping[Key, float], b: Mapping[Key, float]) -> dict[Key, tuple[float, float]]:
    """``{key: (a, b)}`` for the keys both sides measured, keyed as ``a``.

    A side evaluated once (every training seed ``None``: a baseline) is matched with every seed
    of the other side by ``(scene_id, episode)``; otherwise keys must agree in full. Keys only
    one side has are left out."""
    a_once, b_once = _seeds(a) <= {None}, _seeds(b) <= {None}
    out: dict[Key, tuple[float, float]] = {}
    if b_once and not a_once:
        for k, v in a.items():
            if (None, k[1], k[2]) in b:
                out[k] = (float(v), float(b[(None, k[1], k[2])]))
    elif a_once and not b_once:
        for k, v in b.items():
            if (None, k[1], k[2]) in a:
                out[k] = (float(a[(None, k[1], k[2])]), float(v))
    else:
        out = {k: (float(v), float(b[k])) for k, v in a.items() if k in b}
    return dict(sorted(out.items(), key=lambda kv: _key_order(kv[0])))


@dataclass(frozen=True)
class PairedDifference:
    """``a − b`` on matched start poses.

    ``over_seeds``: t interval over the per-seed mean differences (``per_seed``);
    ``over_episodes``: t interval over the per-episode differences, each averaged over seeds;
    ``bootstrap``: percentile interval of the mean of per-seed means, resampling seeds and
    episodes within seed. ``pairs``: matched (seed, episode) pairs."""

    mean: float
    per_seed: dict[Any, float]
    over_seeds: Estimate
    over_episodes: Estimate
    bootstrap: Interval
    pairs: int

    @property
    def seeds(self) -> int:
        return len(self.per_seed)

    def scaled(self, k: float) -> PairedDifference:
        return PairedDifference(self.mean * k, {s: v * k for s, v in self.per_seed.items()},
                                self.over_seeds.scaled(k), self.over_episodes.scaled(k), self.bootstrap.scaled(k),
                                self.pairs)

    def to_json(self) -> dict[str, Any]:
        return {"mean": _num(self.mean), "per_seed": {str(s): v for s, v in self.per_seed.items()},
                "over_seeds": self.over_seeds.to_json(), "over_episodes": self.over_episodes.to_json(),
                "bootstrap": self.bootstrap.to_json(), "pairs": self.pairs}


def paired_difference(a: Mapping[Key, float], b: Mapping[Key, float], *, level: float = LEVEL,
                      resamples: int = RESAMPLES, seed: int = 0) -> PairedDifference:
    """The difference ``a − b`` of two policies' per-episode values on the keys :func:`pair`
    matches, with its intervals over training seeds, over episodes, and bootstrapped."""
    matched = pair(a, b)
    if not matched:
        nan = Estimate(math.nan, math.nan, 0)
        return PairedDifference(math.nan, {}, nan, nan, Interval(math.nan, math.nan, math.nan, 0), 0)
    diffs = {k: x - y for k, (x, y) in matched.items()}
    groups = by_seed(diffs)
    per_seed = {s: float(np.mean(v)) for s, v in groups.items()}
    per_episode: dict[tuple[str, int], list[float]] = {}
    for k, d in diffs.items():
        per_episode.setdefault((k[1], k[2]), []).append(d)
    over_seeds = estimate(per_seed.values(), "training seeds", level)
    over_episodes = estimate((float(np.mean(v)) for v in per_episode.values()), "episodes", level)
    boot = stratified_bootstrap(groups, level=level, resamples=resamples, seed=seed)
    return PairedDifference(over_seeds.mean, per_seed, over_seeds, over_episodes, boot, len(diffs))


def seed_difference(a: Mapping[Any, float], b: Mapping[Any, float], level: float = LEVEL) -> Estimate:
    """``a − b`` of per-seed values (``{training_seed: value}``) with its t interval over seeds;
    a side with the one seed ``None`` (evaluated once) is subtracted from every seed of the other."""
    if set(b) == {None}:
        d = [float(v) - float(b[None]) for s, v in sorted(a.items(), key=lambda kv: str(kv[0]))]
    elif set(a) == {None}:
        d = [float(a[None]) - float(v) for s, v in sorted(b.items(), key=lambda kv: str(kv[0]))]
    else:
        d = [float(a[s]) - float(b[s]) for s in sorted(set(a) & set(b), key=str)]
    return estimate(d, "training seeds", level)


# ---------------------------------------------------------------------------------------------
# Bootstrap, interquartile mean, probability of improvement
# ---------------------------------------------------------------------------------------------

#: statistics :func:`stratified_bootstrap` knows by name, on an array of shape (..., seeds, episodes)
_NAMED: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "mean": lambda x: x.mean(axis=-1).mean(axis=-1),
    "iqm": lambda x: sps.trim_mean(x.reshape(*x.shape[:-2], -1), 0.25, axis=-1),
}


def _groups(groups: Mapping[Any, Sequence[float]] | Sequence[Sequence[float]]) -> list[np.ndarray]:
    seq = list(groups.values()) if isinstance(groups, Mapping) else list(groups)
    return [np.asarray(g, dtype=np.float64) for g in seq if len(g)]


def _statistic_of_lists(statistic: str | Callable[[list[np.ndarray]], float]) -> Callable[[list[np.ndarray]], float]:
    if callable(statistic):
        return statistic
    if statistic == "mean":
        return lambda gs: float(np.mean([g.mean() for g in gs]))
    if statistic == "iqm":
        return lambda gs: iqm(np.concatenate(gs))
    raise ValueError(f"unknown statistic {statistic!r} (use 'mean', 'iqm' or a function)")


def stratified_bootstrap(groups: Mapping[Any, Sequence[float]] | Sequence[Sequence[float]],
                         statistic: str | Callable[[list[np.ndarray]], float] = "mean", *, level: float = LEVEL,
                         resamples: int = RESAMPLES, seed: int = 0, over: str = "training seeds") -> Interval:
    """A percentile bootstrap interval of ``statistic`` over values grouped by training seed:
    each resample draws the seeds with replacement, then each drawn seed's episodes with
    replacement. ``statistic`` is "mean" (the mean of per-seed means), "iqm" (the interquartile
    mean of all values) or a function of the list of per-seed arrays. With one seed this is the
    bootstrap over its episodes."""
    gs = _groups(groups)
    fn = _statistic_of_lists(statistic)
    if not gs:
        return Interval(math.nan, math.nan, math.nan, 0, over, "bootstrap")
    value = fn(gs)
    rng = np.random.default_rng(seed)
    s = len(gs)
    picks = rng.integers(0, s, size=(resamples, s))
    sizes = {len(g) for g in gs}
    if len(sizes) == 1 and isinstance(statistic, str):  # equal groups: one array (resamples, seeds, episodes)
        n = sizes.pop()
        x = np.stack(gs)
        rows = rng.integers(0, n, size=(resamples, s, n))
        dist = _NAMED[statistic](x[picks[:, :, None], rows])
    else:
        dist = np.empty(resamples)
        for b in range(resamples):
            drawn = [gs[i] for i in picks[b]]
            dist[b] = fn([g[rng.integers(0, len(g), len(g))] for g in drawn])
    lo, hi = np.quantile(dist, [(1 - level) / 2, (1 + level) / 2])
    name = "bootstrap over seeds and episodes" if s > 1 else "bootstrap over episodes"
    return Interval(float(value), float(lo), float(hi), s if s > 1 else len(gs[0]),
                    over if s > 1 else "episodes", name)


def iqm(values: Iterable[float]) -> float:
    """The interquartile mean: the mean of the middle 50 % (``scipy.stats.trim_mean(x, 0.25)``)."""
    x = np.asarray(list(values), dtype=np.float64)
    return float(sps.trim_mean(x, 0.25)) if len(x) else math.nan


def iqm_interval(values: Iterable[float] | Mapping[Any, Sequence[float]], *, level: float = LEVEL,
                 resamples: int = RESAMPLES, seed: int = 0) -> Interval:
    """The IQM with a bootstrap interval: stratified over seeds and episodes for values grouped
    by seed (a mapping), else ``scipy.stats.bootstrap`` over one sample's episodes."""
    if isinstance(values, Mapping):
        return stratified_bootstrap(values, "iqm", level=level, resamples=resamples, seed=seed)
    x = np.asarray(list(values), dtype=np.float64)
    if len(x) < 2:
        v = iqm(x)
        return Interval(v, math.nan, math.nan, len(x), "episodes", "bootstrap")
    # scipy >= 1.15 names the generator ``rng``, older ones ``random_state``
    gen = "rng" if "rng" in inspect.signature(sps.bootstrap).parameters else "random_state"
    res = sps.bootstrap((x,), lambda s, axis: sps.trim_mean(s, 0.25, axis=axis), confidence_level=level,
                        n_resamples=resamples, method="percentile", **{gen: np.random.default_rng(seed)})
    ci = res.confidence_interval
    return Interval(iqm(x), float(ci.low), float(ci.high), len(x), "episodes", "bootstrap")


def _u_over_nm(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Mann–Whitney U of x against y over ``n·m`` along the last axis (ties count 1/2)."""
    gt = (x[..., :, None] > y[..., None, :]).mean(axis=(-2, -1))
    eq = (x[..., :, None] == y[..., None, :]).mean(axis=(-2, -1))
    return np.asarray(gt + 0.5 * eq, dtype=np.float64)


def probability_of_improvement(x: Mapping[Any, Sequence[float]], y: Mapping[Any, Sequence[float]]) -> float:
    """P(X > Y) (rliable): over the tasks both have, the mean of ``U / (n·m)``, where ``U`` is the
    Mann–Whitney statistic of task's X runs (``n`` values) against its Y runs (``m``), a pair
    counting 1 when x > y and 1/2 when tied (``scipy.stats.mannwhitneyu(x, y).statistic``)."""
    tasks = [t for t in x if t in y and len(x[t]) and len(y[t])]
    if not tasks:
        return math.nan
    return float(np.mean([_u_over_nm(np.asarray(x[t], float), np.asarray(y[t], float)) for t in tasks]))


def probability_of_improvement_interval(x: Mapping[Any, Sequence[float]], y: Mapping[Any, Sequence[float]],
                                        *, level: float = LEVEL, resamples: int = RESAMPLES,
                                        seed: int = 0) -> Interval:
    """P(X > Y) with rliable's stratified bootstrap: each task's X runs and Y runs are resampled
    with replacement, independently, the tasks kept."""
    tasks = [t for t in x if t in y and len(x[t]) and len(y[t])]
    if not tasks:
        return Interval(math.nan, math.nan, math.nan, 0, "tasks", "bootstrap")
    if all(len(x[t]) == 1 and len(y[t]) == 1 for t in tasks):
        # one run a side (one training seed): every resample is the sample, so there is no interval
        return Interval(probability_of_improvement(x, y), math.nan, math.nan, len(tasks), "tasks",
                        "none: one run per task")
    rng = np.random.default_rng(seed)
    total = np.zeros(resamples)
    for t in tasks:
        xt, yt = np.asarray(x[t], float), np.asarray(y[t], float)
        xs = xt[rng.integers(0, len(xt), size=(resamples, len(xt)))]
        ys = yt[rng.integers(0, len(yt), size=(resamples, len(yt)))]
        total += _u_over_nm(xs, ys)
    dist = total / len(tasks)
    lo, hi = np.quantile(dist, [(1 - level) / 2, (1 + level) / 2])
    return Interval(probability_of_improvement(x, y), float(lo), float(hi), len(tasks), "tasks",
                    "bootstrap of runs within tasks")


# ---------------------------------------------------------------------------------------------
# Power
# ---------------------------------------------------------------------------------------------


def paired_t_power(effect: float, sd: float, n: int, alpha: float = 0.05) -> float:
    """The power of a two-sided paired t-test at level ``alpha`` with ``n`` pairs (training seeds)
    to detect a true mean difference ``effect`` when the differences have standard deviation
    ``sd``: ``P(|T| > t_{1−α/2, n−1})`` for ``T`` noncentral t with ``n − 1`` degrees and
    noncentrality ``effect / sd · √n``."""
    if n < 2 or not sd > 0 or math.isnan(effect):
        return math.nan
    dof = n - 1
    crit = sps.t.ppf(1 - alpha / 2, dof)
    nc = abs(effect) / sd * math.sqrt(n)
    lower = float(sps.nct.cdf(-crit, dof, nc))  # the far tail: scipy returns NaN where it underflows
    return float(sps.nct.sf(crit, dof, nc)) + (0.0 if math.isnan(lower) else lower)


def seeds_needed(effect: float, sd: float, power: float = 0.8, alpha: float = 0.05,
                 max_seeds: int = 100_000) -> int | None:
    """The fewest training seeds (≥ 2) at which :func:`paired_t_power` reaches ``power``; None
    when ``sd`` is not a positive number or more than ``max_seeds`` would be needed."""
    if not sd > 0 or not abs(effect) > 0:
        return None
    if paired_t_power(effect, sd, max_seeds, alpha) < power:
        return None
    lo, hi = 2, 2
    while paired_t_power(effect, sd, hi, alpha) < power:
        lo, hi = hi, min(2 * hi, max_seeds)
    while lo < hi:  # power grows with n: the first n that reaches it
        mid = (lo + hi) // 2
        if paired_t_power(effect, sd, mid, alpha) >= power:
            hi = mid
        else:
            lo = mid + 1
    return lo


@dataclass(frozen=True)
class PowerLine:
    """How many training seeds a paired t-test needs for ``effect``, given ``sd``, the standard
    deviation of the ``seeds`` observed per-seed differences."""

    effect: float
    sd: float
    seeds: int
    needed: int | None
    power_now: float
    power: float = 0.8
    alpha: float = 0.05

    def to_json(self) -> dict[str, Any]:
        return {"effect": self.effect, "sd": _num(self.sd), "seeds": self.seeds, "needed": self.needed,
                "power_now": _num(self.power_now), "power": self.power, "alpha": self.alpha}


def power_line(per_seed_differences: Iterable[float], effect: float, power: float = 0.8,
               alpha: float = 0.05) -> PowerLine:
    """The seeds needed to detect ``effect`` from the spread of observed per-seed paired
    differences (their sample standard deviation), and the power the observed seeds have."""
    d = np.asarray(list(per_seed_differences), dtype=np.float64)
    sd = float(d.std(ddof=1)) if len(d) > 1 else math.nan
    return PowerLine(effect, sd, len(d), seeds_needed(effect, sd, power, alpha),
                     paired_t_power(effect, sd, len(d), alpha), power, alpha)
