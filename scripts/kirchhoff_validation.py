"""Figures of the Kirchhoff model's validation quoted in docs/physics.md §10.5 (the tests in
tests/physics/test_kirchhoff.py assert bounds on the same quantities).

    python scripts/kirchhoff_validation.py [--releases 200]

Prints: Kirchhoff's integrals over 100 s of the ideal model; the step order; the Munk pendulum's
zero crossings against the closed form; the fraction of uncontrolled releases that land flat, for
the vetchanin presets on both models.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kkgym.physics import closed_form as cf
from kkgym.physics import kernel, simulate
from kkgym.physics.params import P, TorusParams, preset
from kkgym.physics.state import make_state, quat_from_axis_angle, quat_from_tilt, rotation_matrix, tilt_of

IDEAL = TorusParams(model="kirchhoff", B_U=0.0, drag=False, circulation="off")
STATES = [
    make_state(velocity=(0.1, -0.05, 0.12), omega=(1.0, -0.5, 3.0),
               quat=quat_from_tilt(0.7, 0.3, 0.2), position=(0.1, 0.2, 0.3)),
    make_state(velocity=(0.25, 0.0, 0.05), omega=(0.0, 0.4, 0.0), quat=quat_from_tilt(1.0)),
    make_state(velocity=(-0.02, 0.2, -0.15), omega=(-2.0, 1.5, -6.0),
               quat=quat_from_tilt(0.2, 2.0, 1.0), position=(-1.0, 0.5, 2.0)),
]


def ideal_packed() -> np.ndarray:
    p = IDEAL.pack()
    p[P.C1] = p[P.C3] = p[P.G] = 0.0
    return p


def run(y0: np.ndarray, h: float, duration: float) -> np.ndarray:
    b = simulate.make_buffer(IDEAL, y0)
    b[0, kernel.B_P:] = ideal_packed()
    kernel.advance(b, h, round(duration / h), False)
    return b[0, :13].copy()


def integrals() -> None:
    print("Kirchhoff's integrals, ideal model, no gravity, 100 s (relative errors)")
    m1, m3 = IDEAL.kirchhoff_masses()
    for h in (5e-4, 2.5e-4):
        worst = np.zeros(3)
        for y0 in STATES:
            y1 = run(y0, h, 100.0)
            e0, p0, l0 = cf.kirchhoff_integrals(IDEAL, y0, g=0.0)
            e1, p1, l1 = cf.kirchhoff_integrals(IDEAL, y1, g=0.0)
            R = rotation_matrix(y1[6:10])
            scale = np.linalg.norm(R @ (np.array([IDEAL.J1, IDEAL.J1, IDEAL.J3]) * y1[3:6])) \
                + np.linalg.norm(np.cross(y1[10:13], R @ (np.array([m1, m1, m3]) * y1[0:3])))
            err = [abs(e1 - e0) / e0, np.linalg.norm(p1 - p0) / np.linalg.norm(p0),
                   np.linalg.norm(l1 - l0) / scale]
            worst = np.maximum(worst, err)
        print(f"  h = {h * 1e3:.2f} ms: energy {worst[0]:.1e}, impulse {worst[1]:.1e}, "
              f"angular impulse {worst[2]:.1e} (of |R L| + |X x R P|)")


def order() -> None:
    y0 = STATES[0]
    fine = run(y0, 1e-4, 4.0)
    errs = [float(np.abs(run(y0, h, 4.0) - fine).max()) for h in (4e-3, 2e-3, 1e-3)]
    print("step order, ideal model, 4 s, h = 4, 2, 1 ms: "
          + ", ".join(f"{math.log2(errs[i] / errs[i + 1]):.3f}" for i in range(2)))


def munk() -> None:
    print("Munk pendulum: first zero crossing of theta and mean half period against the closed form")
    m1, m3 = IDEAL.kirchhoff_masses()
    speed = 0.2
    print(f"  small-angle frequency at 0.2 m/s: {IDEAL.munk_frequency(speed):.4f} rad/s "
          f"(period {2 * math.pi / IDEAL.munk_frequency(speed):.4f} s)")
    for deg in (2.0, 30.0, 70.0, 89.0):
        theta0 = math.radians(deg)
        period = cf.munk_pendulum_period(IDEAL, m3 * speed, theta0)
        q = quat_from_axis_angle((0.0, 1.0, 0.0), 0.5 * math.pi - theta0)
        pb = rotation_matrix(q).T @ np.array([m3 * speed, 0.0, 0.0])
        b = simulate.make_buffer(IDEAL, make_state(velocity=pb / np.array([m1, m1, m3]), quat=q))
        b[0, kernel.B_P:] = ideal_packed()
        ts, th = [0.0], [theta0]
        for _ in range(round(1.6 * period / 2e-3)):
            kernel.advance(b, 2e-4, 10, False)
            e3 = rotation_matrix(b[0, 6:10])[:, 2]
            ts.append(float(b[0, kernel.B_T]))
            th.append(math.atan2(e3[2], e3[0]))
        t, x = np.array(ts), np.array(th)
        s = np.flatnonzero(np.sign(x[1:]) != np.sign(x[:-1]))
        zc = t[s] - x[s] * (t[s + 1] - t[s]) / (x[s + 1] - x[s])
        print(f"  theta0 = {deg:4.1f} deg: period {period:.5f} s, first crossing error "
              f"{abs(zc[0] / (period / 4) - 1):.1e}, half periods "
              f"{np.abs(np.diff(zc) / (period / 2) - 1).max():.1e} (relative)")


def landing(n: int) -> None:
    print(f"uncontrolled releases landing flat ({n} releases as the land-flat env draws them)")
    rng = np.random.default_rng(0)
    ys = []
    for _ in range(n):
        u = rng.random(6)
        r, ph = 0.5 * math.sqrt(u[3]), 2.0 * math.pi * u[4]
        ys.append(make_state(omega=(r * math.cos(ph), r * math.sin(ph), 3.0 * (2 * u[5] - 1)),
                             quat=quat_from_tilt(math.radians(60.0) * u[0], 2 * math.pi * u[1],
                                                 2 * math.pi * u[2]), position=(0.0, 0.0, 1.0)))
    y0 = np.array(ys)
    for name in ("vetchanin_10cm", "vetchanin_12cm", "vetchanin_15cm", "default"):
        row = []
        for label, p in (("paper", preset(name)), ("kirchhoff", preset(name).replace(model="kirchhoff")),
                         ("kirchhoff, disk", preset(name).replace(model="kirchhoff",
                                                                  circulation="disk"))):
            b = simulate.make_buffer(p, y0)
            for _ in range(4000):
                kernel.advance(b, 0.025 / 3, 3, True)
                if not (b[:, kernel.B_STATUS] == kernel.FLYING).any():
                    break
            tl = np.degrees(np.asarray(tilt_of(b[:, 6:10])))
            landed = b[:, kernel.B_STATUS] == kernel.LANDED
            row.append(f"{label}: {np.mean(landed & (tl <= 5)):.0%} within 5 deg, "
                       f"{np.mean(landed & (tl <= 10)):.0%} within 10 deg")
        print(f"  {name:15s} " + "; ".join(row))


def coefficient_table() -> None:
    """The markdown table of docs/physics.md §10.2: the presets' Kirchhoff coefficients."""
    names = ["default", "vetchanin_10cm", "vetchanin_12cm", "vetchanin_15cm", "kirchhoff_spiral",
             "kirchhoff_tumbling", "kirchhoff_chaotic"]
    ps = {n: preset(n).replace(model="kirchhoff") for n in names}
    rows: list[tuple[str, str, object]] = [
        ("eps = d/D", "-", lambda p: p.eps),
        ("k3 = a33 / m_f (strip: 1)", "-", lambda p: p.added_mass_coefficients[0]),
        ("k1 = a11 / m_f (strip: 1/2)", "-", lambda p: p.added_mass_coefficients[1]),
        ("j1 = A11 / (m_f R^2) (strip: 1/2)", "-", lambda p: p.added_mass_coefficients[2]),
        ("M1 = m + a11 + B_U delta m_f", "kg", lambda p: p.kirchhoff_masses()[0]),
        ("M3 = m + a33 + B_U delta m_f", "kg", lambda p: p.kirchhoff_masses()[1]),
        ("J1 = I1 + A11", "kg m^2", lambda p: p.J1),
        ("I* = I1 / (rho_f (D + d)^5)", "-", lambda p: p.I_star),
        ("Ga", "-", lambda p: p.Ga),
        ("broadside terminal speed V", "m/s", lambda p: cf.kirchhoff_terminal_speed(p)),
        ("Munk frequency at V (small angle)", "rad/s",
         lambda p: p.munk_frequency(cf.kirchhoff_terminal_speed(p))),
    ]
    print("| quantity | unit | " + " | ".join(f"`{n}`" for n in names) + " |")
    print("|---|---|" + "---:|" * len(names))
    for label, unit, fn in rows:
        vals = [fn(ps[n]) for n in names]  # type: ignore[operator]
        print(f"| {label} | {unit} | " + " | ".join(f"{v:.4g}" for v in vals) + " |")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--releases", type=int, default=200)
    ap.add_argument("--table", action="store_true", help="only print the coefficient table")
    args = ap.parse_args(argv)
    if args.table:
        coefficient_table()
        return
    integrals()
    order()
    munk()
    landing(args.releases)


if __name__ == "__main__":
    main()
