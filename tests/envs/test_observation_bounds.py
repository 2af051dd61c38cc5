"""The observation bounds (EnvConfig.observation_bounds / observation_low): no reachable state leaves
them, they follow the derivation of EnvConfig.reachable along whole episodes, and they are tight
where the derivation says they are (the drag-limited speed, the damping-limited in-plane rate)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import kkgym
from kkgym.envs import FallingTorusEnv, FallingTorusVectorEnv
from kkgym.envs.config import V_SCALE, W_SCALE, EnvConfig
from kkgym.physics import TorusParams
from kkgym.physics.table import GXY_X, g_xy

ONES = np.ones(3, dtype=np.float32)


def _run(env: gym.Env, action: np.ndarray, seed: int, options: dict | None = None) -> list:
    """States and observations of one episode under a constant action."""
    obs, _ = env.reset(seed=seed, options=options)
    out = [(env.unwrapped.state, obs, 0.0)]  # type: ignore[attr-defined]
    while True:
        obs, _, term, trunc, info = env.step(action)
        out.append((env.unwrapped.state, obs, info["time"]))  # type: ignore[attr-defined]
        if term or trunc:
            return out


def test_height_is_bounded_below_by_zero_and_speeds_are_not_the_old_linear_growth() -> None:
    """The issue's two complaints: a negative height was allowed, and the scaled speed bound was
    +-93 (a torus accelerating for 20 s without drag). With drag on, the speed bound is the
    drag-limited speed: the default torus's is 0.34 m/s, 1.4 in scaled units."""
    space = gym.make("FallingTorus-v0").observation_space
    assert space.low[12] == 0.0
    assert np.all(space.low[:12] == -space.high[:12])
    assert np.all(space.high[0:3] < 2.0), space.high
    # the paper preset has no drag: nothing limits the speed but the time limit
    assert gym.make("FallingTorus-v0", params="paper").observation_space.high[0] > 50.0
    noisy = gym.make("FallingTorus-v0", obs_noise=0.1).observation_space
    assert noisy.low[12] == pytest.approx(-0.4, abs=1e-5)


@pytest.mark.parametrize("env_id", sorted(kkgym.ENV_IDS))
def test_single_and_vector_env_share_the_bounds(env_id: str) -> None:
    env = gym.make(env_id)
    venv = gym.make_vec(env_id, num_envs=2)
    assert env.observation_space == venv.single_observation_space  # type: ignore[attr-defined]


def test_g_xy_falls_more_slowly_than_eps_squared_grows() -> None:
    """The corners of the randomization box hold the largest u / c1 only if T_g / c1, which goes as
    eps^2 / g_xy(D/d - 1), grows with eps: d ln g_xy / d ln(x + 1) > -2 everywhere on the table
    (x = D/d - 1), checked on a fine grid between the nodes."""
    x = np.geomspace(GXY_X[0], GXY_X[-1], 4001)
    lg = np.log([g_xy(float(v)) for v in x])
    slope = np.diff(lg) / np.diff(np.log(x + 1.0))
    assert slope.min() > -2.0, slope.min()


CASES = {
    # max torque on every axis for the whole episode, from 100 m (no landing within 20 s)
    "default": dict(release_height=100.0),
    "randomized": dict(release_height=100.0, gamma_range=(1.05, 1.5), eps_range=(0.1, 0.3),
                       D_range=(0.03, 0.08), obs_noise=0.05, disturbance=1.0, max_spin=10.0,
                       max_omega=2.0, max_tilt_deg=90.0),
    "fixed_torque_small_torus": dict(release_height=100.0, params=TorusParams(D=0.02, d=0.004),
                                     max_torque=2e-6),
    "slender_body_rising": dict(params=TorusParams(gamma=0.5, torque_model="slender_body")),
    "bryan_elapsed": dict(release_height=100.0,
                          params=TorusParams(k_circ=0.5, memory="elapsed", inertia="paper")),
}


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("action", [ONES, np.array([1.0, -1.0, 0.0], dtype=np.float32)],
                         ids=["ones", "in_plane"])
def test_no_state_leaves_the_derived_envelope(case: str, action: np.ndarray) -> None:
    """At every step t of maximal-torque episodes: |U| <= v(t), |Omega12| <= w12(t),
    |Omega3| <= w3(t) of EnvConfig.reachable for the episode's torus (which cannot exceed the box's),
    and every observation inside observation_space."""
    env = gym.make("FallingTorus-v0", **CASES[case])
    u = env.unwrapped
    cfg: EnvConfig = u.config  # type: ignore[attr-defined]
    worst = np.zeros(3)
    for seed in range(2):
        for y, obs, t in _run(env, action, seed):
            assert env.observation_space.contains(obs), (t, obs, env.observation_space.high)
            bounds = cfg.reachable(t, u.torus)  # type: ignore[attr-defined]
            box = cfg.reachable(t)
            assert all(b <= bb * (1 + 1e-12) for b, bb in zip(bounds, box, strict=True))
            got = (np.linalg.norm(y[0:3]), np.linalg.norm(y[3:5]), abs(y[5]))
            worst = np.maximum(worst, np.divide(got, bounds))
    assert np.all(worst <= 1.0), worst


def test_vector_env_observations_stay_inside_under_maximal_torque() -> None:
    venv = FallingTorusVectorEnv(num_envs=16, release_height=100.0, max_episode_steps=None,
                                 gamma_range=(1.1, 1.4), D_range=(0.03, 0.06), disturbance=0.5)
    obs, _ = venv.reset(seed=3)
    space = venv.single_observation_space
    for _ in range(801):
        obs, *_ = venv.step(np.ones((16, 3), dtype=np.float32))
        assert all(space.contains(o) for o in obs)


def test_edge_on_fall_reaches_the_speed_bound_within_its_derivation() -> None:
    """A torus released edge-on (tilt 90 deg) without rotation or torque keeps its orientation and
    falls in its plane, where the drag is least: it settles at sqrt(G / DIP), which the bound
    sqrt(sqrt(2) G / DIP) (1 + margin) exceeds by 2^(1/4) x 1.01 and no more."""
    env = FallingTorusEnv(release_height=100.0, max_omega=0.0, max_spin=0.0, disturbance=0.0)
    path = _run(env, np.zeros(3, dtype=np.float32), 0, {"tilt_deg": 90.0})
    speed = np.linalg.norm(path[-1][0][0:3])
    p = env.torus
    dip = 0.5 * p.rho_f * p.C_ip * p.A_ip / p.m_f
    assert speed == pytest.approx(math.sqrt(abs(p.gamma - 1.0) * p.g / dip), rel=1e-3)
    bound = env.config.reachable(20.0, p)[0]
    assert bound >= speed
    assert bound / speed == pytest.approx(2 ** 0.25 * 1.01, rel=2e-3)
    assert env.observation_space.high[0] * V_SCALE >= bound


def test_in_plane_rate_bound_is_attained_where_damping_balances_the_torque() -> None:
    """No spin, no disturbance, the largest torque about axes 1 and 2: Omega12 is parallel to the
    torque and tends to sqrt(2) u / c1 with rate c1 / I1 (0.32 /s: within 0.2 % after 20 s),
    which is the bound (less its 1 % margin)."""
    env = FallingTorusEnv(release_height=100.0, max_omega=0.0, max_spin=0.0, disturbance=0.0)
    path = _run(env, np.array([1.0, 1.0, 0.0], dtype=np.float32), 0, {"tilt_deg": 0.0})
    w12 = float(np.linalg.norm(path[-1][0][3:5]))
    p = env.torus
    stationary = math.sqrt(2.0) * env.config.torque_bound_for(p) / p.c1
    t = path[-1][2]
    assert w12 == pytest.approx(stationary * (1 - math.exp(-p.c1 / p.I1 * t)), rel=1e-4)
    assert env.config.reachable(t, p)[1] == pytest.approx(stationary * 1.01, rel=1e-9)
    assert env.observation_space.high[3] * W_SCALE >= stationary * 1.01


def test_reset_params_beyond_the_box_are_refused() -> None:
    env = FallingTorusEnv(gamma_range=(1.1, 1.3))
    env.reset(seed=0, options={"params": TorusParams(gamma=1.2)})
    with pytest.raises(ValueError, match="options\\['params'\\] must not reach beyond"):
        env.reset(seed=0, options={"params": TorusParams(gamma=1.2, drag=False)})
    with pytest.raises(ValueError, match="options\\['params'\\] must not reach beyond"):
        env.reset(seed=0, options={"params": TorusParams(gamma=1.5)})
