"""What both models and both paths of the kernel share: the state as a 13-tuple and its helpers,
the RK4 step's shape (:func:`_rk4_of`), the rate bound of the step subdivision, the clearance, the
status codes, the integration constants and the batch buffer's layout (:class:`Column`).

Parameter vectors are :meth:`kkgym.physics.params.TorusParams.pack` rows, indices in
:class:`kkgym.physics.params.P`; state indices are :class:`kkgym.physics.state.S`.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from kkgym._jit import jit_rows
from kkgym.physics.params import N_PAPER_PARAMS, N_PARAMS, P
from kkgym.physics.state import N_STATE, S, axis_cosine

Vec = tuple[float, float, float, float, float, float, float, float, float, float, float, float, float]
ParamVec = tuple[float, ...]  # N_PARAMS floats, indices P
#: Packed parameters: the (N_PARAMS,) vector, or the same values as a tuple (the hot loop's form).
Params = NDArray[np.float64] | ParamVec

#: Status codes written by the integrators (:func:`kkgym.physics.kernel.advance`).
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
#
# The state travels through the hot loop as a 13-tuple of floats: it stays in registers, and the
# compiler needs no aliasing analysis (array-based stages were 2x slower here).
#
# Which functions are inlined where. The small helpers (_load, _axpy, _lane_state, _step_x, ...) are
# jit_rows functions: numba compiles each once and LLVM inlines it into every caller when it links
# them (no call is left in the block path's machine code, which is the same as when numba inlined
# them). Inlined by numba instead (jit_inline), each call site was typed and lowered again: the
# block step compiled in about twice the time (7.0 against 3.1 s by numba's pass timings). Only the
# right-hand sides and the RK4 steps made of them are jit_inline: the block path's lane loop must
# hold their whole body for LLVM to vectorise it, and LLVM would not inline a body that large.


@jit_rows
def _load(y: NDArray[np.float64]) -> Vec:
    return (y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7], y[8], y[9], y[10], y[11], y[12])


@jit_rows
def _store(v: Vec, y: NDArray[np.float64]) -> None:
    for j in range(N_STATE):
        y[j] = v[j]


@jit_rows
def _axpy(y: Vec, a: float, k: Vec) -> Vec:
    """y + a k, elementwise."""
    return (y[0] + a * k[0], y[1] + a * k[1], y[2] + a * k[2], y[3] + a * k[3], y[4] + a * k[4],
            y[5] + a * k[5], y[6] + a * k[6], y[7] + a * k[7], y[8] + a * k[8], y[9] + a * k[9],
            y[10] + a * k[10], y[11] + a * k[11], y[12] + a * k[12])


@jit_rows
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


def _rk4_of(f: Callable[..., Vec]) -> Callable[..., Vec]:
    """One classical RK4 step of size h from (t, y) for the right-hand side ``f(t, y, p, u0, u1,
    u2)`` (a compile-time constant of the closure): every row-path RK4 step of the kernel is this
    body (the block path's too, :func:`kkgym.physics.kernel.blocks._block_step_of`, with the lanes
    vectorised), so all give the same numbers."""

    def rk4(t: float, y: Vec, p: Params, u0: float, u1: float, u2: float, h: float) -> Vec:
        k1 = f(t, y, p, u0, u1, u2)
        k2 = f(t + 0.5 * h, _axpy(y, 0.5 * h, k1), p, u0, u1, u2)
        k3 = f(t + 0.5 * h, _axpy(y, 0.5 * h, k2), p, u0, u1, u2)
        k4 = f(t + h, _axpy(y, h, k3), p, u0, u1, u2)
        return _rk4_combine(y, h / 6.0, k1, k2, k3, k4)

    return rk4


@jit_rows
def _clearance(y: Vec, p: Params) -> float:
    c = axis_cosine(y[6], y[7], y[8], y[9])
    s2 = 1.0 - c * c
    s = math.sqrt(s2) if s2 > 0.0 else 0.0
    return y[12] - p[_R] * s - p[_r]


@jit_rows
def clearance(y: NDArray[np.float64], p: NDArray[np.float64]) -> float:
    """Height of the lowest point of the torus above the bottom, z - R sin(theta) - r, m."""
    return _clearance(_load(y), p)


@jit_rows
def _step_x(y: Vec, rc: tuple[float, float, float, float], h: float) -> float:
    """The rate bound of :func:`_subdivision` times h / STEP_ANGLE: one RK4 step of h is enough
    exactly when this is <= 1 (NaN when the state is not finite)."""
    w = abs(y[3]) + abs(y[4]) + abs(y[5])
    rate = w * rc[0] + rc[1] + rc[2] * abs(y[2]) + rc[3] * (abs(y[0]) + abs(y[1]))
    return rate * h * (1.0 / STEP_ANGLE)


@jit_rows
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


@jit_rows
def _finite(y: Vec) -> bool:
    # inf * 0 and nan * 0 are nan, finite * 0 is 0; a tree of sums keeps the dependency chain short.
    a = (y[0] * 0.0 + y[1] * 0.0) + (y[2] * 0.0 + y[3] * 0.0)
    b = (y[4] * 0.0 + y[5] * 0.0) + (y[6] * 0.0 + y[7] * 0.0)
    c = (y[8] * 0.0 + y[9] * 0.0) + (y[10] * 0.0 + y[11] * 0.0)
    return (a + b) + (c + y[12] * 0.0) == 0.0


# ----- the batch buffer ----------------------------------------------------------------------------
# One float64 array (N, B_WIDTH) carries everything a step reads and writes, because each array
# argument costs ~0.15 us to pass from Python and the single env's whole step budget is ~2 us.
class Column(enum.IntEnum):
    """Columns of the batch buffer (row i, column Column.T: row i's time)."""

    Y = 0  # state, 13 columns (kkgym.physics.state.S)
    T = N_STATE  # time since release, s
    U = T + 1  # body torque held over the step (control + disturbance), 3 columns, N m
    STATUS = U + 3  # FLYING / LANDED / NUMERICAL_ERROR, stored as a float
    P = STATUS + 1  # packed parameters, N_PARAMS columns (kkgym.physics.params.P)


B_WIDTH = Column.P + N_PARAMS
# The column names the physics package exports.
B_Y, B_T, B_U, B_STATUS, B_P = Column.Y, Column.T, Column.U, Column.STATUS, Column.P
if N_PAPER_PARAMS != 17 or N_PARAMS != 32:  # load_params and load_params_all spell out each column
    raise ImportError(f"kernel.load_params is written for 17 (32) parameters, the layout has "
                      f"{N_PAPER_PARAMS} ({N_PARAMS})")


@jit_rows
def _load_row(b: NDArray[np.float64], i: int) -> Vec:
    return (b[i, 0], b[i, 1], b[i, 2], b[i, 3], b[i, 4], b[i, 5], b[i, 6], b[i, 7], b[i, 8],
            b[i, 9], b[i, 10], b[i, 11], b[i, 12])


@jit_rows
def load_params(b: NDArray[np.float64], i: int) -> ParamVec:
    """Row i's packed parameters as a tuple: the hot loop reads no array, and creates no view
    (views touch a shared reference count, which threads then fight over)."""
    o = B_P
    return (b[i, o], b[i, o + 1], b[i, o + 2], b[i, o + 3], b[i, o + 4], b[i, o + 5], b[i, o + 6],
            b[i, o + 7], b[i, o + 8], b[i, o + 9], b[i, o + 10], b[i, o + 11], b[i, o + 12],
            b[i, o + 13], b[i, o + 14], b[i, o + 15], b[i, o + 16])


@jit_rows
def load_params_all(b: NDArray[np.float64], i: int) -> ParamVec:
    """Row i's packed parameters, the Kirchhoff model's included (a tuple, as load_params)."""
    o = B_P
    return (b[i, o], b[i, o + 1], b[i, o + 2], b[i, o + 3], b[i, o + 4], b[i, o + 5], b[i, o + 6],
            b[i, o + 7], b[i, o + 8], b[i, o + 9], b[i, o + 10], b[i, o + 11], b[i, o + 12],
            b[i, o + 13], b[i, o + 14], b[i, o + 15], b[i, o + 16], b[i, o + 17], b[i, o + 18],
            b[i, o + 19], b[i, o + 20], b[i, o + 21], b[i, o + 22], b[i, o + 23], b[i, o + 24],
            b[i, o + 25], b[i, o + 26], b[i, o + 27], b[i, o + 28], b[i, o + 29], b[i, o + 30],
            b[i, o + 31])


@jit_rows
def row_clearance(b: NDArray[np.float64], i: int) -> float:
    """:func:`clearance` of row i of a batch buffer, m."""
    return _clearance(_load_row(b, i), load_params(b, i))


def new_buffer(n: int) -> NDArray[np.float64]:
    """A zeroed batch buffer of n rows (status FLYING)."""
    return np.zeros((n, B_WIDTH), dtype=np.float64)
