"""The observation extras beyond the paper's depth state, as gymnasium wrappers.

Each appends its values after those of the env it wraps, so composing them fixes the order::

    env = EgoMapObservation(LastActionObservation(ExploreEnv(spec)))   # depth, last action, map

* :class:`LastActionObservation` (``env.observe_last_action``, ``"last_action"``): the last
  action one-hot (4 values), then whether it collided (1 value); zeros after a reset.
* :class:`EgoMapObservation` (``env.observe_map``, ``"map"``): 17 values of the agent's own
  map of the episode (:class:`~semx.perception.egomap.EgoMap`).
* :class:`LoopObservation` (``env.observe_loop``, ``"loop"``): steps since the last move that
  went anywhere, repeats of the last action, and visits to the current cell (3 values).
* :class:`GridObservation` (``env.observe_grid``, ``"grid"``): the agent's own map as a 16 × 16
  egocentric image of seen floor and obstacles (512 values, :class:`~semx.perception.egogrid.EgoGrid`).
* :class:`AdviceObservation` (``env.observe_advice: frontier | nbv``, ``"advice-frontier"``,
  ``"advice-nbv"``): the planner's next action on the agent's own map, one-hot (3 values).

:func:`observe` applies them by name (``observe(env, ["last_action", "map"])``), and
:func:`spec_wrappers` names those a spec's ``env.observe_*`` turn on: :func:`semx.env.make`
(``gymnasium.make("semx/Explore-v0", ...)``, ``wrappers=[...]`` to choose), :func:`semx.env.make_env`
and the env workers all apply them through :func:`observe`.

The wrappers pass attribute reads they do not answer to the env below (``env.last_frame``,
``env.scene``), as the built-in baselines and the evaluator read them; set attributes on
``unwrap_env(env)``.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from semx.errors import SemxError, did_you_mean
from semx.perception.egogrid import EGOGRID_SIZE, EgoGrid
from semx.perception.egomap import EGOMAP_SIZE, EgoMap
from semx.protocols import Action

#: values appended by ``env.observe_last_action``: the last action one-hot, then its collided flag
LAST_ACTION_SIZE = 5


class ObservationExtra(gym.Wrapper):
    """A wrapper that appends ``size`` values in ``[0, 1]`` to a ``Box`` observation."""

    size = 0

    def __init__(self, env: gym.Env):
        super().__init__(env)
        inner = env.observation_space
        if not isinstance(inner, spaces.Box) or len(inner.shape) != 1:
            raise SemxError(f"{type(self).__name__}: wraps an env with a flat Box observation, not {inner}")
        self.observation_space = spaces.Box(0.0, 1.0, (inner.shape[0] + self.size,), dtype=np.float32)

    def __getattr__(self, name: str) -> Any:
        # only reached when normal lookup fails: the env below answers (gymnasium's wrappers no
        # longer forward reads; semx's baselines and the run metadata read the env's attributes)
        if name.startswith("__") or name == "_np_random" or "env" not in self.__dict__:
            raise AttributeError(name)
        return getattr(self.__dict__["env"], name)

    def _extra_reset(self, info: Mapping[str, Any]) -> np.ndarray:
        raise NotImplementedError

    def _extra_step(self, info: Mapping[str, Any]) -> np.ndarray:
        raise NotImplementedError

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        return np.concatenate([obs, self._extra_reset(info)]), info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return np.concatenate([obs, self._extra_step(info)]), reward, terminated, truncated, info


class LastActionObservation(ObservationExtra):
    """The last action one-hot and whether it collided (``env.observe_last_action``).

    A query or a blocked move leaves the depth unchanged: without this a memoryless
    deterministic policy that once chose such an action would repeat it forever."""

    size = LAST_ACTION_SIZE

    def _extra_reset(self, info: Mapping[str, Any]) -> np.ndarray:
        return np.zeros(LAST_ACTION_SIZE, dtype=np.float32)

    def _extra_step(self, info: Mapping[str, Any]) -> np.ndarray:
        extra = np.zeros(LAST_ACTION_SIZE, dtype=np.float32)
        extra[int(info["action"])] = 1.0
        extra[4] = float(info["collided"])
        return extra


class EgoMapObservation(ObservationExtra):
    """The agent's own map of the episode around its heading (``env.observe_map``): built from
    the frames the env rendered and its odometry, never the scene's ground truth."""

    size = EGOMAP_SIZE

    def __init__(self, env: gym.Env):
        super().__init__(env)
        base = env.unwrapped
        self.egomap = EgoMap(base.camera, base.run_spec.env.step_size_m)  # type: ignore[attr-defined]

    def _extra_reset(self, info: Mapping[str, Any]) -> np.ndarray:
        features: np.ndarray = self.egomap.reset(self.env.unwrapped.last_frame)  # type: ignore[attr-defined]
        return features

    def _extra_step(self, info: Mapping[str, Any]) -> np.ndarray:
        frame = self.env.unwrapped.last_frame  # type: ignore[attr-defined]
        features: np.ndarray = self.egomap.update(frame, moved=int(info["action"]) != int(Action.QUERY),
                                                  collided=bool(info["collided"]))
        return features


#: values appended by ``env.observe_loop``
LOOP_SIZE = 3


class LoopObservation(ObservationExtra):
    """What a policy needs to leave a loop (``env.observe_loop``): the steps since the last
    move that went anywhere, how many times in a row the last action was taken, and how often
    the agent has stood in its current cell this episode. Each count ``k`` appears as
    ``log(1 + k) / log(1 + max_steps)``: it keeps growing over the whole episode where the own
    map's visit count stops at 5 (a policy at a fixed point sees the values change, so the
    fixed point can be learned away).

    Cells are squares of ``env.step_size_m`` on the agent's odometry (its pose), so one forward
    move is one cell."""

    size = LOOP_SIZE

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.cell_m = float(env.unwrapped.run_spec.env.step_size_m)  # type: ignore[attr-defined]
        self._visits: dict[tuple[int, int], int] = {}
        self._still = self._repeats = 0
        self._last = -1
        self._scale = 1.0

    def _cell(self, x: float, y: float) -> tuple[int, int]:
        return int(np.floor(x / self.cell_m)), int(np.floor(y / self.cell_m))

    def _values(self, cell: tuple[int, int]) -> np.ndarray:
        counts = np.array([self._still, self._repeats, self._visits[cell]], dtype=np.float64)
        return (np.log1p(counts) / self._scale).clip(0.0, 1.0).astype(np.float32)

    def _extra_reset(self, info: Mapping[str, Any]) -> np.ndarray:
        base = self.env.unwrapped
        self._scale = float(np.log1p(max(1, int(base.max_steps))))  # type: ignore[attr-defined]
        pose = base.last_frame.pose  # type: ignore[attr-defined]
        cell = self._cell(pose.x, pose.y)
        self._visits = {cell: 1}
        self._still = self._repeats = 0
        self._last = -1
        return self._values(cell)

    def _extra_step(self, info: Mapping[str, Any]) -> np.ndarray:
        action = int(info["action"])
        moved = action == int(Action.MOVE_FORWARD) and not bool(info["collided"])
        self._still = 0 if moved else self._still + 1
        self._repeats = self._repeats + 1 if action == self._last else 1
        self._last = action
        x, y, _ = info["pose"]
        cell = self._cell(float(x), float(y))
        self._visits[cell] = self._visits.get(cell, 0) + 1
        return self._values(cell)


class GridObservation(ObservationExtra):
    """The agent's own map as an egocentric image (``env.observe_grid``): seen floor and
    obstacles on a 16 × 16 square of 0.5 m cells centred on the agent and turned with it,
    built from the frames the env rendered and its odometry, never the scene's ground truth.
    The seen floor reaches as far as the coverage metric counts (``eval.visibility_m``)."""

    size = EGOGRID_SIZE

    def __init__(self, env: gym.Env):
        super().__init__(env)
        base = env.unwrapped
        spec = base.run_spec  # type: ignore[attr-defined]
        self.grid = EgoGrid(base.camera, spec.env.step_size_m, spec.eval.visibility_m)  # type: ignore[attr-defined]

    def _extra_reset(self, info: Mapping[str, Any]) -> np.ndarray:
        return self.grid.reset(self.env.unwrapped.last_frame)  # type: ignore[attr-defined]

    def _extra_step(self, info: Mapping[str, Any]) -> np.ndarray:
        frame = self.env.unwrapped.last_frame  # type: ignore[attr-defined]
        return self.grid.update(frame, moved=int(info["action"]) != int(Action.QUERY),
                                collided=bool(info["collided"]))


#: values appended by ``env.observe_advice``: the planner's next action, one-hot over RotateLeft,
#: MoveForward and RotateRight (a planner never queries)
ADVICE_SIZE = 3


def own_map_planner(env: gym.Env, name: str, field: str) -> Any:
    """Baseline ``name`` built for ``env`` as the evaluator builds it (the env's camera, motion,
    coverage radius and episode length), for use inside training: a privileged one (it reads the
    scene's ground truth) is refused, naming the spec ``field`` that asked for it."""
    from semx.baselines import baseline_context, make_baseline

    base = env.unwrapped
    spec = base.run_spec  # type: ignore[attr-defined]
    ctx = baseline_context(getattr(base, "camera", None), step_size_m=spec.env.step_size_m,
                           rotation_deg=spec.env.rotation_deg, visibility_m=spec.eval.visibility_m,
                           max_steps=spec.env.max_steps)
    planner = make_baseline(name, None, ctx, source=field, path=field)
    if getattr(type(planner), "privileged", False):
        raise SemxError(f"{field}: {name!r} reads the scene's ground truth; "
                        "the agent may only learn from what it could know")
    return planner


def tell_planner(planner: Any, advice: Any, executed: Any) -> None:
    """After a step: the planner learns the action the env executed (its blocked-move check reads
    it); where that was not its ``advice``, its plan is dropped and it plans again from the new pose."""
    planner.last_action = executed
    if executed != advice:
        planner.plan = []


class AdviceObservation(ObservationExtra):
    """A classical planner's next action on the agent's own map (``env.observe_advice``): the
    baseline ``planner`` (``frontier`` or ``nbv``, built as the evaluator builds it) reads each
    frame the env rendered, as it does when it drives, and its choice is appended one-hot. The
    policy decides what to do with it: follow it, or deviate (to query, say).

    After each step the planner is told the action the env executed (its blocked-move check reads
    it); where that was not its advice, its plan is dropped and it plans again from the new pose
    on the next frame. It reads no ground truth (a privileged baseline is refused)."""

    size = ADVICE_SIZE
    planner_name = ""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.planner = own_map_planner(env, self.planner_name, "env.observe_advice")
        self.advice: Action | None = None
        self._seed = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        self._seed = 0 if seed is None else int(seed)
        return super().reset(seed=seed, options=options)

    def _values(self) -> np.ndarray:
        self.advice = Action(int(self.planner(None, self.env.unwrapped)))
        extra = np.zeros(ADVICE_SIZE, dtype=np.float32)
        if int(self.advice) < ADVICE_SIZE:
            extra[int(self.advice)] = 1.0
        return extra

    def _extra_reset(self, info: Mapping[str, Any]) -> np.ndarray:
        self.planner.reset(self._seed)
        return self._values()

    def _extra_step(self, info: Mapping[str, Any]) -> np.ndarray:
        tell_planner(self.planner, self.advice, Action(int(info["action"])))
        return self._values()


class FrontierAdvice(AdviceObservation):
    """:class:`AdviceObservation` of the repaired ``frontier`` explorer."""

    planner_name = "frontier"


class NbvAdvice(AdviceObservation):
    """:class:`AdviceObservation` of the ``nbv`` next-best-view planner."""

    planner_name = "nbv"


#: the observation wrappers by name, in the order a spec's ``env.observe_*`` stack them
WRAPPERS: dict[str, type[ObservationExtra]] = {"last_action": LastActionObservation, "map": EgoMapObservation,
                                               "loop": LoopObservation, "grid": GridObservation,
                                               "advice-frontier": FrontierAdvice,
                                               "advice-nbv": NbvAdvice}


def spec_wrappers(settings: Any) -> list[str]:
    """The wrappers a spec's env section turns on (``observe_last_action``, ``observe_map``,
    ``observe_loop``, ``observe_grid``, ``observe_advice``), in order. ``settings`` is a :class:`~semx.spec.RunSpec` or its
    :class:`~semx.spec.EnvSettings`."""
    e = getattr(settings, "env", settings)
    advice = getattr(e, "observe_advice", None)
    return [name for name, on in (("last_action", e.observe_last_action), ("map", e.observe_map),
                                  ("loop", e.observe_loop), ("grid", getattr(e, "observe_grid", False)),
                                  (f"advice-{advice}", advice is not None)) if on]


def observe(env: gym.Env, names: Sequence[str]) -> gym.Env:
    """``env`` under the observation wrappers ``names`` (each appends after the one before)."""
    if isinstance(names, str):
        names = [names]
    for name in names:
        if name not in WRAPPERS:
            raise SemxError(f"wrappers: no observation wrapper {name!r}{did_you_mean(name, WRAPPERS)}; "
                            f"known: {', '.join(WRAPPERS)}")
        env = WRAPPERS[name](env)
    return env
