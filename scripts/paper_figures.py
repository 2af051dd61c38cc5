"""Reproduce the paper's Figs. 1–2 (Omega1(t) of its eq. (15)) next to the exact solution and the
kernel's integration.

The paper's (15), Omega1 = ±omega1 sin(d²/(4D² + 5d²) · Omega3(0)/omega3 · exp(-omega3 t)), is
schematic: it drops the integration constant (a phase) and inherits the misprinted I3, under which
(I3 − I1)/I1 = d²/(4D² + 5d²) ≈ 0.01. The exact solution (docs/physics.md §2, "Closed forms") is
z = Omega1 + i Omega2 = z(0) exp(−(c1/I1) t − i κ Omega3(0) (1 − exp(−omega3 t)) / omega3),
κ = (I1 − I3)/I1. With the printed I3 the precession is slow (a few radians in a minute); with the
true I3, κ ≈ −0.96 and Omega1 oscillates at about Omega3.

Figure 1: T1,2 = 0 (c1 = 0), the assumption under which the paper derives (15).
Figure 2: c1 of eq. (9), the damped case (17)–(18).

Usage: ``python scripts/paper_figures.py [--out DIR] [--t-end 60] [--omega0 1 0 10]``
(needs matplotlib: ``pip install kkgym[plots]``).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kkgym.physics import closed_form as cf
from kkgym.physics import kernel
from kkgym.physics.params import InertiaModel, P, TorusParams
from kkgym.physics.state import N_STATE, make_state

Array = NDArray[np.float64]
H = 0.005  # s, the environments' substep


def _pyplot() -> Any:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "scripts/paper_figures.py needs matplotlib: pip install 'kkgym[plots]'"
        ) from exc
    return plt


def eq15_printed(t: Array, params: TorusParams, omega0: Array) -> Array:
    """The paper's (15) as printed (sign +, no phase constant), with its printed I3, rad/s."""
    printed = params.replace(inertia=InertiaModel.PAPER)
    D, d = printed.D, printed.d
    w1 = math.hypot(omega0[0], omega0[1])  # omega1 = 32 |K0| / (m (4D^2 + 5d^2)) = |K0| / I1
    w3 = printed.omega3
    return w1 * np.sin(d**2 / (4 * D**2 + 5 * d**2) * omega0[2] / w3 * np.exp(-w3 * t))


def eq15_with_phase(t: Array, params: TorusParams, omega0: Array) -> Array:
    """(15) completed: Omega1 = omega1 sin(C + k Omega3(0)/omega3 exp(-omega3 t)), k = (I3 - I1)/I1,
    with the integration constant C fixed by Omega(0); valid for c1 = 0 and either I3, rad/s."""
    k = (params.I3 - params.I1) / params.I1
    w1 = math.hypot(omega0[0], omega0[1])
    w3 = params.omega3
    C = math.pi / 2 - math.atan2(omega0[1], omega0[0]) - k * omega0[2] / w3
    return w1 * np.sin(C + k * omega0[2] / w3 * np.exp(-w3 * t))


def exact_omega1(t: Array, params: TorusParams, omega0: Array, c1: float) -> Array:
    """Omega1(t) of the exact solution (docs/physics.md §2, "Closed forms"), rad/s."""
    return cf.omega12(t, omega0, params.I1, params.I3, c1, params.c3)[0]


def kernel_omega1(params: TorusParams, omega0: Array, c1: float, t_end: float,
                  every: int = 10) -> tuple[Array, Array]:
    """The kernel's Omega1 every ``every`` substeps of H (rad/s), c1 set in the packed row."""
    b = kernel.new_buffer(1)
    b[0, :N_STATE] = make_state(omega=omega0, position=(0.0, 0.0, 1e7))
    b[0, kernel.B_P:] = params.pack()
    b[0, kernel.B_P + P.C1] = c1
    ts, w = [0.0], [omega0[0]]
    for _ in range(round(t_end / (H * every))):
        kernel.advance(b, H, every, False)
        ts.append(float(b[0, kernel.B_T]))
        w.append(float(b[0, 3]))
    return np.array(ts), np.array(w)


def figure(plt: Any, params: TorusParams, omega0: Array, c1_paper: bool, t_end: float,
           path: Path) -> None:
    """One figure: printed-I3 panel, true-I3 panel, and a zoom on the true-I3 oscillation."""
    printed = params.replace(inertia=InertiaModel.PAPER)
    t = np.linspace(0.0, t_end, 6001)
    fig, axes = plt.subplots(3, 1, figsize=(13, 10), constrained_layout=True)
    c1_label = f"c1 of eq. (9) = {params.c1:.3g} N m s" if c1_paper else "c1 = 0 (T1,2 = 0)"
    fig.suptitle(f"Ω1(t), default torus (D = {params.D} m, d = {params.d} m), "
                 f"Ω(0) = ({omega0[0]:g}, {omega0[1]:g}, {omega0[2]:g}) rad/s, {c1_label}")

    panels = [
        (axes[0], printed, t_end, "printed I3 = (m/4)(D²/2 + 3d²/4): κ = "
         f"{printed.kappa:.4f}, ω3 = {printed.omega3:.4f} /s"),
        (axes[1], params, t_end, "true I3 = (m/4)(D² + 3d²/4): κ = "
         f"{params.kappa:.4f}, ω3 = {params.omega3:.4f} /s"),
        (axes[2], params, min(5.0, t_end), "true I3, first 5 s"),
    ]
    for i, (ax, p, t_show, title) in enumerate(panels):
        c1 = p.c1 if c1_paper else 0.0
        tt = t[t <= t_show] if i < 2 else np.linspace(0.0, t_show, 2001)
        ax.plot(tt, eq15_printed(tt, params, omega0), "--", color="tab:orange", lw=2,
                label="eq. (15) as printed\n(schematic: no phase constant,\nprinted I3, c1 = 0)")
        if not c1_paper:
            ax.plot(tt, eq15_with_phase(tt, p, omega0), "-", color="tab:green", lw=5, alpha=0.35,
                    label="eq. (15) with its phase\nconstant, this panel's I3")
        ax.plot(tt, exact_omega1(tt, p, omega0, c1), "-", color="tab:blue", lw=1.2,
                label="exact, docs/physics.md §2")
        if i == 1:  # fast oscillation over a minute: markers would alias, draw a thin line
            tk, wk = kernel_omega1(p, omega0, c1, t_show, every=2)
            ax.plot(tk, wk, "-", lw=0.5, color="black", label=f"kernel RK4, h = {H} s")
        else:
            tk, wk = kernel_omega1(p, omega0, c1, t_show, every=10 if i == 2 else 100)
            ax.plot(tk, wk, "o", ms=3, color="black", label=f"kernel RK4, h = {H} s")
        if c1_paper:
            env = math.hypot(omega0[0], omega0[1]) * np.exp(-p.c1 / p.I1 * tt)
            ax.plot(tt, env, ":", color="gray", label="bound (18): ±|Ω0| exp(−c1 t / I1)")
            ax.plot(tt, -env, ":", color="gray")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("Ω1 (rad/s)")
        ax.set_xlim(0.0, t_show)
        ax.grid(alpha=0.3)
        ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> list[Path]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("figures"), help="output directory")
    ap.add_argument("--t-end", type=float, default=60.0, help="duration, s")
    ap.add_argument("--omega0", type=float, nargs=3, default=(1.0, 0.0, 10.0),
                    metavar=("W1", "W2", "W3"), help="initial body angular velocity, rad/s")
    args = ap.parse_args(argv)
    plt = _pyplot()
    args.out.mkdir(parents=True, exist_ok=True)
    params = TorusParams(drag=False)
    omega0 = np.asarray(args.omega0, dtype=np.float64)
    paths = []
    for name, c1_paper in (("fig1_eq15_c1_zero.png", False), ("fig2_eq15_c1_paper.png", True)):
        path = args.out / name
        figure(plt, params, omega0, c1_paper, args.t_end, path)
        paths.append(path)
        print(f"wrote {path}")
    return paths


if __name__ == "__main__":
    main()
