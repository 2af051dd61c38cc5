"""TorusParams, Table 1 and the derived quantities (PHYSICS.md §1–§3, §5)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from kkgym.physics import table
from kkgym.physics.params import (
    EPS_MAX_T3,
    N_PARAMS,
    PRESETS,
    InertiaModel,
    MemoryMode,
    P,
    TorqueModel,
    TorusParams,
    preset,
)

# Table 1 of the paper, typed in again here (not imported) so that a typo in table.py is caught.
TABLE1 = {
    1.01: 0.6485, 1.1: 0.6362, 1.2: 0.6238, 1.4: 0.6027, 1.6: 0.5855, 1.8: 0.5711, 2.0: 0.5590,
    3.0: 0.5184, 4.0: 0.4943, 5.0: 0.4776, 6.0: 0.4646, 8.0: 0.4451, 10.0: 0.4304, 20.0: 0.3857,
    40.0: 0.3435, 60.0: 0.3206, 80.0: 0.3055, 100.0: 0.2943,
}


# ----- Table 1 ------------------------------------------------------------------------------------

@pytest.mark.parametrize("x,g", sorted(TABLE1.items()))
def test_table_nodes_reproduced_exactly(x: float, g: float) -> None:
    assert table.g_xy(x) == g


def test_interpolation_is_monotone_and_bracketed_between_nodes() -> None:
    xs = sorted(TABLE1)
    for x0, x1 in itertools.pairwise(xs):
        grid = np.geomspace(x0, x1, 101)
        vals = np.array([table.g_xy(x) for x in grid])
        assert np.all(np.diff(vals) <= 0.0)  # Table 1 decreases; PCHIP must not overshoot
        assert vals.max() <= TABLE1[x0] and vals.min() >= TABLE1[x1]
        assert TABLE1[x1] < table.g_xy(math.sqrt(x0 * x1)) < TABLE1[x0]


def test_written_out_pchip_is_scipys() -> None:
    """table.py writes scipy's PCHIP interpolant out (so that importing kkgym needs no scipy): its
    breakpoints and coefficients must be scipy's exactly, and its evaluation scipy's bit for bit,
    at random points, at the midpoints and next to every node (both sides)."""
    from scipy.interpolate import PchipInterpolator

    ref = PchipInterpolator(np.log(np.asarray(table.GXY_X)), np.asarray(table.GXY_G),
                            extrapolate=False)
    assert np.array_equal(ref.x, np.asarray(table._LOG_X))
    assert np.array_equal(ref.c, np.asarray(table._PCHIP_C))
    lo, hi = table.GXY_RANGE
    xs = list(np.exp(np.random.default_rng(0).uniform(math.log(lo), math.log(hi), 5000)))
    for x0, x1 in itertools.pairwise(table.GXY_X):
        xs += [math.sqrt(x0 * x1), np.nextafter(x0, np.inf), np.nextafter(x1, -np.inf)]
    for x in xs:
        x = float(x)
        if x in TABLE1:
            continue
        assert table.g_xy(x) == float(ref(math.log(x))), x


def test_import_kkgym_imports_no_scipy_subpackage() -> None:
    """scipy.interpolate and scipy.special cost 1-2 s to import; ``import kkgym`` and ``gym.make``
    must not pay it. numba itself imports the top-level ``scipy``, so the scipy modules loaded
    must be exactly those that ``import numba`` loads."""
    import subprocess
    import sys

    listing = "print(sorted(m for m in sys.modules if m.split('.')[0] == 'scipy'))\n"
    kk = ("import sys, gymnasium as gym, numpy as np, kkgym\n"
          "env = gym.make('FallingTorus-v0')\n" + listing)
    nb = "import sys, numba\n" + listing
    out = [subprocess.run([sys.executable, "-c", c], check=True, capture_output=True,
                          text=True).stdout for c in (kk, nb)]
    assert "interpolate" not in out[0] and "special" not in out[0], out[0]
    assert out[0] == out[1]


@pytest.mark.parametrize("x", [1.0, 1.0099, 100.01, 1e3, math.nan, math.inf, -2.0])
def test_out_of_table_raises(x: float) -> None:
    with pytest.raises(ValueError, match="D/d - 1"):
        table.g_xy(x)


@pytest.mark.parametrize("D,d", [(0.05, 0.0249), (0.05, 0.00049), (1.0, 0.005)])
def test_params_out_of_table_raise_naming_D_over_d(D: float, d: float) -> None:
    with pytest.raises(ValueError, match=r"D/d - 1.*D=.*d="):
        TorusParams(D=D, d=d)
    # The slender-body torques need no table, so the same geometry is accepted there.
    assert TorusParams(D=D, d=d, torque_model=TorqueModel.SLENDER_BODY).c1 > 0


def test_params_at_table_ends_are_accepted() -> None:
    # 2.01 / 1.0 - 1 = 1.0099999999999998 in float64: round-off at an end is the end node.
    assert TorusParams(D=2.01, d=1.0).g_xy == 0.6485
    assert TorusParams(D=0.0201, d=0.01).g_xy == 0.6485
    assert TorusParams(D=1.01, d=0.01).g_xy == 0.2943
    for x in (1.01 * (1 - 1e-9), 100.0 * (1 + 1e-9)):  # beyond round-off: still refused
        with pytest.raises(ValueError, match="D/d - 1"):
            table.g_xy(x)


# ----- inertia ------------------------------------------------------------------------------------

@pytest.mark.parametrize("D,d", [(0.05, 0.01), (0.07, 0.03), (0.1, 0.005), (0.3, 0.12)])
def test_solid_torus_inertia_against_standard_formulas(D: float, d: float) -> None:
    p = TorusParams(D=D, d=d)
    R, r = D / 2, d / 2
    m = p.gamma * p.rho_f * (2 * math.pi * R) * (math.pi * r * r)  # Pappus: V = 2 pi R * pi r^2
    assert p.m == pytest.approx(m, rel=1e-14)
    assert pytest.approx(m * (R**2 + 0.75 * r**2), rel=1e-14) == p.I3
    assert pytest.approx(m * (R**2 / 2 + 5 * r**2 / 8), rel=1e-14) == p.I1


def test_thin_ring_has_I3_twice_I1() -> None:
    """Perpendicular-axis theorem for a thin ring; the printed I3 would give I3 ~ I1 instead."""
    p = TorusParams(D=1.0, d=0.01)
    assert pytest.approx(2.0, abs=1e-3) == p.I3 / p.I1
    assert p.kappa == pytest.approx(-1.0, abs=1e-3)
    printed = p.replace(inertia=InertiaModel.PAPER)
    assert pytest.approx(1.0, abs=1e-3) == printed.I3 / printed.I1


@pytest.mark.parametrize("D,d", [(0.05, 0.01), (0.07, 0.03)])
def test_paper_inertia_gives_printed_I3(D: float, d: float) -> None:
    p = TorusParams(D=D, d=d, inertia=InertiaModel.PAPER)
    assert pytest.approx(p.m / 4 * (D**2 / 2 + 3 * d**2 / 4), rel=1e-14) == p.I3
    assert p.I1 == TorusParams(D=D, d=d).I1  # only I3 is misprinted
    # (15)'s factor d^2 / (4 D^2 + 5 d^2) is (I3 - I1)/I1 under the misprint.
    assert -p.kappa == pytest.approx(d**2 / (4 * D**2 + 5 * d**2), rel=1e-12)


# ----- validation ---------------------------------------------------------------------------------

BAD_VALUES = [
    *[(name, v) for name in ("D", "d", "gamma", "rho_f", "nu", "g", "tau")
      for v in (0.0, -1.0, math.nan, math.inf, "1.0", True)],
    *[(name, v) for name in ("B_U", "C_ax", "C_ip") for v in (-1e-9, math.nan, math.inf, "0")],
    ("k_circ", math.nan), ("k_circ", math.inf), ("k_circ", "0.1"),
    ("drag", 1), ("drag", "yes"),
]


@pytest.mark.parametrize("name,value", BAD_VALUES)
def test_invalid_field_raises_naming_it(name: str, value: object) -> None:
    with pytest.raises(ValueError, match=rf"^{name} must"):
        TorusParams(**{name: value})  # type: ignore[arg-type]


def test_neutral_buoyancy_raises() -> None:
    with pytest.raises(ValueError, match=r"^gamma must differ from 1"):
        TorusParams(gamma=1.0)
    assert TorusParams(gamma=0.999).gamma == 0.999


@pytest.mark.parametrize("eps", [0.9165, 0.92, 0.99, 1.0, 2.0])
def test_eps_beyond_damping_limit_raises(eps: float) -> None:
    """(8) damps only for ln(8/eps) > 13/6. The slender-body model reaches large eps (the paper
    model's Table 1 stops at eps = 1/2.01)."""
    assert pytest.approx(0.9165, abs=1e-4) == EPS_MAX_T3
    with pytest.raises(ValueError, match=r"d/D must be <"):
        TorusParams(D=0.05, d=0.05 * eps, torque_model=TorqueModel.SLENDER_BODY)


def test_eps_just_inside_damping_limit_is_accepted() -> None:
    p = TorusParams(D=0.05, d=0.05 * 0.9, torque_model=TorqueModel.SLENDER_BODY)
    assert p.c3 > 0 and p.c1 > 0


@pytest.mark.parametrize("name", ["memory", "inertia", "torque_model"])
def test_bad_enum_string_raises(name: str) -> None:
    with pytest.raises(ValueError, match=rf"^{name} must be one of"):
        TorusParams(**{name: "nonsense"})  # type: ignore[arg-type]


def test_enum_strings_are_coerced() -> None:
    p = TorusParams(memory="elapsed", inertia="paper", torque_model="slender_body")  # type: ignore[arg-type]
    assert p.memory is MemoryMode.ELAPSED
    assert p.inertia is InertiaModel.PAPER
    assert p.torque_model is TorqueModel.SLENDER_BODY


def test_replace_validates_and_rejects_unknown_fields() -> None:
    with pytest.raises(ValueError, match="unknown TorusParams field 'Dd'"):
        TorusParams().replace(Dd=0.1)
    with pytest.raises(ValueError, match=r"^D must"):
        TorusParams().replace(D=-1.0)
    with pytest.raises(AttributeError):
        TorusParams().D = 1.0  # type: ignore[misc]


def test_preset_lookup() -> None:
    assert preset("default") == TorusParams()
    with pytest.raises(ValueError, match="preset must be one of"):
        preset("vetchanin")
    for name in ("vetchanin_10cm", "vetchanin_12cm", "vetchanin_15cm"):
        p = PRESETS[name]
        assert p.d == 0.03 and p.gamma == 1.1
        assert p.D + p.d == pytest.approx(int(name.split("_")[1][:-2]) / 100)
    # The Kirchhoff presets: the default torus, and the regime map's cells at Ga = 1e5 (DISK).
    assert preset("kirchhoff") == TorusParams(model="kirchhoff")
    for name, gamma in (("kirchhoff_spiral", 4.0), ("kirchhoff_tumbling", 7.0),
                        ("kirchhoff_chaotic", 13.0)):
        p = PRESETS[name]
        assert p.model.value == "kirchhoff" and p.circulation.value == "disk"
        assert (p.gamma, p.D, p.d) == (gamma, 0.05, 0.01)
        assert p.Ga == pytest.approx(1e5, rel=1e-12)


# ----- derived values (PHYSICS.md §5) -----------------------------------------------------------

def _digits(x: float, sig: int) -> float:
    return float(f"{x:.{sig}g}")


def test_default_torus_derived_values() -> None:
    p = TorusParams()
    assert p.eps == pytest.approx(0.2) and p.D / p.d - 1 == pytest.approx(4.0)
    assert p.g_xy == 0.4943
    assert _digits(p.m * 1e3, 3) == 14.8  # g
    assert _digits(p.I1, 3) == 4.86e-6
    assert _digits(p.I3, 3) == 9.53e-6
    assert _digits(p.c1 / p.I1, 2) == 0.32
    assert _digits(p.c3 / p.I3, 2) == 0.028
    assert _digits(p.t_g, 2) == 0.16
    assert _digits(p.B_U * p.delta, 2) == 0.081
    assert _digits(p.A, 3) == 0.674
    assert _digits(p.initial_acceleration, 3) == 1.10
    assert _digits(p.Ga, 2) == 1.6e4
    assert _digits(p.T_g, 2) == 1.2e-3
    assert _digits(p.terminal_speed_axial, 2) == 0.16
    # "1 % of T_g gives about 2.5 rad/s^2 about a diameter"
    assert _digits(0.01 * p.T_g / p.I1, 2) == 2.5


def test_default_torus_values_from_first_principles() -> None:
    """The same numbers written out from the formulas of PHYSICS.md, not from the properties."""
    D, d, G, rho, nu, g = 0.05, 0.01, 1.2, 1000.0, 1e-6, 9.81
    p = TorusParams()
    L = math.log(8 / (d / D))
    assert p.c1 == pytest.approx(0.4943 * 8 * math.pi * rho * nu * D**3, rel=1e-14)
    c3 = 4 * math.pi**2 * rho * nu * d**2 * D * (6 * L - 13) / (4 * (L - 2))
    assert p.c3 == pytest.approx(c3, rel=1e-14)
    t_g = math.sqrt(D / ((G - 1) * g))
    delta = math.sqrt(nu * t_g / (math.pi * D**2))
    assert pytest.approx(G / (G + 0.5 + 18 * delta), rel=1e-14) == p.A
    assert p.Ga == pytest.approx(math.sqrt(g * D**3 * (G - 1)) / nu, rel=1e-14)


def test_slender_body_vs_paper_spin_torque() -> None:
    """PHYSICS.md §3.2: the paper's T3 is about 0.23 of slender-body theory's at D/d = 11,
    0.005 at D/d = 101."""
    for ratio, expect, sig in ((11.0, 0.23, 2), (101.0, 0.005, 1)):
        paper = TorusParams(D=ratio * 0.01, d=0.01)
        slender = paper.replace(torque_model=TorqueModel.SLENDER_BODY)
        assert _digits(paper.c3 / slender.c3, sig) == expect
    # And the slender-body pair itself: T3 = -4 pi^2 mu R^3/(L-2), T1,2 = -4 pi^2 mu R^3/(L-3/2).
    s = TorusParams(D=0.1, d=0.005, torque_model=TorqueModel.SLENDER_BODY)
    base = 4 * math.pi**2 * s.mu * s.R**3
    assert s.c3 == pytest.approx(base / (s.L - 2), rel=1e-14)
    assert s.c1 == pytest.approx(base / (s.L - 1.5), rel=1e-14)


def test_paper_T12_length_ambiguity() -> None:
    """PHYSICS.md §3.3: (9) as printed, with D, is ~8x slender-body theory at large D/d; with the
    outer radius (D+d)/2 in place of D it agrees within ~15 %."""
    p = TorusParams(D=1.01, d=0.01)
    s = p.replace(torque_model=TorqueModel.SLENDER_BODY)
    assert 6.0 < p.c1 / s.c1 < 10.0
    c1_outer = p.g_xy * 8 * math.pi * p.mu * ((p.D + p.d) / 2) ** 3
    assert c1_outer / s.c1 == pytest.approx(1.0, abs=0.15)


def test_pack_layout() -> None:
    p = TorusParams(k_circ=0.1, tau=0.5)
    v = p.pack()
    assert v.shape == (N_PARAMS,) and v.dtype == np.float64
    assert v[P.I1] == p.I1 and v[P.I3] == p.I3 and v[P.C1] == p.c1 and v[P.C3] == p.c3
    assert v[P.TAU] == 0.5 and v[P.K_CIRC] == 0.1
    assert v[P.INV_M_FIXED] == pytest.approx(1.0 / p.added_mass_factor)
    assert TorusParams(memory="elapsed").pack()[P.TAU] < 0  # type: ignore[arg-type]
    off = TorusParams(drag=False).pack()
    assert off[P.DRAG_AX] == 0.0 and off[P.DRAG_IP] == 0.0
    assert v[P.DRAG_AX] == pytest.approx(0.5 * p.rho_f * p.C_ax * math.pi * p.D * p.d / p.m_f)
