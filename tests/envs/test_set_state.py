"""FallingTorusEnv.set_state: re-seating the torus mid-episode, as the Lyapunov twin runs do."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import kkgym  # noqa: F401


def _env(env_id: str = "FallingTorus-v0", **kw: object) -> gym.Env:
    env = gym.make(env_id, **kw)
    env.reset(seed=3)
    return env


def _run(env: gym.Env, actions: np.ndarray) -> list[tuple]:
    out = []
    for a in actions:
        obs, r, te, tr, info = env.step(a)
        out.append((obs.copy(), r, te, tr, info["time"]))
        if te or tr:
            break
    return out


def test_set_state_to_its_own_state_changes_nothing() -> None:
    # the disturbance (on by default), time and step count carry on as if nothing happened
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (120, 3)).astype(np.float32)
    a, b = _env(), _env()
    _run(a, actions[:40])
    _run(b, actions[:40])
    obs = b.unwrapped.set_state(b.unwrapped.state)
    assert np.array_equal(obs, a.unwrapped._engine.obs[0])
    assert b.unwrapped._engine.steps[0] == 40 and b.unwrapped.path.shape[0] == 0
    ra, rb = _run(a, actions[40:]), _run(b, actions[40:])
    assert len(ra) == len(rb)
    for x, y in zip(ra, rb, strict=True):
        assert np.array_equal(x[0], y[0]) and x[1:] == y[1:]


def test_set_state_moves_the_torus_and_keeps_time_and_path() -> None:
    env = _env("FallingTorusChaotic-v0")
    for _ in range(10):
        env.step(np.zeros(3, dtype=np.float32))
    u = env.unwrapped
    t, n = u._engine.buf[0, 13], len(u.path)
    s = u.state
    s[0] += 0.01  # body-frame v1, m/s
    s[12] -= 0.5  # height, m
    obs = u.set_state(s)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    assert obs[0] == pytest.approx(s[0] / 0.25, rel=1e-6) and obs[12] == pytest.approx(s[12] / 10.0)
    assert u._engine.buf[0, 13] == t and len(u.path) == n
    np.testing.assert_array_equal(u.path[-1], u.state)
    np.testing.assert_allclose(u.state, s, rtol=0, atol=1e-15)
    _, _, _, _, info = env.step(np.zeros(3, dtype=np.float32))
    assert info["time"] == pytest.approx(t + u.dt)


def test_set_state_renormalises_the_quaternion() -> None:
    env = _env()
    s = env.unwrapped.state
    s[6:10] *= 1.0 + 5e-7
    env.unwrapped.set_state(s)
    assert np.linalg.norm(env.unwrapped.state[6:10]) == pytest.approx(1.0, abs=1e-15)


@pytest.mark.parametrize(("change", "match"), [
    (lambda s: s[:12], "13 finite numbers"),
    (lambda s: np.r_[s[:12], np.nan], "13 finite numbers"),
    (lambda s: "state", "13 finite numbers"),
    (lambda s: np.r_[s[:6], 1.01 * s[6:10], s[10:]], "unit quaternion"),
    (lambda s: np.r_[s[:12], 0.0], "bottom"),
    (lambda s: np.r_[[2.0, 0.0, 0.0], s[3:]], r"\|U\|"),
    (lambda s: np.r_[s[:3], [0.0, 0.0, 50.0], s[6:]], r"\|Omega3\| = 50.0 rad/s exceeds the observation"),
    (lambda s: np.r_[s[:12], 1e3], "height"),
])
def test_set_state_rejects_bad_states(change: object, match: str) -> None:
    env = _env()
    env.step(np.zeros(3, dtype=np.float32))
    u = env.unwrapped
    before = u.state
    with pytest.raises(ValueError, match=match):
        u.set_state(change(u.state))  # type: ignore[operator]
    np.testing.assert_array_equal(u.state, before)


def test_set_state_needs_a_running_episode() -> None:
    env = gym.make("FallingTorus-v0")
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.set_state(np.zeros(13))
    env.reset(seed=0)
    s = env.unwrapped.state
    while True:
        *_, te, tr, _ = env.step(np.zeros(3, dtype=np.float32))
        if te or tr:
            break
    with pytest.raises(RuntimeError, match="reset"):
        env.unwrapped.set_state(s)
