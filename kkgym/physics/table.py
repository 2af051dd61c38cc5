"""Table 1 of the paper (Goren & O'Neill 1980): the torque coefficient g_xy of eq. (9).

g_xy is tabulated against x = D/d - 1 on [1.01, 100]. Between nodes we interpolate monotonically
(PCHIP in log x), which reproduces every node exactly and never overshoots; outside the table we refuse
rather than extrapolate.
"""

from __future__ import annotations

import math

from kkgym.physics import ppoly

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

#: The PCHIP interpolant of g_xy in log x, as scipy's ``PchipInterpolator(np.log(GXY_X), GXY_G)``
#: builds it (breakpoints ``.x`` and cubic coefficients ``.c``, highest power first), written out
#: so that ``import kkgym`` does not import scipy.interpolate (1-2 s); tests/physics/test_table.py
#: checks that both equal scipy's exactly and that g_xy agrees with scipy's evaluation bit for bit
#: (kkgym.physics.ppoly evaluates them as scipy does).
_LOG_X: tuple[float, ...] = (
    0.009950330853168092, 0.09531017980432493, 0.1823215567939546,
    0.3364722366212129, 0.47000362924573563, 0.5877866649021191,
    0.6931471805599453, 1.0986122886681098, 1.3862943611198906,
    1.6094379124341003, 1.791759469228055, 2.0794415416798357,
    2.302585092994046, 2.995732273553991, 3.6888794541139363,
    4.0943445622221, 4.382026634673881, 4.605170185988092,
)
_PCHIP_C: tuple[tuple[float, ...], ...] = (
    (
        0.0012971432182409908, 0.24033656997410682, 0.05191305164630251,
        -0.021739679520313297, 0.05556682565887121, 0.2597346911528782,
        0.0064390316134855805, -0.025244199909010143, -0.043327064719593515,
        0.00018358009988210435, -0.010149725006293986, -0.006361157440392793,
        0.0021844813902781946, 0.001507101393985168, 0.0015375683535150282,
        -0.0070927208393496855, -0.001428006698405971,
    ),
    (
        0.009088900383163515, -0.0118210139043903, 0.011591621379784462,
        0.03148332586348013, 0.0199549203532614, 0.006070094173747431,
        0.017873738549994238, 0.03157570829855075, 0.027719413419948553,
        0.009106897904111686, 0.00933963877343499, 0.005450220173766238,
        -0.000351775158200238, 0.001482220295341669, 0.004131113946206677,
        0.008329578243709914, 0.0051331464739303116,
    ),
    (
        -0.14488112865484337, -0.14330112018843438, -0.13989949568709817,
        -0.13262504196193267, -0.12537991399713697, -0.11836660217961634,
        -0.10843768728439067, -0.09076756448213902, -0.07886773785553515,
        -0.07296908053780367, -0.06963000568997005, -0.06677631582011206,
        -0.06529417703644658, -0.0626332189512195, -0.0584061510927884,
        -0.05429776824249023, -0.051266229051053346,
    ),
    (
        0.6485, 0.6362, 0.6238,
        0.6027, 0.5855, 0.5711,
        0.559, 0.5184, 0.4943,
        0.4776, 0.4646, 0.4451,
        0.4304, 0.3857, 0.3435,
        0.3206, 0.3055,
    ),
)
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
    return ppoly.evaluate(_LOG_X, _PCHIP_C, math.log(x))

