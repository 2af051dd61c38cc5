"""The paper's model (docs/physics.md §§ 2-5; rows whose packed P.MODEL is 0): the right-hand side
of (1), (2), (8), (9) and the kinematics, and the rate coefficients of its step subdivision.

A model module's interface (kkgym.physics.kernel.models): :func:`rhs` and :func:`rate_coefficients`;
this model also has :func:`rhs_fixed`, for the vectorised block path.
"""

from __future__ import annotations

import math

from kkgym._jit import jit_inline, jit_rows
from kkgym.physics.kernel.common import (
    _BU,
    _C1,
    _C3,
    _DAX,
    _DC,
    _DIP,
    _G,
    _GAMMA,
    _I1,
    _I3,
    _INV_I1,
    _INV_I3,
    _INVM,
    _KC,
    _TAU,
    STEP_ANGLE,
    STEP_DECAY,
    Params,
    ParamVec,
    Vec,
)
from kkgym.physics.state import rotation


@jit_rows
def added_mass_factor(t: float, p: Params) -> float:
    """gamma + 1/2 + B_U delta(t) of (1): tau fixed, or tau = t when p[TAU] < 0."""
    tau = p[_TAU]
    if tau < 0.0:
        tau = t if t > 0.0 else 0.0
    return p[_GAMMA] + 0.5 + p[_BU] * p[_DC] * math.sqrt(tau)


@jit_inline
def rhs(t: float, y: Vec, p: Params, u0: float, u1: float, u2: float, fixed: bool = False) -> Vec:
    """dy/dt at (t, y): body torque (u0, u1, u2) N m = control + disturbance. ``fixed`` (a constant
    at each call site) promises FIXED memory, so the vectorised block path need not compute the
    ELAPSED factor in every lane: the same value where the promise holds."""
    v1, v2, v3, w1, w2, w3, qw, qx, qy, qz = y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7], y[8], y[9]

    # Rotation matrix body -> world.
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation(qw, qx, qy, qz)

    gamma = p[_GAMMA]
    g = p[_G]
    # 1 / (gamma + 1/2 + B_U delta): a packed constant for FIXED memory, tau = t when ELAPSED.
    if fixed:
        invM = p[_INVM]
    else:
        invM = 1.0 / added_mass_factor(t, p) if p[_TAU] < 0.0 else p[_INVM]
    A = gamma * invM

    # Eq. (1): F/m_f + (gamma - 1) g_b, with g_b = R^T (0, 0, -g) = -g (r20, r21, r22).
    buoy = -(gamma - 1.0) * g
    sip = math.sqrt(v1 * v1 + v2 * v2)
    # Bryan's circulation force along e3; quadratic form drag per body axis (kkgym extension,
    # zero coefficients when off).
    f1 = buoy * r20 - p[_DIP] * sip * v1
    f2 = buoy * r21 - p[_DIP] * sip * v2
    f3 = buoy * r22 + p[_KC] * g - p[_DAX] * abs(v3) * v3

    # Eqs. (2), (10)-(12) with I1 = I2 and the linear torques (8), (9).
    dI = p[_I1] - p[_I3]
    c1 = p[_C1]
    iI1 = p[_INV_I1]
    return (
        # dU/dt = f - A Omega x U
        f1 * invM - A * (w2 * v3 - w3 * v2),
        f2 * invM - A * (w3 * v1 - w1 * v3),
        f3 * invM - A * (w1 * v2 - w2 * v1),
        (dI * w2 * w3 - c1 * w1 + u0) * iI1,
        (-dI * w1 * w3 - c1 * w2 + u1) * iI1,
        (-p[_C3] * w3 + u2) * p[_INV_I3],
        # Kinematics: dq/dt = q (x) (0, Omega) / 2; dx/dt = R U.
        0.5 * (-qx * w1 - qy * w2 - qz * w3),
        0.5 * (qw * w1 + qy * w3 - qz * w2),
        0.5 * (qw * w2 + qz * w1 - qx * w3),
        0.5 * (qw * w3 + qx * w2 - qy * w1),
        r00 * v1 + r01 * v2 + r02 * v3,
        r10 * v1 + r11 * v2 + r12 * v3,
        r20 * v1 + r21 * v2 + r22 * v3,
    )


@jit_inline
def rhs_fixed(t: float, y: Vec, p: Params, u0: float, u1: float, u2: float) -> Vec:
    """:func:`rhs` with ``fixed``: for blocks whose lanes all have FIXED memory."""
    return rhs(t, y, p, u0, u1, u2, True)


@jit_rows
def rate_coefficients(p: ParamVec) -> tuple[float, float, float, float]:
    """Constants of the subdivision's rate bound (:func:`kkgym.physics.kernel.common._subdivision`),
    hoisted out of the substep loop: the rotation factor, then the decay rates, scaled by
    STEP_ANGLE / STEP_DECAY so that one bound serves both."""
    mmin = p[_GAMMA] + 0.5
    d = STEP_ANGLE / STEP_DECAY
    return (1.0 + abs(p[_I1] - p[_I3]) * p[_INV_I1], (p[_C1] * p[_INV_I1] + p[_C3] * p[_INV_I3]) * d,
            2.0 * p[_DAX] / mmin * d, 4.0 * p[_DIP] / mmin * d)
