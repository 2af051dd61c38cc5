"""A stable-baselines3 ``VecEnv`` over kkgym's native vector env (no DummyVecEnv, no subprocesses).

stable-baselines3 does not take Gymnasium vector envs; this adapter gives it one: the whole batch is
stepped by one compiled call, and SB3's conventions are kept (auto-reset in the same step, the last
observation of an ended episode in ``infos[i]["terminal_observation"]``, ``TimeLimit.truncated``,
``is_success``: the task's own success, landed flat on the land-flat task, the task's regime on a
regime task). Needs the
``train`` extra (``pip install "kkgym[train]"``).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from numpy.typing import NDArray

try:
    from stable_baselines3.common.vec_env.base_vec_env import (
        VecEnv,
        VecEnvIndices,
        VecEnvObs,
        VecEnvStepReturn,
    )
except ImportError as err:  # pragma: no cover - exercised only without the extra
    raise ImportError(
        "kkgym.sb3 needs stable-baselines3: install the extra with `pip install \"kkgym[train]\"`"
    ) from err

from kkgym.envs.vector import FallingTorusVectorEnv

#: The end-of-episode infos passed on (``is_success``: the task's own success, which SB3 reads).
_END_KEYS = ("success", "is_success", "tilt_at_landing_deg", "landing_speed", "fall_time",
             "numerical_error", "regime", "landed")


class FallingTorusSB3VecEnv(VecEnv):
    """``num_envs`` falling tori as an SB3 VecEnv. Keyword arguments go to the env (see
    :class:`kkgym.envs.FallingTorusEnv`); ``max_episode_steps`` truncates as the registration does.

    Seeding follows SB3: ``seed(s)`` makes the next ``reset()`` seed env i with s + i.
    """

    def __init__(self, num_envs: int = 8, max_episode_steps: int | None = 800, **env_kwargs: Any):
        self.venv = FallingTorusVectorEnv(
            num_envs=num_envs, max_episode_steps=max_episode_steps,
            autoreset_mode=AutoresetMode.SAME_STEP, **env_kwargs,
        )
        super().__init__(num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._actions: NDArray[np.float32] | None = None
        self.render_mode = None
        self.env_kwargs = dict(env_kwargs, max_episode_steps=max_episode_steps)

    # ----- VecEnv API -------------------------------------------------------------------------
    def reset(self) -> VecEnvObs:
        seeds = self._seeds
        obs, _ = self.venv.reset(seed=None if all(s is None for s in seeds) else list(seeds))
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: NDArray[Any]) -> None:
        self._actions = np.asarray(actions, dtype=np.float32).reshape(self.num_envs, 3)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_async() must be called before step_wait()")
        obs, rewards, terminated, truncated, infos = self.venv.step(self._actions)
        self._actions = None
        dones = terminated | truncated
        out: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            final_obs = infos["final_obs"]
            for i in np.flatnonzero(dones):
                d = out[i]
                d["terminal_observation"] = final_obs[i]
                d["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                for k in _END_KEYS:
                    if k in infos and infos["_" + k][i]:
                        v = infos[k][i]
                        d[k] = v.item() if isinstance(v, np.generic) else v
        return obs, rewards.astype(np.float32), dones, out

    def close(self) -> None:
        self.venv.close()

    def get_images(self) -> Sequence[NDArray[Any] | None]:
        return [None] * self.num_envs

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.venv, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError(
            f"FallingTorusSB3VecEnv cannot set {attr_name!r} per env: make a new env with the "
            f"changed arguments instead"
        )

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        fn = getattr(self.venv, method_name)
        return [fn(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def _get_indices(self, indices: VecEnvIndices) -> Iterable[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices
