"""The heuristic controllers: SB3's predict interface, leveling, and the open-loop clocks."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the repo root: agents/ is not installed

import kkgym  # noqa: F401
from kkgym.control import heuristics

ALL = [
    heuristics.ZeroTorque(),
    heuristics.RandomTorque(seed=0),
    heuristics.PDLeveler(),
    heuristics.SinusoidalTorque(0.5, 2.0, heuristics.Axis.AXIS_2),
    heuristics.RotatingTorque(0.8, 1.0),
    heuristics.ChaoticTorque(1.0, seed=1),
    heuristics.ChaoticTorque(1.0, seed=1, source=heuristics.ChaosSource.LOGISTIC),
    heuristics.ZigzagTilt(),
    heuristics.SwingOscillator(),
    heuristics.ChaoticTilt(seed=1),
    heuristics.ChaotifyingTilt(),
]


def _obs(n: int, seed: int = 0) -> np.ndarray:
    env = gym.make("FallingTorus-v0")
    return np.stack([env.reset(seed=seed + i)[0] for i in range(n)])


@pytest.mark.parametrize("ctrl", ALL, ids=lambda c: type(c).__name__)
def test_predict_single_and_batch(ctrl: heuristics.Controller) -> None:
    obs = _obs(5)
    a1, s1 = ctrl.predict(obs[0])
    assert a1.shape == (3,) and a1.dtype == np.float32
    ab, sb = ctrl.predict(obs, state=None, episode_start=np.ones(5, dtype=bool),
                          deterministic=True)
    assert ab.shape == (5, 3) and ab.dtype == np.float32
    assert np.all(np.abs(ab) <= 1.0) and np.all(np.abs(a1) <= 1.0)
    if isinstance(ctrl, heuristics.ChaoticTilt):  # the state is each env's Lorenz point
        assert sb.shape == (5, 3) and s1.shape == (1, 3)
    elif isinstance(ctrl, (heuristics.OpenLoopTorque, heuristics.TiltTracker)):
        assert np.array_equal(sb, np.ones(5, dtype=np.int64))
        assert np.array_equal(s1, np.ones(1, dtype=np.int64))
    else:
        assert sb is None and s1 is None
    # the batch rows are the single predictions (not for the controllers that draw at random)
    if not isinstance(ctrl, (heuristics.RandomTorque, heuristics.ChaoticTilt)):
        np.testing.assert_array_equal(ctrl.predict(obs[3])[0], ab[3])


def test_bad_shapes_raise() -> None:
    with pytest.raises(ValueError, match="shape"):
        heuristics.PDLeveler().predict(np.zeros(12))
    with pytest.raises(ValueError, match="state"):
        heuristics.SinusoidalTorque().predict(np.zeros((3, 13)), state=np.zeros(2, dtype=np.int64))


def test_pd_torque_by_hand() -> None:
    """Tilted about body axis 1 (z_b = (0, sin t, cos t)): the torque is about -axis 1, saturated;
    upside down (z3 < 0) the sign flips, so the nearer face is brought down."""
    pd = heuristics.PDLeveler(kp=10.0, kd=0.0, spin_damping=0.0)
    obs = np.zeros((2, 13), dtype=np.float32)
    t = np.radians(3.0)
    obs[0, 6:9] = (0.0, np.sin(t), np.cos(t))
    obs[1, 6:9] = (0.0, np.sin(t), -np.cos(t))
    a, _ = pd.predict(obs)
    np.testing.assert_allclose(a[0], [-10 * np.sin(t), 0, 0], rtol=1e-6)
    np.testing.assert_allclose(a[1], [10 * np.sin(t), 0, 0], rtol=1e-6)
    obs[:, 6:9] = (0.0, 0.0, 1.0)
    obs[:, 3:6] = (0.01, -0.02, 0.1)
    a, _ = heuristics.PDLeveler(kp=1.0, kd=2.0, spin_damping=3.0).predict(obs)
    np.testing.assert_allclose(a[0], [-0.02, 0.04, -0.3], rtol=1e-5)


def _land(ctrl: heuristics.Controller, seed: int, tilt_deg: float | None = None) -> dict:
    env = gym.make("FallingTorus-v0")
    obs, _ = env.reset(seed=seed, options=None if tilt_deg is None else {"tilt_deg": tilt_deg})
    state, start = None, np.array([True])
    while True:
        a, state = ctrl.predict(obs, state=state, episode_start=start)
        start = np.array([False])
        obs, _, term, trunc, info = env.step(a)
        if term or trunc:
            return info


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_pd_levels_a_tilted_torus(seed: int) -> None:
    info = _land(heuristics.PDLeveler(), seed, tilt_deg=60.0)
    assert info["landed"] and info["success"], info
    assert info["tilt_at_landing_deg"] < 5.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_zero_torque_from_60_degrees_fails(seed: int) -> None:
    info = _land(heuristics.ZeroTorque(), seed, tilt_deg=60.0)
    assert info["landed"] and not info["success"]
    assert info["tilt_at_landing_deg"] > 20.0


def test_pd_success_on_seeded_episodes() -> None:
    from kkgym.control.evaluate import run_episodes

    eps = run_episodes(heuristics.PDLeveler(), "FallingTorus-v0", 20, seed=0)
    assert sum(e.success for e in eps) >= 19


def _sequence(ctrl: heuristics.OpenLoopTorque, n: int, batch: int = 1) -> np.ndarray:
    obs = np.zeros((batch, 13), dtype=np.float32)
    state, out = None, []
    for _ in range(n):
        a, state = ctrl.predict(obs, state=state)
        out.append(a)
    return np.stack(out)  # (n, batch, 3)


def test_sinusoid_has_the_stated_frequency() -> None:
    """f = 2 Hz at dt = 25 ms: period 20 steps, sign flip after 10, on the chosen axis only."""
    s = heuristics.SinusoidalTorque(amplitude=0.7, frequency_hz=2.0, axis=heuristics.Axis.AXIS_2,
                                    control_dt=0.025)
    a = _sequence(s, 100)[:, 0]
    np.testing.assert_allclose(a[20:], a[:-20], atol=1e-6)
    np.testing.assert_allclose(a[10:], -a[:-10], atol=1e-6)
    assert np.all(a[:, [0, 2]] == 0.0)
    assert np.isclose(np.abs(a[:, 1]).max(), 0.7, atol=1e-6)
    spectrum = np.abs(np.fft.rfft(a[:, 1]))
    freqs = np.fft.rfftfreq(100, d=0.025)
    assert np.isclose(freqs[np.argmax(spectrum)], 2.0)


def test_rotating_torque_turns_in_the_plane() -> None:
    r = heuristics.RotatingTorque(amplitude=0.5, frequency_hz=1.0, control_dt=0.025)  # 40 steps a turn
    a = _sequence(r, 120)[:, 0]
    np.testing.assert_allclose(np.hypot(a[:, 0], a[:, 1]), 0.5, rtol=1e-6)
    assert np.all(a[:, 2] == 0.0)
    np.testing.assert_allclose(a[40:], a[:-40], atol=1e-6)
    # a quarter turn later the torque has turned +90 degrees: (x, y) -> (-y, x)
    np.testing.assert_allclose(a[10:, 0], -a[:-10, 1], atol=1e-6)
    np.testing.assert_allclose(a[10:, 1], a[:-10, 0], atol=1e-6)


@pytest.mark.parametrize("ctrl", [heuristics.SinusoidalTorque(1.0, 1.5), heuristics.RotatingTorque(1.0, 0.7),
                                  heuristics.ChaoticTorque(1.0, seed=3),
                                  heuristics.ChaoticTorque(1.0, seed=3, source="logistic")],
                         ids=lambda c: type(c).__name__ + getattr(
                             c, "source", heuristics.ChaosSource.LORENZ).value)
def test_open_loop_respects_episode_start(ctrl: heuristics.OpenLoopTorque) -> None:
    """Env 0 restarts at step 7 and replays the sequence from its start; env 1 carries on."""
    ref = _sequence(ctrl, 20)[:, 0]
    obs = np.zeros((2, 13), dtype=np.float32)
    state, out = None, []
    for k in range(20):
        start = np.array([k == 7, False])
        a, state = ctrl.predict(obs, state=state, episode_start=start)
        out.append(a)
    seq = np.stack(out)
    np.testing.assert_array_equal(seq[:, 1], ref)
    np.testing.assert_array_equal(seq[7:, 0], ref[:13])
    assert np.array_equal(state, np.array([13, 20]))


def test_chaotic_torque_is_aperiodic_bounded_and_seeded() -> None:
    for source in heuristics.ChaosSource:
        a = _sequence(heuristics.ChaoticTorque(0.9, seed=0, source=source), 800)[:, 0]
        assert np.all(np.abs(a) <= 0.9 + 1e-12)
        assert a.std(axis=0).min() > 0.05  # it moves on every axis
        for p in range(1, 200):  # no exact period
            assert not np.allclose(a[p:], a[:-p], atol=1e-3)
        b = _sequence(heuristics.ChaoticTorque(0.9, seed=0, source=source), 800)[:, 0]
        c = _sequence(heuristics.ChaoticTorque(0.9, seed=1, source=source), 800)[:, 0]
        np.testing.assert_array_equal(a, b)
        assert not np.allclose(a, c)


def test_random_torque_is_seeded() -> None:
    obs = np.zeros((4, 13), dtype=np.float32)
    a = heuristics.RandomTorque(seed=5).predict(obs)[0]
    b = heuristics.RandomTorque(seed=5).predict(obs)[0]
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, heuristics.RandomTorque(seed=6).predict(obs)[0])


def test_make_heuristic_and_enums() -> None:
    assert isinstance(heuristics.make_heuristic("pd", kp=5.0), heuristics.PDLeveler)
    assert isinstance(heuristics.make_heuristic(heuristics.Heuristic.ROTATING), heuristics.RotatingTorque)
    with pytest.raises(ValueError, match="unknown heuristic"):
        heuristics.make_heuristic("bang-bang")
    with pytest.raises(ValueError, match="axis"):
        heuristics.SinusoidalTorque(axis=3)
    with pytest.raises(ValueError, match="source"):
        heuristics.ChaoticTorque(source="henon")
    with pytest.raises(ValueError, match="control_dt"):
        heuristics.RotatingTorque(control_dt=0.0)
    with pytest.raises(ValueError, match="amplitude"):
        heuristics.SinusoidalTorque(amplitude=2.0)


def test_world_frame_rotating_torque_turns_in_the_world() -> None:
    """With R (body -> world) from a random rotation, obs[6:9] = row 3 of R and obs[9:12] = row 1:
    the body torque, rotated to the world, is amplitude (cos 2 pi f t, sin 2 pi f t, 0)."""
    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    R = q * np.sign(np.linalg.det(q))  # a proper rotation
    obs = np.zeros((1, 13), dtype=np.float32)
    obs[0, 6:9], obs[0, 9:12] = R[2], R[0]
    r = heuristics.RotatingTorque(amplitude=0.5, frequency_hz=0.1, control_dt=0.05,
                                  frame=heuristics.Frame.WORLD)
    state = None
    for k in range(30):
        a, state = r.predict(obs, state=state)
        phi = 2 * np.pi * 0.1 * 0.05 * k
        np.testing.assert_allclose(R @ a[0], [0.5 * np.cos(phi), 0.5 * np.sin(phi), 0.0], atol=1e-6)


# ----- closed-loop regime inducers ---------------------------------------------------------------
def _rotation_obs(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Random orientations R (n, 3, 3), body -> world, and observations with obs[6:9] = world z and
    obs[9:12] = world x in body coordinates (rows 3 and 1 of R), random velocity and rates."""
    Rs = []
    for _ in range(n):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        Rs.append(q * np.sign(np.linalg.det(q)))
    R = np.array(Rs)
    obs = rng.uniform(-0.5, 0.5, size=(n, 13)).astype(np.float32)
    obs[:, 6:9] = R[:, 2, :]
    obs[:, 9:12] = R[:, 0, :]
    return R, obs


def test_tilt_tracker_with_a_level_target_is_the_pd_leveler() -> None:
    """h = 0 asks for a level torus: the law is PDLeveler's, term by term."""
    _, obs = _rotation_obs(np.random.default_rng(1), 50)
    pd = heuristics.PDLeveler(kp=4.0, kd=2.0, spin_damping=1.0)
    zz = heuristics.ZigzagTilt(amplitude_deg=0.0, kp=4.0, kd=2.0, spin_damping=1.0)
    np.testing.assert_allclose(zz.predict(obs)[0], pd.predict(obs)[0], atol=1e-6)


def test_zigzag_tilt_pushes_the_axis_toward_its_world_target() -> None:
    """The body torque, in world axes, turns s e3 toward the target: torque . (s e3 x n) > 0, and
    the target stays in the vertical plane at the given heading with the given amplitude."""
    rng = np.random.default_rng(2)
    R, obs = _rotation_obs(rng, 200)
    c = heuristics.ZigzagTilt(amplitude_deg=20.0, frequency_hz=0.25, heading_deg=30.0, kp=1.0, kd=0.0,
                     spin_damping=0.0, control_dt=0.1)
    steps = np.full(200, 7)  # t = 0.7 s
    h = c.target(steps, np.zeros(200, dtype=bool), obs)
    m = math.sin(math.radians(20.0)) * math.sin(2 * math.pi * 0.25 * 0.7)
    np.testing.assert_allclose(h, np.tile([m * math.cos(math.pi / 6), m * math.sin(math.pi / 6)],
                                          (200, 1)), atol=1e-12)
    a, state = c.predict(obs, state=steps, episode_start=None)
    assert np.array_equal(state, steps + 1)
    n = np.concatenate([h, np.sqrt(1 - (h * h).sum(1, keepdims=True))], axis=1)  # world
    e3 = R[:, :, 2] * np.sign(R[:, 2, 2])[:, None]  # s e3 in the world
    torque_world = np.einsum("nij,nj->ni", R, a.astype(np.float64))
    want = np.cross(e3, n)
    big = np.linalg.norm(want, axis=1) > 0.05
    assert (np.einsum("ni,ni->n", torque_world, want)[big] > 0).all()


def test_swing_oscillator_opposes_the_world_velocity_and_is_time_free() -> None:
    rng = np.random.default_rng(3)
    R, obs = _rotation_obs(rng, 100)
    c = heuristics.SwingOscillator(amplitude_deg=15.0, v0=0.01, heading_deg=90.0)
    h = c.target(np.zeros(100, dtype=np.int64), np.zeros(100, dtype=bool), obs)
    v_world = 0.25 * np.einsum("nij,nj->ni", R, obs[:, 0:3].astype(np.float64))
    np.testing.assert_allclose(heuristics.world_horizontal_velocity(obs) * 0.25, v_world[:, :2], atol=1e-6)
    assert np.allclose(h[:, 0], 0.0, atol=1e-12)  # world y only
    assert np.all(np.sign(h[:, 1]) == -np.sign(v_world[:, 1]))
    assert np.abs(h).max() <= math.sin(math.radians(15.0)) + 1e-12
    a1 = c.predict(obs, state=np.zeros(100, dtype=np.int64))[0]
    a2 = c.predict(obs, state=np.full(100, 500))[0]
    np.testing.assert_array_equal(a1, a2)  # the clock does not enter


def test_chaotic_tilt_is_bounded_aperiodic_seeded_and_restarts() -> None:
    obs = np.zeros((2, 13), dtype=np.float32)
    obs[:, 8] = 1.0  # level, world x = body x
    obs[:, 9] = 1.0

    def targets(seed: int, n: int = 1200, restart: int | None = None) -> np.ndarray:
        c = heuristics.ChaoticTilt(amplitude_deg=20.0, time_scale=1.5, seed=seed, control_dt=0.05)
        state, out = None, []
        for k in range(n):
            start = np.array([k == restart, False]) if restart is not None else None
            h, state = c._advance(obs, state, start)
            out.append(h)
        return np.stack(out)

    a = targets(0)
    assert np.abs(a).max() <= math.sin(math.radians(20.0)) + 1e-12
    assert a[:, 0].std(axis=0).min() > 0.05
    assert not np.allclose(a[:, 0], a[:, 1])  # each env its own start point
    for p in range(1, 400):  # no period within the episode
        assert not np.allclose(a[p:, 0], a[:-p, 0], atol=1e-3)
    np.testing.assert_array_equal(a, targets(0))
    assert not np.allclose(a, targets(1))
    b = targets(0, n=300, restart=100)
    np.testing.assert_array_equal(b[:, 1], a[:300, 1])  # env 1 carries on
    assert not np.allclose(b[100:, 0], a[100:300, 0])  # env 0 restarted from a new point
    with pytest.raises(ValueError, match="state"):
        heuristics.ChaoticTilt().predict(obs, state=np.zeros((3, 3)))


def test_chaotifying_tilt_folds_the_measured_velocity_and_is_time_free() -> None:
    rng = np.random.default_rng(5)
    _, obs = _rotation_obs(rng, 100)
    c = heuristics.ChaotifyingTilt(amplitude_deg=14.0, epsilon=0.0075)
    h = c.target(np.zeros(100, dtype=np.int64), np.zeros(100, dtype=bool), obs)
    v = 0.25 * heuristics.world_horizontal_velocity(obs)
    np.testing.assert_allclose(h, math.sin(math.radians(14.0)) * np.sin(v / 0.0075), rtol=1e-12)
    a1 = c.predict(obs, state=np.zeros(100, dtype=np.int64))[0]
    a2 = c.predict(obs, state=np.full(100, 700))[0]
    np.testing.assert_array_equal(a1, a2)  # a function of the observation alone


def test_chaotification_is_sensitive_and_a_lorenz_target_is_not() -> None:
    """The closed loop of ChaotifyingTilt diverges from a twin displaced by 1e-4 (lambda ~ 1.7 /s);
    ChaoticTilt's Lorenz target ignores the torus, so its twins converge onto the same forced
    path (lambda ~ -0.7 /s, the glide's relaxation), although both paths are classified chaotic
    (test above)."""
    from kkgym.control.evaluate import measure_lyapunov

    env_id = "FallingTorusChaotic-v0"
    dt = gym.make(env_id).unwrapped.config.control_dt
    chaotified = measure_lyapunov(heuristics.ChaotifyingTilt(control_dt=dt), env_id, 3, seed=20_000)
    assert all(r.exponent > 1.0 and r.positive for r in chaotified), chaotified
    lorenz = measure_lyapunov(heuristics.ChaoticTilt(control_dt=dt), env_id, 3, seed=20_000)
    assert all(r.exponent < -0.3 for r in lorenz), [r.exponent for r in lorenz]


def test_the_pd_leveler_is_a_stable_fixed_point_from_any_reset_option() -> None:
    """Twin runs from reset(options=...): a 20-degree tilt levelled by the PD law is a stable fixed
    point of the torus's closed loop, so its largest exponent is negative."""
    from kkgym.control.evaluate import lyapunov_env_factory
    from kkgym.regimes import lyapunov_exponents

    env_id = "FallingTorusChaotic-v0"
    res = lyapunov_exponents(heuristics.PDLeveler(), lyapunov_env_factory(env_id), [0, 1],
                             options={"tilt_deg": 20.0, "omega": (0.05, 0.0, 0.05)})
    assert all(r.exponent < -0.005 and r.duration > 50.0 for r in res), res


@pytest.mark.parametrize(("make", "message"), [
    (lambda: heuristics.ZigzagTilt(amplitude_deg=70.0), "amplitude_deg"),
    (lambda: heuristics.ZigzagTilt(frequency_hz=-1.0), "frequency_hz"),
    (lambda: heuristics.ZigzagTilt(control_dt=0.0), "control_dt"),
    (lambda: heuristics.SwingOscillator(v0=0.0), "v0"),
    (lambda: heuristics.SwingOscillator(kp=float("nan")), "kp"),
    (lambda: heuristics.ChaoticTilt(time_scale=0.0), "time_scale"),
    (lambda: heuristics.ChaoticTilt(seed=1.5), "seed"),
    (lambda: heuristics.ChaotifyingTilt(epsilon=0.0), "epsilon"),
    (lambda: heuristics.ChaotifyingTilt(amplitude_deg=-1.0), "amplitude_deg"),
])
def test_closed_loop_inducers_reject_bad_arguments(make, message: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match=message):
        make()


#: The regime targets of issue #6 on a small seeded set (16 held-out episodes each, seeds 20000+):
#: the inducer reaches its regime in >= 90 % (15 of 16), zero torque in <= 10 % (at most 1).
REGIME_CASES = [
    ("FallingTorusZigzag-v0", "zigzag_tilt", "zigzag"),
    ("FallingTorusZigzag-v0", "swing", "zigzag"),
    ("FallingTorusChaotic-v0", "chaotic_tilt", "chaotic"),
    ("FallingTorusChaotic-v0", "chaotifying_tilt", "chaotic"),
]


@pytest.mark.parametrize(("env_id", "spec", "regime"), REGIME_CASES,
                         ids=[f"{c[1]}-{c[2]}" for c in REGIME_CASES])
def test_closed_loop_inducer_reaches_its_regime(env_id: str, spec: str, regime: str) -> None:
    from kkgym.control.evaluate import make_controller, run_episodes

    eps = run_episodes(make_controller(spec, env_id), env_id, 16, seed=20_000)
    assert sum(e.regime == regime for e in eps) >= 15, [e.regime for e in eps]


@pytest.mark.parametrize("env_id", ["FallingTorusZigzag-v0", "FallingTorusChaotic-v0"])
def test_zero_torque_rarely_gives_the_regime(env_id: str) -> None:
    from kkgym.control.evaluate import run_episodes, target_regime

    eps = run_episodes(heuristics.ZeroTorque(), env_id, 16, seed=20_000)
    assert sum(e.regime == target_regime(env_id) for e in eps) <= 1, [e.regime for e in eps]


class _SteadyGlide(heuristics.TiltTracker):
    """A steady oblique glide: the axis held 10 degrees from the vertical toward world x."""

    def target(self, steps, start, obs):  # type: ignore[no-untyped-def]
        return np.tile([math.sin(math.radians(10.0)), 0.0], (steps.shape[0], 1))


def _returns(ctrl: heuristics.Controller, env_id: str, n: int = 6,
             seed: int = 20_000) -> tuple[float, float, float]:
    """Mean episode return, mean return without the end-of-episode regime bonus, and the mean of
    the task's dense term alone (``reward_task``), on n episodes."""
    venv = gym.make_vec(env_id, num_envs=n)
    obs, _ = venv.reset(seed=[seed + k for k in range(n)])
    alive = np.ones(n, dtype=bool)
    total, bonus, task = np.zeros(n), np.zeros(n), np.zeros(n)
    state, start = None, np.ones(n, dtype=bool)
    while alive.any():
        a, state = ctrl.predict(obs, state=state, episode_start=start)
        start = np.zeros(n, dtype=bool)
        obs, r, term, trunc, info = venv.step(a)
        total += np.where(alive, r, 0.0)
        bonus += np.where(alive, info["reward_regime"], 0.0)
        task += np.where(alive, info["reward_task"], 0.0)
        alive &= ~(term | trunc)
    venv.close()
    return float(total.mean()), float((total - bonus).mean()), float(task.mean())


def _others(control_dt: float) -> dict[str, heuristics.Controller]:
    return {
        "zero": heuristics.ZeroTorque(),
        "steady glide": _SteadyGlide(control_dt=control_dt),
        "zigzag_tilt": heuristics.ZigzagTilt(control_dt=control_dt),
        "swing": heuristics.SwingOscillator(control_dt=control_dt),
        "chaotic_tilt": heuristics.ChaoticTilt(control_dt=control_dt),
        "helical (rotating, world)": heuristics.RotatingTorque(0.5, 0.1, control_dt, heuristics.Frame.WORLD),
        "body sinusoid": heuristics.SinusoidalTorque(1.0, 0.5, control_dt=control_dt),
    }


@pytest.mark.parametrize(("env_id", "own"), [
    ("FallingTorusZigzag-v0", "zigzag_tilt"),
    ("FallingTorusChaotic-v0", "chaotic_tilt"),
])
def test_regime_reward_ranks_the_inducer_first(env_id: str, own: str) -> None:
    """The return, bonus included, ranks the task's inducer above zero torque, a steady glide, the
    other regimes' inducers and the open-loop body-frame sinusoid; so does the task's dense term
    alone, by a margin of 2 over zero torque and the glide. On zigzag the whole dense part (task
    term, effort and tilt penalties) ranks it first too, by the same margin; on chaotic it does
    not: the Lorenz-driven inducer's effort (|a|^2 ~1.2) costs more than its spectral term earns,
    so its dense part is about -0.5, below zero torque's 0."""
    dt = gym.make(env_id).unwrapped.config.control_dt
    res = {name: _returns(c, env_id) for name, c in _others(dt).items()}
    summary = {k: tuple(round(x, 2) for x in v) for k, v in res.items()}
    assert max(res, key=lambda k: res[k][0]) == own, summary  # the return, bonus included
    assert all(res[own][2] > res[k][2] for k in res if k != own), summary  # the task term alone
    assert res[own][2] > res["zero"][2] + 2.0 and res[own][2] > res["steady glide"][2] + 2.0, summary
    if env_id == "FallingTorusZigzag-v0":  # the dense part, penalties included
        assert all(res[own][1] > res[k][1] for k in res if k != own), summary
        assert res[own][1] > res["zero"][1] + 2.0 and res[own][1] > res["steady glide"][1] + 2.0, \
            summary
