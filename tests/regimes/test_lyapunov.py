"""The twin-run Lyapunov estimator (kkgym.regimes.lyapunov) on closed loops with known exponents.

Each toy system is an environment, most of them driven by a controller reading its state, so
that what is measured is the closed loop, as for the torus: a plant that is unstable alone and
stabilised by feedback, a limit cycle made by cubic feedback, the logistic map closed through the
controller, a dynamic controller's memory, the Lorenz flow, and a stable plant forced by a chaotic
oscillator that ignores it (its exponent is the plant's, not the oscillator's)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.linalg import expm

from kkgym.regimes import (
    EuclideanMetric,
    TorusMetric,
    lyapunov_exponent,
    lyapunov_exponents,
    median_interval,
)

FloatArray = NDArray[np.float64]


class ToyEnv:
    """A plant x' = f(x, u) integrated by RK4 with the action u held over the step (dt), or a
    map x <- f(x, u) (``discrete``). The observation is the state (float64), reset draws the
    initial state from the seed, the episode is truncated after ``steps`` steps."""

    def __init__(self, f: Any, x0: Any, dt: float, steps: int, discrete: bool = False) -> None:
        self.f, self.x0, self.dt, self.steps, self.discrete = f, x0, dt, steps, discrete
        self.unwrapped = self

    def reset(self, seed: int | None = None, options: Any = None) -> tuple[FloatArray, dict]:
        self.x = np.array(self.x0(np.random.default_rng(seed)), dtype=np.float64)
        self.k = 0
        return self.x.copy(), {}

    def step(self, u: Any) -> tuple[FloatArray, float, bool, bool, dict]:
        u = np.asarray(u, dtype=np.float64)
        if self.discrete:
            self.x = self.f(self.x, u)
        else:
            h, x = self.dt, self.x
            k1 = self.f(x, u)
            k2 = self.f(x + 0.5 * h * k1, u)
            k3 = self.f(x + 0.5 * h * k2, u)
            k4 = self.f(x + h * k3, u)
            self.x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        self.k += 1
        return self.x.copy(), 0.0, False, self.k >= self.steps, {}

    @property
    def state(self) -> FloatArray:
        return self.x.copy()

    def set_state(self, state: Any) -> FloatArray:
        self.x = np.array(state, dtype=np.float64)
        return self.x.copy()


class Feedback:
    """A memoryless controller u = law(obs), on a batch (N, n)."""

    def __init__(self, law: Any) -> None:
        self.law = law

    def predict(self, obs: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[FloatArray, Any]:
        return np.stack([self.law(o) for o in np.asarray(obs)]), state


# ----- a stable fixed point made by feedback -------------------------------------------------------
A = np.array([[0.5, 2.0], [-2.0, 0.5]])  # an unstable spiral alone: exponent +0.5 /s
K = 1.5  # u = -K x: closed loop A - K I, eigenvalues -1 +- 2i
DT = 0.05


def _linear_env() -> ToyEnv:
    return ToyEnv(lambda x, u: A @ x + u, lambda r: r.normal(size=2), DT, 800)


def test_stable_fixed_point_made_by_feedback() -> None:
    # With u held over each step the closed loop is the linear map M = e^{A dt} - A^-1 (e^{A dt}
    # - I) K: its exponent is ln |eig M| / dt (-1.036 /s here, the continuous loop's -1 /s up to
    # the hold), not the plant's +0.5 /s.
    e = expm(A * DT)
    M = e - np.linalg.solve(A, e - np.eye(2)) * K
    exact = math.log(max(abs(np.linalg.eigvals(M)))) / DT
    assert exact == pytest.approx(-1.0, abs=0.05)
    res = lyapunov_exponents(Feedback(lambda x: -K * x), _linear_env, [0, 1, 2], transient=2.0)
    for r in res:
        assert r.exponent == pytest.approx(exact, abs=1e-5)
        assert r.stderr < 1e-4 and not r.positive and r.end == "truncated"
        assert r.duration == pytest.approx(800 * DT - 2.0 - DT, abs=0.5)
    # open loop: the plant's own exponent
    r = lyapunov_exponent(Feedback(lambda x: 0.0 * x), _linear_env, seed=0, transient=2.0,
                          max_time=10.0)
    assert r.exponent == pytest.approx(0.5, abs=1e-5) and r.positive  # RK4's own error: 2e-6


# ----- a limit cycle -----------------------------------------------------------------------------
def test_limit_cycle_has_a_zero_exponent() -> None:
    # z' = (mu + i w) z + u with u = -|z|^2 z: the Hopf normal form, a stable cycle of radius
    # sqrt(mu); exponents 0 (along the cycle) and -2 mu. Rotation-invariant, so the sampled loop
    # keeps an invariant circle and its largest exponent is 0 too.
    mu, w = 1.0, 2.0

    def plant(x: FloatArray, u: FloatArray) -> FloatArray:
        return np.array([mu * x[0] - w * x[1], w * x[0] + mu * x[1]]) + u

    def env() -> ToyEnv:
        return ToyEnv(plant, lambda r: r.normal(size=2), 0.01, 6000)

    res = lyapunov_exponents(Feedback(lambda x: -(x @ x) * x), env, [0, 1, 2], transient=10.0)
    for r in res:
        assert abs(r.exponent) < 0.01, r.exponent


# ----- chaotic flows and maps --------------------------------------------------------------------
def _lorenz(x: FloatArray, u: FloatArray) -> FloatArray:
    return np.array([10.0 * (x[1] - x[0]), x[0] * (28.0 - x[2]) - x[1],
                     x[0] * x[1] - 8.0 / 3.0 * x[2]]) + u


def test_lorenz_flow() -> None:
    # sigma 10, rho 28, beta 8/3, no control: largest exponent 0.9056 (Sprott, Chaos and
    # Time-Series Analysis, 2003; Wolf et al., Physica D 16, 1985: 0.90). Over 100 time units
    # a finite-time estimate scatters by ~0.015. (A Lorenz loop closed through a controller that
    # holds u = x (rho - z) over the step is a different map, 0.945 at dt = 0.01: the logistic
    # test below closes a chaotic loop exactly.)
    def env() -> ToyEnv:
        return ToyEnv(_lorenz, lambda r: np.array([1.0, 1.0, 20.0]) + r.normal(size=3), 0.01,
                      11_000)

    res = lyapunov_exponents(Feedback(lambda x: 0.0 * x), env, [0, 1, 2], perturbation=1e-7,
                             transient=10.0)
    lam = np.array([r.exponent for r in res])
    assert np.mean(lam) == pytest.approx(0.906, abs=0.04), lam
    assert all(r.positive for r in res)


def test_logistic_map_closed_through_the_controller() -> None:
    # the plant copies its input (x <- u) and the controller answers u = 4 x (1 - x): the logistic
    # map at r = 4, exponent ln 2 per step (dt = 1 s).
    def env() -> ToyEnv:
        return ToyEnv(lambda x, u: u, lambda r: r.uniform(0.1, 0.9, size=1), 1.0, 4000,
                      discrete=True)

    res = lyapunov_exponents(Feedback(lambda x: 4.0 * x * (1.0 - x)), env, [0, 1, 2, 3],
                             perturbation=1e-9, renorm_interval=1.0, transient=10.0)
    lam = np.array([r.exponent for r in res])
    assert np.mean(lam) == pytest.approx(math.log(2.0), abs=0.03), lam


class LorenzDrive:
    """An internal Lorenz oscillator that ignores the plant: u = x_L / 20, its state (N, 3) the
    controller's memory, started from a seeded random point per episode."""

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)

    def predict(self, obs: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[FloatArray, Any]:
        n = np.asarray(obs).shape[0]
        if state is None:
            state = np.array([1.0, 1.0, 20.0]) + self.rng.normal(size=(n, 3))
        x = np.array(state)
        for _ in range(10):
            d = np.stack([10 * (x[:, 1] - x[:, 0]), x[:, 0] * (28 - x[:, 2]) - x[:, 1],
                          x[:, 0] * x[:, 1] - 8 / 3 * x[:, 2]], axis=1)
            x = x + 0.001 * d
        return x[:, :1] / 20.0, x


def test_an_oscillator_that_ignores_the_plant_gives_the_plant_exponent() -> None:
    # x' = -x + u: the twins see the same forcing (the twin's controller is a copy, drawing the
    # same start), so their separation decays as e^-t, however chaotic u is.
    def env() -> ToyEnv:
        return ToyEnv(lambda x, u: -x + u, lambda r: r.normal(size=1), 0.01, 3000)

    for r in lyapunov_exponents(LorenzDrive(seed=3), env, [0, 1, 2], transient=1.0):
        assert r.exponent == pytest.approx(-1.0, abs=1e-6)


class LeakyIntegralFeedback:
    """A dynamic controller: memory z (N, 1) with z <- z + dt (x - z), u = a z. With the plant
    x <- x + dt u (an integrator, sampled exactly), the closed loop is the linear map
    [[1, dt a], [dt, 1 - dt]] on (x, z)."""

    def __init__(self, a: float, dt: float) -> None:
        self.a, self.dt = a, dt

    def predict(self, obs: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[FloatArray, Any]:
        x = np.asarray(obs)[:, :1]
        z = np.zeros_like(x) if state is None else np.asarray(state)
        return self.a * z, z + self.dt * (x - z)


def test_a_dynamic_controller_memory_is_renormalised_with_the_plant() -> None:
    # Were the memory's separation left to grow between renormalisations, the estimate would run
    # away from ln |eig| / dt; scaled with the plant's, it is exact.
    a, dt = 0.6, 0.1
    M = np.array([[1.0, dt * a], [dt, 1.0 - dt]])
    exact = math.log(max(abs(np.linalg.eigvals(M)))) / dt

    def env() -> ToyEnv:
        return ToyEnv(lambda x, u: x + dt * u, lambda r: r.normal(size=1), dt, 600,
                      discrete=True)

    r = lyapunov_exponent(LeakyIntegralFeedback(a, dt), env, seed=0, transient=5.0)
    assert exact > 0.3
    assert r.exponent == pytest.approx(exact, rel=1e-3)


def test_renormalising_a_contraction_does_not_blow_up_a_neutral_direction() -> None:
    # x' = -x (measured) and y' = x (neutral: y is not measured and nothing depends on it, as a
    # position integrates a velocity): every renormalisation scales the contracted x separation
    # back up by e^{tau}; scaled alike, the y separation it leaves would grow as e^{t} (to
    # 1e-4 e^{30} here). Scaled by min(factor, 1), it grows by at most d0 per interval.
    made: list[ToyEnv] = []

    def env() -> ToyEnv:
        e = ToyEnv(lambda x, u: np.array([-x[0], x[0]]), lambda r: r.normal(size=2), 0.01, 3000)
        made.append(e)
        return e

    metric = EuclideanMetric(mask=(True, False))
    r = lyapunov_exponent(Feedback(lambda x: 0.0 * x), env, seed=0, metric=metric, transient=1.0)
    assert r.exponent == pytest.approx(-1.0, abs=1e-6)
    a, b = made
    assert 0.0 < abs(b.x[1] - a.x[1]) <= 60 * 1e-4  # 60 intervals of 0.5 s


# ----- metrics, summaries, validation ------------------------------------------------------------
def _torus_state(rng: np.random.Generator) -> FloatArray:
    q = rng.normal(size=4)
    return np.concatenate([0.1 * rng.normal(size=3), rng.normal(size=3), q / np.linalg.norm(q),
                           rng.normal(size=3)])


def _spin(s: FloatArray, psi: float) -> FloatArray:
    """The same physical state with the body turned by psi about its symmetry axis: q (x) q_z(psi),
    and body-frame U, Omega turned by -psi."""
    c, sn = math.cos(psi), math.sin(psi)
    rz = np.array([[c, sn, 0.0], [-sn, c, 0.0], [0.0, 0.0, 1.0]])
    w, x, y, z = s[6:10]
    hw, hz = math.cos(psi / 2), math.sin(psi / 2)
    q = np.array([w * hw - z * hz, x * hw + y * hz, y * hw - x * hz, z * hw + w * hz])
    return np.concatenate([rz @ s[0:3], rz @ s[3:6], q, s[10:13]])


def test_torus_metric_ignores_neutral_directions_and_scales() -> None:
    rng = np.random.default_rng(0)
    m = TorusMetric.for_body(D=0.05, gamma=1.2)
    assert m.velocity_scale == pytest.approx(math.sqrt(0.2 * 9.81 * 0.05))
    assert m.time_scale == pytest.approx(math.sqrt(0.05 / (0.2 * 9.81)))
    s = _torus_state(rng)
    moved = s.copy()
    moved[10:13] += [3.0, -2.0, 5.0]  # position: neutral
    assert m.distance(s, moved) == 0.0
    assert m.distance(s, _spin(s, 0.7)) == pytest.approx(0.0, abs=1e-12)  # axisymmetric body
    flipped = s.copy()
    flipped[6:10] *= -1.0  # the same rotation
    assert m.distance(s, flipped) == pytest.approx(0.0, abs=1e-12)
    o = m.displaced(s, 1e-4, rng)
    assert m.distance(s, o) == pytest.approx(1e-4, rel=1e-6)
    assert np.linalg.norm(o[6:10]) == pytest.approx(1.0, abs=1e-15)
    assert m.distance(s, m.rescaled(s, o, 0.5)) == pytest.approx(0.5e-4, rel=1e-4)
    # a contraction renormalised (factor 3): the measured separation scales, the neutral ones
    # (position, spin about the axis) do not grow
    o[10:13] += 1e-3
    o = _spin(o, 1e-4)
    up = m.rescaled(s, o, 3.0)
    assert m.distance(s, up) == pytest.approx(3.0 * m.distance(s, o), rel=1e-3)
    np.testing.assert_allclose(up[10:13] - s[10:13], o[10:13] - s[10:13], rtol=1e-12)
    down = m.rescaled(s, o, 0.5)
    np.testing.assert_allclose(down[10:13] - s[10:13], 0.5 * (o[10:13] - s[10:13]), rtol=1e-12)
    assert m.distance(s, m.rescaled(s, _spin(s, 1e-3), 5.0)) == pytest.approx(0.0, abs=1e-12)
    dv = s.copy()
    dv[0:3] += 1e-3 * m.velocity_scale * np.array([0.6, 0.0, 0.8])
    assert m.distance(s, dv) == pytest.approx(1e-3, rel=1e-9)
    with pytest.raises(ValueError, match="gamma"):
        TorusMetric.for_body(D=0.05, gamma=1.0)
    with pytest.raises(ValueError, match="D"):
        TorusMetric.for_body(D=-1.0, gamma=1.2)


def test_euclidean_metric_mask_and_scale() -> None:
    m = EuclideanMetric(scale=(1.0, 2.0, 1.0), mask=(True, True, False))
    a = np.zeros(3)
    assert m.distance(a, np.array([3.0, 8.0, 100.0])) == pytest.approx(5.0)
    o = m.displaced(a, 0.1, np.random.default_rng(1))
    assert m.distance(a, o) == pytest.approx(0.1) and o[2] == 0.0
    with pytest.raises(ValueError, match="mask"):
        EuclideanMetric(mask=(True,)).distance(a, a)


def test_median_interval_is_the_order_statistic_interval() -> None:
    med, lo, hi = median_interval(np.arange(1.0, 201.0))
    # n = 200: ranks 86 and 115 (Conover's table: P(B <= 85) = 0.0200 <= 0.025 < P(B <= 86))
    assert (med, lo, hi) == (100.5, 86.0, 115.0)
    rng = np.random.default_rng(0)
    covered = 0
    for _ in range(400):
        _, lo, hi = median_interval(rng.normal(size=51))
        covered += lo <= 0.0 <= hi
    assert 0.93 <= covered / 400 <= 0.99  # the nominal 95 % (exact >= 0.95 by construction)
    assert all(math.isnan(v) for v in median_interval([]))
    with pytest.raises(ValueError, match="confidence"):
        median_interval([1.0], confidence=95)


@pytest.mark.parametrize("n", range(5, 21))
@pytest.mark.parametrize("confidence", [0.95, 0.9, 0.99])
def test_median_interval_against_the_binomial_for_small_samples(n: int, confidence: float) -> None:
    """[x_(k), x_(n+1-k)] covers the median with chance 1 - 2 P(B <= k - 1), B ~ Binomial(n, 1/2):
    the interval is the tightest whose chance reaches the level, and none when even the whole
    range falls short (n = 5 at 95 %: 1 - 2/32 = 0.9375; the former code gave the range)."""
    from scipy.stats import binom

    xs = np.random.default_rng(n).permutation(np.arange(1.0, n + 1.0))
    med, lo, hi = median_interval(xs, confidence)
    assert med == np.median(xs)
    if 1.0 - 2.0 * binom.cdf(0, n, 0.5) < confidence:  # not even [x_(1), x_(n)]
        assert (lo, hi) == (-math.inf, math.inf)
        return
    k = int(lo)  # lo is the k-th smallest value
    assert hi == n + 1 - k  # the k-th largest
    assert 1.0 - 2.0 * binom.cdf(k - 1, n, 0.5) >= confidence
    assert k == (n + 1) // 2 or 1.0 - 2.0 * binom.cdf(k, n, 0.5) < confidence


def test_median_interval_of_too_few_values_is_unbounded() -> None:
    for n in range(1, 6):
        med, lo, hi = median_interval(np.arange(float(n)))
        assert med == (n - 1) / 2 and (lo, hi) == (-math.inf, math.inf)
    assert median_interval(np.arange(6.0)) == (2.5, 0.0, 5.0)  # coverage 1 - 2/64 = 0.969


def test_arguments_are_validated() -> None:
    ctrl = Feedback(lambda x: -K * x)
    for kw, name in [({"perturbation": 0.0}, "perturbation"),
                     ({"renorm_interval": -1.0}, "renorm_interval"),
                     ({"transient": -1.0}, "transient"),
                     ({"max_time": math.nan}, "max_time")]:
        with pytest.raises(ValueError, match=name):
            lyapunov_exponents(ctrl, _linear_env, [0], **kw)
    with pytest.raises(ValueError, match="seeds"):
        lyapunov_exponents(ctrl, _linear_env, [])

    class Uncopyable(Feedback):
        def __deepcopy__(self, memo: dict) -> Any:
            raise TypeError("no copies")

    with pytest.raises(ValueError, match="twin="):
        lyapunov_exponents(Uncopyable(lambda x: -K * x), _linear_env, [0])
    r = lyapunov_exponent(Uncopyable(lambda x: -K * x), _linear_env, seed=0, max_time=5.0,
                          transient=1.0, twin=ctrl)
    assert r.exponent < 0.0 and r.end == "max_time"
