"""``info["success"]`` and ``info["is_success"]`` mean the task's own success, at the end of every
episode, in the single and the vector env, on every task: landed within success_tilt_deg of flat on
the land-flat task; the classifier naming the task's regime on a regime task. SB3's EvalCallback
reads is_success: its success rate is the task's (before, the single env reported no is_success and
a regime episode classified as its regime reported success False)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import kkgym  # noqa: F401 (registers the ids)
from kkgym.control.evaluate import make_controller

#: env id -> (a controller that often succeeds, the task's regime or None for land-flat).
CASES = {
    "FallingTorus-v0": ("pd", None),
    "FallingTorusZigzag-v0": ("zigzag_tilt", "zigzag"),
    "FallingTorusHelical-v0": ("rotating:amplitude=0.5,frequency_hz=0.1,frame=world", "helical"),
    "FallingTorusChaotic-v0": ("chaotic_tilt", "chaotic"),
}


def _expected(info: dict[str, Any], regime: str | None) -> bool:
    if regime is not None:
        return bool(info["regime"] == regime)
    return bool(info["landed"] and info["tilt_at_landing_deg"] <= 5.0)


class _Ends(gym.Wrapper):
    """Keeps the info of every episode's last step."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.ends: list[dict[str, Any]] = []

    def step(self, action: Any) -> Any:
        out = super().step(action)
        if out[2] or out[3]:
            self.ends.append(out[4])
        return out


@pytest.mark.parametrize("env_id", sorted(CASES))
def test_eval_callback_success_rate_is_the_tasks_success(env_id: str) -> None:
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    spec, regime = CASES[env_id]
    wrapped: list[_Ends] = []

    def make() -> gym.Env:
        env = _Ends(gym.make(env_id))
        wrapped.append(env)
        return Monitor(env)

    eval_env = DummyVecEnv([make])
    model = PPO("MlpPolicy", DummyVecEnv([lambda: gym.make(env_id)]), n_steps=64, batch_size=64,
                device="cpu", seed=0)
    controller = make_controller(spec, env_id, seed=0)
    model.predict = controller.predict  # type: ignore[method-assign]  # evaluate a heuristic
    model.set_logger(configure(None, []))
    cb = EvalCallback(eval_env, n_eval_episodes=4, eval_freq=1, deterministic=True, verbose=0)
    cb.init_callback(model)
    eval_env.seed(0)
    cb.on_step()
    ends = wrapped[0].ends
    assert len(ends) == 4
    for info in ends:
        assert info["success"] is info["is_success"] is _expected(info, regime), info
    assert cb._is_success_buffer == [info["is_success"] for info in ends]
    assert any(cb._is_success_buffer)  # the controller succeeds, and SB3 sees it


@pytest.mark.parametrize("env_id", sorted(CASES))
def test_vector_env_success_is_the_tasks_success(env_id: str) -> None:
    spec, regime = CASES[env_id]
    n = 4
    venv = gym.make_vec(env_id, num_envs=n)
    controller = make_controller(spec, env_id, seed=0)
    obs, _ = venv.reset(seed=20)
    starts = np.ones(n, dtype=bool)
    state = None
    seen: list[bool] = []
    while len(seen) < n:
        a, state = controller.predict(obs, state=state, episode_start=starts, deterministic=True)
        obs, _, term, trunc, infos = venv.step(np.asarray(a, dtype=np.float32))
        starts = term | trunc
        for i in np.flatnonzero(starts):
            assert infos["_success"][i] and infos["_is_success"][i]
            row = {k: infos[k][i] for k in ("landed", "tilt_at_landing_deg", "regime", "success",
                                           "is_success") if k in infos}
            assert bool(row["success"]) == bool(row["is_success"]) == _expected(row, regime), row
            seen.append(bool(row["is_success"]))
        assert not np.any(infos.get("is_success", np.zeros(n, bool)) & ~starts)
    assert any(seen)
