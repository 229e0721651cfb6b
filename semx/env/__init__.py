"""The exploration task as a gymnasium environment (``semx/Explore-v0``).

* :class:`ExploreEnv` (:mod:`semx.env.core`): scene, step, reward and the paper's depth state;
  its :class:`~semx.env.perception.Perception` holds the detector and the VLM.
* :mod:`semx.env.wrappers`: the observation extras (``env.observe_last_action``,
  ``env.observe_map``) as gymnasium wrappers.
* :func:`make` (the entry point of ``gymnasium.make("semx/Explore-v0", ...)``) and
  :func:`make_env` (a run's env) build the env and apply the wrappers its spec turns on.

What each plugin is built with, and when a phase needs the detector or the VLM, is the run's
:class:`~semx.composition.CompositionPlan`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping, Sequence

import gymnasium as gym

from semx.env.core import ENV_ID, ExploreEnv, run_spec_of, unwrap_env
from semx.env.perception import Perception
from semx.env.state import REDUCTIONS, depth_state, obstacle_state, state_reducer
from semx.env.wrappers import (ADVICE_SIZE, LAST_ACTION_SIZE, LOOP_SIZE, WRAPPERS, AdviceObservation, EgoMapObservation,
                               GridObservation, LastActionObservation, LoopObservation, observe, spec_wrappers)
from semx.errors import SemxError
from semx.spec import EnvSettings, RunSpec, spec_from_mapping

__all__ = ["ADVICE_SIZE", "ENV_ID", "LAST_ACTION_SIZE", "LOOP_SIZE", "REDUCTIONS", "WRAPPERS", "AdviceObservation", "EgoMapObservation", "ExploreEnv",
           "GridObservation", "LastActionObservation", "LoopObservation", "Perception", "depth_state", "make", "make_env", "observe",
           "obstacle_state", "spec_wrappers", "state_reducer", "unwrap_env"]


def make_env(spec: RunSpec | Mapping[str, Any], run_dir: str | Path | None = None, registry: Any = None, *,
             env_index: int = 0, env_count: int = 1, detect_always: bool = False,
             wrappers: Sequence[str] | None = None, source: str | None = None) -> gym.Env:
    """A run's env: built from its spec, with the run folder for the plugins' files (caches),
    under the observation wrappers the spec's ``env.observe_*`` turn on (or ``wrappers``).

    ``detect_always`` runs the detector on every step of every phase that any phase needs it
    in (a relabelling trainer passes :func:`semx.composition.run_detects_always` of its spec;
    the env does not read the agent's settings); ``source`` (default the run folder's
    ``spec.yaml``) names the spec in a plugin's build errors. ``env_index`` of ``env_count``
    envs of one run (env workers) share its VLM budget."""
    spec = run_spec_of(spec)
    if source is None:
        source = str(Path(run_dir) / "spec.yaml") if run_dir is not None else "<spec>"
    env = ExploreEnv(spec, run_dir=str(run_dir) if run_dir is not None else None, registry=registry,
                     env_index=env_index, env_count=env_count, source=source,
                     detect_always=bool(detect_always))
    return observe(env, spec_wrappers(spec) if wrappers is None else wrappers)


_ENV_FIELDS = frozenset(EnvSettings.model_fields)
_ENV_KWARGS = frozenset({"registry", "run_dir", "render_mode", "env_index", "env_count", "overrides",
                         "detect_always", "source"})


def make(spec: RunSpec | EnvSettings | Mapping[str, Any] | None = None, *, wrappers: Sequence[str] | None = None,
         **kwargs: Any) -> gym.Env:
    """Entry point of ``semx/Explore-v0``.

    ``gymnasium.make("semx/Explore-v0", spec=...)`` takes a RunSpec, a mapping of one, the env
    part alone as an EnvSettings, or nothing. ``env=`` gives the env part (an EnvSettings or a
    mapping), and further keywords that are ``env`` field names set those fields::

        gymnasium.make("semx/Explore-v0", spec=run_spec)
        gymnasium.make("semx/Explore-v0", env=EnvSettings(width=64, height=48, state_size=16))
        gymnasium.make("semx/Explore-v0", width=64, height=48, state_size=16, max_steps=50)
        gymnasium.make("semx/Explore-v0", spec=run_spec, wrappers=["last_action", "map"])

    With ``env=`` or env field keywords, they replace or update the env part of ``spec``
    (the RunSpec defaults when ``spec`` is not given). ``wrappers`` names the observation
    wrappers (:data:`~semx.env.wrappers.WRAPPERS`, applied in that order); by default those the
    spec's ``env.observe_*`` turn on. ``registry``, ``run_dir``, ``render_mode``, ``env_index``,
    ``env_count``, ``overrides``, ``detect_always`` and ``source`` go to :class:`ExploreEnv`;
    any other keyword is an error.
    """
    from semx.errors import did_you_mean

    if isinstance(spec, EnvSettings):
        spec = RunSpec(env=spec)
    env_part = kwargs.pop("env", None)
    fields = {k: kwargs.pop(k) for k in list(kwargs) if k in _ENV_FIELDS}
    unknown = sorted(set(kwargs) - _ENV_KWARGS)
    if unknown:
        known = sorted(_ENV_KWARGS | _ENV_FIELDS | {"spec", "env", "wrappers"})
        raise SemxError(f"{ENV_ID}: unknown keyword {unknown[0]!r}{did_you_mean(unknown[0], known)}; "
                        "give spec=, env=, wrappers=, an env field, or one of " + ", ".join(sorted(_ENV_KWARGS)))
    if env_part is not None or fields:
        data = run_spec_of(spec).model_dump(mode="json")
        if isinstance(env_part, EnvSettings):
            data["env"] = env_part.model_dump(mode="json")
        elif isinstance(env_part, Mapping):
            data["env"] = dict(env_part)
        elif env_part is not None:
            raise SemxError(f"env: expected EnvSettings or a mapping, not {type(env_part).__name__}")
        data["env"] = {**data["env"], **fields}
        spec = spec_from_mapping(data)
    env = ExploreEnv(spec, **kwargs)
    return observe(env, spec_wrappers(env.run_spec) if wrappers is None else wrappers)


if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="semx.env:make")
