"""Translation, eq. (1) and the kinematics dx/dt = R U (PHYSICS.md §2, §4.5), against results that
can be worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from kkgym.physics import closed_form as cf
from kkgym.physics import kernel, simulate
from kkgym.physics.params import MemoryMode, TorusParams
from kkgym.physics.state import POS, QUAT, VEL, make_state, quat_from_tilt, rotation_matrix

H = 0.005  # s
Z0 = 1e4  # m, high enough never to land


def _fall(params: TorusParams, tilt: float, duration: float, azimuth: float = 0.0, h: float = H):
    """Released at rest with a fixed tilt and no rotation; returns (state, t, status)."""
    y0 = make_state(quat=quat_from_tilt(tilt, azimuth), position=(0.0, 0.0, Z0))
    return simulate.integrate(params, y0, duration, h)


@pytest.mark.parametrize("params", [
    TorusParams(drag=False),
    TorusParams(D=0.07, d=0.03, gamma=1.1, drag=False),
    TorusParams(drag=False, tau=1.0),
], ids=["default", "vetchanin", "tau=1s"])
@pytest.mark.parametrize("tilt", [0.0, 0.4, 1.2])
def test_straight_fall_constant_acceleration(params: TorusParams, tilt: float) -> None:
    """PHYSICS.md §4.5: Omega = 0, no drag: world velocity = -a t z_hat, x = y = 0, q unchanged."""
    a = cf.straight_fall_acceleration(params)
    assert a == pytest.approx((params.gamma - 1) * params.g
                              / (params.gamma + 0.5 + params.B_U * params.delta), rel=1e-14)
    y, t, status = _fall(params, tilt, 10.0, azimuth=0.8)
    assert status == kernel.FLYING
    R = rotation_matrix(y[QUAT])
    v_world = R @ y[VEL]
    speed = a * t
    np.testing.assert_allclose(v_world, [0.0, 0.0, -speed], rtol=0, atol=1e-10 * speed)
    drop = 0.5 * a * t * t
    assert abs(y[POS][0]) <= 1e-10 * drop and abs(y[POS][1]) <= 1e-10 * drop
    assert Z0 - y[POS][2] == pytest.approx(drop, rel=1e-10)
    np.testing.assert_allclose(y[QUAT], quat_from_tilt(tilt, 0.8), atol=1e-15)
    # In the body frame the velocity has in-plane components when tilted: the test is not trivial.
    if tilt > 0:
        assert np.linalg.norm(y[VEL][:2]) > 0.1 * speed


def test_rising_torus_accelerates_upward() -> None:
    params = TorusParams(gamma=0.8, drag=False)
    a = cf.straight_fall_acceleration(params)
    y, t, _ = _fall(params, 0.4, 5.0)
    v_world = rotation_matrix(y[QUAT]) @ y[VEL]
    np.testing.assert_allclose(v_world, [0.0, 0.0, a * t], rtol=0, atol=1e-10 * a * t)
    assert y[POS][2] - Z0 == pytest.approx(0.5 * a * t * t, rel=1e-10)


@pytest.mark.parametrize("flip", [False, True], ids=["face_up", "face_down"])
def test_flat_fall_reaches_terminal_speed(flip: bool) -> None:
    """With drag and a flat torus, (gamma - 1) g = DRAG_AX v^2 at steady state."""
    params = TorusParams()
    vt = cf.flat_terminal_speed(params)
    assert vt == pytest.approx(math.sqrt(2 * (params.gamma - 1) * params.m_f * params.g
                                         / (params.rho_f * params.C_ax * math.pi * params.D
                                            * params.d)), rel=1e-14)
    y, _, _ = _fall(params, math.pi if flip else 0.0, 20.0)
    v_world = rotation_matrix(y[QUAT]) @ y[VEL]
    assert -v_world[2] == pytest.approx(vt, rel=1e-6)
    assert abs(v_world[0]) + abs(v_world[1]) <= 1e-12


def test_terminal_speed_is_independent_of_the_added_mass() -> None:
    """The added-mass factor only sets how fast the terminal speed is approached."""
    vts = []
    for B_U in (0.0, 18.0, 100.0):
        params = TorusParams(B_U=B_U)
        y, _, _ = _fall(params, 0.0, 30.0)
        vts.append(-(rotation_matrix(y[QUAT]) @ y[VEL])[2])
    np.testing.assert_allclose(vts, cf.flat_terminal_speed(TorusParams()), rtol=1e-6)


@pytest.mark.parametrize("k_circ", [0.05, -0.1])
def test_bryan_force_shifts_the_acceleration_along_e3(k_circ: float) -> None:
    """F_circ = k_circ m_f g e3: in the body frame,
    dU/dt = f_gravity + k_circ g e3 / (gamma + 1/2 + B_U delta)."""
    params = TorusParams(drag=False, k_circ=k_circ)
    base = TorusParams(drag=False)
    tilt = 0.4
    y, t, _ = _fall(params, tilt, 5.0)
    y0, _, _ = _fall(base, tilt, 5.0)
    M = params.added_mass_factor
    shift = k_circ * params.g / M  # m/s^2 along body axis 3
    np.testing.assert_allclose(y[VEL] - y0[VEL], [0.0, 0.0, shift * t], rtol=0,
                               atol=1e-12 * abs(shift) * t + 1e-13)
    # The full body-frame velocity is a t (gravity part, along R^T(-z)) plus the shift.
    a = cf.straight_fall_acceleration(base)
    g_dir = rotation_matrix(y[QUAT]).T @ np.array([0.0, 0.0, -1.0])
    np.testing.assert_allclose(y[VEL], a * t * g_dir + np.array([0.0, 0.0, shift * t]),
                               rtol=0, atol=1e-10 * a * t)


def _elapsed_acceleration(params: TorusParams, t: float) -> float:
    """(gamma - 1) g / (gamma + 1/2 + B_U sqrt(nu t / (pi D^2))), m/s^2."""
    delta = math.sqrt(params.nu * t / (math.pi * params.D**2))
    return (params.gamma - 1.0) * params.g / (params.gamma + 0.5 + params.B_U * delta)


@pytest.mark.parametrize("h,tol", [(0.005, 1e-6), (2.5e-4, 1e-8)])
def test_elapsed_memory_against_quadrature(h: float, tol: float) -> None:
    """MemoryMode.ELAPSED: tau = t, so delta grows like sqrt(t). A flat, non-rotating, drag-free
    fall then has dv/dt = (gamma - 1) g / (gamma + 1/2 + B_U sqrt(nu t / (pi D^2))); v and the drop
    are quadratures (substituting t = s^2 removes the sqrt singularity at 0, which also limits RK4
    to about order 1.5 here: the tolerances are 1e-6 at h = 5 ms, 1e-8 at 0.25 ms)."""
    params = TorusParams(drag=False, memory=MemoryMode.ELAPSED)
    T = 5.0
    y, t, _ = _fall(params, 0.0, T, h=h)

    def dv_ds(s: float) -> float:
        return _elapsed_acceleration(params, s * s) * 2.0 * s

    def ddrop_ds(s: float) -> float:  # drop(T) = int_0^T (T - t) a(t) dt
        return (t - s * s) * dv_ds(s)

    v_exact = quad(dv_ds, 0.0, math.sqrt(t), epsabs=0.0, epsrel=1e-13, limit=200)[0]
    drop_exact = quad(ddrop_ds, 0.0, math.sqrt(t), epsabs=0.0, epsrel=1e-13, limit=200)[0]
    assert -y[VEL][2] == pytest.approx(v_exact, rel=tol)
    assert Z0 - y[POS][2] == pytest.approx(drop_exact, rel=tol)
    # The memory term matters: a FIXED-tau fall ends at a clearly different speed.
    v_fixed = cf.straight_fall_acceleration(TorusParams(drag=False)) * t
    assert abs(v_fixed - v_exact) > 0.01 * v_exact


def test_tilted_fall_with_drag_glides_sideways() -> None:
    """Not a closed form but a sign check: with drag, a tilted non-rotating torus drifts
    horizontally (edge-on and axial drag differ), toward the side its axis leans to (azimuth 0: +x).
    """
    y, _, _ = _fall(TorusParams(), 0.4, 5.0)
    assert abs(y[POS][1]) < 1e-12
    assert y[POS][0] > 0.01
