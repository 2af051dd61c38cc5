"""Environments by id, for training and evaluation alike: the registration's arguments with a
caller's on top, and vector envs built the fastest way the id allows.

Everything here is generic over the registered ids (``kkgym.ENV_IDS`` and a user's own): an id whose
registration uses kkgym's vector entry point runs on the native vector env; anything else falls
back to Gymnasium's / SB3's generic vectorisation.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym

import kkgym

NATIVE_VECTOR_ENTRY = "kkgym.envs.vector:FallingTorusVectorEnv"


def check_env_id(env_id: str) -> gym.envs.registration.EnvSpec:
    """The registration of ``env_id``, or a ValueError listing the kkgym ids. ``MODULE:ID`` is
    Gymnasium's form for an id that importing MODULE registers (as ``gym.make`` reads it): the
    module is imported, then ID looked up."""
    module, colon, name = env_id.rpartition(":")
    if colon:
        import importlib

        try:
            importlib.import_module(module)
        except ImportError as err:
            raise ValueError(f"environment id {env_id!r}: importing {module!r}, which should "
                             f"register {name!r}, failed: {err}") from None
        env_id = name
    try:
        return gym.spec(env_id)
    except gym.error.Error:
        raise ValueError(
            f"environment id {env_id!r} is not registered; kkgym registers: "
            f"{', '.join(sorted(kkgym.ENV_IDS))}"
        ) from None


def env_construction(env_id: str, env_kwargs: Mapping[str, Any] | None = None) -> tuple[
    dict[str, Any], int | None, bool
]:
    """(keyword arguments, max_episode_steps, native) for building ``env_id``'s environments:
    the registration's kwargs updated by ``env_kwargs``, and whether the native vector env serves it.
    """
    spec = check_env_id(env_id)
    kwargs = dict(spec.kwargs or {})
    kwargs.update(env_kwargs or {})
    native = spec.vector_entry_point == NATIVE_VECTOR_ENTRY
    return kwargs, spec.max_episode_steps, native


def make_sb3_env(env_id: str, n_envs: int, seed: int | None = None,
                 env_kwargs: Mapping[str, Any] | None = None) -> Any:
    """An SB3 VecEnv of ``n_envs`` copies of ``env_id`` (the native one when the id allows), seeded
    so that env i's first episode uses ``seed + i``."""
    kwargs, steps, native = env_construction(env_id, env_kwargs)
    venv: Any
    if native:
        from kkgym.sb3 import FallingTorusSB3VecEnv

        venv = FallingTorusSB3VecEnv(num_envs=n_envs, max_episode_steps=steps, **kwargs)
    else:
        from stable_baselines3.common.env_util import make_vec_env

        venv = make_vec_env(env_id, n_envs=n_envs, env_kwargs=kwargs)
    if seed is not None:
        venv.seed(seed)
    return venv


def make_gym_vector_env(env_id: str, n_envs: int,
                        env_kwargs: Mapping[str, Any] | None = None) -> gym.vector.VectorEnv:
    """A Gymnasium vector env of ``env_id`` (NEXT_STEP autoreset), native when the id allows."""
    kwargs, steps, native = env_construction(env_id, env_kwargs)
    if native:
        from kkgym.envs.vector import FallingTorusVectorEnv

        return FallingTorusVectorEnv(num_envs=n_envs, max_episode_steps=steps, **kwargs)
    return gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="sync",
                        **(dict(env_kwargs or {})))


def keep_torch_threads(venv: Any, threads: int = 1) -> Any:
    """Wrap an SB3 VecEnv so that torch's CPU thread count is re-applied after every step.

    The native vector env steps batches of >= 64 rows with numba's OpenMP threading layer, which
    shares libgomp with torch and resets its thread count: torch's next ops then run 2 threads
    against numba's spinning workers and get ~15x slower (measured: tanh on (1024, 64) 0.3 -> 5 ms).
    """
    import torch
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class TorchThreads(VecEnvWrapper):
        def reset(self) -> Any:
            obs = self.venv.reset()
            torch.set_num_threads(threads)
            return obs

        def step_wait(self) -> Any:
            out = self.venv.step_wait()
            torch.set_num_threads(threads)
            return out

    return TorchThreads(venv)

