"""Largest finite-time Lyapunov exponent of a closed loop (a controller on an environment), by twin
runs with renormalisation (Benettin, Galgani, Giorgilli & Strelcyn, Meccanica 15, 1980).

Chaos means sensitive dependence on initial conditions: a path classified ``chaotic`` proves nothing
about it (a chirp or a noisy record can look broadband). This module measures it. Two copies of an
environment are reset alike; after the first step the twin is displaced by ``perturbation`` in a
random direction of a state metric; both are stepped with the same controller (the twin with a deep
copy of it, made before the first call, so that a seeded controller draws alike in both); every
``renorm_interval`` seconds the separation d is measured, log(d / perturbation) is accumulated once
the release transient is over, and the twin is re-seated at ``perturbation`` from the original
along the current separation (``env.unwrapped.set_state``). The estimate is the accumulated log
growth over the accumulated time, 1/s.

Nothing here imports Gymnasium or the physics: an environment is anything with ``reset(seed=...,
options=...) -> (obs, info)``, ``step(action) -> (obs, reward, terminated, truncated, info)`` and an
``unwrapped`` (itself if it has no wrapper) with ``state`` (the full state vector), ``set_state(state)
-> obs`` and ``dt`` (s per step); a controller is anything with SB3's ``predict(obs, state,
episode_start, deterministic) -> (action, state)``, called on a batch (N, obs_dim) of observations.
Definitions and choices are in ``docs/regimes.md`` ("Sensitive dependence: the Lyapunov exponent").
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

#: Default displacement of the twin, in the metric's units (nondimensional for :class:`TorusMetric`).
#: The controller sees the twin through its observation, which a float32 observation resolves to
#: ~1e-7 of its scale: 1e-4 gives the perturbation hundreds of float32 steps, so the feedback of
#: the displaced state is resolved to < 1 %, and it stays 1e-4 of the attractor's size, far inside
#: the linear regime (over a renormalisation interval it grows by e^(lambda tau) ~ 2 at most here).
DEFAULT_PERTURBATION = 1e-4
#: Default time between renormalisations, s: short against 1 / lambda for the rates met here
#: (< 2 /s), long against the control step.
DEFAULT_RENORM_INTERVAL = 0.5
#: Number of consecutive blocks whose mean rates give the standard error of an estimate.
N_BLOCKS = 5


class StateMetric(Protocol):
    """A distance between two states of the same system, and the two displacements the twin method
    needs. Implementations: :class:`TorusMetric`, :class:`EuclideanMetric`."""

    def distance(self, ref: FloatArray, other: FloatArray) -> float:
        """Distance between two states (the norm of their separation)."""
        ...

    def displaced(self, ref: FloatArray, size: float, rng: np.random.Generator) -> FloatArray:
        """A state at ``size`` from ``ref`` in a random direction."""
        ...

    def rescaled(self, ref: FloatArray, other: FloatArray, factor: float) -> FloatArray:
        """The state at ref + factor (other - ref) in the measured directions. In the neutral
        directions (those the distance leaves out) the separation is scaled by min(factor, 1):
        where the measured separation contracts, renormalising (factor > 1) must not blow up a
        neutral one that does not contract (a position offset), interval after interval."""
        ...


@dataclass(frozen=True)
class EuclideanMetric:
    """The Euclidean norm of (other - ref) / scale over the components in ``mask`` (all by default).

    Components outside the mask are neutral directions: not measured, not displaced, and in
    :meth:`rescaled` scaled by min(factor, 1). For systems whose state is a plain vector (the
    tests' toy systems).
    """

    scale: float | tuple[float, ...] = 1.0
    mask: tuple[bool, ...] | None = None

    def _weights(self, n: int) -> FloatArray:
        s = np.broadcast_to(np.asarray(self.scale, dtype=np.float64), (n,))
        w = 1.0 / s
        if self.mask is not None:
            if len(self.mask) != n:
                raise ValueError(f"mask must have one entry per state component ({n}), got "
                                 f"{len(self.mask)}")
            w = np.where(np.asarray(self.mask, dtype=bool), w, 0.0)
        return np.asarray(w, dtype=np.float64)

    def distance(self, ref: FloatArray, other: FloatArray) -> float:
        d = (np.asarray(other, dtype=np.float64) - ref) * self._weights(len(ref))
        return float(np.sqrt(d @ d))

    def displaced(self, ref: FloatArray, size: float, rng: np.random.Generator) -> FloatArray:
        ref = np.asarray(ref, dtype=np.float64)
        w = self._weights(len(ref))
        direction = np.where(w > 0.0, rng.standard_normal(len(ref)), 0.0)
        step = np.divide(direction, w, out=np.zeros_like(direction), where=w > 0.0)
        other = ref + step
        return self.rescaled(ref, other, size / self.distance(ref, other))

    def rescaled(self, ref: FloatArray, other: FloatArray, factor: float) -> FloatArray:
        ref = np.asarray(ref, dtype=np.float64)
        w = self._weights(len(ref))
        f = np.where(w > 0.0, factor, min(factor, 1.0))
        return np.asarray(ref + f * (np.asarray(other, dtype=np.float64) - ref))


def _qmul(a: FloatArray, b: FloatArray) -> FloatArray:
    """Hamilton product of quaternions (w, x, y, z)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def _rotate(q: FloatArray, v: FloatArray) -> FloatArray:
    """v (3,) rotated by the unit quaternion q = (w, x, y, z): body -> world."""
    w, x, y, z = q
    r = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])
    return np.asarray(r @ v)


@dataclass(frozen=True)
class TorusMetric:
    """The state norm of a falling body (state: U body-frame m/s, Omega body-frame rad/s, unit
    quaternion q body -> world, world position m; 13 numbers, the layout of ``kkgym.physics``):

        d^2 = |dV|^2 / U_g^2 + |d omega|^2 t_g^2 + |d e3|^2,

    with V = R U and omega = R Omega the world-frame velocity and angular velocity, e3 the symmetry
    axis in the world frame, U_g = sqrt(|Gamma - 1| g D) and t_g = sqrt(D / (|Gamma - 1| g)) the
    gravitational velocity and time (PHYSICS.md section 5: 0.099 m/s and 0.16 s for the default
    torus).

    Left out, as neutral directions: the position (the dynamics do not depend on it: a shifted
    twin stays shifted, and a stable fall would show lambda = 0 instead of its decay rate), and the
    rotation about the symmetry axis (the torus is axisymmetric, I1 = I2). :meth:`rescaled`
    scales them by min(factor, 1), never up.
    """

    velocity_scale: float
    time_scale: float

    @classmethod
    def for_body(cls, D: float, gamma: float, g: float = 9.81) -> TorusMetric:
        """The metric with the gravitational scales of a body of diameter D (m), density ratio
        gamma != 1 and gravity g (m/s^2)."""
        for name, v in (("D", D), ("g", g)):
            if not (isinstance(v, (int, float, np.floating)) and math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        if not (isinstance(gamma, (int, float, np.floating)) and math.isfinite(gamma)) \
                or gamma <= 0.0 or gamma == 1.0:
            raise ValueError(f"gamma must be finite, > 0 and != 1, got {gamma!r}")
        a = abs(gamma - 1.0) * g
        return cls(velocity_scale=math.sqrt(a * D), time_scale=math.sqrt(D / a))

    def _features(self, s: FloatArray) -> FloatArray:
        q = s[6:10] / np.linalg.norm(s[6:10])
        v = _rotate(q, s[0:3]) / self.velocity_scale
        w = _rotate(q, s[3:6]) * self.time_scale
        e3 = _rotate(q, np.array([0.0, 0.0, 1.0]))
        return np.concatenate([v, w, e3])

    def distance(self, ref: FloatArray, other: FloatArray) -> float:
        d = self._features(np.asarray(other, dtype=np.float64)) - self._features(
            np.asarray(ref, dtype=np.float64))
        return float(np.sqrt(d @ d))

    def displaced(self, ref: FloatArray, size: float, rng: np.random.Generator) -> FloatArray:
        ref = np.asarray(ref, dtype=np.float64)
        z = rng.standard_normal(9)
        other = ref.copy()
        other[0:3] += 1e-3 * self.velocity_scale * z[0:3]
        other[3:6] += 1e-3 / self.time_scale * z[3:6]
        # a small rotation of the body (in its own axes): tilts the axis (and turns the body
        # about it, a neutral direction)
        half = 0.5e-3 * z[6:9]
        w, x, y, zq = ref[6:10]
        hx, hy, hz = half
        other[6:10] = ref[6:10] + np.array([
            -x * hx - y * hy - zq * hz, w * hx + y * hz - zq * hy,
            w * hy + zq * hx - x * hz, w * hz + x * hy - y * hx])
        other[6:10] /= np.linalg.norm(other[6:10])
        for _ in range(2):  # the quaternion's normalisation makes the first scaling inexact
            other = self.rescaled(ref, other, size / self.distance(ref, other))
        return other

    def rescaled(self, ref: FloatArray, other: FloatArray, factor: float) -> FloatArray:
        ref = np.asarray(ref, dtype=np.float64)
        o = np.asarray(other, dtype=np.float64)
        out = ref.copy()
        neutral = min(factor, 1.0)
        out[10:13] = ref[10:13] + neutral * (o[10:13] - ref[10:13])  # position
        # the relative rotation ref -> other in body axes, as a rotation vector: its components 1,
        # 2 tilt the symmetry axis (measured), component 3 turns the body about it (neutral)
        qa = ref[6:10] / np.linalg.norm(ref[6:10])
        qb = o[6:10] / np.linalg.norm(o[6:10])
        r = _qmul(qa * np.array([1.0, -1.0, -1.0, -1.0]), qb)
        if r[0] < 0.0:
            r = -r  # the same rotation, the short way round
        s_half = float(np.linalg.norm(r[1:4]))
        angle = 2.0 * math.atan2(s_half, float(r[0]))
        rotvec = r[1:4] * (angle / s_half) if s_half > 0.0 else 2.0 * r[1:4]
        rotvec = rotvec * np.array([factor, factor, neutral])
        a = float(np.linalg.norm(rotvec))
        if a > 0.0:
            dq = np.concatenate([[math.cos(0.5 * a)], math.sin(0.5 * a) * rotvec / a])
        else:
            dq = np.array([1.0, 0.0, 0.0, 0.0])
        q = _qmul(qa, dq)
        q = q / np.linalg.norm(q)
        out[6:10] = q
        # V = R U and omega = R Omega are measured in the world frame: scale their separation
        # there, then express them in the new body axes (scaling U in body axes would turn a
        # neutral spin offset into a velocity separation)
        qinv = q * np.array([1.0, -1.0, -1.0, -1.0])
        for sl in (slice(0, 3), slice(3, 6)):
            va, vb = _rotate(qa, ref[sl]), _rotate(qb, o[sl])
            out[sl] = _rotate(qinv, va + factor * (vb - va))
        return np.asarray(out)


@dataclass(frozen=True)
class LyapunovResult:
    """A finite-time estimate of the largest Lyapunov exponent of one episode.

    Attributes:
        exponent: sum of log(d_j / d0) over the accumulated intervals, over their total time, 1/s
            (NaN if no interval was accumulated).
        stderr: standard error of ``exponent`` from the means of N_BLOCKS consecutive blocks of
            intervals (the local rates are correlated, block means much less), 1/s; NaN with fewer
            than N_BLOCKS intervals.
        duration: accumulated time, s.
        local_rates: log(d_j / d0) / interval of each accumulated interval, 1/s.
        end: why the twin run ended: ``"terminated"``, ``"truncated"`` or ``"max_time"``.
        seed: the reset seed of the episode.
    """

    exponent: float
    stderr: float
    duration: float
    local_rates: FloatArray
    end: str
    seed: int

    @property
    def positive(self) -> bool:
        """Whether the exponent exceeds 0 by more than 1.96 standard errors."""
        return bool(self.exponent - 1.959963984540054 * self.stderr > 0.0)


def _check_positive(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return float(value)


def default_metric(env: Any) -> StateMetric:
    """:class:`TorusMetric` of the episode's torus for an env whose ``unwrapped`` has a ``torus``
    (kkgym's FallingTorusEnv: the body's D, gamma, g), else :class:`EuclideanMetric`."""
    torus = getattr(env.unwrapped, "torus", None)
    if torus is not None:
        return TorusMetric.for_body(torus.D, torus.gamma, torus.g)
    return EuclideanMetric()


def lyapunov_exponents(
    controller: Any,
    make_env: Callable[[], Any],
    seeds: Sequence[int],
    *,
    options: Mapping[str, Any] | None = None,
    perturbation: float = DEFAULT_PERTURBATION,
    renorm_interval: float = DEFAULT_RENORM_INTERVAL,
    transient: float = 5.0,
    max_time: float | None = None,
    metric: StateMetric | Callable[[Any], StateMetric] | None = None,
    direction_seed: int = 0,
    deterministic: bool = True,
    twin: Any = None,
) -> list[LyapunovResult]:
    """Finite-time largest Lyapunov exponents of ``controller`` in closed loop, one per seed.

    The episodes run side by side: 2 len(seeds) envs from ``make_env``, the originals stepped with
    ``controller`` on a batch (len(seeds), obs_dim), the twins with a deep copy of it (made before
    its first call) on theirs. Where the controller's state is a float array of the same shape for
    both (a dynamic controller's memory), renormalisation scales its separation by the same factor
    as the env's; any other state is left as it evolves.

    Args:
        controller: anything with ``predict(obs, state, episode_start, deterministic)``.
        make_env: a function returning a new environment (see the module docstring).
        seeds: reset seeds, one episode each (twins share the seed and ``options``).
        options: ``reset(options=...)`` for every episode.
        perturbation: separation d0 of the twins after each renormalisation, in the metric's
            units, > 0 (default 1e-4: see DEFAULT_PERTURBATION).
        renorm_interval: time between renormalisations, s, > 0; rounded to whole steps (>= 1).
        transient: intervals ending before this time since reset are not accumulated, s >= 0 (the
            separation aligns with the most unstable direction meanwhile; 5 s is the release
            transient the regime classifier drops too).
        max_time: stop accumulating at this time since reset, s (None: at the episode's end).
        metric: a :class:`StateMetric`, or a function env -> metric (default
            :func:`default_metric`, applied to each original env after its reset).
        direction_seed: seed of the random initial directions (one generator for all episodes).
        deterministic: passed to ``predict``.
        twin: the controller of the twins (default: ``copy.deepcopy(controller)`` before its first
            call). It must act as ``controller`` would: a seeded controller must draw alike.

    Returns:
        One :class:`LyapunovResult` per seed, in order.
    """
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("seeds must hold at least one seed")
    d0 = _check_positive("perturbation", perturbation)
    tau = _check_positive("renorm_interval", renorm_interval)
    if isinstance(transient, bool) or not isinstance(transient, (int, float, np.integer,
                                                                 np.floating)) \
            or not math.isfinite(transient) or transient < 0.0:
        raise ValueError(f"transient must be finite and >= 0, got {transient!r}")
    t_stop = math.inf if max_time is None else _check_positive("max_time", max_time)
    n = len(seeds)
    envs_a = [make_env() for _ in range(n)]
    envs_b = [make_env() for _ in range(n)]
    if twin is None:
        try:
            twin = copy.deepcopy(controller)
        except Exception as err:
            raise ValueError(
                f"controller {controller!r} cannot be deep-copied for the twin runs ({err}); pass "
                f"twin=, a second controller that acts as it does") from None
    opts = None if options is None else dict(options)
    obs_a = np.stack([np.asarray(e.reset(seed=s, options=opts)[0]) for e, s in zip(envs_a, seeds,
                                                                                   strict=True)])
    obs_b = np.stack([np.asarray(e.reset(seed=s, options=opts)[0]) for e, s in zip(envs_b, seeds,
                                                                                   strict=True)])
    dt = float(envs_a[0].unwrapped.dt)
    every = max(1, round(tau / dt))
    metrics = [_resolve_metric(metric, e) for e in envs_a]
    rng = np.random.default_rng(direction_seed)
    active = np.ones(n, dtype=bool)
    end = ["max_time"] * n
    rates: list[list[float]] = [[] for _ in range(n)]
    state_a: Any = None
    state_b: Any = None
    start = np.ones(n, dtype=bool)
    step = 0
    while active.any():
        act_a, state_a = controller.predict(obs_a, state=state_a, episode_start=start,
                                            deterministic=deterministic)
        act_b, state_b = twin.predict(obs_b, state=state_b, episode_start=start,
                                      deterministic=deterministic)
        start = np.zeros(n, dtype=bool)
        act_a, act_b = np.asarray(act_a), np.asarray(act_b)
        step += 1
        t = step * dt
        for i in np.flatnonzero(active):
            oa, _, ta, tra, _ = envs_a[i].step(act_a[i])
            ob, _, tb, trb, _ = envs_b[i].step(act_b[i])
            obs_a[i], obs_b[i] = oa, ob
            if ta or tb or tra or trb:
                active[i] = False
                end[i] = "terminated" if (ta or tb) else "truncated"
        if t > t_stop + 1e-9 * dt:
            active[:] = False
        if step == 1:  # displace the twins, now that the envs are stepping
            for i in np.flatnonzero(active):
                sa = envs_a[i].unwrapped.state
                obs_b[i] = envs_b[i].unwrapped.set_state(metrics[i].displaced(sa, d0, rng))
            continue
        if (step - 1) % every != 0:
            continue
        factors = np.ones(n)
        for i in np.flatnonzero(active):
            sa, sb = envs_a[i].unwrapped.state, envs_b[i].unwrapped.state
            d = metrics[i].distance(sa, sb)
            if d > 0.0:
                if t >= transient + 0.5 * dt:
                    rates[i].append(math.log(d / d0) / (every * dt))
                factors[i] = d0 / d
                obs_b[i] = envs_b[i].unwrapped.set_state(metrics[i].rescaled(sa, sb, d0 / d))
            else:  # the twins coincide to the last bit: count no growth, displace anew
                if t >= transient + 0.5 * dt:
                    rates[i].append(math.log(1e-12) / (every * dt))
                factors[i] = 0.0
                obs_b[i] = envs_b[i].unwrapped.set_state(metrics[i].displaced(sa, d0, rng))
        state_b = _rescale_state(state_a, state_b, factors, active)
    return [_result(r, every * dt, e, s) for r, e, s in zip(rates, end, seeds, strict=True)]


def lyapunov_exponent(controller: Any, make_env: Callable[[], Any], seed: int = 0,
                      **kwargs: Any) -> LyapunovResult:
    """:func:`lyapunov_exponents` of one episode (same keyword arguments)."""
    return lyapunov_exponents(controller, make_env, [seed], **kwargs)[0]


def _resolve_metric(metric: StateMetric | Callable[[Any], StateMetric] | None,
                    env: Any) -> StateMetric:
    if metric is None:
        return default_metric(env)
    if hasattr(metric, "distance"):
        return metric  # type: ignore[return-value]
    return metric(env)  # type: ignore[operator]


def _rescale_state(state_a: Any, state_b: Any, factors: FloatArray, rows: NDArray[np.bool_]) -> Any:
    """The twins' controller state with each renormalised row's separation scaled like the env's."""
    if not (isinstance(state_a, np.ndarray) and isinstance(state_b, np.ndarray)) \
            or state_a.shape != state_b.shape or state_a.dtype.kind != "f" \
            or state_a.ndim < 1 or state_a.shape[0] != factors.shape[0]:
        return state_b
    out = np.array(state_b, copy=True)
    f = factors.reshape((-1,) + (1,) * (state_a.ndim - 1))
    scaled = state_a + f * (state_b - state_a)
    out[rows] = scaled[rows]
    return out


def _result(rates: list[float], interval: float, end: str, seed: int) -> LyapunovResult:
    r = np.asarray(rates, dtype=np.float64)
    if r.size == 0:
        return LyapunovResult(math.nan, math.nan, 0.0, r, end, seed)
    lam = float(r.mean())
    if r.size >= N_BLOCKS:
        blocks = [b.mean() for b in np.array_split(r, N_BLOCKS)]
        se = float(np.std(blocks, ddof=1) / math.sqrt(N_BLOCKS))
    else:
        se = math.nan
    return LyapunovResult(lam, se, float(r.size * interval), r, end, seed)


def median_interval(values: ArrayLike, confidence: float = 0.95) -> tuple[float, float, float]:
    """The median of ``values`` and its distribution-free confidence interval: the order statistics
    ``[x_(k), x_(n+1-k)]`` with the largest k such that P(Binomial(n, 1/2) <= k - 1) <=
    (1 - confidence) / 2, which cover the median with chance 1 - 2 P(B <= k - 1) >= confidence
    whatever the distribution (Conover, Practical Nonparametric Statistics, 3rd ed., section 3.2).
    The binomial tail is summed in exact integers. NaN values are dropped.

    Returns:
        (median, low, high); NaN for no values. When n is too small for the confidence asked
        (n <= 5 at 95 %: even the whole range covers the median with chance only 1 - 2^(1-n)), no
        order statistics give it, and the interval is (-inf, inf).
    """
    if not (isinstance(confidence, float) and 0.0 < confidence < 1.0):
        raise ValueError(f"confidence must be a float in (0, 1), got {confidence!r}")
    v = np.sort(np.asarray(values, dtype=np.float64).ravel())
    v = v[np.isfinite(v)]
    n = v.size
    if n == 0:
        return (math.nan, math.nan, math.nan)
    k = _median_rank(n, confidence)
    if k == 0:
        return (float(np.median(v)), -math.inf, math.inf)
    return (float(np.median(v)), float(v[k - 1]), float(v[n - k]))


def _median_rank(n: int, confidence: float) -> int:
    """The largest k <= (n + 1) // 2 with P(Binomial(n, 1/2) <= k - 1) <= (1 - confidence) / 2,
    in exact arithmetic (0: none)."""
    tail = Fraction(1.0 - confidence) / 2 * 2**n  # the allowed tail, in counts of the 2^n outcomes
    below, c, k = 0, 1, 0  # below = sum_{j < k} C(n, j); c = C(n, k)
    while k < (n + 1) // 2 and below + c <= tail:
        below += c
        c = c * (n - k) // (k + 1)
        k += 1
    return k


__all__ = [
    "DEFAULT_PERTURBATION",
    "DEFAULT_RENORM_INTERVAL",
    "EuclideanMetric",
    "LyapunovResult",
    "StateMetric",
    "TorusMetric",
    "default_metric",
    "lyapunov_exponent",
    "lyapunov_exponents",
    "median_interval",
]
