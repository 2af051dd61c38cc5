"""Pickle and cloudpickle round trips mid-episode: the copy steps exactly like the original, through
episode ends, unseeded resets (the generators travel with it) and auto-resets."""

from __future__ import annotations

import pickle
from collections.abc import Callable
from typing import Any

import cloudpickle
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import kkgym  # noqa: F401  (registers the ids)
from kkgym.envs import FallingTorusVectorEnv
from kkgym.physics import kernel
from kkgym.sb3 import FallingTorusSB3VecEnv

PICKLERS = {
    "pickle": (pickle.dumps, pickle.loads),
    "cloudpickle": (cloudpickle.dumps, cloudpickle.loads),
}
CONFIGS = {
    "default": ("FallingTorus-v0", {}),
    "randomized_noisy": ("FallingTorus-v0", {
        "gamma_range": (1.1, 1.4), "eps_range": (0.1, 0.3), "D_range": (0.03, 0.08),
        "obs_noise": 0.05, "disturbance": 0.5, "release_height": 0.3}),
    "zigzag": ("FallingTorusZigzag-v0", {"release_height": 0.5, "max_episode_time": 5.0}),
}


def same(a: Any, b: Any) -> bool:
    """Exact equality of nested step results (arrays bit for bit, NaN equal to NaN)."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        nan = a.dtype.kind == "f"
        return a.dtype == b.dtype and np.array_equal(a, b, equal_nan=nan)
    return bool(a == b) or (a != a and b != b)


def run_single(env: gym.Env, actions: np.ndarray) -> list[Any]:
    """Step through the actions, resetting (unseeded) at each episode end."""
    out = []
    for a in actions:
        step = env.step(a)
        out.append(step)
        if step[2] or step[3]:
            out.append(env.reset())
    return out


@pytest.mark.parametrize("pickler", sorted(PICKLERS))
@pytest.mark.parametrize("config", sorted(CONFIGS))
def test_single_env_round_trip_mid_episode_steps_identically(config: str, pickler: str) -> None:
    dumps, loads = PICKLERS[pickler]
    env_id, kw = CONFIGS[config]
    env = gym.make(env_id, **kw)
    env.reset(seed=5)
    rng = np.random.default_rng(0)
    run_single(env, rng.uniform(-1, 1, (150, 3)).astype(np.float32))  # past an episode end or two
    clone = loads(dumps(env))
    acts = rng.uniform(-1, 1, (400, 3)).astype(np.float32)
    assert same(run_single(env, acts), run_single(clone, acts))


def test_a_rendered_env_round_trips_without_its_figure() -> None:
    pytest.importorskip("matplotlib")
    env = gym.make("FallingTorus-v0", render_mode="rgb_array")
    env.reset(seed=1)
    env.step(np.zeros(3, dtype=np.float32))
    frame = env.render()
    clone = pickle.loads(pickle.dumps(env))
    acts = np.full((20, 3), 0.2, dtype=np.float32)
    assert same(run_single(env, acts), run_single(clone, acts))
    assert clone.render().shape == frame.shape
    env.close()
    clone.close()


def run_vector(env: Any, actions: np.ndarray) -> list[Any]:
    return [env.step(a) for a in actions]


@pytest.mark.parametrize("pickler", sorted(PICKLERS))
@pytest.mark.parametrize(("num_envs", "mode"), [(4, AutoresetMode.NEXT_STEP),
                                                (4, AutoresetMode.SAME_STEP),
                                                (64, AutoresetMode.NEXT_STEP)])
@pytest.mark.parametrize("randomized", [True, False])
def test_vector_env_round_trip_mid_episode_steps_identically(num_envs: int, mode: AutoresetMode,
                                                              pickler: str, randomized: bool) -> None:
    """64 envs take the parallel (prange) path; 4 the serial one. Without randomization the
    NEXT_STEP autoreset draws in compiled code through the generators' addresses, which the copy
    must not take over (they would point into the original's generators)."""
    dumps, loads = PICKLERS[pickler]
    extra = {"gamma_range": (1.1, 1.4)} if randomized else {}
    env = FallingTorusVectorEnv(num_envs=num_envs, autoreset_mode=mode, release_height=0.3,
                                obs_noise=0.02, **extra)
    env.reset(seed=3)
    rng = np.random.default_rng(1)
    run_vector(env, rng.uniform(-1, 1, (60, num_envs, 3)).astype(np.float32))
    clone = loads(dumps(env))
    # The step's scratch is made anew in the copy, on a cache line (kernel.new_workspace).
    assert all(e._engine.batch.ws.ctypes.data % kernel.CACHE_LINE == 0 for e in (env, clone))
    acts = rng.uniform(-1, 1, (150, num_envs, 3)).astype(np.float32)
    assert same(run_vector(env, acts), run_vector(clone, acts))
    # Both keep going after an unseeded reset too.
    assert same(env.reset(), clone.reset())
    assert same(run_vector(env, acts[:20]), run_vector(clone, acts[:20]))
    # The copy's draws are its own: stepping it first through autoresets leaves the original's
    # generators as they were, so the original then steps the same.
    fresh = loads(dumps(env))
    first = run_vector(fresh, acts)
    assert same(first, run_vector(env, acts))


@pytest.mark.parametrize("pickler", sorted(PICKLERS))
def test_sb3_adapter_round_trip_mid_episode_steps_identically(pickler: str) -> None:
    dumps, loads = PICKLERS[pickler]
    env = FallingTorusSB3VecEnv(num_envs=3, release_height=0.3)
    env.seed(7)
    env.reset()
    rng = np.random.default_rng(2)

    def run(e: FallingTorusSB3VecEnv, acts: np.ndarray) -> list[Any]:
        out = []
        for a in acts:
            e.step_async(a)
            out.append(e.step_wait())
        return out

    run(env, rng.uniform(-1, 1, (50, 3, 3)))
    clone = loads(dumps(env))
    acts = rng.uniform(-1, 1, (150, 3, 3))
    assert same(run(env, acts), run(clone, acts))


@pytest.mark.parametrize("make", [
    lambda: gym.make("FallingTorus-v0"),
    lambda: FallingTorusVectorEnv(num_envs=2),
], ids=["single", "vector"])
def test_envs_round_trip_before_reset_and_after_close(make: Callable[[], Any]) -> None:
    env = make()
    fresh = pickle.loads(pickle.dumps(env))
    assert same(env.reset(seed=4), fresh.reset(seed=4))
    env.close()
    closed = pickle.loads(pickle.dumps(env))
    assert same(closed.reset(seed=4), fresh.reset(seed=4))
