"""The RK4 kernel against the closed forms of PHYSICS.md §4 (items 1–4 and 6; item 5 is in
test_translation.py).

Relative error of Omega, used throughout: the largest absolute error over the three components
and over all recorded times (every 0.1 s, compared at the kernel's returned time), divided by the
largest norm of the exact Omega over the run. Drag does not act on Omega, but it is switched off
and the torus starts at z = 1e7 m with ``land=False`` so that nothing but the rotation matters.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from kkgym.envs.config import EnvConfig
from kkgym.physics import closed_form as cf
from kkgym.physics import kernel, reference, simulate
from kkgym.physics.params import InertiaModel, P, TorqueModel, TorusParams
from kkgym.physics.state import N_STATE, OMEGA, VEL, make_state, quat_from_tilt

Array = NDArray[np.float64]

T_END = 10.0  # s
H_DEFAULT = EnvConfig().h  # s, the environments' default substep (25 ms / 3 = 8.33 ms)
H_FINE = 2.5e-4  # s
RECORD_EVERY = 0.1  # s
TOL_DEFAULT = 1e-5
TOL_FINE = 1e-9

GEOMETRIES: dict[str, dict[str, Any]] = {
    "default": {},  # D = 0.05, d = 0.01, gamma = 1.2
    "vetchanin": {"D": 0.07, "d": 0.03, "gamma": 1.1},
    "slender": {"D": 0.1, "d": 0.005},
}
OMEGA0S = [(2.0, -1.0, 10.0), (0.5, 0.3, -7.0), (-1.5, 2.0, 4.0)]  # rad/s


def _params(geometry: str, inertia: InertiaModel, torque: TorqueModel) -> TorusParams:
    return TorusParams(drag=False, inertia=inertia, torque_model=torque, **GEOMETRIES[geometry])


def record_packed(
    p: Array, y0: Array, h: float, t_end: float = T_END, every: float = RECORD_EVERY,
    torque: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> tuple[Array, Array]:
    """Record the kernel's path from a packed parameter vector (so coefficients can be edited)."""
    b = kernel.new_buffer(1)
    b[0, kernel.B_Y:kernel.B_Y + N_STATE] = y0
    b[0, kernel.B_U:kernel.B_U + 3] = torque
    b[0, kernel.B_P:] = p
    nsub = round(every / h)
    ts, ys = [0.0], [b[0, :N_STATE].copy()]
    for _ in range(round(t_end / every)):
        kernel.advance(b, h, nsub, False)
        assert b[0, kernel.B_STATUS] == kernel.FLYING
        ts.append(float(b[0, kernel.B_T]))
        ys.append(b[0, :N_STATE].copy())
    return np.array(ts), np.array(ys)


def omega_error(params: TorusParams, omega0: tuple[float, float, float], h: float) -> float:
    """Relative error of the kernel's Omega against PHYSICS.md §4.2 over T_END."""
    y0 = make_state(omega=omega0, position=(0.0, 0.0, 1e7))
    ts, ys, status = simulate.record(params, y0, T_END, h, round(RECORD_EVERY / h), land=False)
    assert status == kernel.FLYING
    exact = cf.omega(ts, omega0, params.I1, params.I3, params.c1, params.c3)
    return float(np.max(np.abs(ys[:, OMEGA] - exact)) / np.max(np.linalg.norm(exact, axis=1)))


# ----- items 1 and 2: Omega(t) exactly ----------------------------------------------------------

@pytest.mark.parametrize("omega0", OMEGA0S)
@pytest.mark.parametrize("torque", list(TorqueModel))
@pytest.mark.parametrize("inertia", list(InertiaModel))
@pytest.mark.parametrize("geometry", list(GEOMETRIES))
def test_omega_matches_closed_form(
    geometry: str, inertia: InertiaModel, torque: TorqueModel, omega0: tuple[float, float, float]
) -> None:
    params = _params(geometry, inertia, torque)
    assert omega_error(params, omega0, H_DEFAULT) <= TOL_DEFAULT
    assert omega_error(params, omega0, H_FINE) <= TOL_FINE


@pytest.mark.parametrize("torque", list(TorqueModel))
@pytest.mark.parametrize("inertia", list(InertiaModel))
# water, and a fluid viscous enough for Omega3 to decay by 95 % in 10 s
@pytest.mark.parametrize("nu", [1e-6, 1e-4])
def test_omega3_decays_as_eq13(inertia: InertiaModel, torque: TorqueModel, nu: float) -> None:
    """Eq. (13): Omega3(t) = Omega3(0) exp(-omega3 t), omega3 = c3/I3, relative to Omega3(0)."""
    params = TorusParams(drag=False, inertia=inertia, torque_model=torque, nu=nu)
    w30 = 10.0
    y0 = make_state(omega=(2.0, -1.0, w30), position=(0.0, 0.0, 1e7))
    for h, tol in ((H_DEFAULT, TOL_DEFAULT), (H_FINE, TOL_FINE)):
        ts, ys, _ = simulate.record(params, y0, T_END, h, round(RECORD_EVERY / h), land=False)
        exact = w30 * np.exp(-params.c3 / params.I3 * ts)
        assert np.max(np.abs(ys[:, 5] - exact)) / w30 <= tol
    if nu == 1e-4:
        assert exact[-1] < 0.2 * w30  # the decay itself is exercised, not only the spin


def test_eq13_rate_is_the_printed_omega3() -> None:
    """With the printed inertia, c3/I3 is (13)'s
    omega3 = 16 pi^2 rho nu d^2 D (6L - 13)/(L - 2) / (m (2D^2 + 3d^2))."""
    p = TorusParams(inertia=InertiaModel.PAPER)
    L = math.log(8.0 * p.D / p.d)
    w3 = (16.0 * math.pi**2 * p.rho_f * p.nu * p.d**2 * p.D * (6.0 * L - 13.0) / (L - 2.0)
          / (p.m * (2.0 * p.D**2 + 3.0 * p.d**2)))
    assert p.omega3 == pytest.approx(w3, rel=1e-13)


@pytest.mark.parametrize("geometry", list(GEOMETRIES))
@pytest.mark.parametrize("inertia", list(InertiaModel))
def test_transverse_decay_eq17_and_bound_eq18(geometry: str, inertia: InertiaModel) -> None:
    """(17): Omega1^2 + Omega2^2 = Omega0^2 exp(-2 c1 t / I1);
    (18): |Omega1| <= |Omega0| exp(-c1 t / I1)."""
    params = _params(geometry, inertia, TorqueModel.PAPER)
    omega0 = (2.0, -1.0, 10.0)
    y0 = make_state(omega=omega0, position=(0.0, 0.0, 1e7))
    ts, ys, _ = simulate.record(params, y0, T_END, H_FINE, round(RECORD_EVERY / H_FINE), land=False)
    w0sq = omega0[0] ** 2 + omega0[1] ** 2
    envelope = np.exp(-params.c1 / params.I1 * ts)
    wsq = ys[:, 3] ** 2 + ys[:, 4] ** 2
    np.testing.assert_allclose(wsq, w0sq * envelope**2, rtol=1e-10)
    assert np.all(np.abs(ys[:, 3]) <= math.sqrt(w0sq) * envelope * (1.0 + 1e-10))
    assert envelope[-1] < 0.9  # the damping is visible over the run


# ----- item 3 and eq. (15): c1 = 0 --------------------------------------------------------------

@pytest.mark.parametrize("h", [H_DEFAULT, H_FINE])
@pytest.mark.parametrize("geometry", list(GEOMETRIES))
@pytest.mark.parametrize("inertia", list(InertiaModel))
def test_c1_zero_keeps_K1sq_plus_K2sq_eq14_and_follows_eq15(
    geometry: str, inertia: InertiaModel, h: float
) -> None:
    params = _params(geometry, inertia, TorqueModel.PAPER)
    p = params.pack()
    p[P.C1] = 0.0
    omega0 = (2.0, -1.0, 10.0)
    y0 = make_state(omega=omega0, position=(0.0, 0.0, 1e7))
    ts, ys = record_packed(p, y0, h)

    tol = TOL_DEFAULT if h == H_DEFAULT else TOL_FINE

    # (14): K1^2 + K2^2 = I1^2 (Omega1^2 + Omega2^2) constant. RK4 shrinks a rotation's amplitude by
    # theta^6/144 per step, theta = |kappa| Omega3 h: 2e-7 over 10 s at h = 0.005, 1e-15 at H_FINE.
    k2 = cf.transverse_momentum_sq(ys[:, 3:5], params.I1)
    assert np.max(np.abs(k2 / k2[0] - 1.0)) <= tol

    # (15) with its integration constant made explicit, written in the paper's form:
    # Omega1 = omega1 sin(C - k Omega3(0) exp(-omega3 t) / omega3), k = (I3 - I1) / I1,
    # omega1 = |K0| / I1 = |Omega_12(0)|; with the printed I3, k = d^2 / (4 D^2 + 5 d^2).
    I1, I3, w3 = params.I1, params.I3, params.c3 / params.I3
    k = (I3 - I1) / I1
    if inertia is InertiaModel.PAPER:
        assert k == pytest.approx(params.d**2 / (4 * params.D**2 + 5 * params.d**2), rel=1e-12)
    else:
        assert k == pytest.approx(
            (4 * params.D**2 + params.d**2) / (4 * params.D**2 + 5 * params.d**2), rel=1e-12)
    w1 = math.hypot(omega0[0], omega0[1])
    phi0 = math.atan2(omega0[1], omega0[0])
    C = phi0 + math.pi / 2.0 + k * omega0[2] / w3
    arg = C - k * omega0[2] * np.exp(-w3 * ts) / w3
    exact1 = w1 * np.sin(arg)
    exact2 = -w1 * np.cos(arg)
    scale = math.sqrt(w1**2 + omega0[2] ** 2)
    assert np.max(np.abs(ys[:, 3] - exact1)) / scale <= tol
    assert np.max(np.abs(ys[:, 4] - exact2)) / scale <= tol


# ----- item 6: fourth order -----------------------------------------------------------------------
# Steps 5, 2.5 and 1.25 ms: at 10 ms this case (|Omega|_1 = 13 rad/s) is at the edge of the kernel's
# step subdivision, which would split some substeps in two and blur the measured ratio.
ORDER_STEPS = (0.005, 0.0025, 0.00125)

def _orders(errors: list[float]) -> list[float]:
    return [math.log2(a / b) for a, b in itertools.pairwise(errors)]


def test_fourth_order_on_omega_against_closed_form() -> None:
    """Solid torus, Omega3 = 10 rad/s: strong precession (kappa = -0.96), errors above round-off."""
    params = TorusParams(drag=False)
    errors = [omega_error(params, (2.0, -1.0, 10.0), h) for h in ORDER_STEPS]
    assert errors[-1] > 1e-11  # well above round-off, so the ratio measures truncation
    for order in _orders(errors):
        assert 3.7 <= order <= 4.3


def test_fourth_order_on_full_state_against_dop853() -> None:
    """All 13 components of a moving, tilted, spinning torus (drag off: |v|v is not smooth at 0 and
    drag's rate would add to the subdivision rule), against DOP853 at rtol 1e-13.
    Error: max over times and components of |y - y_ref| / scale, scale = max(|y_ref|, 1) per
    component (for the position: the largest displacement from the start)."""
    params = TorusParams(drag=False)
    y0 = make_state(velocity=(0.05, 0.02, -0.1), omega=(2.0, -1.0, 10.0), quat=quat_from_tilt(0.3),
                    position=(0.0, 0.0, 1e3))
    errors = []
    for h in ORDER_STEPS:
        ts, ys, _ = simulate.record(params, y0, T_END, h, round(0.5 / h), land=False)
        _, yr = reference.solve_reference(params, y0, ts, rtol=1e-13, atol=1e-15)
        scale = np.maximum(np.abs(yr).max(axis=0), 1.0)
        scale[10:] = np.maximum(np.abs(yr[:, 10:] - yr[0, 10:]).max(axis=0), 1e-3)
        errors.append(float(np.max(np.abs(ys - yr) / scale)))
    assert errors[-1] > 1e-10
    for order in _orders(errors):
        assert 3.7 <= order <= 4.3


# ----- item 4: the homogeneous momentum equation and its Riccati form ----------------------------

def _homogeneous(params: TorusParams) -> Array:
    """Packed vector with gravity, drag and the Bryan force off: dU/dt + A Omega x U = 0."""
    p = params.pack()
    p[P.G] = 0.0
    p[P.DRAG_AX] = 0.0
    p[P.DRAG_IP] = 0.0
    p[P.K_CIRC] = 0.0
    return p


U0 = (0.1, 0.05, 0.3)  # m/s


@pytest.mark.parametrize("torque", [(0.0, 0.0, 0.0), (1e-6, -5e-7, 1e-6)])
@pytest.mark.parametrize("inertia", list(InertiaModel))
def test_homogeneous_speed_is_constant(
    inertia: InertiaModel, torque: tuple[float, float, float]
) -> None:
    """sigma = |U| of (5) is a constant of (3)-(4) for any Omega(t)."""
    params = TorusParams(inertia=inertia)
    y0 = make_state(velocity=U0, omega=(2.0, -1.0, 10.0), quat=quat_from_tilt(0.7),
                    position=(0.0, 0.0, 1e7))
    sigma = float(np.linalg.norm(U0))
    for h, tol in ((H_DEFAULT, 1e-7), (H_FINE, 1e-9)):
        _, ys = record_packed(_homogeneous(params), y0, h, torque=torque)
        speed = np.linalg.norm(ys[:, VEL], axis=1)
        assert np.max(np.abs(speed / sigma - 1.0)) <= tol
        # and U really turns: the check is not trivially met by U = const
        assert np.max(np.abs(ys[:, VEL] - ys[0, VEL])) > 0.1 * sigma


@pytest.mark.parametrize("geometry", list(GEOMETRIES))
@pytest.mark.parametrize("inertia", list(InertiaModel))
def test_homogeneous_velocity_matches_riccati_with_closed_form_omega(
    geometry: str, inertia: InertiaModel
) -> None:
    """U from the kernel vs (5)-(6) integrated with Omega(t) from §4.2 and A = params.A, relative
    to |U(0)|: <= 1e-5 at the default step, <= 1e-8 at H_FINE."""
    params = _params(geometry, inertia, TorqueModel.PAPER)
    omega0 = (2.0, -1.0, 10.0)
    y0 = make_state(velocity=U0, omega=omega0, position=(0.0, 0.0, 1e7))
    c = cf.coefficients(params)

    def omega_of_t(t: float) -> Array:
        return cf.omega(np.array([t]), omega0, c["I1"], c["I3"], c["c1"], c["c3"])[0]

    for h, tol in ((H_DEFAULT, TOL_DEFAULT), (H_FINE, 1e-8)):
        ts, ys = record_packed(_homogeneous(params), y0, h)
        u_ric = cf.integrate_riccati(omega_of_t, c["A"], U0, ts)
        assert np.max(np.abs(ys[:, VEL] - u_ric)) / np.linalg.norm(U0) <= tol


def test_homogeneous_velocity_matches_riccati_under_axial_torque() -> None:
    """A constant axial torque u3: Omega3 = u3/c3 + (Omega3(0) - u3/c3) exp(-omega3 t), and
    z = Omega1 + i Omega2 = z(0) exp(-(c1/I1) t - i kappa int_0^t Omega3), still in closed form."""
    params = TorusParams()
    u3 = 1e-6  # N m
    omega0 = (2.0, -1.0, 10.0)
    I1, I3, c1, c3 = params.I1, params.I3, params.c1, params.c3
    w3, kappa, w3inf = c3 / I3, (I1 - I3) / I1, u3 / c3

    def omega_of_t(t: float) -> Array:
        o3 = w3inf + (omega0[2] - w3inf) * math.exp(-w3 * t)
        phase = kappa * (w3inf * t + (omega0[2] - w3inf) * (-math.expm1(-w3 * t)) / w3)
        z = complex(omega0[0], omega0[1]) * np.exp(-(c1 / I1) * t - 1j * phase)
        return np.array([z.real, z.imag, o3])

    y0 = make_state(velocity=U0, omega=omega0, position=(0.0, 0.0, 1e7))
    ts, ys = record_packed(_homogeneous(params), y0, H_FINE, torque=(0.0, 0.0, u3))
    exact_omega = np.array([omega_of_t(t) for t in ts])
    assert np.max(np.abs(ys[:, OMEGA] - exact_omega)) / 10.0 <= TOL_FINE
    u_ric = cf.integrate_riccati(omega_of_t, params.A, U0, ts)
    assert np.max(np.abs(ys[:, VEL] - u_ric)) / np.linalg.norm(U0) <= 1e-8


def test_homogeneous_velocity_matches_direct_integration_of_eq4() -> None:
    """The kernel's U also equals eq. (4) integrated by DOP853 (independent of (5)-(6))."""
    params = TorusParams()
    omega0 = (2.0, -1.0, 10.0)
    y0 = make_state(velocity=U0, omega=omega0, position=(0.0, 0.0, 1e7))
    ts, ys = record_packed(_homogeneous(params), y0, H_FINE)
    A = params.A

    def f(t: float, u: Array) -> Array:
        w = cf.omega(np.array([t]), omega0, params.I1, params.I3, params.c1, params.c3)[0]
        return -A * np.cross(w, u)

    sol = solve_ivp(f, (0.0, ts[-1]), U0, method="DOP853", t_eval=ts, rtol=1e-12, atol=1e-14)
    assert np.max(np.abs(ys[:, VEL] - sol.y.T)) / np.linalg.norm(U0) <= 1e-8
