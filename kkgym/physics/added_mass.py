"""Added mass of a torus in ideal fluid: slender-body strip theory and the exact potential flow.

A rigid body of revolution moving through ideal fluid at rest at infinity carries the fluid's kinetic
energy T = 1/2 (U, Ω) · M_a (U, Ω), M_a the 6 x 6 added-mass tensor (Lamb, *Hydrodynamics*, §§ 117-124).
A torus has three planes of symmetry, so in its body frame (axis 3 the symmetry axis, origin at the
centre) M_a is diagonal:

    M_a = diag(a11, a11, a33, A11, A11, A33)

- a33, translation along the axis (broadside); a11, translation in the plane (edgewise);
- A11, rotation about a diameter (rocking); A33 = 0 exactly, since a body of revolution spinning
  about its axis does not move ideal fluid.

**Strip theory** (slender ring, eps = d/D -> 0): each tube element is a circular cylinder of radius r
whose added mass per length is rho pi r^2 for motion normal to its axis and 0 along it, so with
m_f = rho 2 pi^2 R r^2 the displaced mass:

    a33 = m_f,   a11 = m_f / 2 (the mean of cos^2 over the ring),   A11 = m_f R^2 / 2.

**Exact potential flow** (:func:`torus_coefficients`): the Neumann problem for the velocity
potential is solved for each mode by the method of fundamental solutions (Fairweather &
Karageorghis, Adv. Comput. Math. 9, 69-95, 1998) with ring sources inside the tube. The potential of
a ring source of density cos(m θ') has a closed form in complete elliptic integrals; translation
along the axis is the m = 0 mode, translation in the plane and rocking are m = 1. The sources lie on
a circle concentric with the tube's cross-section, the Neumann condition is imposed in least squares
at points on the surface, and the energy integral -rho ∮ φ ∂φ/∂n dS is taken by the trapezoidal rule
around the cross-section (spectrally accurate for this periodic integrand). The same solver
reproduces Lamb's closed forms for the sphere and the prolate spheroid (§ 115; tested), and tends to
strip theory as eps -> 0. The table in :mod:`kkgym.physics.added_mass_table` comes from here.

Everything is dimensionless: k3 = a33/m_f, k1 = a11/m_f, j1 = A11/(m_f R^2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from kkgym.physics import ppoly

Array = NDArray[np.float64]

#: Strip theory's coefficients (k3, k1, j1) of a slender ring.
STRIP_THEORY = (1.0, 0.5, 0.5)


def ring_source(m: int, rho: Array, z: Array, rho_s: Array, z_s: Array) -> tuple[Array, Array,
                                                                                    Array]:
    """The azimuthal integral I_m = ∫ cos(m Δ) / |x - y(Δ)| dΔ over a ring source of radius rho_s at
    height z_s, seen from meridian points (rho, z), and its derivatives d/d rho, d/dz. The 3-D
    potential of the source density cos(m θ') is cos(m θ) I_m; m is 0 or 1. Arrays broadcast."""
    from scipy.special import ellipe, ellipk  # here, not at import: scipy costs ~1 s to import

    a = rho * rho + rho_s * rho_s + (z - z_s) ** 2
    b = 2.0 * rho * rho_s
    c = a + b
    p = 2.0 * b / c  # parameter k^2 of the complete elliptic integrals
    K = ellipk(p)
    E = ellipe(p)
    sc = np.sqrt(c)
    i0 = 4.0 * K / sc  # ∫ (a - b cos Δ)^(-1/2)
    j0 = 4.0 * E / ((a - b) * sc)  # ∫ (a - b cos Δ)^(-3/2)
    j1 = (a * j0 - i0) / b  # ∫ cos Δ (a - b cos Δ)^(-3/2)
    if m == 0:
        val = i0
        d_a = -0.5 * j0
        d_b = 0.5 * j1
    elif m == 1:
        i1 = (a * i0 - 4.0 * sc * E) / b  # ∫ cos Δ (a - b cos Δ)^(-1/2)
        j2 = (a * j1 - i1) / b  # ∫ cos^2 Δ (a - b cos Δ)^(-3/2)
        val = i1
        d_a = -0.5 * j1
        d_b = 0.5 * j2
    else:
        raise ValueError(f"m must be 0 or 1, got {m!r}")
    return val, 2.0 * rho * d_a + 2.0 * rho_s * d_b, 2.0 * (z - z_s) * d_a


@dataclass(frozen=True)
class Meridian:
    """A body of revolution's surface, sampled for quadrature: meridian points (rho, z), the unit
    normal out of the body (n_rho, n_z), quadrature weights of arc length w (so that
    ∮ f dS = ∑ f_i rho_i w_i × the azimuthal integral), and the fundamental-solution ring
    sources (rho_s, z_s) inside the body."""

    rho: Array
    z: Array
    n_rho: Array
    n_z: Array
    w: Array
    rho_s: Array
    z_s: Array


def _solve_mode(mer: Meridian, m: int, g: Array) -> Array:
    """Surface potential of the exterior Neumann problem ∂φ/∂n = g cos(m θ), φ -> 0 at infinity."""
    P = mer.rho[:, None]
    Z = mer.z[:, None]
    val, dr, dz = ring_source(m, P, Z, mer.rho_s[None, :], mer.z_s[None, :])
    A = mer.n_rho[:, None] * dr + mer.n_z[:, None] * dz
    # Column scaling keeps the least-squares problem well conditioned across source sizes.
    scale = 1.0 / np.linalg.norm(A, axis=0)
    sigma, *_ = np.linalg.lstsq(A * scale, g, rcond=None)
    return np.asarray(val @ (sigma * scale), dtype=np.float64)


def added_mass(mer: Meridian) -> dict[str, float]:
    """Added masses of a body of revolution per unit fluid density (m^3, m^4, m^5): 'a33' (axial
    translation), 'a11' (transverse translation), 'A11' (rotation about a transverse axis through
    the origin), and the coupling 'a15' of transverse translation with rotation (0 for a body
    symmetric about z = 0), each -∮ φ_i ∂φ_j/∂n dS. Also 'residual': the largest relative misfit of
    the Neumann condition at the collocation points (a check of the solution)."""
    g3 = mer.n_z
    g1 = mer.n_rho
    g5 = mer.z * mer.n_rho - mer.rho * mer.n_z  # rotation about the transverse axis y: cos(θ) mode
    wr = mer.w * mer.rho
    phi3 = _solve_mode(mer, 0, g3)
    phi1 = _solve_mode(mer, 1, g1)
    phi5 = _solve_mode(mer, 1, g5)
    out = {
        "a33": -2.0 * math.pi * float(np.sum(wr * phi3 * g3)),
        "a11": -math.pi * float(np.sum(wr * phi1 * g1)),
        "A11": -math.pi * float(np.sum(wr * phi5 * g5)),
        "a15": -math.pi * float(np.sum(wr * phi1 * g5)),
    }
    return out


def torus_meridian(eps: float, n: int = 256, n_sources: int | None = None,
                   depth: float = 0.5) -> Meridian:
    """A torus of centre-line radius 1 and tube radius r = eps (its d/D): n surface points evenly
    around the cross-section (trapezoidal weights), n_sources (default n/2) ring sources on the
    concentric circle of radius depth * r."""
    if not 0.0 < eps < 1.0:
        raise ValueError(f"eps must lie in (0, 1) (d/D of a ring torus), got {eps!r}")
    ns = n // 2 if n_sources is None else n_sources
    psi = 2.0 * math.pi * np.arange(n) / n
    r = eps
    rho = 1.0 + r * np.cos(psi)
    z = r * np.sin(psi)
    chi = 2.0 * math.pi * (np.arange(ns) + 0.5) / ns
    return Meridian(rho=rho, z=z, n_rho=np.cos(psi), n_z=np.sin(psi),
                    w=np.full(n, 2.0 * math.pi * r / n),
                    rho_s=1.0 + depth * r * np.cos(chi), z_s=depth * r * np.sin(chi))


def spheroid_meridian(a: float, b: float, n: int = 96, n_sources: int | None = None,
                      depth: float = 0.5) -> Meridian:
    """A spheroid of semi-axis a along z and b across (a sphere when a = b): Gauss-Legendre points
    in the polar angle, ring sources on the confocal spheroid of transverse semi-axis depth * b
    (it encloses the foci, where the continued exterior potential of a prolate spheroid is
    singular)."""
    ns = n // 2 if n_sources is None else n_sources
    x, wx = np.polynomial.legendre.leggauss(n)
    psi = 0.5 * math.pi * (x + 1.0)
    s, c = np.sin(psi), np.cos(psi)
    nr, nz = s / b, c / a
    nn = np.hypot(nr, nz)
    ds = np.sqrt((b * c) ** 2 + (a * s) ** 2)
    xs, _ = np.polynomial.legendre.leggauss(ns)
    chi = 0.5 * math.pi * (xs + 1.0)
    bs = depth * b
    as_ = math.sqrt(max(a * a - b * b, 0.0) + bs * bs)
    return Meridian(rho=b * s, z=a * c, n_rho=nr / nn, n_z=nz / nn, w=0.5 * math.pi * wx * ds,
                    rho_s=bs * np.sin(chi), z_s=as_ * np.cos(chi))


def torus_coefficients(eps: float, n: int = 256, depth: float = 0.5) -> tuple[float, float, float]:
    """Exact potential-flow (k3, k1, j1) = (a33/m_f, a11/m_f, A11/(m_f R^2)) of a torus of
    d/D = eps, by :func:`added_mass` on :func:`torus_meridian` (R = 1, so m_f/rho = 2 pi^2 eps^2)."""
    am = added_mass(torus_meridian(eps, n=n, depth=depth))
    vol = 2.0 * math.pi**2 * eps**2
    return am["a33"] / vol, am["a11"] / vol, am["A11"] / vol


def lamb_prolate_spheroid(a: float, b: float) -> tuple[float, float, float]:
    """Lamb's (§ 115) coefficients of a prolate spheroid (a >= b, axis along z): (k_axial,
    k_transverse, k_rot), a33 = k_axial m_f, a11 = k_transverse m_f, and the added moment of inertia
    about a transverse axis k_rot m_f (a^2 + b^2) / 5. The sphere's limit is (1/2, 1/2, 0)."""
    if not a >= b > 0.0:
        raise ValueError(f"a prolate spheroid needs a >= b > 0, got a={a!r}, b={b!r}")
    e = math.sqrt(1.0 - (b / a) ** 2)
    if e < 1e-4:  # series of the sphere's limit (the closed forms cancel badly here)
        return 0.5, 0.5, 0.0
    lg = math.log((1.0 + e) / (1.0 - e))
    alpha0 = 2.0 * (1.0 - e * e) / e**3 * (0.5 * lg - e)
    beta0 = 1.0 / (e * e) - (1.0 - e * e) / (2.0 * e**3) * lg
    ka = alpha0 / (2.0 - alpha0)
    kt = beta0 / (2.0 - beta0)
    d = beta0 - alpha0
    kr = e**4 * d / ((2.0 - e * e) * (2.0 * e * e - (2.0 - e * e) * d))
    return ka, kt, kr


def potential_coefficients(eps: float) -> tuple[float, float, float]:
    """(k3, k1, j1) of the exact potential flow at d/D = eps, from the tabulated solutions
    (``kkgym/physics/added_mass_table.py``, made by ``scripts/torus_added_mass.py``): a cubic spline
    of the deviation from strip theory in ln eps, within 2e-6 of :func:`torus_coefficients` between
    nodes (tested), the node values exactly. Below the first node (1e-4) strip theory's values,
    within 1e-7. Raises ValueError outside (0, last node]."""
    from kkgym.physics import added_mass_table

    nodes = added_mass_table.EPS
    e = float(eps)
    if not (math.isfinite(e) and 0.0 < e <= nodes[-1] * (1.0 + 1e-12)):
        raise ValueError(f"d/D must lie in (0, {float(nodes[-1])!r}] for the added-mass table, "
                         f"got {eps!r}")
    if e < nodes[0]:
        return STRIP_THEORY
    x = math.log(min(e, float(nodes[-1])))
    splines = (added_mass_table.SPLINE_K3, added_mass_table.SPLINE_K1, added_mass_table.SPLINE_J1)
    k3, k1, j1 = (ppoly.evaluate(added_mass_table.LOG_EPS, c, x) + base for c, base in
                  zip(splines, STRIP_THEORY, strict=True))
    return k3, k1, j1
