"""Reference path for validation: the kernel's own right-hand side through scipy's DOP853.

Nothing here is fast; it exists so that the RK4 kernel can be checked against an independent,
adaptive, high-order integration of exactly the same equations (and so users can do the same).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp

from kkgym.physics import kernel
from kkgym.physics.params import TorusParams

Array = NDArray[np.float64]


def solve_reference(
    params: TorusParams | Array, y0: ArrayLike, t_eval: ArrayLike,
    torque: Callable[[float], ArrayLike] | ArrayLike = (0.0, 0.0, 0.0),
    rtol: float = 1e-12, atol: float = 1e-14, method: str = "DOP853", land: bool = False,
) -> tuple[Array, Array]:
    """Integrate y' = rhs(t, y) with solve_ivp; returns (t (M,), y (M, 13)).

    ``params`` is a TorusParams or an already packed vector (to test with modified coefficients);
    ``torque`` a constant (3,) N m or a function of t. With ``land`` the integration stops at contact
    (clearance = 0, located by solve_ivp's event root-finding) and the contact state is the last row.
    """
    p = params.pack() if isinstance(params, TorusParams) else np.asarray(params, dtype=np.float64)
    te = np.asarray(t_eval, dtype=np.float64)
    if callable(torque):
        tq = torque

        def f(t: float, y: Array) -> Array:
            return kernel.rhs_py(t, y, p, np.asarray(tq(t), dtype=np.float64))
    else:
        u = np.asarray(torque, dtype=np.float64)

        def f(t: float, y: Array) -> Array:
            return kernel.rhs_py(t, y, p, u)

    events = None
    if land:
        def contact(t: float, y: Array) -> float:
            return float(kernel.clearance(np.ascontiguousarray(y), p))
        contact.terminal = True  # type: ignore[attr-defined]
        contact.direction = -1  # type: ignore[attr-defined]
        events = [contact]
    sol = solve_ivp(f, (float(te[0]), float(te[-1])), np.asarray(y0, dtype=np.float64),
                    method=method, t_eval=te, rtol=rtol, atol=atol, events=events)
    if sol.status == -1:
        raise RuntimeError(f"reference integration failed: {sol.message}")
    t_out, y_out = sol.t, sol.y.T
    if land and sol.t_events[0].size:
        t_out = np.append(t_out, sol.t_events[0][0])
        y_out = np.vstack([y_out, sol.y_events[0][0]])
    return t_out, y_out
