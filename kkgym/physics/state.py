"""Named state indices and orientation helpers (PHYSICS.md §1).

A state is a float64 vector of ``N_STATE = 13`` numbers: body-frame velocity U (m/s), body-frame
angular velocity Omega (rad/s), the unit quaternion q = (w, x, y, z) taking body to world, and the world
position x (m, z up, bottom at z = 0). A batch is an array of shape (N, 13).
"""

from __future__ import annotations

import enum
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from kkgym._jit import jit_inline


class S(enum.IntEnum):
    """Indices into a state vector."""

    V1 = 0  # body-frame velocity, m/s
    V2 = 1
    V3 = 2
    W1 = 3  # body-frame angular velocity, rad/s
    W2 = 4
    W3 = 5
    QW = 6  # unit quaternion, body -> world
    QX = 7
    QY = 8
    QZ = 9
    X = 10  # world position, m
    Y = 11
    Z = 12


N_STATE = len(S)
VEL = slice(S.V1, S.V3 + 1)
OMEGA = slice(S.W1, S.W3 + 1)
QUAT = slice(S.QW, S.QZ + 1)
POS = slice(S.X, S.Z + 1)


def quat_mul(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Hamilton product a (x) b of quaternions (w, x, y, z), shape (..., 4)."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_from_axis_angle(axis: ArrayLike, angle: float) -> NDArray[np.float64]:
    """Quaternion of a rotation by ``angle`` (rad) about ``axis`` (any length > 0)."""
    a = np.asarray(axis, dtype=np.float64)
    n = float(np.linalg.norm(a))
    if not n > 0.0:
        raise ValueError(f"axis must be non-zero, got {axis!r}")
    s = math.sin(angle / 2.0)
    return np.array([math.cos(angle / 2.0), *(s * a / n)])


def quat_from_tilt(tilt: float, azimuth: float = 0.0, spin_angle: float = 0.0) -> NDArray[np.float64]:
    """Orientation whose symmetry axis e3 is tilted by ``tilt`` (rad) from the vertical, leaning toward
    the world azimuth ``azimuth`` (rad from +x), after a rotation ``spin_angle`` (rad) about e3:
    q = q_z(azimuth) (x) q_y(tilt) (x) q_z(spin_angle)."""
    qz = quat_from_axis_angle((0.0, 0.0, 1.0), azimuth)
    qy = quat_from_axis_angle((0.0, 1.0, 0.0), tilt)
    qs = quat_from_axis_angle((0.0, 0.0, 1.0), spin_angle)
    return quat_mul(quat_mul(qz, qy), qs)


def rotation_rows(qw: Any, qx: Any, qy: Any, qz: Any) -> tuple[Any, ...]:
    """The entries of R(q), body -> world, row by row (r00, r01, r02, r10, ..., r22), for a unit
    quaternion. Plain arithmetic on floats or arrays: the one copy of these formulas, shared by the
    numpy helpers here and, compiled (:data:`rotation`), by the kernel and the environments."""
    return (
        1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy - qw * qz), 2.0 * (qx * qz + qw * qy),
        2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qx * qx + qz * qz), 2.0 * (qy * qz - qw * qx),
        2.0 * (qx * qz - qw * qy), 2.0 * (qy * qz + qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy),
    )


def axis_cos(qw: Any, qx: Any, qy: Any, qz: Any) -> Any:
    """|e3 . z| = |R_33| of q / |q|, q of any length: the cosine of the tilt (either face down).
    Plain arithmetic on floats or arrays, compiled as :data:`axis_cosine`."""
    n2 = qw * qw + qx * qx + qy * qy + qz * qz
    return abs(1.0 - 2.0 * (qx * qx + qy * qy) / n2)


#: :func:`rotation_rows` and :func:`axis_cos` for compiled code (inlined where they are called).
rotation = jit_inline(rotation_rows)
axis_cosine = jit_inline(axis_cos)


def rotation_matrix(q: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrix R(q), body -> world, shape (..., 3, 3); q need not be normalised."""
    qa: NDArray[np.float64] = np.asarray(q, dtype=np.float64)
    qa = qa / np.linalg.norm(qa, axis=-1, keepdims=True)
    r = rotation_rows(*np.moveaxis(qa, -1, 0))
    return np.stack([np.stack(r[0:3], axis=-1), np.stack(r[3:6], axis=-1),
                     np.stack(r[6:9], axis=-1)], axis=-2)


def tilt_of(q: ArrayLike) -> NDArray[np.float64] | float:
    """Tilt theta in [0, pi/2] rad: angle between e3 and the vertical, either face (cos = |e3 . z|)."""
    qa: NDArray[np.float64] = np.asarray(q, dtype=np.float64)
    out = np.arccos(np.clip(axis_cos(*np.moveaxis(qa, -1, 0)), 0.0, 1.0))
    return float(out) if out.ndim == 0 else out


def make_state(
    velocity: ArrayLike = (0.0, 0.0, 0.0),
    omega: ArrayLike = (0.0, 0.0, 0.0),
    quat: ArrayLike = (1.0, 0.0, 0.0, 0.0),
    position: ArrayLike = (0.0, 0.0, 0.0),
) -> NDArray[np.float64]:
    """A state vector from its parts (body-frame velocity and angular velocity, q, world position)."""
    y = np.empty(N_STATE, dtype=np.float64)
    y[VEL] = velocity
    y[OMEGA] = omega
    q = np.asarray(quat, dtype=np.float64)
    n = float(np.linalg.norm(q))
    if not (math.isfinite(n) and n > 0.0):
        raise ValueError(f"quat must be a finite non-zero quaternion, got {quat!r}")
    y[QUAT] = q / n
    y[POS] = position
    if not np.all(np.isfinite(y)):
        raise ValueError(f"state must be finite, got {y!r}")
    return y
