"""Closed-form results of the model (PHYSICS.md §4), usable as oracles and by users.

With no control, no disturbance and I1 = I2, the angular equations (2), (8), (9) are linear in
(Omega1, Omega2) once Omega3 is known, and Omega3 decays exponentially, so everything is explicit:

- eq. (13): Omega3(t) = Omega3(0) exp(-w3 t), w3 = c3 / I3;
- z = Omega1 + i Omega2 obeys dz/dt = -(c1/I1) z - i kappa Omega3(t) z, kappa = (I1 - I3)/I1, so
  z(t) = z(0) exp(-(c1/I1) t - i kappa Omega3(0) (1 - exp(-w3 t)) / w3). This contains (17), (18),
  (14) (c1 = 0) and the spinning-torus solution (15) with the true I3 (its integration constant is a
  phase). The paper's Riccati approximation (19)-(20) is not needed.
- eqs. (3)-(6): the homogeneous momentum equation dU/dt + A Omega x U = 0 keeps |U| = sigma, and
  U = sigma (-2a, -2b, 1 - a^2 - b^2) / (1 + a^2 + b^2) with (a, b) solving the Riccati pair (6).
- Omega = 0 and no drag: a straight fall with constant acceleration (gamma - 1) g / (gamma + 1/2 + B_U delta).

Functions take the coefficients (I1, I3, c1, c3, A) explicitly, so both inertia conventions and both
torque models are covered; :func:`coefficients` reads them from a params object.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from kkgym.physics.params import TorusParams

Array = NDArray[np.float64]


def coefficients(params: TorusParams) -> dict[str, float]:
    """I1, I3 (kg m^2), c1, c3 (N m s) and A (-) of a params object, by name."""
    return {"I1": params.I1, "I3": params.I3, "c1": params.c1, "c3": params.c3, "A": params.A}


def _phase_integral(t: Array, w3: float) -> Array:
    """int_0^t exp(-w3 s) ds = (1 - exp(-w3 t)) / w3, and t when w3 = 0 (expm1 keeps it exact)."""
    if w3 == 0.0:
        return t
    return -np.expm1(-w3 * t) / w3


def omega3(t: ArrayLike, omega3_0: float, I3: float, c3: float) -> Array:
    """Eq. (13): Omega3(t) = Omega3(0) exp(-(c3/I3) t), rad/s."""
    return omega3_0 * np.exp(-(c3 / I3) * np.asarray(t, dtype=np.float64))


def omega12(
    t: ArrayLike, omega_0: ArrayLike, I1: float, I3: float, c1: float, c3: float
) -> tuple[Array, Array]:
    """Exact (Omega1(t), Omega2(t)) in rad/s from the initial Omega(0) = (O1, O2, O3) (PHYSICS.md §4.2)."""
    o1, o2, o3 = (float(x) for x in np.asarray(omega_0, dtype=np.float64))
    tt = np.asarray(t, dtype=np.float64)
    kappa = (I1 - I3) / I1
    phase = kappa * o3 * _phase_integral(tt, c3 / I3)
    z = complex(o1, o2) * np.exp(-(c1 / I1) * tt - 1j * phase)
    return z.real, z.imag


def omega(t: ArrayLike, omega_0: ArrayLike, I1: float, I3: float, c1: float, c3: float) -> Array:
    """Exact Omega(t), shape (len(t), 3), rad/s."""
    o1, o2 = omega12(t, omega_0, I1, I3, c1, c3)
    o3 = omega3(t, float(np.asarray(omega_0)[2]), I3, c3)
    return np.stack([o1, o2, np.broadcast_to(o3, np.shape(o1))], axis=-1)


def transverse_momentum_sq(omega_12: Array, I1: float) -> Array:
    """K1^2 + K2^2 = I1^2 (Omega1^2 + Omega2^2), kg^2 m^4 / s^2: constant when c1 = 0 (eq. (14))."""
    o = np.asarray(omega_12, dtype=np.float64)
    return I1**2 * (o[..., 0] ** 2 + o[..., 1] ** 2)


def riccati_rhs(omega_abs: ArrayLike, ab: ArrayLike) -> Array:
    """Eq. (6), with omega_abs = A Omega (rad/s, the scaled angular velocity): d(a, b)/dt, 1/s."""
    p1, p2, p3 = (float(x) for x in np.asarray(omega_abs, dtype=np.float64))
    a, b = (float(x) for x in np.asarray(ab, dtype=np.float64))
    da = 0.5 * p2 * a * a - p1 * b * a - 0.5 * p2 * (b * b - 1.0) + p3 * b
    db = -0.5 * p1 * b * b + p2 * a * b + 0.5 * p1 * (a * a - 1.0) - p3 * a
    return np.array([da, db])


def velocity_from_riccati(ab: ArrayLike, sigma: float) -> Array:
    """Eq. (5): U = sigma (-2a, -2b, 1 - a^2 - b^2) / (1 + a^2 + b^2), shape (..., 3), m/s."""
    x = np.asarray(ab, dtype=np.float64)
    a, b = x[..., 0], x[..., 1]
    rho = a * a + b * b
    return sigma * np.stack([-2.0 * a, -2.0 * b, 1.0 - rho], axis=-1) / (1.0 + rho)[..., None]


def riccati_from_velocity(u: ArrayLike) -> tuple[Array, float]:
    """Inverse of (5): ((a, b), sigma) with sigma = +-|U| chosen so that the projection is regular."""
    v = np.asarray(u, dtype=np.float64)
    norm = float(np.linalg.norm(v))
    if not norm > 0.0:
        raise ValueError(f"u must be non-zero to define (a, b), got {u!r}")
    sigma = norm if v[2] >= 0.0 else -norm
    w = v / sigma
    rho = (1.0 - w[2]) / (1.0 + w[2])
    return np.array([-w[0] * (1.0 + rho) / 2.0, -w[1] * (1.0 + rho) / 2.0]), sigma


def integrate_riccati(
    omega_of_t: Callable[[float], ArrayLike], A: float, u0: ArrayLike, t_eval: ArrayLike,
    rtol: float = 1e-12, atol: float = 1e-14,
) -> Array:
    """U(t) of the homogeneous equation (3)-(4) through the Riccati pair (5)-(6), shape (len(t), 3).

    ``omega_of_t(t)`` gives Omega (rad/s) at time t; the pair is integrated with DOP853.
    """
    from scipy.integrate import solve_ivp

    ab0, sigma = riccati_from_velocity(u0)
    te = np.asarray(t_eval, dtype=np.float64)

    def f(t: float, ab: Array) -> Array:
        return riccati_rhs(A * np.asarray(omega_of_t(t), dtype=np.float64), ab)

    sol = solve_ivp(f, (float(te[0]), float(te[-1])), ab0, method="DOP853", t_eval=te,
                    rtol=rtol, atol=atol)
    if not sol.success:
        raise RuntimeError(f"Riccati integration failed: {sol.message}")
    return velocity_from_riccati(sol.y.T, sigma)


def straight_fall_acceleration(params: TorusParams) -> float:
    """|dU/dt| with Omega = 0 and no drag or Bryan force: |gamma - 1| g / (gamma + 1/2 + B_U delta), m/s^2.

    Directed along gravity for gamma > 1, against it for gamma < 1 (FIXED memory time).
    """
    return params.initial_acceleration


def flat_terminal_speed(params: TorusParams) -> float:
    """Speed of a flat, non-rotating fall at which drag balances the buoyancy-corrected weight, m/s.

    (gamma - 1) g = (1/2) rho_f C_ax A_ax / m_f v^2 (the added-mass factor drops out at steady state).
    """
    return params.terminal_speed_axial


def landing_time_straight(z0: float, tilt: float, params: TorusParams) -> float:
    """Contact time of a torus released at rest at height z0 (m) with constant tilt (rad), no drag,
    Omega = 0: the lowest point z - R sin(tilt) - r reaches 0 under constant acceleration, s."""
    gap = z0 - params.R * math.sin(tilt) - params.r
    if not gap > 0.0:
        raise ValueError(f"z0 must put the torus above the bottom, got z0={z0!r} (gap {gap!r} m)")
    if params.gamma < 1.0:
        raise ValueError(f"a rising torus (gamma={params.gamma!r} < 1) never lands")
    return math.sqrt(2.0 * gap / params.initial_acceleration)


# ----- the Kirchhoff model (docs/physics.md §10) ----------------------------------------------------


def kirchhoff_integrals(params: TorusParams, y: ArrayLike, t: float = 0.0,
                        g: float | None = None) -> tuple[float, Array, Array]:
    """Kirchhoff's integrals of a state y (13,) of the ideal model (no viscosity, drag or
    circulation): the energy 1/2 U.P + 1/2 Omega.L + (m - m_f) g z (J; g defaults to params.g, pass
    0 without gravity), the world-frame impulse R P (kg m/s) and the world-frame angular impulse
    R L + X x R P (kg m^2/s, about the world origin), with P = diag(M1, M1, M3) U and
    L = diag(J1, J1, J3) Omega. Without gravity all three are conserved; with it, the energy and the
    horizontal impulse."""
    from kkgym.physics.state import rotation_matrix

    s = np.asarray(y, dtype=np.float64)
    m1, m3 = params.kirchhoff_masses(t)
    U, W, X = s[0:3], s[3:6], s[10:13]
    Pb = np.array([m1, m1, m3]) * U
    Lb = np.array([params.J1, params.J1, params.J3]) * W
    R = rotation_matrix(s[6:10])
    Pw = R @ Pb
    gz = params.g if g is None else g
    energy = 0.5 * float(U @ Pb) + 0.5 * float(W @ Lb) + (params.m - params.m_f) * gz * float(X[2])
    return energy, Pw, R @ Lb + np.cross(X, Pw)


def munk_pendulum_period(params: TorusParams, impulse: float, theta0: float) -> float:
    """Period (s) of the ideal Kirchhoff rocking of a torus that translates with impulse |P|
    (kg m/s) and starts at rest at angle theta0 (rad) between its axis and P (docs/physics.md §10.3).

    With P fixed in the world and Omega about the in-plane axis normal to P and e3, the Munk moment
    gives J1 theta'' = -P^2 (1/M1 - 1/M3) sin(theta) cos(theta): a pendulum in phi = 2 theta with
    small-angle frequency omega0^2 = P^2 (1/M1 - 1/M3) / J1, so the period is 4 K(sin^2 theta0) /
    omega0 (K the complete elliptic integral of the first kind, parameter m = k^2). theta = 0 is
    broadside (stable when M3 > M1), theta = pi/2 edgewise (unstable); from near edgewise the torus
    turns broadside in a quarter period."""
    from scipy.special import ellipk

    m1, m3 = params.kirchhoff_masses()
    w0 = math.sqrt(impulse * impulse * (1.0 / m1 - 1.0 / m3) / params.J1)
    return 4.0 * float(ellipk(math.sin(theta0) ** 2)) / w0


def kirchhoff_terminal_speed(params: TorusParams) -> float:
    """Broadside terminal speed of the Kirchhoff model, m/s: the root of
    (m - m_f) g = 1/2 rho_f C_ax A_ax V^2 + 8 pi^2 mu R V / L (quadratic and Stokes drag along the
    axis); the paper model's :func:`flat_terminal_speed` when the Stokes term is dropped."""
    if not params.drag:
        return math.inf
    a = 0.5 * params.rho_f * params.C_ax * params.A_ax
    b = params.stokes_drag[0]
    w = abs(params.m - params.m_f) * params.g
    if a == 0.0:
        return w / b
    return (-b + math.sqrt(b * b + 4.0 * a * w)) / (2.0 * a)
