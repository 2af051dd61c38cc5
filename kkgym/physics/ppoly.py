"""Evaluation of a piecewise cubic written out as scipy builds it, without importing scipy.

kkgym's two interpolated tables (Table 1's g_xy in ``table.py``, the added masses in
``added_mass_table.py``) are scipy interpolants (``PchipInterpolator``, ``CubicSpline``) whose
breakpoints ``.x`` and coefficients ``.c`` are written out as literals, because importing
scipy.interpolate costs 1-2 s of every ``import kkgym``. :func:`evaluate` repeats the arithmetic of
scipy's ``PPoly.__call__`` (``scipy/interpolate/_ppoly.pyx``: ``find_interval``, then
``evaluate_poly1``) step for step, so the values are scipy's bit for bit (tested against scipy in
tests/physics/test_params.py and tests/physics/test_added_mass.py).
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence


def evaluate(breaks: Sequence[float], coefs: Sequence[Sequence[float]], t: float) -> float:
    """The piecewise polynomial at t, which must lie in [breaks[0], breaks[-1]]: the interval i with
    breaks[i] <= t < breaks[i + 1] (the last one at the right end), s = t - breaks[i], and
    sum_k coefs[k][i] s^(n-1-k) summed from the constant term up, the powers of s built up by
    products, as scipy sums them. ``coefs`` is scipy's ``.c`` (highest power first)."""
    i = min(bisect.bisect_right(breaks, t) - 1, len(breaks) - 2)
    s = t - breaks[i]
    res, z = 0.0, 1.0
    for k in range(len(coefs) - 1, -1, -1):
        res = res + coefs[k][i] * z
        z = z * s
    return res
