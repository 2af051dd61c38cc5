"""The torus's added masses: the potential-flow solver against Lamb's closed forms, its
convergence, the slender limit (strip theory), the symmetry, and the table the model reads."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kkgym.physics import added_mass as am
from kkgym.physics import added_mass_table as table
from kkgym.physics.params import TorusParams


@pytest.mark.parametrize(("a", "b"), [(1.0, 1.0), (1.5, 1.0), (4.0, 1.0)])
def test_solver_reproduces_lamb_for_spheroids(a: float, b: float) -> None:
    """Sphere and prolate spheroids (Lamb § 115): axial and transverse translation and rotation
    about a transverse axis, every mode of the solver, within 1e-9."""
    res = am.added_mass(am.spheroid_meridian(a, b, n=160))
    vol = 4.0 / 3.0 * math.pi * a * b * b
    ka, kt, kr = am.lamb_prolate_spheroid(a, b)
    assert res["a33"] / vol == pytest.approx(ka, abs=1e-9)
    assert res["a11"] / vol == pytest.approx(kt, abs=1e-9)
    assert res["A11"] / (vol * (a * a + b * b) / 5.0) == pytest.approx(kr, abs=1e-9)
    assert abs(res["a15"]) <= 1e-9 * res["A11"] + 1e-12


def test_sphere_is_half_its_displaced_mass() -> None:
    assert am.lamb_prolate_spheroid(1.0, 1.0) == (0.5, 0.5, 0.0)
    res = am.added_mass(am.spheroid_meridian(1.0, 1.0, n=64))
    assert res["a33"] == pytest.approx(0.5 * 4.0 / 3.0 * math.pi, rel=1e-13)


@pytest.mark.parametrize("eps", [0.1, 0.2, 0.4286, 0.9])
def test_torus_solution_converged(eps: float) -> None:
    """The same coefficients with half the points (the table's n = 256: within 1e-11) and with the
    sources deeper or shallower inside the tube (within 1e-8); the translation-rotation coupling
    vanishes by symmetry."""
    ref = np.array(am.torus_coefficients(eps, n=256))
    assert np.allclose(am.torus_coefficients(eps, n=128), ref, rtol=0.0, atol=1e-11)
    for depth in (0.3, 0.7):
        assert np.allclose(am.torus_coefficients(eps, n=256, depth=depth), ref, rtol=0.0,
                           atol=1e-8)
    res = am.added_mass(am.torus_meridian(eps, n=256))
    assert abs(res["a15"]) <= 1e-12 * res["A11"]


def test_slender_limit_is_strip_theory() -> None:
    """As eps -> 0 the exact coefficients tend to strip theory's (1, 1/2, 1/2), the deviation
    shrinking faster than eps (like eps^2 ln(1/eps))."""
    devs = []
    for eps in (0.04, 0.02, 0.01):
        k = np.array(am.torus_coefficients(eps))
        devs.append(float(np.abs(k - np.array(am.STRIP_THEORY)).max()))
    assert devs[-1] <= 2e-4
    assert devs[0] / devs[1] > 3.0 and devs[1] / devs[2] > 3.0


def test_thick_torus_departs_from_strip_theory_the_expected_way() -> None:
    """Fat tori carry more fluid broadside and less edgewise and rocking than strip theory says:
    the cross-section's interaction with the rest of the ring."""
    k3, k1, j1 = am.torus_coefficients(0.4286)
    assert k3 > 1.0 and k1 < 0.5 and j1 < 0.5
    assert k3 - k1 > 0.5  # the Munk moment is stronger than strip theory's


def test_table_is_the_solver_at_its_nodes_and_close_between() -> None:
    """At its nodes the table is the solver's result, to the solver's rounding on this CPU: its dense
    solve goes through LAPACK, whose kernels are chosen per CPU, and at the fattest node (d/D 0.92)
    table and solver differed by 3e-12 on an AMD EPYC (the table was made on an AVX-512 machine;
    the other nodes agree to 2e-15 there)."""
    nodes = np.asarray(table.EPS)
    for i in (0, 30, 60, len(nodes) - 1):
        exact = am.torus_coefficients(float(nodes[i]))
        got = am.potential_coefficients(float(nodes[i]))
        assert got == pytest.approx(exact, abs=1e-10)
        assert got == pytest.approx((table.K3[i], table.K1[i], table.J1[i]), abs=1e-12)
    for i in (5, 28, 50, 80):
        e = math.sqrt(nodes[i] * nodes[i + 1])
        assert np.abs(np.subtract(am.potential_coefficients(e), am.torus_coefficients(e))).max() \
            <= 2e-6


def test_table_range_errors() -> None:
    with pytest.raises(ValueError, match="d/D must lie in"):
        am.potential_coefficients(0.95)
    with pytest.raises(ValueError, match="d/D must lie in"):
        am.potential_coefficients(0.0)
    assert am.potential_coefficients(1e-5) == am.STRIP_THEORY
    with pytest.raises(ValueError, match="eps must lie in"):
        am.torus_meridian(1.0)
    with pytest.raises(ValueError, match="m must be 0 or 1"):
        am.ring_source(2, np.ones(1), np.zeros(1), np.ones(1), np.ones(1))


def test_params_read_the_chosen_added_mass() -> None:
    p = TorusParams(model="kirchhoff")
    s = TorusParams(model="kirchhoff", added_mass="strip")
    assert s.added_mass_coefficients == am.STRIP_THEORY
    assert p.added_mass_coefficients == pytest.approx(am.torus_coefficients(0.2), abs=2e-6)
    assert p.a33 == pytest.approx(p.added_mass_coefficients[0] * p.m_f, rel=1e-15)
    rocking = p.A11
    assert rocking == pytest.approx(p.added_mass_coefficients[2] * p.m_f * p.R**2, rel=1e-15)
    assert p.J3 == p.I3  # a body of revolution spinning about its axis moves no ideal fluid


def test_table_module_is_what_the_script_writes() -> None:
    """The written-out splines are scipy's CubicSpline of the committed node values: the module's
    text is exactly what ``scripts/torus_added_mass.py`` writes from them."""
    import importlib.util
    import pathlib

    path = pathlib.Path(__file__).resolve().parents[2] / "scripts" / "torus_added_mass.py"
    spec = importlib.util.spec_from_file_location("torus_added_mass", path)
    assert spec is not None and spec.loader is not None
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    text = script.table_text(np.asarray(table.EPS), np.asarray(table.K3), np.asarray(table.K1),
                             np.asarray(table.J1))
    assert pathlib.Path(table.__file__).read_text() == text


def test_table_read_without_scipy_is_scipys_spline_bit_for_bit() -> None:
    """potential_coefficients evaluates the written-out splines (kkgym.physics.ppoly) exactly as
    scipy's CubicSpline would: at random eps, next to every node and at the ends."""
    from scipy.interpolate import CubicSpline

    x = np.log(np.asarray(table.EPS))
    splines = [CubicSpline(x, np.asarray(col) - s)
               for col, s in zip((table.K3, table.K1, table.J1), am.STRIP_THEORY, strict=True)]
    lo, hi = table.EPS[0], table.EPS[-1]
    eps = list(np.exp(np.random.default_rng(1).uniform(math.log(lo), math.log(hi), 3000)))
    eps += [lo, hi] + [float(np.nextafter(e, d)) for e in table.EPS[1:-1] for d in (0.0, 1.0)]
    for e in eps:
        t = math.log(float(e))
        want = tuple(float(s(t)) + b for s, b in zip(splines, am.STRIP_THEORY, strict=True))
        assert am.potential_coefficients(float(e)) == want, e
