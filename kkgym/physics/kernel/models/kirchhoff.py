"""The Kirchhoff model (docs/physics.md §10; rows whose packed P.MODEL is 1): the right-hand side of
Kirchhoff's equations with the torus's own added mass, and the rate coefficients of its step
subdivision.

A model module's interface (kkgym.physics.kernel.models): :func:`rhs` and :func:`rate_coefficients`.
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
    _DJ,
    _G,
    _GAMMA,
    _IMU1,
    _IMU3,
    _INV_J1,
    _INV_J3,
    _K1,
    _K3,
    _KC,
    _LR,
    _LT,
    _MUNK,
    _ROTU,
    _ROTW,
    _SAX,
    _SIP,
    _TAU,
    STEP_ANGLE,
    STEP_DECAY,
    Params,
    ParamVec,
    Vec,
)
from kkgym.physics.state import rotation


@jit_inline
def rhs(t: float, y: Vec, p: Params, u0: float, u1: float, u2: float) -> Vec:
    """dy/dt of the Kirchhoff model (docs/physics.md §10) at (t, y), body torque (u0, u1, u2) N m.

    Per unit displaced mass m_f, with mu1 = gamma + k1 + B_U delta, mu3 = gamma + k3 + B_U delta:
    mu dU/dt = -Omega x (mu U) + f (Kirchhoff's momentum equation; P = m_f mu U), and
    J dOmega/dt = -Omega x (J Omega) - U x (M_a U) + T (the Munk moment in the second term)."""
    v1, v2, v3, w1, w2, w3, qw, qx, qy, qz = y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7], y[8], y[9]

    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation(qw, qx, qy, qz)

    gamma = p[_GAMMA]
    g = p[_G]
    dk = p[_K3] - p[_K1]  # (mu3 - mu1), the memory term being isotropic
    if not p[_TAU] < 0.0:
        im1 = p[_IMU1]
        im3 = p[_IMU3]
    else:  # ELAPSED memory: tau = t
        bd = p[_BU] * p[_DC] * math.sqrt(t if t > 0.0 else 0.0)
        im1 = 1.0 / (gamma + p[_K1] + bd)
        im3 = 1.0 / (gamma + p[_K3] + bd)
    r31 = 1.0 + dk * im1  # mu3 / mu1
    r13 = 1.0 - dk * im3  # mu1 / mu3

    # Quasi-steady forces per m_f: incidence-dependent drag along -U plus the Stokes drag,
    # circulation from incidence (perpendicular to U, in the plane of U and e3) and from rocking
    # (Omega_ip x U).
    s2 = v1 * v1 + v2 * v2
    sp = math.sqrt(s2 + v3 * v3)
    iv = 1.0 / sp if sp > 0.0 else 0.0
    cd = (p[_DAX] * v3 * v3 + p[_DIP] * s2) * iv
    cip = cd + p[_SIP]
    ft = -p[_LT] * v3 * iv
    lr = p[_LR]
    buoy = -(gamma - 1.0) * g
    f1 = buoy * r20 - cip * v1 - ft * v3 * v1 + lr * w2 * v3
    f2 = buoy * r21 - cip * v2 - ft * v3 * v2 - lr * w1 * v3
    f3 = buoy * r22 + p[_KC] * g - (cd + p[_SAX]) * v3 + ft * s2 + lr * (w1 * v2 - w2 * v1)

    # Rocking damping: the viscous c1 of (9), and the tube's cross-flow drag (strip theory).
    cr = p[_C1] + p[_ROTU] * abs(v3) + p[_ROTW] * math.sqrt(w1 * w1 + w2 * w2)
    dj = p[_DJ]
    mk = p[_MUNK]
    ij1 = p[_INV_J1]
    return (
        f1 * im1 - r31 * w2 * v3 + w3 * v2,
        f2 * im1 - w3 * v1 + r31 * w1 * v3,
        f3 * im3 - r13 * (w1 * v2 - w2 * v1),
        (dj * w2 * w3 - mk * v2 * v3 - cr * w1 + u0) * ij1,
        (-dj * w1 * w3 + mk * v1 * v3 - cr * w2 + u1) * ij1,
        (-p[_C3] * w3 + u2) * p[_INV_J3],
        0.5 * (-qx * w1 - qy * w2 - qz * w3),
        0.5 * (qw * w1 + qy * w3 - qz * w2),
        0.5 * (qw * w2 + qz * w1 - qx * w3),
        0.5 * (qw * w3 + qx * w2 - qy * w1),
        r00 * v1 + r01 * v2 + r02 * v3,
        r10 * v1 + r11 * v2 + r12 * v3,
        r20 * v1 + r21 * v2 + r22 * v3,
    )


@jit_rows
def rate_coefficients(p: ParamVec) -> tuple[float, float, float, float]:
    """The paper model's :func:`kkgym.physics.kernel.models.paper.rate_coefficients` for the
    Kirchhoff model, in the same form (rate = rc0 |Omega|_1 + rc1 + rc2 |v3| + rc3 (|v1| + |v2|)),
    the memory term left out (it only slows the rates):
    rotation with precession, the Omega x (mu U) turning of U, rocking lift and the quadratic rocking
    damping per |Omega|; the viscous decay and the Stokes drag; the Munk coupling of U and Omega
    (the geometric mean of its two off-diagonal Jacobian blocks), drag and lift linearised, and the
    fall-speed rocking damping per |U|."""
    d = STEP_ANGLE / STEP_DECAY
    mmin = p[_GAMMA] + min(p[_K1], p[_K3])
    ratio = (p[_GAMMA] + max(p[_K1], p[_K3])) / mmin
    ij1 = p[_INV_J1]
    rw = 1.0 + abs(p[_DJ]) * ij1 + ratio + p[_LR] / mmin + 2.0 * p[_ROTW] * ij1 * d
    rd = (p[_C1] * ij1 + p[_C3] * p[_INV_J3] + (p[_SAX] + p[_SIP]) / mmin) * d
    # Drag: its decay rates are 2 C V along the velocity and C V across it, C between DRAG_IP and
    # DRAG_AX by the incidence; the lift from incidence adds at most LIFT_T V.
    ru = math.sqrt(abs(p[_MUNK]) * ij1 * (ratio + p[_LR] / mmin)) \
        + (2.0 * max(p[_DAX], p[_DIP]) + p[_LT]) / mmin * d
    return (rw, rd, ru + p[_ROTU] * ij1 * d, ru)
