"""Numerical safety, one case per test: fast and absurd spins, tiny and large tori, nearly neutral
buoyancy, maximal torque for a whole episode against the derived observation bounds, and non-finite
values injected into the kernel's buffer."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import kkgym  # noqa: F401  (registers the ids)
from kkgym.envs import FallingTorusEnv, FallingTorusVectorEnv
from kkgym.envs.config import NOISE_CLIP
from kkgym.physics import TorusParams, kernel, make_state, simulate
from kkgym.physics import closed_form as cf
from kkgym.physics.state import N_STATE

ZERO = np.zeros(3, dtype=np.float32)
ONES = np.ones(3, dtype=np.float32)


def run_episode(env: gym.Env, action: Any = None, seed: int = 0,
                options: dict[str, Any] | None = None) -> tuple[list[tuple], dict[str, Any]]:
    """Steps (obs, reward, term, trunc, info) of one episode; random actions if action is None."""
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed, options=options)
    out = [(obs, 0.0, False, False, info)]
    while True:
        a = rng.uniform(-1, 1, 3).astype(np.float32) if action is None else action
        step = env.step(a)
        out.append(step)
        if step[2] or step[3]:
            return out, step[4]


def assert_clean(env: gym.Env, steps: list[tuple]) -> None:
    for obs, r, *_ in steps:
        assert np.all(np.isfinite(obs)) and math.isfinite(r)
        assert env.observation_space.contains(obs), (obs, env.observation_space.high)


# ----- spin -----------------------------------------------------------------------------------
def test_very_fast_spin_is_integrated_accurately_in_the_env() -> None:
    """2000 rad/s about the axis with a small wobble: the transverse rate precesses at
    kappa Omega3 ~ 1960 rad/s, 16 rad per 8.3 ms substep, far beyond RK4's stability limit (2.8);
    the kernel's subdivision must carry it. Omega against the closed form (PHYSICS.md §4.2) over
    1 s, relative to max |Omega|."""
    params = TorusParams()
    env = FallingTorusEnv(params=params, max_spin=2000.0, max_omega=0.5, disturbance=0.0,
                          release_height=10.0)
    w0 = (0.3, 0.2, 2000.0)
    env.reset(seed=0, options={"omega": w0, "tilt_deg": 0.0})
    ts, ws = [0.0], [env.state[3:6]]
    for _ in range(40):
        _, r, term, trunc, info = env.step(ZERO)
        assert not (term or trunc) and math.isfinite(r)
        ts.append(info["time"])
        ws.append(env.state[3:6])
    assert math.isclose(ts[-1], 1.0, rel_tol=1e-9)
    exact = cf.omega(np.array(ts), w0, params.I1, params.I3, params.c1, params.c3)
    err = np.max(np.abs(np.array(ws) - exact)) / np.max(np.linalg.norm(exact, axis=1))
    assert err <= 1e-5

    # Plain RK4 at the same substep, without the subdivision, is unstable on this case.
    p = params.pack()
    y = make_state(omega=w0, position=(0.0, 0.0, 10.0))
    h, u = env.config.h, np.zeros(3)
    with np.errstate(all="ignore"):
        for i in range(120):
            t = i * h
            k1 = kernel.rhs_py(t, y, p, u)
            k2 = kernel.rhs_py(t + h / 2, y + h / 2 * k1, p, u)
            k3 = kernel.rhs_py(t + h / 2, y + h / 2 * k2, p, u)
            k4 = kernel.rhs_py(t + h, y + h * k3, p, u)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert not np.all(np.isfinite(y)) or np.linalg.norm(y[3:5]) > 1e3 * math.hypot(*w0[:2])


def test_absurd_spin_truncates_with_numerical_error_and_finite_obs() -> None:
    env = gym.make("FallingTorus-v0", max_spin=1e9)
    steps, info = run_episode(env, ZERO, options={"omega": (0, 0, 1e9)})
    assert len(steps) == 2  # the first step ends it
    obs, r, term, trunc, _ = steps[-1]
    assert trunc and not term and info["numerical_error"]
    assert np.all(np.isfinite(obs)) and math.isfinite(r) and env.observation_space.contains(obs)


def test_absurd_spin_in_one_vector_row_leaves_the_others_running() -> None:
    env = FallingTorusVectorEnv(num_envs=3, max_spin=1e9, autoreset_mode=AutoresetMode.SAME_STEP)
    env.reset(seed=0, options={"omega": (0.0, 0.0, 1.0)})
    mask = np.array([False, True, False])
    env.reset(options={"reset_mask": mask, "omega": (0.0, 0.0, -1e9)})
    obs, r, term, trunc, infos = env.step(np.zeros((3, 3), dtype=np.float32))
    assert trunc.tolist() == [False, True, False] and not term.any()
    assert infos["numerical_error"].tolist() == [False, True, False]
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(r))
    assert np.all(np.isfinite(infos["final_obs"]))


def test_spin_up_from_rest_under_a_large_torque_is_subdivided() -> None:
    params = TorusParams(D=0.005, d=0.001)  # I1 = 4.9e-11 kg m^2
    y0 = make_state(position=(0.0, 0.0, 1.0))
    h = 0.025 / 3
    torque = (1.2e-5, 0.0, 0.0)  # the default torus's bound
    y, _, _ = simulate.integrate(params, y0, h, h, torque=torque)
    ref, _, _ = simulate.integrate(params, y0, h, h / 256, torque=torque)
    assert np.linalg.norm(y[0:3] - ref[0:3]) <= 1e-4 * np.linalg.norm(ref[0:3])
    assert np.linalg.norm(y[6:10] - ref[6:10]) <= 1e-6
    # What a user sees: a 5 mm torus drawn by D_range gets the default torus's torque bound, and its
    # first observation leaves observation_space (obs[12] = 5.58 > high 4.28 today).
    env = FallingTorusEnv(D_range=(0.005, 0.005), release_height=0.0031, max_tilt_deg=0.0,
                          max_omega=0.0, max_spin=0.0, disturbance=0.0, max_episode_time=0.01)
    env.reset(seed=0)
    obs, *_ = env.step(np.array([1.0, 1.0, 0.0], dtype=np.float32))
    assert env.observation_space.contains(obs)


def test_coarse_substep_from_rest_into_stiff_drag_is_subdivided() -> None:
    params = TorusParams(gamma=0.5)
    y0 = make_state(position=(0.0, 0.0, 1.0))
    y, _, _ = simulate.integrate(params, y0, 0.2, 0.2)
    ref, _, _ = simulate.integrate(params, y0, 0.2, 0.2 / 200)
    assert abs(y[2] - ref[2]) <= 1e-4 * abs(ref[2])
    env = FallingTorusEnv(params=params, control_dt=0.2, substeps=1, max_tilt_deg=0.0,
                          max_omega=0.0, max_spin=0.0, disturbance=0.0)
    env.reset(seed=0)
    obs, *_ = env.step(ZERO)
    assert env.observation_space.contains(obs)


# ----- extreme tori ---------------------------------------------------------------------------
def test_tiny_torus_runs_full_episodes_and_lands() -> None:
    """D = 1 mm, d = 0.2 mm: damping c1/I1 ~ 800 /s, so every substep is subdivided (~27 RK4 steps).
    It settles at ~2.5 cm/s, so it is released from 20 cm to land within the 20 s limit."""
    params = TorusParams(D=1e-3, d=2e-4)
    env = gym.make("FallingTorus-v0", params=params, release_height=0.2)
    for seed in range(3):
        steps, info = run_episode(env, seed=seed)
        assert_clean(env, steps)
        assert steps[-1][2] and info["landed"] and math.isfinite(info["landing_speed"])
        assert info["landing_speed"] < 0.1


def test_tiny_torus_landing_does_not_depend_on_the_substep() -> None:
    """The subdivision makes the stiff tiny torus converge: 3 and 24 substeps per control step give
    the same landing time and tilt (no control, no disturbance)."""
    params = TorusParams(D=1e-3, d=2e-4)
    ends = []
    for substeps in (3, 24):
        env = FallingTorusEnv(params=params, release_height=0.05, substeps=substeps,
                              disturbance=0.0)
        _, info = run_episode(env, ZERO, seed=4)
        assert info["landed"]
        ends.append((info["fall_time"], info["tilt_at_landing_deg"]))
    assert math.isclose(ends[0][0], ends[1][0], rel_tol=1e-6)
    assert math.isclose(ends[0][1], ends[1][1], rel_tol=1e-5, abs_tol=1e-6)


def test_large_torus_runs_full_episodes_and_lands() -> None:
    params = TorusParams(D=1.0, d=0.2)
    env = gym.make("FallingTorus-v0", params=params)
    for seed in range(3):
        steps, info = run_episode(env, seed=seed)
        assert_clean(env, steps)
        assert steps[-1][2] and info["landed"] and math.isfinite(info["landing_speed"])


@pytest.mark.parametrize(("gamma", "moves"), [(1.001, "down"), (0.999, "up")])
def test_nearly_neutral_torus_runs_to_the_time_limit(gamma: float, moves: str) -> None:
    """Gamma = 1.001 barely falls (settling ~1 cm/s: 20 s is not enough from 1 m); 0.999 rises.
    Both truncate at 20 s (800 steps) with nothing non-finite."""
    env = gym.make("FallingTorus-v0", params=TorusParams(gamma=gamma), disturbance=0.0)
    steps, info = run_episode(env, ZERO, options={"tilt_deg": 0.0})
    assert_clean(env, steps)
    assert len(steps) == 801 and steps[-1][3] and not steps[-1][2]
    assert math.isclose(info["time"], 20.0, rel_tol=1e-9)
    dz = info["height"] - 1.0
    assert (dz < 0) if moves == "down" else (dz > 0)
    assert abs(dz) < 0.5


# ----- maximal torque for a whole episode vs the derived bounds ---------------------------------
MAX_TORQUE_CASES = {
    "default": ({"release_height": 100.0}, None),
    "randomized": ({"release_height": 100.0, "gamma_range": (1.05, 1.5), "eps_range": (0.1, 0.3),
                    "D_range": (0.03, 0.08), "obs_noise": 0.05, "disturbance": 1.0,
                    "max_spin": 10.0, "max_omega": 2.0, "max_tilt_deg": 90.0}, None),
    "rising_no_drag": ({}, TorusParams(gamma=0.05, drag=False, B_U=0.0)),
    "paper_inertia_bryan_elapsed": ({"release_height": 100.0, "max_tilt_deg": 90.0},
                                    TorusParams(inertia="paper", k_circ=0.5, memory="elapsed")),
    "full_torque_fraction": ({"release_height": 100.0, "torque_fraction": 1.0}, None),
}


@pytest.mark.parametrize("case", sorted(MAX_TORQUE_CASES))
def test_maximal_torque_for_a_whole_episode_stays_inside_the_derived_bounds(case: str) -> None:
    """Action +1 on all axes for the full 20 s. Every observation must be inside observation_space
    (EnvConfig.observation_bounds), and the state must obey the derivation's bounds at every
    instant t, not only at the end: |U(t)| <= |U0| + a t, |Omega(t)| <= sqrt(I_max/I_min) |Omega0|
    + u_max t / I_min, z(t) <= z0 + |U0| t + a t^2 / 2."""
    kw, params = MAX_TORQUE_CASES[case]
    env = gym.make("FallingTorus-v0", **kw, **({} if params is None else {"params": params}))
    u = env.unwrapped
    cfg = u.config
    for seed in range(2):
        steps, info = run_episode(env, ONES, seed=seed)
        assert_clean(env, steps)
        assert len(steps) == 801 and steps[-1][3] and "numerical_error" not in info
        assert math.isclose(info["time"], 20.0, rel_tol=1e-9)
    # The bound terms of one episode's torus, checked along it at every step.
    env.reset(seed=1)
    p = u.torus
    a = (abs(p.gamma - 1.0) + abs(p.k_circ)) * p.g / (p.gamma + 0.5)
    i_min, i_max = min(p.I1, p.I3), max(p.I1, p.I3)
    u_max = math.sqrt(3.0) * cfg.torque_bound * (1.0 + NOISE_CLIP * cfg.disturbance)
    y0 = u.state
    U0, W0, z0 = np.linalg.norm(y0[0:3]), np.linalg.norm(y0[3:6]), y0[12]
    worst = np.zeros(3)
    for _ in range(800):
        *_, info = env.step(ONES)
        y, t = u.state, info["time"]
        ratios = (np.linalg.norm(y[0:3]) / (U0 + a * t),
                  np.linalg.norm(y[3:6]) / (math.sqrt(i_max / i_min) * W0 + u_max * t / i_min),
                  (y[12] - z0) / (U0 * t + a * t * t / 2) if y[12] > z0 else 0.0)
        worst = np.maximum(worst, ratios)
    assert np.all(worst <= 1.0 + 1e-9), worst
    assert np.all(env.observation_space.high < np.inf)


# ----- non-finite values in the buffer ----------------------------------------------------------
TUMBLING = make_state(velocity=(0.01, -0.02, -0.1), omega=(0.3, -0.2, 2.0),
                      quat=(0.9, 0.3, 0.2, 0.1), position=(0.0, 0.0, 0.5))


@pytest.mark.parametrize("component", range(N_STATE))
@pytest.mark.parametrize("advance", [kernel.advance, kernel.advance_parallel], ids=["serial", "parallel"])
def test_non_finite_state_on_entry_gives_numerical_error_and_no_new_nan(component: int,
                                                                         advance: Any) -> None:
    for bad in (np.nan, np.inf, -np.inf):
        b = simulate.make_buffer(TorusParams(), [TUMBLING, TUMBLING])
        b[0, component] = bad
        before = b.copy()
        advance(b, 1 / 120, 3, True)
        assert b[0, kernel.B_STATUS] == kernel.NUMERICAL_ERROR
        # The row is left exactly as it came in: no NaN is written anywhere else.
        assert np.array_equal(b[0, :kernel.B_STATUS], before[0, :kernel.B_STATUS], equal_nan=True)
        assert np.isnan(b[0]).sum() == np.isnan(before[0]).sum()
        assert b[1, kernel.B_STATUS] == kernel.FLYING and np.all(np.isfinite(b[1]))
        advance(b, 1 / 120, 3, True)  # and it stays frozen
        assert np.array_equal(b[0, :kernel.B_STATUS], before[0, :kernel.B_STATUS], equal_nan=True)


def test_non_finite_torque_on_entry_gives_numerical_error_with_the_state_kept() -> None:
    for bad in (np.nan, np.inf):
        b = simulate.make_buffer(TorusParams(), TUMBLING, torque=(0.0, bad, 0.0))
        before = b.copy()
        kernel.advance(b, 1 / 120, 3, True)
        assert b[0, kernel.B_STATUS] == kernel.NUMERICAL_ERROR
        assert np.array_equal(b[0, :N_STATE], before[0, :N_STATE])


def test_non_finite_time_on_entry_gives_numerical_error() -> None:
    b = simulate.make_buffer(TorusParams(), TUMBLING)
    b[0, kernel.B_T] = np.nan
    kernel.advance(b, 1 / 120, 3, True)
    assert b[0, kernel.B_STATUS] == kernel.NUMERICAL_ERROR


def test_env_never_returns_nan_even_from_a_corrupted_state() -> None:
    env = FallingTorusEnv()
    env.reset(seed=0)
    env.step(ZERO)
    env._engine.buf[0, 3] = np.nan
    obs, r, _, trunc, info = env.step(ZERO)
    assert trunc and info["numerical_error"]
    assert np.all(np.isfinite(obs)) and math.isfinite(r)
