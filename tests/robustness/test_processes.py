"""The envs across processes and through a save/load cycle: SB3's SubprocVecEnv and Gymnasium's
AsyncVectorEnv (2 workers, spawn / forkserver: each worker imports kkgym and loads the numba cache
afresh) give the numbers of their synchronous counterparts; a PPO model trained with VecNormalize
over the SB3 adapter reloads with its statistics and acts exactly as before."""

from __future__ import annotations

import functools
import multiprocessing as mp
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import kkgym  # noqa: F401  (registers the ids)
from kkgym.sb3 import FallingTorusSB3VecEnv

STEPS = 300
#: Released low, so that a few hundred steps cross several episode ends (auto-resets).
KW = {"release_height": 0.3, "obs_noise": 0.01}


def _actions(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1, 1, (STEPS, n, 3)).astype(np.float32)


def _sb3_run(venv: Any) -> list[tuple[np.ndarray, ...]]:
    venv.seed(123)
    out = [(venv.reset(),)]
    for a in _actions(venv.num_envs):
        obs, rew, done, infos = venv.step(a)
        # DummyVecEnv stores rewards as float32, SubprocVecEnv as float64: compare as float32.
        terminal = np.array([i.get("terminal_observation", np.zeros(13, np.float32)) for i in infos])
        out.append((obs, rew.astype(np.float32), done, terminal))
    venv.close()
    return out


def _equal(a: list[tuple[np.ndarray, ...]], b: list[tuple[np.ndarray, ...]]) -> None:
    assert len(a) == len(b)
    for k, (x, y) in enumerate(zip(a, b, strict=True)):
        for u, v in zip(x, y, strict=True):
            assert np.array_equal(u, v), f"step {k}"


@pytest.mark.parametrize("start_method", ["spawn", "forkserver"])
def test_sb3_subproc_vec_env_equals_dummy_vec_env(start_method: str) -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if start_method not in mp.get_all_start_methods():
        pytest.skip(f"{start_method} is not available on this platform")
    # "kkgym:" makes gym.make import kkgym (which registers the ids) in a fresh worker; a bare
    # "FallingTorus-v0" is unknown there under spawn / forkserver (gymnasium.error.NameNotFound).
    fns = [functools.partial(gym.make, "kkgym:FallingTorus-v0", **KW) for _ in range(2)]
    ref = _sb3_run(DummyVecEnv(fns))
    got = _sb3_run(SubprocVecEnv(fns, start_method=start_method))
    assert sum(int(s[2].sum()) for s in ref[1:]) >= 2  # episodes did end and auto-reset
    _equal(ref, got)


def _gym_run(env: gym.vector.VectorEnv) -> list[tuple[np.ndarray, ...]]:
    obs, _ = env.reset(seed=321)
    out = [(obs,)]
    for a in _actions(env.num_envs, seed=1):
        obs, rew, term, trunc, _ = env.step(a)
        out.append((obs, np.asarray(rew, dtype=np.float64), term, trunc))
    env.close()
    return out


def test_gymnasium_async_vector_env_equals_sync_and_native_vector_envs() -> None:
    native = _gym_run(gym.make_vec("FallingTorus-v0", num_envs=2, **KW))
    sync = _gym_run(gym.make_vec("FallingTorus-v0", num_envs=2, vectorization_mode="sync", **KW))
    async_ = _gym_run(gym.make_vec("FallingTorus-v0", num_envs=2, vectorization_mode="async",
                                   vector_kwargs={"context": "spawn"}, **KW))
    assert sum(int(s[2].sum()) for s in sync[1:]) >= 2
    _equal(sync, async_)
    _equal(sync, native)


def test_ppo_with_vecnormalize_reloads_and_acts_identically(tmp_path: Path) -> None:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(1)
    train_env = VecNormalize(FallingTorusSB3VecEnv(num_envs=4, **KW), norm_obs=True,
                             norm_reward=True)
    train_env.seed(0)
    model = PPO("MlpPolicy", train_env, n_steps=64, batch_size=64, n_epochs=2, seed=0,
                device="cpu", policy_kwargs={"net_arch": [32, 32]})
    model.learn(1024)
    assert train_env.obs_rms.count > 1000  # the statistics did move
    model.save(tmp_path / "ppo")
    train_env.save(str(tmp_path / "vecnormalize.pkl"))

    loaded_env = VecNormalize.load(str(tmp_path / "vecnormalize.pkl"),
                                   FallingTorusSB3VecEnv(num_envs=4, **KW))
    loaded = PPO.load(tmp_path / "ppo", env=loaded_env, device="cpu")
    for name in ("mean", "var", "count"):
        assert np.array_equal(getattr(train_env.obs_rms, name), getattr(loaded_env.obs_rms, name))
    for name in ("clip_obs", "epsilon", "gamma", "norm_obs"):
        assert getattr(train_env, name) == getattr(loaded_env, name)

    # Same raw observations -> same normalised observations -> same deterministic actions, along
    # 100 closed-loop steps of two identically seeded evaluation envs.
    train_env.training = loaded_env.training = False
    envs = [(model, FallingTorusSB3VecEnv(num_envs=4, **KW), train_env),
            (loaded, FallingTorusSB3VecEnv(num_envs=4, **KW), loaded_env)]
    obs = []
    for _, e, _ in envs:
        e.seed(99)
        obs.append(e.reset())
    for _ in range(100):
        acts = [m.predict(norm.normalize_obs(o), deterministic=True)[0]
                for (m, _, norm), o in zip(envs, obs, strict=True)]
        assert np.array_equal(acts[0], acts[1])
        assert np.array_equal(train_env.normalize_obs(obs[0]), loaded_env.normalize_obs(obs[1]))
        obs = [e.step(a)[0] for (_, e, _), a in zip(envs, acts, strict=True)]
    assert np.array_equal(obs[0], obs[1])
