"""Labelled synthetic trajectories for testing and benchmarking the regime classifier.

Every path is built from a known construction, so its label is known by design (the labelling
convention is in ``docs/regimes.md``). Velocities are the exact time derivatives of the positions
(analytic, or from the same ODE), except the noisy straight falls, whose velocity is
``np.gradient`` of the position. Times are s, lengths m, all in the world frame with z up.

Typical scales follow a small body (D = 3-10 cm) falling at 0.1-0.2 m/s: records of 10-60 s
sampled every 25-50 ms, lateral amplitudes of 0.5-20 D, tilts of a few to 30 degrees.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import odeint
from scipy.ndimage import gaussian_filter1d

from kkgym.regimes.classifier import Regime, Trajectory

FloatArray = NDArray[np.float64]
Lateral = tuple[FloatArray, FloatArray]  # (T, 2) horizontal position m, (T, 2) velocity m/s

#: Mean lateral oscillation period of the Lorenz x(t) signal at rho = 28, in Lorenz time units; used
#: to map Lorenz time onto a chosen physical period.
LORENZ_PERIOD = 0.7
#: Rejection-sampling cap: draws that cannot fit their constraints fail loudly instead of looping.
_MAX_DRAWS = 1000


# ----- small building blocks ---------------------------------------------------------------------


class _Base:
    """Common draws of one path: diameter, sampling, duration, descent speed."""

    def __init__(
        self,
        rng: np.random.Generator,
        duration: tuple[float, float] = (10.0, 60.0),
        n_samples: int | None = None,
    ) -> None:
        self.D = float(rng.uniform(0.03, 0.1))  # m
        self.dt = float(rng.uniform(0.025, 0.05))  # s
        if n_samples is None:
            self.T = float(rng.uniform(*duration))  # s
            n = int(self.T / self.dt) + 1
        else:
            n = n_samples
            self.T = (n - 1) * self.dt
        self.t: FloatArray = np.arange(n, dtype=np.float64) * self.dt
        self.U = float(rng.uniform(0.1, 0.2))  # descent speed, m/s


def _rot2(angle: float) -> FloatArray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def _qmul(a: FloatArray, b: FloatArray) -> FloatArray:
    """Hamilton product of (..., 4) quaternions (w, x, y, z)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def _quat_tilted(theta: FloatArray, azimuth: FloatArray, spin: FloatArray, upside_down: bool) -> FloatArray:
    """(T, 4) body->world quaternions: spin psi about the body axis, then a tilt theta (rad)
    of the axis towards the horizontal direction ``azimuth`` (rad); optionally turned over (the
    torus is symmetric, so e3 pointing down is the same physical state)."""
    half = 0.5 * theta
    q_tilt = np.stack(
        [np.cos(half), -np.sin(azimuth) * np.sin(half), np.cos(azimuth) * np.sin(half), 0 * half],
        axis=-1,
    )
    q_spin = np.stack([np.cos(0.5 * spin), 0 * spin, 0 * spin, np.sin(0.5 * spin)], axis=-1)
    q = _qmul(q_tilt, q_spin)
    if upside_down:
        q = _qmul(q, np.array([0.0, 1.0, 0.0, 0.0]))
    return q


def _orientation_following(
    rng: np.random.Generator, t: FloatArray, u: FloatArray, theta_max_deg: float
) -> FloatArray:
    """Quaternions whose axis tilts towards the lateral velocity u (T, 2), by up to theta_max,
    with a random steady spin about the axis: a gliding body leans into its motion."""
    speed = np.linalg.norm(u, axis=1)
    scale = speed.max() if speed.max() > 0.0 else 1.0
    theta = np.radians(theta_max_deg) * speed / scale
    azimuth = np.arctan2(u[:, 1], u[:, 0])
    spin = rng.uniform(-2.0, 2.0) * t + rng.uniform(0.0, 2.0 * math.pi)
    return _quat_tilted(theta, azimuth, spin, upside_down=bool(rng.random() < 0.5))


def _descent(
    rng: np.random.Generator, b: _Base, modulation_omega: float | None = None
) -> tuple[FloatArray, FloatArray]:
    """Vertical position and velocity (T,): steady descent at U, optionally modulated at
    ``modulation_omega`` rad/s (a zigzagging body falls fastest mid-swing, twice per period)."""
    t = b.t
    z0 = float(rng.uniform(2.0, 10.0))
    if modulation_omega is None:
        return z0 - b.U * t, np.full_like(t, -b.U)
    m = float(rng.uniform(0.0, 0.3))
    ph = float(rng.uniform(0.0, 2.0 * math.pi))
    w = modulation_omega
    z = z0 - b.U * (t - m * (np.cos(w * t + ph) - math.cos(ph)) / w)
    vz = -b.U * (1.0 + m * np.sin(w * t + ph))
    return z, vz


def _drift(rng: np.random.Generator, b: _Base, max_ratio: float) -> FloatArray:
    """A steady horizontal drift velocity (2,) m/s of up to max_ratio * U, random heading."""
    speed = float(rng.uniform(0.0, max_ratio)) * b.U
    heading = float(rng.uniform(0.0, 2.0 * math.pi))
    return speed * np.array([math.cos(heading), math.sin(heading)])


def _pick_period(
    rng: np.random.Generator,
    b: _Base,
    amplitude: float,
    cycles: tuple[float, float],
    speed_ratio: tuple[float, float] = (0.05, 4.0),
) -> float | None:
    """A period P (s) with T/P in ``cycles`` and lateral speed 2 pi A / P within ``speed_ratio``
    times U and P >= 20 dt (harmonics stay well below Nyquist); None if no such period exists."""
    lo = max(b.T / cycles[1], 2.0 * math.pi * amplitude / (speed_ratio[1] * b.U), 20.0 * b.dt)
    hi = min(b.T / cycles[0], 2.0 * math.pi * amplitude / (speed_ratio[0] * b.U))
    if lo >= hi:
        return None
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def _draw_oscillation(
    rng: np.random.Generator,
    cycles: tuple[float, float],
    n_samples: int | None,
    amplitude: tuple[float, float],
) -> tuple[_Base, float, float]:
    """Common draws, an amplitude A (m, log-uniform in ``amplitude`` times D) and a period P (s)
    that fit together (see :func:`_pick_period`), redrawn until they do."""
    for _ in range(_MAX_DRAWS):
        b = _Base(rng, n_samples=n_samples)
        A = b.D * math.exp(rng.uniform(math.log(amplitude[0]), math.log(amplitude[1])))
        P = _pick_period(rng, b, A, cycles)
        if P is not None:
            return b, A, P
    raise RuntimeError(f"no period fits cycles={cycles}, amplitude={amplitude} D")


def _ramp(rng: np.random.Generator, t: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Amplitude envelope a(t) = 1 - exp(-t / tau) and its derivative, tau in [0.3, 3] s half of
    the time (an oscillation growing after release), else a(t) = 1."""
    if rng.random() < 0.5:
        return np.ones_like(t), np.zeros_like(t)
    tau = float(rng.uniform(0.3, 3.0))
    e = np.exp(-t / tau)
    return 1.0 - e, e / tau


def _assemble(
    b: _Base,
    lateral: Lateral,
    vertical: tuple[FloatArray, FloatArray],
    quat: FloatArray,
    rng: np.random.Generator,
) -> Trajectory:
    """Stack lateral and vertical parts, add a random horizontal offset, build the Trajectory."""
    h, dh = lateral
    z, vz = vertical
    offset = rng.uniform(-1.0, 1.0, 2)
    position = np.column_stack([h + offset, z])
    velocity = np.column_stack([dh, vz])
    return Trajectory(t=b.t, position=position, velocity=velocity, quat=quat, D=b.D)


# ----- VERTICAL ----------------------------------------------------------------------------------


def _vertical(rng: np.random.Generator, kind: int, n_samples: int | None = None) -> Trajectory:
    """0: straight vertical; 1: oblique steady glide; 2: straight with smooth noise << D."""
    b = _Base(rng, n_samples=n_samples)
    t = b.t
    drift = np.zeros(2) if kind == 0 else _drift(rng, b, 1.0)
    h = np.outer(t, drift)
    dh = np.tile(drift, (t.size, 1))
    if kind == 2:
        # Band-limited noise (correlation time tau_c): wake-induced jitter, not sensor noise.
        amp = float(rng.uniform(0.005, 0.05)) * b.D
        tau_c = float(rng.uniform(0.2, 2.0))
        noise = gaussian_filter1d(rng.standard_normal((t.size, 2)), tau_c / b.dt, axis=0)
        noise *= amp / max(float(noise.std()), 1e-300)
        h = h + noise
        dh = np.gradient(h, t, axis=0)
    tilt = np.radians(rng.uniform(0.0, 10.0)) + np.radians(1.0) * np.sin(rng.uniform(0.5, 3.0) * t)
    azimuth = np.full_like(t, rng.uniform(0.0, 2.0 * math.pi))
    spin = rng.uniform(-1.0, 1.0) * t
    quat = _quat_tilted(tilt, azimuth, spin, upside_down=bool(rng.random() < 0.5))
    return _assemble(b, (h, dh), _descent(rng, b), quat, rng)


# ----- ZIGZAG ------------------------------------------------------------------------------------


def _zigzag(
    rng: np.random.Generator,
    kind: int,
    cycles: tuple[float, float] = (3.0, 60.0),
    n_samples: int | None = None,
    amplitude: tuple[float, float] = (0.5, 20.0),
) -> Trajectory:
    """0: planar sinusoid with drift; 1: flutter with a third harmonic, a slight out-of-plane
    component (minor/major <= 0.15), a growing amplitude and a modulated descent;
    2: planar quasi-periodic (two incommensurate frequencies)."""
    b, A, P = _draw_oscillation(rng, cycles, n_samples, amplitude)
    t = b.t
    w = 2.0 * math.pi / P
    ph = float(rng.uniform(0.0, 2.0 * math.pi))
    if kind == 0:
        s = A * np.sin(w * t + ph)
        ds = A * w * np.cos(w * t + ph)
        p_perp = np.zeros_like(t)
        dp_perp = np.zeros_like(t)
    elif kind == 1:
        a3 = float(rng.uniform(0.0, 0.3))
        env, denv = _ramp(rng, t)
        base = np.sin(w * t + ph) + a3 * np.sin(3.0 * (w * t + ph))
        dbase = w * (np.cos(w * t + ph) + 3.0 * a3 * np.cos(3.0 * (w * t + ph)))
        s = A * env * base
        ds = A * (denv * base + env * dbase)
        e = float(rng.uniform(0.0, 0.15))
        p_perp = e * A * env * np.cos(w * t + ph)
        dp_perp = e * A * (denv * np.cos(w * t + ph) - env * w * np.sin(w * t + ph))
    else:
        ratio = float(rng.uniform(1.2, 3.3))
        a2 = float(rng.uniform(0.2, 1.0))
        ph2 = float(rng.uniform(0.0, 2.0 * math.pi))
        norm = 1.0 / math.sqrt(1.0 + a2**2)  # keep the total amplitude at A
        s = A * norm * (np.sin(w * t + ph) + a2 * np.sin(ratio * w * t + ph2))
        ds = A * norm * w * (np.cos(w * t + ph) + a2 * ratio * np.cos(ratio * w * t + ph2))
        p_perp = np.zeros_like(t)
        dp_perp = np.zeros_like(t)
    R = _rot2(float(rng.uniform(0.0, 2.0 * math.pi)))
    drift = _drift(rng, b, 0.5)
    h = np.column_stack([s, p_perp]) @ R.T + np.outer(t, drift)
    dh = np.column_stack([ds, dp_perp]) @ R.T + drift
    quat = _orientation_following(rng, t, dh - drift, float(rng.uniform(5.0, 30.0)))
    vertical = _descent(rng, b, modulation_omega=2.0 * w if kind == 1 else None)
    return _assemble(b, (h, dh), vertical, quat, rng)


# ----- HELICAL -----------------------------------------------------------------------------------


def _helical(
    rng: np.random.Generator,
    kind: int,
    cycles: tuple[float, float] = (3.0, 60.0),
    n_samples: int | None = None,
    amplitude: tuple[float, float] = (0.5, 20.0),
) -> Trajectory:
    """0: circle / elliptic helix (minor/major 0.6-1) with drift; 1: spiral (radius changing
    linearly by up to +-80 %, or growing from release); 2: epicycle, a quasi-periodic rotation
    (a second, smaller circle at an incommensurate frequency, either sense, whose velocity
    amplitude is 10-35 % of the main one). Both senses of rotation."""
    b, A, P = _draw_oscillation(rng, cycles, n_samples, amplitude)
    t = b.t
    sense = 1.0 if rng.random() < 0.5 else -1.0
    w = sense * 2.0 * math.pi / P
    ph = float(rng.uniform(0.0, 2.0 * math.pi))
    ell = float(rng.uniform(0.6, 1.0)) if kind == 0 else 1.0
    c, s_ = np.cos(w * t + ph), np.sin(w * t + ph)
    if kind == 0:
        h = A * np.column_stack([c, ell * s_])
        dh = A * w * np.column_stack([-s_, ell * c])
    elif kind == 1:
        if rng.random() < 0.5:
            g = float(rng.uniform(-0.8, 0.8))
            r = A * (1.0 + g * (t / b.T - 0.5))
            dr = np.full_like(t, A * g / b.T)
        else:
            env, denv = _ramp(rng, t)
            r, dr = A * env, A * denv
        h = r[:, None] * np.column_stack([c, s_])
        dh = dr[:, None] * np.column_stack([c, s_]) + r[:, None] * w * np.column_stack([-s_, c])
    else:
        ratio = float(rng.uniform(0.2, 0.8) if rng.random() < 0.5 else rng.uniform(1.3, 3.5))
        w2 = (1.0 if rng.random() < 0.5 else -1.0) * ratio * abs(w)
        vel_ratio = float(rng.uniform(0.1, 0.35))
        A2 = vel_ratio * A * abs(w) / abs(w2)
        ph2 = float(rng.uniform(0.0, 2.0 * math.pi))
        c2, s2 = np.cos(w2 * t + ph2), np.sin(w2 * t + ph2)
        h = A * np.column_stack([c, s_]) + A2 * np.column_stack([c2, s2])
        dh = A * w * np.column_stack([-s_, c]) + A2 * w2 * np.column_stack([-s2, c2])
    R = _rot2(float(rng.uniform(0.0, 2.0 * math.pi)))
    drift = _drift(rng, b, 0.5)
    h = h @ R.T + np.outer(t, drift)
    dh = dh @ R.T + drift
    quat = _orientation_following(rng, t, dh - drift, float(rng.uniform(5.0, 30.0)))
    return _assemble(b, (h, dh), _descent(rng, b), quat, rng)


# ----- CHAOTIC -----------------------------------------------------------------------------------


def _lorenz_rhs(rho: float) -> Callable[[FloatArray, float], FloatArray]:
    def rhs(y: FloatArray, _s: float) -> FloatArray:
        x1, x2, x3 = y[0], y[1], y[2]
        return np.array([10.0 * (x2 - x1), x1 * (rho - x3) - x2, x1 * x2 - (8.0 / 3.0) * x3])

    return rhs


def _lorenz(rng: np.random.Generator, s_eval: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Lorenz (sigma = 10, beta = 8/3, rho in [28, 35]) on the attractor at Lorenz times
    ``s_eval`` (N,): states (N, 3) and their time derivatives (N, 3)."""
    rho = float(rng.uniform(28.0, 35.0))
    rhs = _lorenz_rhs(rho)
    y0 = np.array([1.0, 1.0, 20.0]) + rng.normal(0.0, 5.0, 3)
    spin_up = 40.0  # Lorenz time units to land on the attractor
    # LSODA (odeint) is several times faster here than solve_ivp's pure-Python steppers.
    y = odeint(rhs, y0, np.concatenate([[0.0], spin_up + s_eval]), rtol=1e-8, atol=1e-8, mxstep=100_000)[1:]
    x1, x2, x3 = y.T
    dy = np.column_stack([10.0 * (x2 - x1), x1 * (rho - x3) - x2, x1 * x2 - (8.0 / 3.0) * x3])
    return y, dy


def _chaotic(rng: np.random.Generator, kind: int, n_samples: int | None = None) -> Trajectory:
    """0: Lorenz (x, y) as horizontal position; 1: Lorenz (x, z) or (y, z) as horizontal position;
    2: Lorenz (x, y) as horizontal velocity (position its integral). Mean lateral period P in
    [0.5, 3] s, at least 20 periods in the record, lateral size 1-5 D, lateral speed <= 4 U."""
    for _ in range(_MAX_DRAWS):
        b = _Base(rng, duration=(30.0, 60.0), n_samples=n_samples)
        P = float(rng.uniform(0.5, 3.0))
        if n_samples is None and b.T / P < 20.0:
            continue
        size = b.D * float(rng.uniform(1.0, 5.0))  # lateral std, m
        tau = P / LORENZ_PERIOD  # physical seconds per Lorenz time unit
        if kind < 2 and 2.0 * math.pi * size / P > 4.0 * b.U:
            continue
        break
    else:
        raise RuntimeError("no chaotic path fits the duration and speed limits")
    t = b.t
    y, dy = _lorenz(rng, t / tau)
    if kind == 0:
        cols = [0, 1]
    elif kind == 1:
        cols = [0, 2] if rng.random() < 0.5 else [1, 2]
    else:
        cols = [0, 1]
    if kind < 2:
        sig = y[:, cols]
        mean = sig.mean(axis=0)
        scale = size / float(np.sqrt(((sig - mean) ** 2).sum(axis=1).mean()))
        h = scale * (sig - mean)
        dh = scale * dy[:, cols] / tau
    else:
        # Velocity proportional to the Lorenz (x, y): rms lateral speed 0.3-2 U. The position is
        # its exact integral, obtained by integrating it alongside the Lorenz state.
        vel_rms = float(rng.uniform(0.3, 2.0)) * b.U
        sig = y[:, cols]
        scale = vel_rms / float(np.sqrt((sig**2).sum(axis=1).mean()))
        dh = scale * sig
        h = np.zeros_like(dh)
        # trapezoid on the sampled velocity, refined by the exact derivative (Hermite, O(dt^4))
        dv = scale * dy[:, cols] / tau
        inc = 0.5 * b.dt * (dh[1:] + dh[:-1]) + b.dt**2 / 12.0 * (dv[:-1] - dv[1:])
        h[1:] = np.cumsum(inc, axis=0)
    R = _rot2(float(rng.uniform(0.0, 2.0 * math.pi)))
    drift = _drift(rng, b, 0.3)
    u = dh @ R.T
    h = h @ R.T + np.outer(t, drift)
    dh = u + drift
    quat = _orientation_following(rng, t, u, float(rng.uniform(5.0, 30.0)))
    return _assemble(b, (h, dh), _descent(rng, b), quat, rng)


# ----- TUMBLING ----------------------------------------------------------------------------------


def _tumbling(rng: np.random.Generator, kind: int, n_samples: int | None = None) -> Trajectory:
    """The body rotates end over end about a horizontal axis at 0.25-2 rev/s while gliding
    sideways (perpendicular to that axis, 0.3-1.5 U) with a lateral surge twice per revolution.
    0: steady rate about a fixed axis; 1: non-uniform rate, slowly precessing axis, curved glide."""
    b = _Base(rng, n_samples=n_samples)
    t = b.t
    f = float(rng.uniform(0.25, 2.0))  # rev/s
    Om = 2.0 * math.pi * f * (1.0 if rng.random() < 0.5 else -1.0)
    beta0 = float(rng.uniform(0.0, 2.0 * math.pi))  # heading of the glide
    glide = float(rng.uniform(0.3, 1.5)) * b.U
    surge = float(rng.uniform(0.0, 0.3))
    if kind == 0:
        alpha = Om * t + rng.uniform(0.0, 2.0 * math.pi)
        beta = np.full_like(t, beta0)
        dbeta = np.zeros_like(t)
    else:
        a = float(rng.uniform(0.1, 0.4))  # < 1/2: the rotation never reverses
        alpha = Om * t + a * np.sin(2.0 * Om * t) + rng.uniform(0.0, 2.0 * math.pi)
        k = float(rng.uniform(-0.05, 0.05))  # rad/s
        beta = beta0 + k * t
        dbeta = np.full_like(t, k)
    speed = glide * (1.0 + surge * np.cos(2.0 * Om * t))
    heading = np.column_stack([np.cos(beta), np.sin(beta)])
    dh = speed[:, None] * heading
    if kind == 0:
        # exact integral of the surging glide along a fixed heading
        dist = glide * (t + surge * np.sin(2.0 * Om * t) / (2.0 * Om))
        h = dist[:, None] * heading
    else:
        # exact derivative is kept; the position is a fourth-order Hermite integral of it
        acc = glide * (-2.0 * Om * surge * np.sin(2.0 * Om * t))[:, None] * heading + (speed * dbeta)[
            :, None
        ] * np.column_stack([-np.sin(beta), np.cos(beta)])
        inc = 0.5 * b.dt * (dh[1:] + dh[:-1]) + b.dt**2 / 12.0 * (acc[:-1] - acc[1:])
        h = np.vstack([np.zeros(2), np.cumsum(inc, axis=0)])
    # Rotation by alpha about the horizontal axis perpendicular to the glide, after a spin.
    ax = np.column_stack([-np.sin(beta), np.cos(beta), np.zeros_like(t)])
    q_tumble = np.column_stack([np.cos(0.5 * alpha), np.sin(0.5 * alpha)[:, None] * ax])
    spin = rng.uniform(-1.0, 1.0) * t
    q_spin = np.stack([np.cos(0.5 * spin), 0 * spin, 0 * spin, np.sin(0.5 * spin)], axis=-1)
    quat = _qmul(q_tumble, q_spin)
    return _assemble(b, (h, dh), _descent(rng, b), quat, rng)


# ----- UNDETERMINED ------------------------------------------------------------------------------


def _curved_glide(rng: np.random.Generator) -> Trajectory:
    """A glide at 0.5-1.5 U whose heading turns steadily by 20-60 deg over the record and whose
    speed changes by up to +-40 %, with wiggles of at most 0.08 D: not a straight fall, and no
    oscillation either (what a fall from rest often looks like while it settles)."""
    b = _Base(rng)
    t = b.t
    s_ = t / b.T
    turn = np.radians(rng.uniform(20.0, 60.0)) * (1.0 if rng.random() < 0.5 else -1.0)
    beta = rng.uniform(0.0, 2.0 * math.pi) + turn * s_
    dbeta = np.full_like(t, turn / b.T)
    v0 = float(rng.uniform(0.5, 1.5)) * b.U
    kappa = float(rng.uniform(-0.4, 0.4))
    speed = v0 * (1.0 + kappa * s_)
    dspeed = np.full_like(t, v0 * kappa / b.T)
    e = np.column_stack([np.cos(beta), np.sin(beta)])
    n_ = np.column_stack([-np.sin(beta), np.cos(beta)])
    dh = speed[:, None] * e
    acc = dspeed[:, None] * e + (speed * dbeta)[:, None] * n_
    inc = 0.5 * b.dt * (dh[1:] + dh[:-1]) + b.dt**2 / 12.0 * (acc[:-1] - acc[1:])
    h = np.vstack([np.zeros(2), np.cumsum(inc, axis=0)])
    wig = float(rng.uniform(0.0, 0.08)) * b.D
    w = 2.0 * math.pi / float(rng.uniform(1.0, 5.0))
    h = h + wig * np.sin(w * t)[:, None] * n_[0]
    dh = dh + wig * w * np.cos(w * t)[:, None] * n_[0]
    quat = _orientation_following(rng, t, dh, float(rng.uniform(5.0, 30.0)))
    return _assemble(b, (h, dh), _descent(rng, b), quat, rng)


def _undetermined(rng: np.random.Generator, kind: int) -> Trajectory:
    """0: any regime cut to 10-63 samples; 1: a sinusoidal zigzag or a circular helix with only
    0.5-1.2 oscillations in the record; 2: a body that hardly moves (all positions within 0.5 D);
    3: a curved glide."""
    if kind == 0:
        n = int(rng.integers(10, 64))
        maker = int(rng.integers(0, 5))
        sub = int(rng.integers(0, 3))
        if maker == 0:
            return _vertical(rng, sub, n_samples=n)
        if maker == 1:
            return _zigzag(rng, sub, cycles=(0.05, 60.0), n_samples=n)
        if maker == 2:
            return _helical(rng, sub, cycles=(0.05, 60.0), n_samples=n)
        if maker == 3:
            return _chaotic(rng, sub, n_samples=n)
        return _tumbling(rng, sub % 2, n_samples=n)
    if kind == 1:
        # amplitude >= 2 D, so that even after the drift fit the path is clearly not VERTICAL
        oscillation = _zigzag if rng.random() < 0.5 else _helical
        return oscillation(rng, 0, cycles=(0.5, 1.2), amplitude=(2.0, 20.0))
    if kind == 3:
        return _curved_glide(rng)
    b = _Base(rng)
    t = b.t
    creep = float(rng.uniform(0.0, 0.5)) * b.D / b.T  # m/s: total travel < 0.5 D
    h = np.zeros((t.size, 2))
    z = 1.0 - creep * t
    quat = _quat_tilted(np.full_like(t, np.radians(rng.uniform(0.0, 20.0))), np.zeros_like(t), 0 * t, False)
    return _assemble(b, (h, np.zeros_like(h)), (z, np.full_like(t, -creep)), quat, rng)


# ----- public ------------------------------------------------------------------------------------

_SUBTYPES: dict[Regime, int] = {
    Regime.VERTICAL: 3,
    Regime.ZIGZAG: 3,
    Regime.HELICAL: 3,
    Regime.CHAOTIC: 3,
    Regime.TUMBLING: 2,
    Regime.UNDETERMINED: 4,
}


def make_one(regime: Regime, kind: int, rng: np.random.Generator) -> Trajectory:
    """One synthetic trajectory of ``regime``, construction ``kind`` (see each maker's
    docstring; kinds are 0..n-1 with n = 3, except TUMBLING with 2 and UNDETERMINED with 4)."""
    if not isinstance(regime, Regime):
        raise ValueError(f"regime must be a Regime, got {regime!r}")
    n = _SUBTYPES[regime]
    if isinstance(kind, bool) or not isinstance(kind, (int, np.integer)) or not 0 <= kind < n:
        raise ValueError(f"kind must be an integer in [0, {n - 1}] for {regime.name}, got {kind!r}")
    kind = int(kind)
    if regime is Regime.VERTICAL:
        return _vertical(rng, kind)
    if regime is Regime.ZIGZAG:
        return _zigzag(rng, kind)
    if regime is Regime.HELICAL:
        return _helical(rng, kind)
    if regime is Regime.CHAOTIC:
        return _chaotic(rng, kind)
    if regime is Regime.TUMBLING:
        return _tumbling(rng, kind)
    return _undetermined(rng, kind)


def make_labelled_set(n_per_class: int, seed: int) -> list[tuple[Trajectory, Regime]]:
    """A labelled set of ``n_per_class`` trajectories of each :class:`Regime`, constructions
    (kinds) cycled within each class so that they are balanced.

    Args:
        n_per_class: trajectories per regime, >= 1.
        seed: seed of the ``numpy.random.Generator`` that draws everything (same seed, same set).

    Returns:
        (trajectory, label) pairs, grouped by regime in declaration order.
    """
    if isinstance(n_per_class, bool) or not isinstance(n_per_class, (int, np.integer)):
        raise ValueError(f"n_per_class must be an integer >= 1, got {n_per_class!r}")
    if n_per_class < 1:
        raise ValueError(f"n_per_class must be an integer >= 1, got {n_per_class!r}")
    rng = np.random.default_rng(seed)
    out: list[tuple[Trajectory, Regime]] = []
    for regime in Regime:
        for k in range(int(n_per_class)):
            out.append((make_one(regime, k % _SUBTYPES[regime], rng), regime))
    return out


# ----- paths that earned a regime they do not have (issue 14) -------------------------------------
# Each is a fall sampled like a regime task's episode (60 s at 20 Hz, the default torus's D and
# descent speed); the first TRANSIENT_S seconds stand for the release transient that
# classify_sustained(..., transient=TRANSIENT_S) drops.

#: Sampling of the failure paths: a regime task's control step, s; record length, s; the dropped
#: release transient, s; the default torus's diameter, m, and settled descent speed, m/s.
FAILURE_DT = 0.05
FAILURE_DURATION = 60.0
FAILURE_TRANSIENT = 5.0
FAILURE_D = 0.05
FAILURE_DESCENT = 0.16


def _failure_path(h: FloatArray, dh: FloatArray, t: FloatArray,
                  rng: np.random.Generator) -> Trajectory:
    """A fall at FAILURE_DESCENT with horizontal position h and velocity dh (T, 2), the body
    leaning up to 10 degrees into its lateral motion."""
    z = 10.0 - FAILURE_DESCENT * t
    quat = _orientation_following(rng, t, dh, 10.0)
    return Trajectory(t=t, position=np.column_stack([h, z]),
                      velocity=np.column_stack([dh, np.full_like(t, -FAILURE_DESCENT)]),
                      quat=quat, D=FAILURE_D)


def _failure_time() -> FloatArray:
    return np.arange(0.0, FAILURE_DURATION + 0.5 * FAILURE_DT, FAILURE_DT)


def chirped_decaying_spiral(rng: np.random.Generator, decay_s: float | None = 15.0) -> Trajectory:
    """What the first chaotic PPO policy made: a counter-clockwise spiral whose turning frequency
    sweeps up from 0.3 to 2.5 Hz, faster and faster (f - 0.3 Hz grows as t^2: a spin-up), while
    its radius decays from 1 D (e-folding ``decay_s`` s; None: no decay). Over the whole record
    the sweep smears its one line into a broad band (0-1 test K ~ 1)."""
    t = _failure_time()
    f0, f1, T = 0.3, 2.5, float(t[-1])
    phase = 2.0 * math.pi * (f0 * t + (f1 - f0) * t**3 / (3.0 * T * T)) + rng.uniform(0, 2 * math.pi)
    dphase = 2.0 * math.pi * (f0 + (f1 - f0) * (t / T) ** 2)
    if decay_s is None:
        r, dr = np.full_like(t, FAILURE_D), np.zeros_like(t)
    else:
        r = FAILURE_D * np.exp(-t / decay_s)
        dr = -r / decay_s
    e = np.column_stack([np.cos(phase), np.sin(phase)])
    n = np.column_stack([-np.sin(phase), np.cos(phase)])
    return _failure_path(r[:, None] * e, dr[:, None] * e + (r * dphase)[:, None] * n, t, rng)


def _swing(t: FloatArray, amplitude: float, t0: float, period: float,
           one_sided: bool) -> tuple[FloatArray, FloatArray]:
    """A swing along x of ``amplitude`` m starting at t0 (s): one full sine period (out to
    +amplitude, back, out to -amplitude, back) or one half (out and back on one side), then
    nothing (the position is continuous, the velocity jumps at the ends)."""
    span = 0.5 * period if one_sided else period
    inside = (t > t0) & (t < t0 + span)
    w = 2.0 * math.pi / period
    x = np.where(inside, amplitude * np.sin(w * (t - t0)), 0.0)
    dx = np.where(inside, amplitude * w * np.cos(w * (t - t0)), 0.0)
    return x, dx


def single_swing(rng: np.random.Generator, one_sided: bool = False) -> Trajectory:
    """A single +-5 D swing (8 s, right after the transient) then a straight vertical fall; with
    ``one_sided`` one 5 D excursion to one side and back."""
    t = _failure_time()
    x, dx = _swing(t, 5.0 * FAILURE_D, FAILURE_TRANSIENT + 1.0, 8.0, one_sided)
    h = np.column_stack([x, np.zeros_like(x)])
    dh = np.column_stack([dx, np.zeros_like(dx)])
    return _failure_path(h, dh, t, rng)


def noisy_vertical_fall(rng: np.random.Generator, sigma: float = 0.1) -> Trajectory:
    """A straight vertical fall whose horizontal positions carry white noise of ``sigma`` D
    (a measured track), velocities by central differences."""
    t = _failure_time()
    h = sigma * FAILURE_D * rng.standard_normal((t.size, 2))
    dh = np.gradient(h, t, axis=0)
    return _failure_path(h, dh, t, rng)


def slanted_glide(rng: np.random.Generator) -> Trajectory:
    """A straight oblique glide: steady horizontal velocity of 0.5 times the descent speed."""
    t = _failure_time()
    heading = float(rng.uniform(0.0, 2.0 * math.pi))
    v = 0.5 * FAILURE_DESCENT * np.array([math.cos(heading), math.sin(heading)])
    return _failure_path(np.outer(t, v), np.tile(v, (t.size, 1)), t, rng)


def transient_then_vertical(rng: np.random.Generator) -> Trajectory:
    """A zigzag of 3 D at 0.3 Hz from release that dies out (e-folding 8 s, so it outlasts the
    5 s transient), then a straight vertical fall."""
    t = _failure_time()
    w = 2.0 * math.pi * 0.3
    env = 3.0 * FAILURE_D * np.exp(-t / 8.0)
    x = env * np.sin(w * t)
    dx = env * (w * np.cos(w * t) - np.sin(w * t) / 8.0)
    return _failure_path(np.column_stack([x, 0 * x]), np.column_stack([dx, 0 * dx]), t, rng)


def quasi_periodic(rng: np.random.Generator, planar: bool = True) -> Trajectory:
    """Two incommensurate frequencies, 0.25 Hz and 0.25 golden-ratio Hz (0.40 Hz), of 1 D and
    0.7 D: along one line (``planar``, a beating zigzag), or as two circles of opposite senses
    (loops). Regular, not chaotic: its spectrum is two lines."""
    t = _failure_time()
    golden = 0.5 * (1.0 + math.sqrt(5.0))
    w1, w2 = 2.0 * math.pi * 0.25, 2.0 * math.pi * 0.25 * golden
    a1, a2 = FAILURE_D, 0.7 * FAILURE_D
    p1, p2 = rng.uniform(0.0, 2.0 * math.pi, 2)
    if planar:
        x = a1 * np.sin(w1 * t + p1) + a2 * np.sin(w2 * t + p2)
        dx = a1 * w1 * np.cos(w1 * t + p1) + a2 * w2 * np.cos(w2 * t + p2)
        heading = float(rng.uniform(0.0, 2.0 * math.pi))
        e = np.array([math.cos(heading), math.sin(heading)])
        return _failure_path(np.outer(x, e), np.outer(dx, e), t, rng)
    h = a1 * np.column_stack([np.cos(w1 * t + p1), np.sin(w1 * t + p1)]) \
        + a2 * np.column_stack([np.cos(-w2 * t + p2), np.sin(-w2 * t + p2)])
    dh = a1 * w1 * np.column_stack([-np.sin(w1 * t + p1), np.cos(w1 * t + p1)]) \
        - a2 * w2 * np.column_stack([-np.sin(-w2 * t + p2), np.cos(-w2 * t + p2)])
    return _failure_path(h, dh, t, rng)


def sustained_chaos(rng: np.random.Generator) -> Trajectory:
    """A genuinely chaotic fall for comparison: the horizontal velocity is the Lorenz (x, y)
    (rho 28-35, on the attractor), mean lateral period 1-1.5 s, rms lateral speed 0.5 of the
    descent speed, the position its exact integral; sustained over the whole record."""
    t = _failure_time()
    tau = float(rng.uniform(1.0, 1.5)) / LORENZ_PERIOD  # s per Lorenz time unit
    y, dy = _lorenz(rng, t / tau)
    sig = y[:, :2]
    scale = 0.5 * FAILURE_DESCENT / float(np.sqrt((sig ** 2).sum(axis=1).mean()))
    dh = scale * sig
    dv = scale * dy[:, :2] / tau
    inc = 0.5 * FAILURE_DT * (dh[1:] + dh[:-1]) + FAILURE_DT ** 2 / 12.0 * (dv[:-1] - dv[1:])
    h = np.vstack([np.zeros(2), np.cumsum(inc, axis=0)])
    return _failure_path(h, dh, t, rng)


#: The paths of issue 14, by name: each earned (or could earn) a regime it does not have. None is
#: chaotic; :func:`sustained_chaos` is the chaotic path they must rank below.
FAILURE_PATHS: dict[str, Callable[[np.random.Generator], Trajectory]] = {
    "chirped decaying spiral": chirped_decaying_spiral,
    "single swing": single_swing,
    "one-sided swing": lambda rng: single_swing(rng, one_sided=True),
    "noise on a vertical fall": noisy_vertical_fall,
    "slanted straight glide": slanted_glide,
    "transient then vertical fall": transient_then_vertical,
    "quasi-periodic (planar)": quasi_periodic,
    "quasi-periodic (loops)": lambda rng: quasi_periodic(rng, planar=False),
}
