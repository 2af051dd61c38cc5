"""The chaotic task's dense term (kkgym.envs.tasks.chaotic.dense) on prescribed
horizontal-velocity signals: periodic and two-frequency paths, planar or circular, earn about
nothing however large; a Lorenz-driven (broadband) one earns clearly more; small motion earns
little. The same term inside the env: reset clears its spectrum."""

from __future__ import annotations

import math
from collections.abc import Callable

import gymnasium as gym
import numpy as np
import pytest

from kkgym.envs.layout import N_CFG, Cfg
from kkgym.envs.tasks import chaotic

DT = 0.05  # the default control step
A = 0.05  # m/s, a sizeable lateral velocity (0.2 v_scale)
Signal = Callable[[float], tuple[float, float]]


def _dense(sig: Signal, duration: float = 60.0, skip: float = 10.0) -> float:
    """Mean per-second dense term over [skip, duration] s for the horizontal velocity sig(t)."""
    cfg = np.zeros((1, N_CFG))
    cfg[0, Cfg.V_SCALE] = 0.25
    cfg[0, Cfg.DT] = DT
    work = np.zeros((1, chaotic.N_WORK))
    vx, vy = sig(0.0)
    work[0, chaotic.Work.VMEAN], work[0, chaotic.Work.VMEAN + 1] = vx, vy
    out = []
    for k in range(1, int(duration / DT)):
        vx, vy = sig(k * DT)
        out.append(chaotic.dense(0, vx, vy, cfg, 1.0, work))
    return float(np.mean(out[int(skip / DT):]))


def _lorenz(n: int, time_scale: float = 1.5) -> np.ndarray:
    """x, y of the Lorenz system (10, 28, 8/3) on the attractor, one row per control step of
    time_scale x DT Lorenz time (Euler substeps of 1/10 of it)."""
    s = np.array([1.0, 1.0, 20.0])
    rows = []
    for k in range(2000 + 10 * n):
        h = 0.01 if k < 2000 else time_scale * DT / 10
        x, y, z = s
        s = s + h * np.array([10 * (y - x), x * (28 - z) - y, x * y - 8 / 3 * z])
        if k >= 2000 and (k - 2000) % 10 == 9:
            rows.append(s[:2].copy())
    return np.array(rows) / 15.0  # |x|, |y| up to ~1


_TWO_PI = 2.0 * math.pi
PERIODIC: dict[str, Signal] = {
    "planar 0.3 Hz": lambda t: (A * math.sin(_TWO_PI * 0.3 * t), 0.0),
    "planar 0.25 Hz (between bins)": lambda t: (A * math.sin(_TWO_PI * 0.25 * t), 0.0),
    "planar 0.5 Hz with drift": lambda t: (0.03 + A * math.sin(_TWO_PI * 0.5 * t), 0.01),
    "circle 0.2 Hz": lambda t: (A * math.cos(_TWO_PI * 0.2 * t), A * math.sin(_TWO_PI * 0.2 * t)),
    "circle 0.37 Hz": lambda t: (A * math.cos(_TWO_PI * 0.37 * t), A * math.sin(_TWO_PI * 0.37 * t)),
    "two frequencies (quasi-periodic loops)": lambda t: (
        A * math.cos(_TWO_PI * 0.2 * t) + 0.5 * A * math.cos(_TWO_PI * 0.55 * t),
        A * math.sin(_TWO_PI * 0.2 * t) + 0.5 * A * math.sin(_TWO_PI * 0.55 * t)),
}


def _lorenz_signal(scale: float) -> Signal:
    xy = _lorenz(int(60.0 / DT) + 2)
    return lambda t: (scale * xy[round(t / DT), 0], scale * xy[round(t / DT), 1])


def _scaled(sig: Signal, g: float) -> Signal:
    return lambda t: (g * sig(t)[0], g * sig(t)[1])


@pytest.mark.parametrize("gain", [1.0, 4.0])
@pytest.mark.parametrize("name", list(PERIODIC))
def test_periodic_paths_earn_about_nothing(name: str, gain: float) -> None:
    # At most 0.05 per second (the window's leakage), i.e. < 3 over a whole 60 s episode.
    assert _dense(_scaled(PERIODIC[name], gain)) < 0.05


@pytest.mark.parametrize("gain", [1.0, 4.0])
def test_broadband_path_earns_clearly_more_than_periodic_ones_and_rest(gain: float) -> None:
    chaotic_reward = _dense(_lorenz_signal(gain * A))
    periodic = max(_dense(_scaled(s, gain)) for s in PERIODIC.values())
    assert _dense(lambda t: (0.0, 0.0)) == 0.0
    assert chaotic_reward > 5.0 * periodic, (chaotic_reward, periodic)


def test_small_motion_earns_little() -> None:
    # The same Lorenz path at 1/25 of the size: below the (0.2 v_scale)^2 power floor.
    assert _dense(_lorenz_signal(A / 25.0)) < 0.1 * _dense(_lorenz_signal(A))


def test_reset_clears_the_spectrum() -> None:
    env = gym.make("FallingTorusChaotic-v0")
    env.reset(seed=0)
    for _ in range(100):
        env.step(np.array([1.0, -1.0, 0.5], dtype=np.float32))
    work = env.unwrapped._engine.work
    assert np.any(work[:, chaotic.Work.SPEC:chaotic.Work.SPEC + 2 * chaotic.N_SPEC] != 0.0)
    env.reset(seed=1)
    np.testing.assert_array_equal(work[:, chaotic.Work.SPEC:chaotic.Work.SPEC + 2 * chaotic.N_SPEC], 0.0)


def _episode_return(traj: object) -> tuple[float, float]:
    """The chaotic task's return on a path (the dense term over its horizontal velocity at the
    task's control step, integrated over the episode, and the end bonus, paid when the sustained
    verdict after the 5 s transient is chaotic), and its dense part alone."""
    from kkgym.envs.rewards import RewardWeights
    from kkgym.regimes import Regime, classify_sustained

    v = traj.velocity[:, :2]  # type: ignore[attr-defined]
    sig: Signal = lambda t: (float(v[round(t / DT), 0]), float(v[round(t / DT), 1]))  # noqa: E731
    duration = (len(v) - 1) * DT
    dense = _dense(sig, duration=duration, skip=0.0) * duration
    is_chaotic = classify_sustained(traj, transient=5.0).regime is Regime.CHAOTIC  # type: ignore[arg-type]
    bonus = RewardWeights("chaotic")["regime"] if is_chaotic else 0.0
    return dense + bonus, dense


def test_paths_of_issue_14_rank_below_sustained_chaos() -> None:
    """Each path that earned a regime it does not have (kkgym.regimes.synthetic.FAILURE_PATHS:
    the chirped decaying spiral, single swings, noise on a vertical fall, a slanted glide, a
    transient then a vertical fall, quasi-periodic paths), and a chirp that does not decay, earns
    less than a fifth of a sustained chaotic path's return, and less than a fifth of its dense
    part alone: the end bonus follows the sustained verdict, and none of them is broadband for
    long (issue 14, items 3 and 4)."""
    from kkgym.regimes import synthetic

    chaos = [_episode_return(synthetic.sustained_chaos(np.random.default_rng(k))) for k in range(2)]
    ret_chaos, dense_chaos = min(r for r, _ in chaos), min(d for _, d in chaos)
    assert ret_chaos > 50.0
    # Item 4 names a chirp, a decaying oscillation ("transient then vertical fall") and a
    # quasi-periodic path; the chirp is also taken without decay, sweeping its one line over many
    # bins for the whole episode.
    paths = {**synthetic.FAILURE_PATHS,
             "chirped spiral, no decay": lambda rng: synthetic.chirped_decaying_spiral(rng, decay_s=None)}
    for name, make in paths.items():
        ret, dense = _episode_return(make(np.random.default_rng(0)))
        assert ret < 0.2 * ret_chaos and dense < 0.2 * dense_chaos, (name, ret, dense, dense_chaos)
