"""Convenience drivers of the kernel: build batch buffers, integrate for a duration, record paths.

These are thin Python loops over :func:`kkgym.physics.kernel.advance`; the environments call the
kernel directly.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from kkgym.physics import kernel
from kkgym.physics.params import TorusParams
from kkgym.physics.state import N_STATE

Array = NDArray[np.float64]
TorqueProgram = Callable[[float, Array], ArrayLike]
"""torque(t, y) -> body-frame torque (3,) in N m, held over one recording interval."""


def make_buffer(
    params: TorusParams | Sequence[TorusParams], states: ArrayLike, t0: float = 0.0,
    torque: ArrayLike = (0.0, 0.0, 0.0),
) -> Array:
    """A batch buffer (N, B_WIDTH) from states (N, 13) or (13,), params (one or N), torque (3,) or (N, 3)."""
    y = np.atleast_2d(np.asarray(states, dtype=np.float64))
    if y.shape[1] != N_STATE:
        raise ValueError(f"states must have {N_STATE} columns, got shape {y.shape}")
    n = y.shape[0]
    b = kernel.new_buffer(n)
    b[:, kernel.B_Y:kernel.B_Y + N_STATE] = y
    b[:, kernel.B_T] = t0
    b[:, kernel.B_U:kernel.B_U + 3] = np.broadcast_to(np.asarray(torque, dtype=np.float64), (n, 3))
    if isinstance(params, TorusParams):
        b[:, kernel.B_P:] = params.pack()
    else:
        if len(params) != n:
            raise ValueError(f"params must be one TorusParams or {n}, got {len(params)}")
        b[:, kernel.B_P:] = np.stack([p.pack() for p in params])
    return b


def integrate(
    params: TorusParams, y0: ArrayLike, duration: float, h: float,
    torque: ArrayLike = (0.0, 0.0, 0.0), land: bool = False, t0: float = 0.0,
) -> tuple[Array, float, int]:
    """Integrate one state for ``duration`` seconds with substep h (s), constant body torque (N m).

    Returns (state (13,), time s, status). ``duration`` must be a whole number of substeps.
    """
    if not (math.isfinite(h) and h > 0.0):
        raise ValueError(f"h must be finite and > 0, got {h!r}")
    n = round(duration / h)
    if n < 0 or not math.isclose(n * h, duration, rel_tol=1e-9, abs_tol=1e-12):
        raise ValueError(f"duration must be a non-negative multiple of h={h!r}, got {duration!r}")
    b = make_buffer(params, y0, t0, torque)
    kernel.advance(b, h, n, land)
    return b[0, :N_STATE].copy(), float(b[0, kernel.B_T]), int(b[0, kernel.B_STATUS])


def record(
    params: TorusParams, y0: ArrayLike, t_end: float, h: float, substeps: int,
    torque: TorqueProgram | None = None, land: bool = True,
) -> tuple[Array, Array, int]:
    """Record a path every ``substeps`` substeps of h until t_end, contact or a numerical error.

    Returns times (M,) s, states (M, 13) and the final status; the torque program is sampled at the
    start of each recording interval and held over it (a zero-order hold, like the env's control).
    """
    b = make_buffer(params, y0)
    ts = [0.0]
    ys = [b[0, :N_STATE].copy()]
    nsteps = math.ceil(t_end / (h * substeps) - 1e-9)
    for _ in range(nsteps):
        if torque is not None:
            b[0, kernel.B_U:kernel.B_U + 3] = torque(float(b[0, kernel.B_T]), b[0, :N_STATE])
        kernel.advance(b, h, substeps, land)
        ts.append(float(b[0, kernel.B_T]))
        ys.append(b[0, :N_STATE].copy())
        if b[0, kernel.B_STATUS] != kernel.FLYING:
            break
    return np.array(ts), np.array(ys), int(b[0, kernel.B_STATUS])
