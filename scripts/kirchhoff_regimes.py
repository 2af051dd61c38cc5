"""Regime map of uncontrolled falls on the Kirchhoff model, over (I*, Ga), and pictures of its
natural regimes (docs/physics.md §10.6).

    python scripts/kirchhoff_regimes.py [--out docs/img] [--duration 150] [--quick] [--replot]

Each cell is one fall from rest of a torus of d/D = 0.2 (D = 5 cm), released 17 deg off flat, far
from the bottom: either with a slight rocking out of the plane of the tilt (0.02 rad/s, so that a
planar path can leave its plane: the generic release), or exactly in a plane of symmetry (the
planar release, whose path stays in that plane). The dimensionless moment of inertia
I* = I1 / (rho_f (D + d)^5) is set by the density ratio, the Galileo (Archimedes) number
Ga = sqrt(g D^3 |gamma - 1|) / nu by the viscosity.
The path after the first ``--transient`` seconds is classified by kkgym.regimes' sustained verdict
(docs/regimes.md: the regime must hold in each third of it);
a TUMBLING path whose flips come at irregular intervals (coefficient of variation of the intervals
above CHAOTIC_FLIP_CV) is reported as CHAOTIC, the intermittent flipping that Field et al. call
chaotic. Three maps: the DISK closure (a thin perforated disk's circulation) with both releases,
and the default RING closure with the generic one.
Writes kirchhoff_regime_map.png, kirchhoff_falls.png and kirchhoff_regimes.json into --out.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kkgym.physics import kernel
from kkgym.physics.params import TorusParams
from kkgym.physics.simulate import make_buffer
from kkgym.physics.state import make_state, quat_from_tilt, rotation_matrix
from kkgym.regimes import Regime, Trajectory, classify_sustained

EPS = 0.2
D = 0.05
TILT0 = 0.3  # rad
#: Initial angular velocity of the generic release (about body axis 1, normal to the plane of the
#: tilt, which is about axis 2), rad/s; the planar release has none.
RELEASES = {"generic": (0.02, 0.0, 0.0), "planar": (0.0, 0.0, 0.0)}
#: The maps: (closure, release).
MAPS = [("disk", "generic"), ("disk", "planar"), ("ring", "generic")]
DT = 0.05  # s between samples
SUBSTEPS = 6
#: Flip intervals more irregular than this (std / mean) make a tumbling path chaotic.
CHAOTIC_FLIP_CV = 0.25
GAMMAS = [1.05, 1.1, 1.2, 1.4, 1.7, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 10.0, 13.0, 16.0,
          20.0, 25.0, 30.0, 40.0]
GAS = [30.0, 100.0, 200.0, 500.0, 1e3, 2e3, 5e3, 1e4, 3e4, 1e5]
COLOURS = {"vertical": "#4c72b0", "zigzag": "#55a868", "helical": "#c44e52", "chaotic": "#8172b2",
           "tumbling": "#ccb974", "undetermined": "#bbbbbb"}


def torus(gamma: float, ga: float, circulation: str) -> TorusParams:
    nu = math.sqrt(9.81 * D**3 * abs(gamma - 1.0)) / ga
    return TorusParams(D=D, d=EPS * D, gamma=gamma, nu=nu, model="kirchhoff",
                       circulation=circulation)


def falls(params: list[TorusParams], duration: float, release: str) -> np.ndarray:
    """States (samples, rows, 13) every DT of uncontrolled falls from the release above."""
    y0 = make_state(omega=RELEASES[release], quat=quat_from_tilt(TILT0),
                    position=(0.0, 0.0, 1e5))
    b = make_buffer(params, np.tile(y0, (len(params), 1)))
    out = [b[:, :13].copy()]
    for _ in range(round(duration / DT)):
        kernel.advance(b, DT / SUBSTEPS, SUBSTEPS, False)
        out.append(b[:, :13].copy())
    if np.any(b[:, kernel.B_STATUS] != kernel.FLYING):
        raise RuntimeError("a fall ended early (numerical error)")
    return np.array(out)


def trajectory(states: np.ndarray, D: float) -> Trajectory:
    R = rotation_matrix(states[:, 6:10])
    v = np.einsum("mij,mj->mi", R, states[:, 0:3])
    t = DT * np.arange(len(states))
    return Trajectory(t=t, position=states[:, 10:13], velocity=v, quat=states[:, 6:10], D=D)


def regime_of(states: np.ndarray, D: float, transient: float) -> tuple[str, dict[str, float]]:
    """The sustained regime after the transient (it must hold in every third of the rest,
    kkgym.regimes.classify_sustained), TUMBLING split into regular and chaotic."""
    sus = classify_sustained(trajectory(states, D), transient=transient)
    res = sus.whole
    tr = trajectory(states, D).window(transient)
    e3z = rotation_matrix(tr.quat)[:, 2, 2]
    crossings = tr.t[1:][np.sign(e3z[1:]) != np.sign(e3z[:-1])]
    cv = float(np.std(np.diff(crossings)) / np.mean(np.diff(crossings))) \
        if len(crossings) >= 4 else float("nan")
    regime = sus.regime
    if regime is Regime.TUMBLING and cv > CHAOTIC_FLIP_CV:
        regime = Regime.CHAOTIC
    speed = float(np.mean(-tr.velocity[:, 2]))
    return regime.value, {"flips": float(res.features.flips), "flip_cv": cv,
                          "fall_speed": speed}


def regime_grid(circulation: str, release: str, duration: float, transient: float,
                gammas: list[float], gas: list[float]) -> list[dict[str, Any]]:
    cells = []
    params = [torus(g, ga, circulation) for ga in gas for g in gammas]
    states = falls(params, duration, release)
    for k, p in enumerate(params):
        regime, info = regime_of(states[:, k], p.D, transient)
        re = info["fall_speed"] * p.D_outer / p.nu
        cells.append({"gamma": p.gamma, "Ga": p.Ga, "I_star": p.I_star, "Re": re,
                      "regime": regime, **info})
    return cells


def draw_map(grids: dict[str, list[dict[str, Any]]], path: Path) -> None:
    from kkgym._optional import pyplot

    plt = pyplot("plots")
    fig, axes = plt.subplots(1, len(grids), figsize=(5.6 * len(grids), 5.0), sharey=True)
    for ax, (key, cells) in zip(np.atleast_1d(axes), grids.items(), strict=True):
        for name, colour in COLOURS.items():
            pts = [c for c in cells if c["regime"] == name]
            if pts:
                ax.scatter([c["I_star"] for c in pts], [c["Re"] for c in pts], c=colour, s=46,
                           marker="s", label=name, edgecolors="none")
        # Field et al. (1997)'s disk diagram, its regions' borders as they are usually quoted
        # (approximate; see docs/physics.md §10.6): steady below Re ~ 100, tumbling above
        # I* ~ 0.04, chaotic between periodic and tumbling.
        ax.axhline(100.0, color="k", lw=0.8, ls="--")
        ax.axvline(0.04, color="k", lw=0.8, ls=":")
        ax.text(0.0056, 60.0, "disks: steady below Re ~ 100", fontsize=7)
        ax.text(0.042, 3e4, "disks: tumbling\nabove I* ~ 0.04", fontsize=7)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("I* = I1 / (rho_f (D + d)^5)")
        closure, release = key.split("/")
        ax.set_title(f"circulation = {closure}, {release} release")
        ax.grid(alpha=0.3, which="both")
    np.atleast_1d(axes)[0].set_ylabel("Re = mean fall speed x (D + d) / nu")
    # One legend for the figure, naming every regime drawn in any panel.
    drawn = {c["regime"] for cells in grids.values() for c in cells}
    handles = [plt.Line2D([], [], ls="none", marker="s", ms=7, color=colour, label=name)
               for name, colour in COLOURS.items() if name in drawn]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=9, frameon=False)
    fig.suptitle(f"Uncontrolled falls on the Kirchhoff model, d/D = {EPS}: regime by the "
                 "kkgym.regimes classifier")
    fig.tight_layout(rect=(0.0, 0.06, 1.0, 1.0))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def pick_examples(grids: dict[str, list[dict[str, Any]]]) -> dict[str, dict[str, Any]]:
    """One DISK cell per unsteady regime, at the largest Ga where it occurs (the cleanest paths):
    the zigzag from the planar release, the others from the generic one."""
    out = {}
    for name, key in (("zigzag", "disk/planar"), ("helical", "disk/generic"),
                      ("tumbling", "disk/generic"), ("chaotic", "disk/generic")):
        found = [c for c in grids[key] if c["regime"] == name]
        if found:
            # Ga rounded: the grid's Ga come out of nu with round-off (1e5 * (1 +- 1e-16)),
            # which must not decide between two cells of the same row.
            best = max(found, key=lambda c: (round(math.log10(c["Ga"]), 6), -abs(math.log(c["gamma"]))))
            out[name] = {**best, "release": key.split("/")[1]}
    return out


def draw_falls(examples: dict[str, dict[str, Any]], duration: float, path: Path) -> None:
    from kkgym._optional import pyplot
    from kkgym.physics.state import tilt_of

    plt = pyplot("plots")
    n = len(examples)
    fig = plt.figure(figsize=(4.2 * n, 7.2))
    for k, (name, c) in enumerate(examples.items()):
        ga = c["Ga"]
        p = torus(c["gamma"], ga, "disk")
        s = falls([p], duration, c["release"])[:, 0]
        show = s[round(30.0 / DT):round(60.0 / DT)]  # 30 s of the path after the transient
        x, y, z = show[:, 10], show[:, 11], show[:, 12]
        ax = fig.add_subplot(2, n, k + 1, projection="3d")
        ax.plot(x, y, z - z[0], color="tab:blue", lw=1.0)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        half = max(0.5 * max(np.ptp(x), np.ptp(y)), 2 * p.D)
        ax.set_xlim(x.mean() - half, x.mean() + half)
        ax.set_ylim(y.mean() - half, y.mean() + half)
        ax.set_title(f"{name} ({c['release']} release): gamma = {c['gamma']:g}, Ga = {ga:.0f}"
                     f"\nI* = {c['I_star']:.3f}, Re = {c['Re']:.0f}; path from 30 to 60 s",
                     fontsize=9)
        ax2 = fig.add_subplot(2, n, n + k + 1)
        t = DT * np.arange(len(s))
        e3z = rotation_matrix(s[:, 6:10])[:, 2, 2]
        ax2.plot(t, np.degrees(np.arccos(np.clip(e3z, -1.0, 1.0))), color="tab:red", lw=0.8,
                 label="axis from up (deg)")
        ax2.plot(t, np.degrees(np.asarray(tilt_of(s[:, 6:10]))), color="tab:green", lw=0.6,
                 alpha=0.7, label="tilt (deg)")
        ax2.set_xlabel("time (s)")
        ax2.set_ylim(0.0, 180.0)
        ax2.grid(alpha=0.3)
        if k == 0:
            ax2.legend(fontsize=7, loc="upper right")
    fig.suptitle("Natural regimes of the Kirchhoff model (circulation = disk), no control")
    fig.tight_layout()
    fig.savefig(path, dpi=80)


def _rounded(x: Any) -> Any:
    """x with its floats to 5 significant digits (the JSON is a record, not a checkpoint)."""
    if isinstance(x, float):
        return float(f"{x:.5g}") if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _rounded(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_rounded(v) for v in x]
    return x


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("docs/img"))
    ap.add_argument("--duration", type=float, default=150.0, help="simulated fall, s")
    ap.add_argument("--transient", type=float, default=30.0, help="left out of the classification, s")
    ap.add_argument("--quick", action="store_true", help="a coarse grid (a smoke run)")
    ap.add_argument("--replot", action="store_true",
                    help="redraw the map from --out's kirchhoff_regimes.json, simulating nothing")
    args = ap.parse_args(argv)
    if args.replot:
        saved: dict[str, Any] = json.loads((args.out / "kirchhoff_regimes.json").read_text())
        draw_map(saved["grids"], args.out / "kirchhoff_regime_map.png")
        print(f"redrew {args.out / 'kirchhoff_regime_map.png'}")
        return saved
    gammas, gas = (GAMMAS[::4], GAS[::3]) if args.quick else (GAMMAS, GAS)
    grids = {f"{c}/{r}": regime_grid(c, r, args.duration, args.transient, gammas, gas)
             for c, r in MAPS}
    for key, cells in grids.items():
        print(f"circulation / release = {key}")
        for ga in gas:
            row = [c for c in cells if abs(c["Ga"] / ga - 1.0) < 1e-9]
            print(f"  Ga {ga:>8g}: " + " ".join(f"{c['regime'][:4]:>5s}" for c in row))
        print("  gamma:      " + " ".join(f"{g:>5g}" for g in gammas))
    draw_map(grids, args.out / "kirchhoff_regime_map.png")
    examples = pick_examples(grids)
    draw_falls(examples, args.duration, args.out / "kirchhoff_falls.png")
    result = {"eps": EPS, "D": D, "tilt0": TILT0, "releases": RELEASES, "duration": args.duration,
              "transient": args.transient, "grids": grids, "examples": examples}
    (args.out / "kirchhoff_regimes.json").write_text(json.dumps(_rounded(result), indent=1) + "\n")
    print(f"wrote {args.out / 'kirchhoff_regime_map.png'}, kirchhoff_falls.png, "
          "kirchhoff_regimes.json")
    return result


if __name__ == "__main__":
    main()
