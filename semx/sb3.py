"""A gymnasium ``VectorEnv`` as a stable-baselines3 ``VecEnv`` (SB3 accepts only its own).

Built by :func:`semx.envpool.to_sb3`; imports stable-baselines3, so only import it when you use it.
The vector env must reset sub-envs in the step that ends their episode
(``autoreset_mode=SAME_STEP``); the last observation goes to ``info["terminal_observation"]``
and ``TimeLimit.truncated`` is set as SB3 expects.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv


class GymVectorAsSB3(VecEnv):
    """SB3's ``VecEnv`` interface over ``venv``; the first reset is seeded with ``seed``."""

    def __init__(self, venv: Any, seed: int | None = 0) -> None:
        self.venv = venv  # before VecEnv.__init__, which asks it for render_mode
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._seed: int | None = seed
        self._actions: np.ndarray | None = None

    def reset(self) -> Any:
        obs, _ = self.venv.reset(seed=self._seed)
        self._seed = None
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> Any:
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        dones = np.logical_or(terminated, truncated)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        final = info.get("final_obs") if isinstance(info, dict) else None
        for i in np.flatnonzero(dones):
            if final is not None:
                infos[i]["terminal_observation"] = final[i]
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def seed(self, seed: int | None = None) -> Sequence[None]:
        self._seed = seed
        return [None] * self.num_envs

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return list(self.venv.get_attr(attr_name))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        self.venv.set_attr(attr_name, value)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any) -> list[Any]:
        return list(self.venv.call(method_name, *args, **kwargs))

    def env_is_wrapped(self, wrapper_class: Any, indices: Any = None) -> list[bool]:
        return [False] * self.num_envs

    def get_images(self) -> Sequence[np.ndarray | None]:
        return list(self.venv.render() or [None] * self.num_envs)
