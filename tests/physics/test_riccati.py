"""The Riccati representation (5)-(6) of the homogeneous momentum equation (3)-(4), on its own.

PHYSICS.md §4.4: for any Omega(t), U = sigma (-2a, -2b, 1 - a^2 - b^2) / (1 + a^2 + b^2) with
(a, b) solving (6) with A Omega_i in place of Omega_i. Errors are relative to sigma = |U(0)|.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from kkgym.physics import closed_form as cf
from kkgym.physics.params import TorusParams

Array = NDArray[np.float64]


def omega_sinusoidal(t: float) -> Array:
    """A time-varying Omega(t), rad/s, with every component moving."""
    return np.array([math.sin(1.3 * t), 0.5 * math.cos(0.7 * t), 2.0 + math.sin(t)])


def direct_eq4(omega_of_t, A: float, u0: Array, ts: Array) -> Array:  # type: ignore[no-untyped-def]
    """Eq. (4), dU/dt = -A Omega x U, integrated directly with DOP853."""
    sol = solve_ivp(lambda t, u: -A * np.cross(omega_of_t(t), u), (ts[0], ts[-1]), u0,
                    method="DOP853", t_eval=ts, rtol=1e-12, atol=1e-14)
    assert sol.success
    return sol.y.T


@pytest.mark.parametrize("A", [1.0, TorusParams().A])
@pytest.mark.parametrize("u0", [(0.1, 0.05, 0.3), (0.3, -0.2, -0.1), (0.0, 0.2, 0.01)])
def test_riccati_equals_direct_integration(A: float, u0: tuple[float, float, float]) -> None:
    ts = np.linspace(0.0, 10.0, 201)
    u_direct = direct_eq4(omega_sinusoidal, A, np.array(u0), ts)
    u_ric = cf.integrate_riccati(omega_sinusoidal, A, u0, ts)
    sigma = float(np.linalg.norm(u0))
    assert np.max(np.abs(u_ric - u_direct)) / sigma <= 1e-8
    # sigma is the constant of (5): both paths keep |U|.
    np.testing.assert_allclose(np.linalg.norm(u_ric, axis=1), sigma, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(u_direct, axis=1), sigma, rtol=1e-9)
    assert np.max(np.abs(u_direct - u_direct[0])) > 0.1 * sigma  # U does turn


finite = st.floats(-3.0, 3.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(a=finite, b=finite, w1=finite, w2=finite, w3=finite, sigma=st.floats(0.1, 5.0))
def test_riccati_rhs_makes_eq5_solve_eq4(
    a: float, b: float, w1: float, w2: float, w3: float, sigma: float
) -> None:
    """Pointwise: d/dt of (5) along (6) equals -Omega x U (the exactness of the printed pair),
    with the derivative of (5) taken analytically by the chain rule."""
    w = np.array([w1, w2, w3])
    da, db = cf.riccati_rhs(w, (a, b))
    n = 1.0 + a * a + b * b
    # Partial derivatives of U = sigma (-2a, -2b, 1 - a^2 - b^2) / n.
    dU_da = sigma * np.array([(-2.0 * n + 4.0 * a * a), 4.0 * a * b, -4.0 * a]) / n**2
    dU_db = sigma * np.array([4.0 * a * b, (-2.0 * n + 4.0 * b * b), -4.0 * b]) / n**2
    u = cf.velocity_from_riccati((a, b), sigma)
    lhs = dU_da * da + dU_db * db
    np.testing.assert_allclose(lhs, -np.cross(w, u), atol=1e-12 * sigma * (1.0 + np.abs(w).sum()))


component = st.floats(-10.0, 10.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(u1=component, u2=component, u3=component)
def test_round_trip_velocity_riccati(u1: float, u2: float, u3: float) -> None:
    u = np.array([u1, u2, u3])
    norm = float(np.linalg.norm(u))
    if norm < 1e-6:
        return
    ab, sigma = cf.riccati_from_velocity(u)
    assert abs(sigma) == pytest.approx(norm, rel=1e-14)
    # sigma's sign puts U on the regular hemisphere: a^2 + b^2 <= 1, far from the pole at infinity.
    assert ab[0] ** 2 + ab[1] ** 2 <= 1.0 + 1e-12
    np.testing.assert_allclose(cf.velocity_from_riccati(ab, sigma), u, rtol=0, atol=1e-14 * norm)


def test_round_trip_riccati_velocity() -> None:
    rng = np.random.default_rng(0)
    ab = rng.uniform(-1.0, 1.0, size=(100, 2))
    ab = ab[(ab**2).sum(axis=1) < 1.0]
    for sigma in (0.7, -0.7):
        u = cf.velocity_from_riccati(ab, sigma)
        np.testing.assert_allclose(np.linalg.norm(u, axis=1), abs(sigma), rtol=1e-14)
        for row_ab, row_u in zip(ab, u, strict=True):
            ab2, s2 = cf.riccati_from_velocity(row_u)
            # (a, b) is unique given sigma's sign; inside the unit disc the sign is that of sigma.
            assert s2 == pytest.approx(sigma, rel=1e-14)
            np.testing.assert_allclose(ab2, row_ab, atol=1e-13)


def test_zero_velocity_has_no_riccati_form() -> None:
    with pytest.raises(ValueError, match="non-zero"):
        cf.riccati_from_velocity((0.0, 0.0, 0.0))
