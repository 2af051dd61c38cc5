"""Table 1 of the paper (Goren & O'Neill 1980): the torque coefficient g_xy of eq. (9).

g_xy is tabulated against x = D/d - 1 on [1.01, 100]. Between nodes we interpolate monotonically
(PCHIP in log x), which reproduces every node exactly and never overshoots; outside the table we refuse
rather than extrapolate.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.interpolate import PchipInterpolator

#: Nodes x = D/d - 1 of Table 1.
GXY_X: tuple[float, ...] = (
    1.01, 1.1, 1.2, 1.4, 1.6, 1.8, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 20.0, 40.0, 60.0, 80.0, 100.0,
)
#: g_x = g_y at those nodes.
GXY_G: tuple[float, ...] = (
    0.6485, 0.6362, 0.6238, 0.6027, 0.5855, 0.5711, 0.5590, 0.5184, 0.4943,
    0.4776, 0.4646, 0.4451, 0.4304, 0.3857, 0.3435, 0.3206, 0.3055, 0.2943,
)
GXY_RANGE: tuple[float, float] = (GXY_X[0], GXY_X[-1])
#: Relative slack at the table's ends, for round-off only: D/d = 2.01 gives D/d - 1 =
#: 1.0099999999999998 in float64, which is the node 1.01, not a point outside the table.
END_RTOL = 1e-12

_interp = PchipInterpolator(np.log(np.asarray(GXY_X)), np.asarray(GXY_G), extrapolate=False)
_nodes = dict(zip(GXY_X, GXY_G, strict=True))


def snap_to_range(x: float) -> float:
    """x, moved onto the nearer end of Table 1's range when within END_RTOL of it; else x."""
    lo, hi = GXY_RANGE
    if lo * (1.0 - END_RTOL) <= x < lo:
        return lo
    if hi < x <= hi * (1.0 + END_RTOL):
        return hi
    return x


def g_xy(x: float) -> float:
    """g_xy at x = D/d - 1, -. Raises ValueError outside [1.01, 100] (beyond round-off)."""
    x = snap_to_range(float(x))
    lo, hi = GXY_RANGE
    if not (math.isfinite(x) and lo <= x <= hi):
        raise ValueError(f"D/d - 1 must lie in Table 1's range [{lo}, {hi}], got {x!r}")
    if x in _nodes:  # exact table values, not PCHIP's round-off through log/exp
        return _nodes[x]
    return float(_interp(math.log(x)))
