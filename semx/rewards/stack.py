"""The layered reward: ``R_C`` on a collision, otherwise ``Σ_i w_i · r_i`` (eq. 1 and eq. 2).

The stack owns the weighting. Layers return raw terms; every raw term goes into
``info["reward_terms"]`` so that the replay buffer can store them and re-weight them when a
curriculum phase changes the weights (:func:`combine` is the one formula both use).
"""

from __future__ import annotations

import math
from typing import Iterable, Mapping, overload

import numpy as np

from semx.errors import PluginError, SemxError
from semx.protocols import RewardLayer, StepContext


@overload
def combine(
    terms: Mapping[str, float],
    weights: Mapping[str, float],
    collided: bool | np.ndarray,
    collision_penalty: float,
    names: list[str] | None = None,
) -> float: ...


@overload
def combine(
    terms: np.ndarray,
    weights: Mapping[str, float] | np.ndarray,
    collided: bool | np.ndarray,
    collision_penalty: float,
    names: list[str] | None = None,
) -> np.ndarray: ...


def combine(
    terms: Mapping[str, float] | np.ndarray,
    weights: Mapping[str, float] | np.ndarray,
    collided: bool | np.ndarray,
    collision_penalty: float,
    names: list[str] | None = None,
) -> float | np.ndarray:
    """The reward of eq. 1/2 for one step (mappings) or a batch (arrays ``[B, L]``, ``[L]``).

    With arrays, ``names`` is not needed: ``terms[:, i]`` pairs with ``weights[i]``.
    """
    if isinstance(terms, Mapping):
        assert isinstance(weights, Mapping), "a step's terms by name need weights by name"
        if collided:
            return float(collision_penalty)
        return float(sum(weights.get(k, 0.0) * float(v) for k, v in terms.items()))
    t = np.asarray(terms, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    explore = t @ w if t.size else np.zeros(t.shape[:-1])
    return np.where(np.asarray(collided, dtype=bool), collision_penalty, explore)


class RewardStack:
    """Scores a step with every layer and combines the raw terms with the current weights."""

    def __init__(
        self,
        layers: Mapping[str, RewardLayer],
        weights: Mapping[str, float] | None = None,
        collision_penalty: float = -1.0,
        origins: Mapping[str, str] | None = None,
    ):
        self.layers = dict(layers)
        #: ``{layer name: plugin origin}`` for error messages (the host fills it; default: the name)
        self.origins: dict[str, str] = dict(origins or {})
        self.collision_penalty = float(collision_penalty)
        self.weights: dict[str, float] = {}
        #: layers that are not scored (term 0, no metrics, no work): the env marks those that no
        #: phase of the run weights (:meth:`set_idle`); weighting one scores it again
        self.idle: frozenset[str] = frozenset()
        self.set_weights(weights or {})

    @property
    def names(self) -> list[str]:
        return list(self.layers)

    @property
    def requires(self) -> frozenset[str]:
        return self.requires_under(self.weights)

    def requires_under(self, weights: Mapping[str, float]) -> frozenset[str]:
        """What the layers that ``weights`` weight non-zero need: "detections", "vlm"."""
        need: set[str] = set()
        for name, layer in self.layers.items():
            if float(weights.get(name, 0.0)) != 0.0:
                need |= set(getattr(layer, "requires", frozenset()))
        return frozenset(need)

    def set_weights(self, weights: Mapping[str, float]) -> None:
        unknown = sorted(set(weights) - set(self.layers))
        if unknown:
            raise KeyError(f"weights for unconfigured layers: {', '.join(unknown)}")
        self.weights = {name: float(weights.get(name, 0.0)) for name in self.layers}
        self.idle = frozenset(n for n in self.idle if self.weights[n] == 0.0)

    def set_idle(self, names: Iterable[str]) -> None:
        """Stop scoring ``names`` (those weighted now are kept): a layer that no phase weights
        only costs time, and its term of 0 is what every weighting makes of it anyway."""
        names = list(names)
        unknown = sorted(set(names) - set(self.layers))
        if unknown:
            raise KeyError(f"idle layers that are not configured: {', '.join(unknown)}")
        self.idle = frozenset(n for n in names if self.weights[n] == 0.0)

    def weight_vector(self) -> np.ndarray:
        return np.array([self.weights[n] for n in self.layers], dtype=np.float32)

    def _plugin_error(self, name: str, method: str, err: BaseException | None, what: str = "") -> PluginError:
        origin = self.origins.get(name, name)
        detail = what or f"raised in {method}(): {type(err).__name__}: {str(err).splitlines()[0][:300] if str(err) else ''}"
        return PluginError(f"reward layer {name!r} (plugin {origin}) {detail}", kind="reward_layer",
                           name=name, origin=origin)

    def reset(self) -> None:
        for name, layer in self.layers.items():
            try:
                layer.reset()
            except SemxError:
                raise
            except Exception as err:  # noqa: BLE001 - a plugin bug, reported as one line naming it
                raise self._plugin_error(name, "reset", err) from err

    def score(self, step: StepContext) -> tuple[float, dict[str, float], dict[str, float]]:
        """``(reward, raw terms by layer, metrics by "layer/metric")`` for one step.

        Every layer scores every step, even on a collision or at weight 0, so its per-episode
        memory (seen keypoints, seen classes) stays true to what the agent saw, except an
        :attr:`idle` one (weighted in no phase), whose term is 0 without a call. A layer that
        raises, or returns a value that is not a finite number, is a
        :class:`~semx.errors.PluginError` naming the layer and its plugin.
        """
        terms: dict[str, float] = {}
        metrics: dict[str, float] = {}
        for name, layer in self.layers.items():
            if name in self.idle:
                terms[name] = 0.0
                continue
            try:
                out = layer.score(step)
                value = float(out.value)
                items = [(f"{name}/{key}", float(v)) for key, v in dict(out.metrics).items()]
            except SemxError:
                raise
            except Exception as err:  # noqa: BLE001 - a plugin bug, reported as one line naming it
                raise self._plugin_error(name, "score", err) from err
            if not math.isfinite(value):
                raise self._plugin_error(name, "score", None, f"returned a reward term of {value} from score()")
            terms[name] = value
            metrics.update(items)
        reward = combine(terms, self.weights, step.frame.collided, self.collision_penalty)
        return reward, terms, metrics
