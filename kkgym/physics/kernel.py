"""The compiled physics kernel: right-hand side of (1), (2), (8), (9) and the kinematics (the
paper's model), and of Kirchhoff's equations with the torus's added mass (the Kirchhoff model,
docs/physics.md §10, rows whose packed P.MODEL is 1), and a fixed-step RK4 integrator with substeps,
quaternion renormalisation, step subdivision where the dynamics get fast, and landing located
inside the substep.

One implementation serves one state and a batch: :func:`advance` loops over the rows of an (N, 13)
batch in one thread; :func:`advance_parallel` is the same loop under ``prange``; both call
:func:`_advance_one`. The single env calls :func:`advance` with N = 1.

Parameter vectors are :meth:`kkgym.physics.params.TorusParams.pack` rows, indices in
:class:`kkgym.physics.params.P`; state indices are :class:`kkgym.physics.state.S`.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable

import numba as nb
import numpy as np
from numpy.typing import NDArray

from kkgym._jit import jit, jit_inline, jit_parallel, jit_rows, njit
from kkgym.physics.params import N_PAPER_PARAMS, N_PARAMS, P
from kkgym.physics.state import N_STATE, S, axis_cosine, rotation

Vec = tuple[float, float, float, float, float, float, float, float, float, float, float, float, float]
ParamVec = tuple[float, ...]  # N_PARAMS floats, indices P
#: Packed parameters: the (N_PARAMS,) vector, or the same values as a tuple (the hot loop's form).
Params = NDArray[np.float64] | ParamVec

#: Status codes written by :func:`advance`.
FLYING = 0
LANDED = 1
NUMERICAL_ERROR = 2

#: Largest rotation per RK4 step, rad (RK4's phase error per step is about STEP_ANGLE^5 / 120).
STEP_ANGLE = 0.25
#: Largest decay per RK4 step, nepers: viscous damping and drag. A decay is easier on RK4 than a
#: rotation (real, not imaginary, eigenvalues); on default falls, where drag dominates the bound,
#: 0.5 changes the state by less than 3e-8 over 0.5 s against 0.25 (docs/physics.md).
STEP_DECAY = 0.5
#: Largest subdivision of one substep; beyond it the state is declared a numerical error.
MAX_SUBDIVISION = 4096
#: Most iterations to locate contact inside a step (bisection alone would reach float64 resolution
#: of the step in ~53; the Illinois iteration takes ~6-10).
CONTACT_ITERS = 60
#: Contact is located to this fraction of the step length (8e-15 s at the default 8.3 ms
#: substep: the contact state is then exact to ~1e-15 in SI units).
CONTACT_TOL = 1e-12

# Integer constants for numba (IntEnum members are not compile-time constants there).
_V1, _V2, _V3 = int(S.V1), int(S.V2), int(S.V3)
_W1, _W2, _W3 = int(S.W1), int(S.W2), int(S.W3)
_QW, _QX, _QY, _QZ = int(S.QW), int(S.QX), int(S.QY), int(S.QZ)
_X, _Y, _Z = int(S.X), int(S.Y), int(S.Z)
_GAMMA, _G, _I1, _I3 = int(P.GAMMA), int(P.G), int(P.I1), int(P.I3)
_C1, _C3, _BU, _DC, _TAU = int(P.C1), int(P.C3), int(P.BU), int(P.DELTA_COEF), int(P.TAU)
_KC, _DAX, _DIP, _R, _r = int(P.K_CIRC), int(P.DRAG_AX), int(P.DRAG_IP), int(P.R), int(P.r)
_INVM, _INV_I1, _INV_I3 = int(P.INV_M_FIXED), int(P.INV_I1), int(P.INV_I3)
_MODEL, _K1, _K3, _IMU1, _IMU3 = int(P.MODEL), int(P.K1), int(P.K3), int(P.INV_MU1), int(P.INV_MU3)
_MUNK, _DJ, _INV_J1, _INV_J3 = int(P.MUNK), int(P.DJ), int(P.INV_J1), int(P.INV_J3)
_LT, _LR, _ROTU, _ROTW = int(P.LIFT_T), int(P.LIFT_R), int(P.ROT_U), int(P.ROT_W)
_SAX, _SIP = int(P.STOKES_AX), int(P.STOKES_IP)

# The decorators (and why: no fastmath, error_model="numpy", no NRT on the per-row code, the rule for
# parallel callers) are kkgym._jit's, shared by every compiled module.
_jit = jit
_jit_inline = jit_inline
_jit_parallel = jit_parallel
_jit_rows = jit_rows

# The state travels through the hot loop as a 13-tuple of floats: it stays in registers, and the
# compiler needs no aliasing analysis (array-based stages were 2x slower here).
#
# Which functions are inlined where. The small helpers (_load, _axpy, _lane_state, _step_x, ...) are
# _jit_rows functions: numba compiles each once and LLVM inlines it into every caller when it links
# them (no call is left in the block path's machine code, which is the same as when numba inlined
# them). Inlined by numba instead (_jit_inline), each call site was typed and lowered again: the
# block step compiled in about twice the time (7.0 against 3.1 s by numba's pass timings). Only the
# right-hand sides and the RK4 steps made of them are _jit_inline: the block path's lane loop must
# hold their whole body for LLVM to vectorise it, and LLVM would not inline a body that large.


@_jit_rows
def _load(y: NDArray[np.float64]) -> Vec:
    return (y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7], y[8], y[9], y[10], y[11], y[12])


@_jit_rows
def _store(v: Vec, y: NDArray[np.float64]) -> None:
    for j in range(N_STATE):
        y[j] = v[j]


@_jit_rows
def _axpy(y: Vec, a: float, k: Vec) -> Vec:
    """y + a k, elementwise."""
    return (y[0] + a * k[0], y[1] + a * k[1], y[2] + a * k[2], y[3] + a * k[3], y[4] + a * k[4],
            y[5] + a * k[5], y[6] + a * k[6], y[7] + a * k[7], y[8] + a * k[8], y[9] + a * k[9],
            y[10] + a * k[10], y[11] + a * k[11], y[12] + a * k[12])


@_jit_rows
def _rk4_combine(y: Vec, h6: float, k1: Vec, k2: Vec, k3: Vec, k4: Vec) -> Vec:
    """y + h/6 (k1 + 2 k2 + 2 k3 + k4), with the quaternion renormalised."""
    z0 = y[0] + h6 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
    z1 = y[1] + h6 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
    z2 = y[2] + h6 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
    z3 = y[3] + h6 * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
    z4 = y[4] + h6 * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4])
    z5 = y[5] + h6 * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5])
    z6 = y[6] + h6 * (k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6])
    z7 = y[7] + h6 * (k1[7] + 2.0 * k2[7] + 2.0 * k3[7] + k4[7])
    z8 = y[8] + h6 * (k1[8] + 2.0 * k2[8] + 2.0 * k3[8] + k4[8])
    z9 = y[9] + h6 * (k1[9] + 2.0 * k2[9] + 2.0 * k3[9] + k4[9])
    z10 = y[10] + h6 * (k1[10] + 2.0 * k2[10] + 2.0 * k3[10] + k4[10])
    z11 = y[11] + h6 * (k1[11] + 2.0 * k2[11] + 2.0 * k3[11] + k4[11])
    z12 = y[12] + h6 * (k1[12] + 2.0 * k2[12] + 2.0 * k3[12] + k4[12])
    # Renormalise the quaternion: the flow keeps |q| = 1, RK4 only to O(h^5).
    n = 1.0 / math.sqrt(z6 * z6 + z7 * z7 + z8 * z8 + z9 * z9)
    return (z0, z1, z2, z3, z4, z5, z6 * n, z7 * n, z8 * n, z9 * n, z10, z11, z12)


@_jit_rows
def added_mass_factor(t: float, p: Params) -> float:
    """gamma + 1/2 + B_U delta(t) of (1): tau fixed, or tau = t when p[TAU] < 0."""
    tau = p[_TAU]
    if tau < 0.0:
        tau = t if t > 0.0 else 0.0
    return p[_GAMMA] + 0.5 + p[_BU] * p[_DC] * math.sqrt(tau)


@_jit_inline
def _f(t: float, y: Vec, p: Params, u0: float, u1: float, u2: float, fixed: bool = False) -> Vec:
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


@_jit_inline
def _f_k(t: float, y: Vec, p: Params, u0: float, u1: float, u2: float) -> Vec:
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


@_jit_rows
def rhs(t: float, y: NDArray[np.float64], p: NDArray[np.float64], u: NDArray[np.float64],
        out: NDArray[np.float64]) -> None:
    """dy/dt at (t, y) for one state (13,), params (N_PARAMS,), torque (3,) N m, into ``out`` (13,);
    the Kirchhoff model's when p[P.MODEL] is 1."""
    if p.shape[0] > _MODEL and p[_MODEL] != 0.0:
        _store(_f_k(t, _load(y), p, u[0], u[1], u[2]), out)
    else:
        _store(_f(t, _load(y), p, u[0], u[1], u[2]), out)


def _rk4_of(f: Callable[..., Vec]) -> Callable[..., Vec]:
    """One classical RK4 step of size h from (t, y) for the right-hand side ``f(t, y, p, u0, u1,
    u2)`` (a compile-time constant of the closure): every row-path RK4 step of the kernel is this
    body (the block path's too, :func:`_block_step_of`, with the lanes vectorised), so all give the
    same numbers."""

    def rk4(t: float, y: Vec, p: Params, u0: float, u1: float, u2: float, h: float) -> Vec:
        k1 = f(t, y, p, u0, u1, u2)
        k2 = f(t + 0.5 * h, _axpy(y, 0.5 * h, k1), p, u0, u1, u2)
        k3 = f(t + 0.5 * h, _axpy(y, 0.5 * h, k2), p, u0, u1, u2)
        k4 = f(t + h, _axpy(y, h, k3), p, u0, u1, u2)
        return _rk4_combine(y, h / 6.0, k1, k2, k3, k4)

    return rk4


#: One RK4 step of the paper model (:func:`_f`, memory read per row), inlined where it is used.
_rk4 = _jit_inline(_rk4_of(_f))
#: :func:`_rk4` of the Kirchhoff model's right-hand side :func:`_f_k` (no ``fixed``: Kirchhoff
#: rows never take the vectorised block path, the only caller that promises FIXED memory).
_rk4_k = _jit_inline(_rk4_of(_f_k))


@_jit_rows
def _f_call(t: float, y: Vec, p: Params, u0: float, u1: float, u2: float) -> Vec:
    """:func:`_f` as a function call."""
    return _f(t, y, p, u0, u1, u2)


#: :func:`_rk4` calling one compiled copy of :func:`_f` four times, for the envs' row integrator
#: (:data:`_advance_row_paper`): inlining the right-hand side at the four stages made a first step
#: compile ~4 s longer, for ~1 us of a single env's ~27 us step.
_rk4_lean = _jit_rows(_rk4_of(_f_call))


@_jit_rows
def _clearance(y: Vec, p: Params) -> float:
    c = axis_cosine(y[6], y[7], y[8], y[9])
    s2 = 1.0 - c * c
    s = math.sqrt(s2) if s2 > 0.0 else 0.0
    return y[12] - p[_R] * s - p[_r]


@_jit_rows
def clearance(y: NDArray[np.float64], p: NDArray[np.float64]) -> float:
    """Height of the lowest point of the torus above the bottom, z - R sin(theta) - r, m."""
    return _clearance(_load(y), p)


@_jit_rows
def _rate_coefficients(p: ParamVec) -> tuple[float, float, float, float]:
    """Constants of :func:`_subdivision`'s rate bound, hoisted out of the substep loop: the rotation
    factor, then the decay rates, scaled by STEP_ANGLE / STEP_DECAY so that one bound serves both."""
    mmin = p[_GAMMA] + 0.5
    d = STEP_ANGLE / STEP_DECAY
    return (1.0 + abs(p[_I1] - p[_I3]) * p[_INV_I1], (p[_C1] * p[_INV_I1] + p[_C3] * p[_INV_I3]) * d,
            2.0 * p[_DAX] / mmin * d, 4.0 * p[_DIP] / mmin * d)


@_jit_rows
def _rate_coefficients_k(p: ParamVec) -> tuple[float, float, float, float]:
    """:func:`_rate_coefficients` of the Kirchhoff model, in the same form (rate = rc0 |Omega|_1 +
    rc1 + rc2 |v3| + rc3 (|v1| + |v2|)), the memory term left out (it only slows the rates):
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


@_jit_rows
def _step_x(y: Vec, rc: tuple[float, float, float, float], h: float) -> float:
    """The rate bound of :func:`_subdivision` times h / STEP_ANGLE: one RK4 step of h is enough
    exactly when this is <= 1 (NaN when the state is not finite)."""
    w = abs(y[3]) + abs(y[4]) + abs(y[5])
    rate = w * rc[0] + rc[1] + rc[2] * abs(y[2]) + rc[3] * (abs(y[0]) + abs(y[1]))
    return rate * h * (1.0 / STEP_ANGLE)


@_jit_rows
def _subdivision(y: Vec, rc: tuple[float, float, float, float], h: float) -> int:
    """How many RK4 steps one substep h needs so that the rotation per step stays below STEP_ANGLE
    and the decay below STEP_DECAY (their fractions of the limit added).

    The rotation rate is |Omega| times 1 + |kappa| for the precession it drives; the decay rates
    are c1/I1 + c3/I3 and the linearised drag; 1-norms stand in for 2-norms (a bound within
    sqrt(3), and no square roots on the hot path). On default falls (8.3 ms substeps, spins of a
    few rad/s, drag at the fall speed) this is 1, so the default path is plain fixed-step RK4.
    MAX_SUBDIVISION + 1 means too many (or NaN).
    """
    x = _step_x(y, rc, h)
    if x <= 1.0:
        return 1
    if not x < MAX_SUBDIVISION:
        return MAX_SUBDIVISION + 1
    return math.ceil(x)


@_jit_rows
def _finite(y: Vec) -> bool:
    # inf * 0 and nan * 0 are nan, finite * 0 is 0; a tree of sums keeps the dependency chain short.
    a = (y[0] * 0.0 + y[1] * 0.0) + (y[2] * 0.0 + y[3] * 0.0)
    b = (y[4] * 0.0 + y[5] * 0.0) + (y[6] * 0.0 + y[7] * 0.0)
    c = (y[8] * 0.0 + y[9] * 0.0) + (y[10] * 0.0 + y[11] * 0.0)
    return (a + b) + (c + y[12] * 0.0) == 0.0


# ----- the batch buffer ----------------------------------------------------------------------------
# One float64 array (N, B_WIDTH) carries everything a step reads and writes, because each array
# argument costs ~0.15 us to pass from Python and the single env's whole step budget is ~2 us.
class B(enum.IntEnum):
    """Columns of the batch buffer."""

    Y = 0  # state, 13 columns (kkgym.physics.state.S)
    T = N_STATE  # time since release, s
    U = T + 1  # body torque held over the step (control + disturbance), 3 columns, N m
    STATUS = U + 3  # FLYING / LANDED / NUMERICAL_ERROR, stored as a float
    P = STATUS + 1  # packed parameters, N_PARAMS columns (kkgym.physics.params.P)


B_WIDTH = B.P + N_PARAMS
# The column names the physics package exports.
B_Y, B_T, B_U, B_STATUS, B_P = B.Y, B.T, B.U, B.STATUS, B.P
if N_PAPER_PARAMS != 17 or N_PARAMS != 32:  # load_params and load_params_all spell out each column
    raise ImportError(f"kernel.load_params is written for 17 (32) parameters, the layout has "
                      f"{N_PAPER_PARAMS} ({N_PARAMS})")


@_jit_rows
def _load_row(b: NDArray[np.float64], i: int) -> Vec:
    return (b[i, 0], b[i, 1], b[i, 2], b[i, 3], b[i, 4], b[i, 5], b[i, 6], b[i, 7], b[i, 8],
            b[i, 9], b[i, 10], b[i, 11], b[i, 12])


@_jit_rows
def load_params(b: NDArray[np.float64], i: int) -> ParamVec:
    """Row i's packed parameters as a tuple: the hot loop reads no array, and creates no view
    (views touch a shared reference count, which threads then fight over)."""
    o = B_P
    return (b[i, o], b[i, o + 1], b[i, o + 2], b[i, o + 3], b[i, o + 4], b[i, o + 5], b[i, o + 6],
            b[i, o + 7], b[i, o + 8], b[i, o + 9], b[i, o + 10], b[i, o + 11], b[i, o + 12],
            b[i, o + 13], b[i, o + 14], b[i, o + 15], b[i, o + 16])


@_jit_rows
def load_params_all(b: NDArray[np.float64], i: int) -> ParamVec:
    """Row i's packed parameters, the Kirchhoff model's included (a tuple, as load_params)."""
    o = B_P
    return (b[i, o], b[i, o + 1], b[i, o + 2], b[i, o + 3], b[i, o + 4], b[i, o + 5], b[i, o + 6],
            b[i, o + 7], b[i, o + 8], b[i, o + 9], b[i, o + 10], b[i, o + 11], b[i, o + 12],
            b[i, o + 13], b[i, o + 14], b[i, o + 15], b[i, o + 16], b[i, o + 17], b[i, o + 18],
            b[i, o + 19], b[i, o + 20], b[i, o + 21], b[i, o + 22], b[i, o + 23], b[i, o + 24],
            b[i, o + 25], b[i, o + 26], b[i, o + 27], b[i, o + 28], b[i, o + 29], b[i, o + 30],
            b[i, o + 31])


@_jit_rows
def row_clearance(b: NDArray[np.float64], i: int) -> float:
    """:func:`clearance` of row i of a batch buffer, m."""
    return _clearance(_load_row(b, i), load_params(b, i))


def _row_integrator(hot: Callable[..., Vec], step: Callable[..., Vec], load: Callable[..., ParamVec],
                    rates: Callable[[ParamVec], tuple[float, float, float, float]]
                    ) -> Callable[[NDArray[np.float64], int, float, int, bool], None]:
    """The body of :func:`advance_row` for one model: its RK4 step at the hot site (``hot``: the
    step of every substep, inlined or called) and in the contact search (``step``: a compiled
    function that is called, not inlined: :func:`_rk4_call` or :func:`_rk4_k_call`), its parameter
    loader and its rate coefficients (compile-time constants of the closure). One body serves both
    models, and each compiled function holds only its own model's arithmetic: compiling both
    models' inlined right-hand sides into one function took five times as long."""

    def advance_model_row(b: NDArray[np.float64], i: int, h: float, nsub: int,
                          land: bool) -> None:
        p = load(b, i)
        rc = rates(p)
        u0 = b[i, B_U]
        u1 = b[i, B_U + 1]
        u2 = b[i, B_U + 2]
        t = b[i, B_T]
        v = _load_row(b, i)
        status = FLYING
        if not (math.isfinite(t) and _finite(v)):
            b[i, B_STATUS] = NUMERICAL_ERROR
            return
        # The lowest point is at least z - R - r above the bottom: far from it, skip the exact test.
        near = p[_R] + p[_r]
        for _ in range(nsub):
            k = _subdivision(v, rc, h)
            while status == FLYING:
                if k > MAX_SUBDIVISION:
                    status = NUMERICAL_ERROR
                    break
                # Try the substep as k steps of h/k. The rate bound is read at the start of each step;
                # a step that ends where the bound asks for finer steps (the torus spun up, or drag
                # grew from rest) is not trusted: the substep is redone with twice as many steps.
                hk = h / k
                w = v
                tw = t
                redo = False
                for _i in range(k):
                    wn = hot(tw, w, p, u0, u1, u2, hk)
                    if _subdivision(wn, rc, hk) > 1:
                        redo = True
                        break
                    if land and wn[12] <= near and _clearance(wn, p) <= 0.0:
                        # Contact inside this step: the root of g(s) = clearance after an RK4 step of
                        # length s from the state before, by the Illinois variant of regula falsi
                        # (superlinear, and it keeps the bracket: g(lo) > 0 >= g(hi)), falling back
                        # to bisection where the secant point is not strictly inside the bracket.
                        # g(0) > 0: the step started above the bottom (flying). The contact state is
                        # the one at hi, touching or just past contact, as bisection gave it, in
                        # ~8 RK4 steps instead of ~53.
                        lo = 0.0
                        glo = _clearance(w, p)
                        hi = hk
                        ghi = _clearance(wn, p)
                        side = 0
                        tol = CONTACT_TOL * hk
                        for _b in range(CONTACT_ITERS):
                            if hi - lo <= tol or ghi == 0.0:
                                break
                            mid = hi - ghi * ((hi - lo) / (ghi - glo))
                            if not (lo < mid < hi):
                                mid = 0.5 * (lo + hi)
                                if mid <= lo or mid >= hi:
                                    break
                            g = _clearance(step(tw, w, p, u0, u1, u2, mid), p)
                            if g <= 0.0:
                                hi = mid
                                ghi = g
                                if side < 0:  # hi moved twice running: halve the stale end's value
                                    glo *= 0.5
                                side = -1
                            else:
                                lo = mid
                                glo = g
                                if side > 0:
                                    ghi *= 0.5
                                side = 1
                        w = step(tw, w, p, u0, u1, u2, hi)
                        tw += hi
                        status = LANDED
                        break
                    w = wn
                    tw += hk
                if redo:
                    k *= 2
                    continue
                v = w
                t = tw
                break
            if status != FLYING:
                break
        # Non-finite values propagate through every later stage (and make the step check above ask for
        # ever finer steps), so one test per call suffices; the row then keeps the state it had when
        # the call began.
        if status == NUMERICAL_ERROR or not _finite(v):
            b[i, B_STATUS] = NUMERICAL_ERROR
            return
        for j in range(N_STATE):
            b[i, j] = v[j]
        b[i, B_T] = t
        b[i, B_STATUS] = status

    return advance_model_row


@_jit_rows
def _rk4_call(t: float, y: Vec, p: Params, u0: float, u1: float, u2: float, h: float) -> Vec:
    """:func:`_rk4` as a function call: the row integrator's three uses share one compiled copy
    (inlined at each, the scalar path took twice as long to compile, ~16 s more of a first step's
    CPU, and ran no faster; the block path inlines the whole RK4 step in its lane loop,
    :func:`_block_step_of`, where the lanes are vectorised)."""
    return _rk4(t, y, p, u0, u1, u2, h)


@_jit_rows
def _rk4_k_call(t: float, y: Vec, p: Params, u0: float, u1: float, u2: float, h: float) -> Vec:
    """:func:`_rk4_k` as a function call, as :func:`_rk4_call` is of :func:`_rk4`."""
    return _rk4_k(t, y, p, u0, u1, u2, h)


# Two builds of the paper model's row integrator. The envs' (kkgym.envs.integrators) calls the RK4
# step everywhere, and that step calls one compiled right-hand side (_rk4_lean): their first step
# compiles in about half the CPU time. The kernel's own API
# (advance_row, hence advance, advance_parallel and the general integrators) inlines it at the hot
# site, the step tried in every substep (the contact search keeps the call): ~10 % faster per
# step, for long simulations, at ~8 s more CPU on the first call that compiles it. The same IEEE
# operations in the same order either way, so the same numbers (tests/envs/test_integrators.py).
_advance_row_paper = _jit_rows(_row_integrator(_rk4_lean, _rk4_lean, load_params,
                                               _rate_coefficients))
_advance_row_paper_inlined = _jit_rows(_row_integrator(_rk4, _rk4_call, load_params,
                                                       _rate_coefficients))
_advance_row_kirchhoff = _jit_rows(_row_integrator(_rk4_k_call, _rk4_k_call, load_params_all,
                                                   _rate_coefficients_k))


@_jit_rows
def advance_row(b: NDArray[np.float64], i: int, h: float, nsub: int, land: bool) -> None:
    """Advance row i of a batch buffer in place by nsub substeps of h, or until contact (either
    model: the row's packed P.MODEL chooses)."""
    if b[i, B_P + _MODEL] != 0.0:
        _advance_row_kirchhoff(b, i, h, nsub, land)
    else:
        _advance_row_paper_inlined(b, i, h, nsub, land)


# ----- the vectorised block path -------------------------------------------------------------------
# Rows are stepped LANES at a time through a small workspace laid out lane-minor (quantity j of lane
# l at ws[j * LANES + l]), so the loop over lanes is one LLVM turns into AVX2 code: every access is
# at a compile-time offset from one pointer, so no aliasing checks are needed. Each substep, each
# lane takes the k RK4 steps advance_row would take (k from the same rate bound, up to BLOCK_K);
# lanes needing fewer idle while the others finish. A lane leaves the block path at the first
# substep where it needs more than BLOCK_K steps, where a step ends needing a finer one, or where
# a step ends touching the bottom: it is then finished by :func:`advance_row` from the state at the
# start of that substep (which locates the contact). Both paths do the same IEEE operations in the
# same order, so every row gets bit for bit what :func:`advance_row` alone gives it (tests/physics/
# test_block_path.py checks this, fallbacks included).
LANES = 8
#: Most RK4 steps per substep on the block path.
BLOCK_K = 4
_WT = N_STATE  # time
_WP = _WT + 1  # packed params of the paper model, N_PAPER_PARAMS rows
_WU = _WP + N_PAPER_PARAMS  # torque, 3 rows
_WRC = _WU + 3  # rate coefficients of _subdivision, 4 rows
_WNEAR = _WRC + 4  # R + r: below this height contact is possible (the exact test is made there)
_WACT = _WNEAR + 1  # 1.0 while the lane is on the block path
_WFAIL = _WACT + 1  # the substep at which it left (nsub if it never did)
_WY0 = _WFAIL + 1  # state at the start of the substep, N_STATE rows
_WT0 = _WY0 + N_STATE  # time at the start of the substep
_WK = _WT0 + 1  # RK4 steps this substep
_WHK = _WK + 1  # their length, h / k
_WROWS = _WHK + 1
#: Floats of scratch space a block needs.
WORKSPACE = _WROWS * LANES
#: Fewer rows than this in a block are stepped by advance_row directly (a block costs LANES rows).
MIN_BLOCK_ROWS = 4


@_jit_rows
def _lane_state(ws: NDArray[np.float64], o: int) -> Vec:
    W = LANES
    return (ws[o], ws[o + W], ws[o + 2 * W], ws[o + 3 * W], ws[o + 4 * W], ws[o + 5 * W],
            ws[o + 6 * W], ws[o + 7 * W], ws[o + 8 * W], ws[o + 9 * W], ws[o + 10 * W],
            ws[o + 11 * W], ws[o + 12 * W])


@_jit_rows
def _lane_p(ws: NDArray[np.float64], L: int) -> Params:
    W = LANES
    o = _WP * W + L
    return (ws[o], ws[o + W], ws[o + 2 * W], ws[o + 3 * W], ws[o + 4 * W], ws[o + 5 * W],
            ws[o + 6 * W], ws[o + 7 * W], ws[o + 8 * W], ws[o + 9 * W], ws[o + 10 * W],
            ws[o + 11 * W], ws[o + 12 * W], ws[o + 13 * W], ws[o + 14 * W], ws[o + 15 * W],
            ws[o + 16 * W])


@_jit_rows
def _lane_rc(ws: NDArray[np.float64], L: int) -> tuple[float, float, float, float]:
    W = LANES
    r = _WRC * W + L
    return (ws[r], ws[r + W], ws[r + 2 * W], ws[r + 3 * W])


@_jit_rows
def _block_begin(ws: NDArray[np.float64], h: float, s: float) -> int:
    """Start substep s: per lane, k as advance_row computes it, h / k, and the state to go back to.
    Returns the largest k among the lanes still on the path (0 if none)."""
    W = LANES
    for L in range(W):
        y = _lane_state(ws, L)
        x = _step_x(y, _lane_rc(ws, L), h)
        # _subdivision's k, as a float: 1, ceil(x), or more than BLOCK_K (also for NaN).
        kf = 1.0 if x <= 1.0 else (math.ceil(x) if x <= BLOCK_K else BLOCK_K + 1.0)
        act = ws[_WACT * W + L] > 0.0
        stay = act and kf <= BLOCK_K
        ws[_WK * W + L] = kf
        ws[_WHK * W + L] = h / kf
        for j in range(N_STATE):
            ws[(_WY0 + j) * W + L] = y[j]
        ws[_WT0 * W + L] = ws[_WT * W + L]
        ws[_WACT * W + L] = 1.0 if stay else 0.0
        f = _WFAIL * W + L
        ws[f] = s if (act and not stay) else ws[f]
    kmax = 0.0
    for L in range(W):
        if ws[_WACT * W + L] > 0.0 and ws[_WK * W + L] > kmax:
            kmax = ws[_WK * W + L]
    return int(kmax)


@_jit_inline
def _f_fixed(t: float, y: Vec, p: Params, u0: float, u1: float, u2: float) -> Vec:
    """:func:`_f` with ``fixed``: for blocks whose lanes all have FIXED memory."""
    return _f(t, y, p, u0, u1, u2, True)


#: :func:`_rk4` of :func:`_f_fixed`, for :func:`_block_step_fixed`.
_rk4_fixed = _jit_inline(_rk4_of(_f_fixed))


def _block_step_of(rk4: Callable[..., Vec]) -> Callable[..., None]:
    """``step(ws, m, s, land)``: RK4 step m of the current substep s in every lane with k > m (the
    others are unchanged), the RK4 step ``rk4`` (a compile-time constant of the closure).

    Lane-outer: the whole RK4 step of a lane is one iteration of the lane loop, which LLVM
    vectorises, with the state and the slopes in registers. Stage-outer instead (one copy of the
    right-hand side, the slopes kept in the workspace) compiles ~2 s faster (3.1 against 5.3 s by
    numba's pass timings) but cost +4.8 % of the 1024-env step's instructions
    (``benchmarks/instructions.py``). With the loop's helpers (:func:`_lane_state`, :func:`_axpy`,
    ...) compiled once and inlined by LLVM (the note above :func:`_load`), this step compiles
    faster than the stage-outer one did with helpers inlined by numba (7.0 s; docs/robustness.md,
    "The compile cache")."""

    def step(ws: NDArray[np.float64], m: float, s: float, land: bool) -> None:
        W = LANES
        for L in range(W):
            y = _lane_state(ws, L)
            p = _lane_p(ws, L)
            t = ws[_WT * W + L]
            hk = ws[_WHK * W + L]
            u = _WU * W + L
            wn = rk4(t, y, p, ws[u], ws[u + W], ws[u + 2 * W], hk)
            x = _step_x(wn, _lane_rc(ws, L), hk)
            on = ws[_WACT * W + L] > 0.0 and m < ws[_WK * W + L]
            # Below R + r contact is possible: the lane stays only while its exact clearance is
            # positive (where advance_row would go on too); at contact the scalar path redoes the
            # substep and locates it.
            good = x <= 1.0 and not (land and wn[12] <= ws[_WNEAR * W + L]
                                     and _clearance(wn, p) <= 0.0)
            keep = on and good
            fail = on and not good
            for j in range(N_STATE):
                ws[j * W + L] = wn[j] if keep else (ws[(_WY0 + j) * W + L] if fail else y[j])
            ws[_WT * W + L] = t + hk if keep else (ws[_WT0 * W + L] if fail else t)
            ws[_WACT * W + L] = 0.0 if fail else ws[_WACT * W + L]
            f = _WFAIL * W + L
            ws[f] = s if fail else ws[f]

    return step


#: The block step for blocks with an ELAPSED-memory lane (the added-mass factor per lane and stage).
_block_step = _jit_rows(_block_step_of(_rk4))
#: ... for blocks whose lanes all have FIXED memory (the default torus).
_block_step_fixed = _jit_rows(_block_step_of(_rk4_fixed))


def _block_integrator(row: Callable[..., None], any_memory: bool,
                      step_any: Callable[..., None]) -> Callable[..., None]:
    """The block path for rows of the paper model: :func:`_advance_block`'s body with ``row`` (the
    scalar path that finishes the lanes that leave the block path) and, when ``any_memory``,
    ``step_any`` (:func:`_block_step`) for blocks with an ELAPSED-memory lane. Without
    ``any_memory`` such a block is stepped row by row on ``row`` (the same numbers) and only
    :func:`_block_step_fixed` is compiled in: compile only what the rows need (issue 16)."""

    def advance_block(b: NDArray[np.float64], rows: NDArray[np.int64], start: int, cnt: int,
                      h: float, nsub: int, land: bool, ws: NDArray[np.float64]) -> None:
        """Rows rows[start:start + cnt] (cnt <= LANES, all FLYING) by nsub substeps, as row."""
        fixed = True
        for L in range(cnt):
            fixed = fixed and b[rows[start + L], B_P + _TAU] >= 0.0
        if not (fixed or any_memory):
            for L in range(cnt):
                row(b, rows[start + L], h, nsub, land)
            return
        W = LANES
        for L in range(W):
            i = rows[start + L] if cnt > L else rows[start]  # idle lanes copy lane 0 (and are ignored)
            for j in range(N_STATE):
                ws[j * W + L] = b[i, j]
            t = b[i, B_T]
            ws[_WT * W + L] = t
            for j in range(N_PAPER_PARAMS):
                ws[(_WP + j) * W + L] = b[i, B_P + j]
            for j in range(3):
                ws[(_WU + j) * W + L] = b[i, B_U + j]
            rc = _rate_coefficients(load_params(b, i))
            for j in range(4):
                ws[(_WRC + j) * W + L] = rc[j]
            ws[_WNEAR * W + L] = b[i, B_P + _R] + b[i, B_P + _r]
            ok = cnt > L and math.isfinite(t) and _finite(_load_row(b, i))
            ws[_WACT * W + L] = 1.0 if ok else 0.0
            ws[_WFAIL * W + L] = float(nsub) if ok else 0.0
        for s in range(nsub):
            kmax = _block_begin(ws, h, float(s))
            if kmax == 0:
                break
            for m in range(kmax):
                if fixed:
                    _block_step_fixed(ws, float(m), float(s), land)
                else:
                    step_any(ws, float(m), float(s), land)
        for L in range(cnt):
            i = rows[start + L]
            fail = int(ws[_WFAIL * W + L])
            v = _lane_state(ws, L)
            t = ws[_WT * W + L]
            if fail >= nsub:
                if _finite(v):
                    for j in range(N_STATE):
                        b[i, j] = v[j]
                    b[i, B_T] = t
                else:  # as advance_row: the row keeps the state it had when the call began
                    b[i, B_STATUS] = NUMERICAL_ERROR
                continue
            if fail == 0:
                row(b, i, h, nsub, land)
                continue
            # Finish on the scalar path from the start of substep `fail`; after a numerical error the
            # row gets back the state it had when the call began, as advance_row would leave it.
            y0 = _load_row(b, i)
            t0 = b[i, B_T]
            for j in range(N_STATE):
                b[i, j] = v[j]
            b[i, B_T] = t
            row(b, i, h, nsub - fail, land)
            if b[i, B_STATUS] == NUMERICAL_ERROR:
                for j in range(N_STATE):
                    b[i, j] = y0[j]
                b[i, B_T] = t0

    return advance_block


def _listed_integrator(row: Callable[..., None]) -> Callable[..., None]:
    """``integrate(b, rows, start, cnt, h, nsub, land, ws)``: ``row`` (the scalar path) of each of
    rows[start:start + cnt] (all FLYING) in turn; ws is unused (:func:`advance_chunk`'s scratch)."""

    def integrate(b: NDArray[np.float64], rows: NDArray[np.int64], start: int, cnt: int,
                  h: float, nsub: int, land: bool, ws: NDArray[np.float64]) -> None:
        for k in range(start, start + cnt):
            row(b, rows[k], h, nsub, land)

    return integrate


def _chunk_integrator(row: Callable[..., None], block: Callable[..., None],
                      any_model: bool) -> Callable[..., None]:
    """``integrate(b, rows, start, cnt, h, nsub, land, ws)`` over rows[start:start + cnt]
    (cnt <= LANES, all FLYING): on ``block`` (the vectorised block path) when there are at least
    MIN_BLOCK_ROWS of them, else on ``row`` (the scalar path) one by one. With ``any_model`` the
    rows may be of either model, and a chunk holding a Kirchhoff row takes the scalar path. ws is a
    scratch array of WORKSPACE floats."""

    def integrate(b: NDArray[np.float64], rows: NDArray[np.int64], start: int, cnt: int,
                  h: float, nsub: int, land: bool, ws: NDArray[np.float64]) -> None:
        scalar = cnt < MIN_BLOCK_ROWS
        if any_model:
            for k in range(start, start + cnt):
                scalar = scalar or b[rows[k], B_P + _MODEL] != 0.0
        if scalar:
            for k in range(start, start + cnt):
                row(b, rows[k], h, nsub, land)
        else:
            block(b, rows, start, cnt, h, nsub, land, ws)

    return integrate


# Each integrator family compiles only its rows' code (issue 16: a first step compiles what it
# needs). The block path exists for the paper model only; "fixed" promises FIXED memory in every row.
#: Rows of either model, either memory: the general block path (the rows' P.MODEL and TAU choose).
_advance_block = _jit_rows(_block_integrator(advance_row, True, _block_step))
#: ... of the paper model, FIXED memory (the default torus): only _block_step_fixed compiled in.
_advance_block_paper_fixed = _jit_rows(_block_integrator(_advance_row_paper, False,
                                                         _block_step_fixed))
#: ... of the paper model, either memory.
_advance_block_paper = _jit_rows(_block_integrator(_advance_row_paper, True, _block_step))

_listed_paper = _jit_rows(_listed_integrator(_advance_row_paper))
_listed_kirchhoff = _jit_rows(_listed_integrator(_advance_row_kirchhoff))
#: :func:`_listed_integrator` of :func:`advance_row`: rows of either model on the scalar path.
advance_listed = _jit_rows(_listed_integrator(advance_row))
#: :func:`_chunk_integrator` over rows of any model: the kernel's own (advance, advance_parallel).
advance_chunk = _jit_rows(_chunk_integrator(advance_row, _advance_block, True))
advance_chunk.__doc__ = _chunk_integrator.__doc__

#: Integrators by the kind of rows they serve (Engine picks one by its tori, see :func:`kind_of`):
#: kind -> (scalar path, the path of a vector step). Each is integrate(b, rows, start, cnt, h,
#: nsub, land, ws) as :func:`advance_chunk`, and each gives every row the numbers advance_row gives
#: it (tests/physics/test_block_path.py).
INTEGRATORS: dict[str, tuple[Callable[..., None], Callable[..., None]]] = {
    "paper-fixed": (_listed_paper, _jit_rows(_chunk_integrator(
        _advance_row_paper, _advance_block_paper_fixed, False))),
    "paper": (_listed_paper, _jit_rows(_chunk_integrator(
        _advance_row_paper, _advance_block_paper, False))),
    "kirchhoff": (_listed_kirchhoff, _listed_kirchhoff),
    "any": (advance_listed, advance_chunk),
}


def kind_of(model_is_kirchhoff: bool, elapsed_memory: bool) -> str:
    """The key of :data:`INTEGRATORS` serving rows of one torus."""
    if model_is_kirchhoff:
        return "kirchhoff"
    return "paper" if elapsed_memory else "paper-fixed"


def union_kind(a: str, b: str) -> str:
    """The key of :data:`INTEGRATORS` serving rows of both kinds."""
    if a == b:
        return a
    if "kirchhoff" in (a, b) or "any" in (a, b):
        return "any"
    return "paper"


@_jit
def flying_rows(b: NDArray[np.float64]) -> NDArray[np.int64]:
    """Indices of the FLYING rows of a batch buffer, in order."""
    n = b.shape[0]
    rows = np.empty(n, dtype=np.int64)
    m = 0
    for i in range(n):  # branch-free: every row is written, only FLYING ones are kept
        rows[m] = i
        m += b[i, B_STATUS] == FLYING
    return rows[:m]


@_jit
def advance_rows(b: NDArray[np.float64], rows: NDArray[np.int64], h: float, nsub: int,
                 land: bool) -> None:
    """:func:`advance` of the listed rows (each FLYING, each listed once), in one thread."""
    m = rows.shape[0]
    ws = np.empty(WORKSPACE)
    for c in range(0, m, LANES):
        advance_chunk(b, rows, c, min(LANES, m - c), h, nsub, land, ws)


@_jit
def advance(b: NDArray[np.float64], h: float, nsub: int, land: bool) -> None:
    """Advance a batch buffer b (N, B_WIDTH) in place by nsub RK4 substeps of h seconds.

    Rows whose status is not FLYING on entry are left alone. A row that touches the bottom (when
    ``land``) stops at the contact state and time with status LANDED; one whose state turns
    non-finite, or would need more than MAX_SUBDIVISION steps per substep, gets NUMERICAL_ERROR and
    keeps the state and time it had when the call began. Every row gets exactly the numbers
    :func:`advance_row` gives it alone (N = 1 is the single-state case); rows are stepped LANES at a
    time on the vectorised block path where that is faster.
    """
    if b.shape[0] < MIN_BLOCK_ROWS:  # no block: spare the two small allocations
        advance_scalar(b, h, nsub, land)
        return
    advance_rows(b, flying_rows(b), h, nsub, land)


@_jit_rows
def advance_scalar(b: NDArray[np.float64], h: float, nsub: int, land: bool) -> None:
    """:func:`advance` by :func:`advance_row` alone, one row after another: the reference the block
    path is tested against, bit for bit."""
    for i in range(b.shape[0]):
        if b[i, B_STATUS] == FLYING:
            advance_row(b, i, h, nsub, land)


@_jit_parallel
def advance_parallel(b: NDArray[np.float64], h: float, nsub: int, land: bool) -> None:
    """:func:`advance` with the blocks of rows shared among threads: same per-row code, same
    numbers. (The prange loop is here, not in a callee: a compiled caller of a parallel function
    must be parallel itself, kkgym._jit rule 1.)"""
    rows = flying_rows(b)
    m = rows.shape[0]
    nblk = (m + LANES - 1) // LANES
    for c in nb.prange(nblk):
        ws = np.empty(WORKSPACE)
        advance_chunk(b, rows, c * LANES, min(LANES, m - c * LANES), h, nsub, land, ws)


def new_buffer(n: int) -> NDArray[np.float64]:
    """A zeroed batch buffer of n rows (status FLYING)."""
    return np.zeros((n, B_WIDTH), dtype=np.float64)


#: Bytes of a cache line: where :func:`new_workspace` starts each block's scratch.
CACHE_LINE = 64


def new_workspace(blocks: int) -> NDArray[np.float64]:
    """Zeroed scratch for ``blocks`` blocks, (blocks, WORKSPACE) float64, each row starting on a
    cache line (:data:`CACHE_LINE` bytes).

    The block path's lane loops read and write LANES consecutive floats (one 64-byte line) per
    variable; NumPy starts a large array 16 bytes past a line, which splits every one of those
    accesses over two lines (the 1024-row block path, measured in-process and interleaved: 3-10 %
    slower). numba's own arrays (:func:`advance_rows`) are 32-byte aligned, which measured as fast
    as 64.
    """
    if not isinstance(blocks, (int, np.integer)) or blocks < 0:
        raise ValueError(f"blocks must be an integer >= 0, got {blocks!r}")
    n = int(blocks) * WORKSPACE
    flat = np.zeros(n + CACHE_LINE // 8)
    start = (-flat.ctypes.data % CACHE_LINE) // 8
    return flat[start:start + n].reshape(int(blocks), WORKSPACE)


def fast_advance() -> Callable[[NDArray[np.float64], float, int, bool], None]:
    """:func:`advance` without numba's type dispatch and without releasing the GIL (together about
    0.5 us of a call's overhead), for calls on a single state. Arguments must be exactly
    (C-contiguous float64 2-D, float, int, bool)."""
    sig = (nb.float64[:, ::1], nb.float64, nb.int64, nb.boolean)
    _advance_holding_gil.compile(sig)  # type: ignore[attr-defined]
    return _advance_holding_gil.overloads[sig].entry_point  # type: ignore[attr-defined, no-any-return]


# Compiled without nogil: for a call of a microsecond, releasing and retaking the GIL is ~0.1 us.
@njit(error_model="numpy")
def _advance_holding_gil(b: NDArray[np.float64], h: float, nsub: int, land: bool) -> None:
    advance(b, h, nsub, land)


def rhs_py(t: float, y: NDArray[np.float64], p: NDArray[np.float64],
           u: NDArray[np.float64]) -> NDArray[np.float64]:
    """The kernel's right-hand side as a plain function returning dy/dt (for solve_ivp and tests)."""
    out = np.empty(N_STATE)
    rhs(float(t), np.ascontiguousarray(y, dtype=np.float64), p, u, out)
    return out


