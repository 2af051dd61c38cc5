"""Simulated falls of the torus under open-loop torque programs: each regime can be produced, the
classifier says so, and each regime task's reward ranks the program of its regime first."""

from __future__ import annotations

import math
from collections.abc import Callable

import gymnasium as gym
import numpy as np
import pytest
from scipy.interpolate import CubicSpline

import kkgym  # noqa: F401
from kkgym.envs.regime_info import TRANSIENT_S, classify_path
from kkgym.physics import TorusParams, make_state, quat_from_tilt, rotation_matrix
from kkgym.physics.simulate import record
from kkgym.regimes import Regime

P = TorusParams()
UMAX = 0.01 * P.T_g  # the environments' default torque bound, N m
DT = 0.025
Program = Callable[[float, np.ndarray], tuple[float, float, float]]


def zero(t: float, y: np.ndarray) -> tuple[float, float, float]:
    return (0.0, 0.0, 0.0)


def sinusoid(t: float, y: np.ndarray) -> tuple[float, float, float]:
    """1 % of T_g at 0.4 Hz about body axis 1: the tilt rocks in one plane (swings of ~0.8 D; at
    0.5 Hz they are ~0.2 D, below the classifier's D/4: no regime)."""
    return (UMAX * math.sin(0.8 * math.pi * t), 0.0, 0.0)


def world_rotating(t: float, y: np.ndarray) -> tuple[float, float, float]:
    """0.3 % of T_g turning in the world's horizontal plane at 0.1 Hz: the tilt precesses."""
    w = 2.0 * math.pi * 0.1
    tw = np.array([0.3 * UMAX * math.cos(w * t), 0.3 * UMAX * math.sin(w * t), 0.0])
    return tuple(rotation_matrix(y[6:10]).T @ tw)  # type: ignore[return-value]


def logistic_tilt(amp: float = 0.12, hold: float = 0.6) -> Program:
    """Open-loop torques that would make the tilt angles follow two logistic-map sequences (r = 4,
    fully chaotic), one value every ``hold`` seconds joined by a cubic spline: u = I1 th'' + c1 th'."""
    n = 200
    x = np.empty((2, n))
    x[:, 0] = (0.3141, 0.7071)
    for k in range(1, n):
        x[:, k] = 4.0 * x[:, k - 1] * (1.0 - x[:, k - 1])
    tk = hold * np.arange(n)
    s = [CubicSpline(tk, amp * (2.0 * x[j] - 1.0)) for j in range(2)]

    def prog(t: float, y: np.ndarray) -> tuple[float, float, float]:
        u = [P.I1 * float(sj(t, 2)) + P.c1 * float(sj(t, 1)) for sj in s]
        return (float(np.clip(u[0], -UMAX, UMAX)), float(np.clip(u[1], -UMAX, UMAX)), 0.0)

    return prog


PROGRAMS: dict[Regime, Program] = {
    Regime.VERTICAL: zero,
    Regime.ZIGZAG: sinusoid,
    Regime.HELICAL: world_rotating,
    Regime.CHAOTIC: logistic_tilt(),
}


def fall(program: Program, duration: float = 60.0) -> np.ndarray:
    y0 = make_state(quat=quat_from_tilt(0.0), position=(0.0, 0.0, 100.0))
    _, ys, _ = record(P, y0, duration, DT / 3, 3, torque=program, land=True)
    return ys


@pytest.mark.parametrize("regime", list(PROGRAMS), ids=lambda r: r.value)
def test_open_loop_program_produces_its_regime(regime: Regime) -> None:
    assert classify_path(fall(PROGRAMS[regime]), DT, P.D) is regime


def test_zero_torque_from_rest_is_vertical_even_from_a_tilt() -> None:
    y0 = make_state(quat=quat_from_tilt(0.4), position=(0.0, 0.0, 100.0))
    _, ys, _ = record(P, y0, 40.0, DT / 3, 3, torque=None, land=True)
    assert classify_path(ys, DT, P.D) is Regime.VERTICAL  # a steady oblique glide


def test_too_short_an_episode_is_undetermined() -> None:
    ys = fall(sinusoid, duration=TRANSIENT_S + 1.0)
    assert classify_path(ys, DT, P.D) is Regime.UNDETERMINED


def _episode_return(env_id: str, program: Program) -> tuple[float, str]:
    env = gym.make(env_id, disturbance=0.0, control_dt=DT, substeps=3, max_episode_steps=2400)
    env.reset(seed=0, options={"tilt_deg": 0.0, "omega": (0.0, 0.0, 0.0)})
    umax = env.unwrapped.config.torque_bound
    total, t = 0.0, 0.0
    while True:
        a = np.asarray(program(t, env.unwrapped.state), dtype=np.float32) / umax
        _, r, term, trunc, info = env.step(a)
        total += r
        t += DT
        if term or trunc:
            return total, info["regime"]


@pytest.mark.parametrize(("env_id", "regime"), [
    ("FallingTorusZigzag-v0", Regime.ZIGZAG),
    ("FallingTorusHelical-v0", Regime.HELICAL),
    ("FallingTorusChaotic-v0", Regime.CHAOTIC),
])
def test_regime_task_reward_ranks_its_own_regime_first(env_id: str, regime: Regime) -> None:
    results = {r: _episode_return(env_id, prog) for r, prog in PROGRAMS.items()}
    assert results[regime][1] == regime.value  # the env's info["regime"] agrees
    best = max(results, key=lambda r: results[r][0])
    assert best is regime, {r.value: round(v[0], 2) for r, v in results.items()}


def test_vector_env_reports_the_same_regime_and_bonus_as_single_envs() -> None:
    kw = dict(release_height=2.0, max_episode_time=12.0, max_episode_steps=240)
    venv = gym.make_vec("FallingTorusZigzag-v0", num_envs=2, **kw)
    venv.reset(seed=4)
    singles = [gym.make("FallingTorusZigzag-v0", **kw) for _ in range(2)]
    for i, e in enumerate(singles):
        e.reset(seed=4 + i)
    a = np.zeros((2, 3), dtype=np.float32)
    ended: dict[int, tuple[dict, dict, int]] = {}
    for k in range(240):
        a[:, 0] = math.sin(0.05 * math.pi * k)
        _, r, te, tr, info = venv.step(a)
        for i, e in enumerate(singles):
            if i in ended:
                continue
            _, sr, ste, strn, sinfo = e.step(a[i])
            assert sr == r[i] and ste == te[i] and strn == tr[i]
            if ste or strn:
                ended[i] = (sinfo, {key: info[key][i] for key in ("regime", "reward_regime")}, k)
        if len(ended) == 2:
            break
    assert len(ended) == 2
    for sinfo, vinfo, _ in ended.values():
        assert vinfo["regime"] == sinfo["regime"] != ""
        assert vinfo["reward_regime"] == sinfo["reward_regime"]
