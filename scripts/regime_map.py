"""Regime maps: classify falls of the default torus under open-loop torque programs on a grid of
amplitude (fraction of T_g) x frequency, and draw them.

    python scripts/regime_map.py [--out docs/img] [--duration 40]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kkgym.physics import TorusParams
from kkgym.plotting import regime_map, rotating_torque, sinusoidal_torque


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("docs/img"))
    ap.add_argument("--duration", type=float, default=40.0, help="simulated fall, s")
    args = ap.parse_args(argv)
    p = TorusParams()
    amps = [0.001, 0.002, 0.003, 0.005, 0.01]
    freqs = [0.1, 0.2, 0.3, 0.5, 0.8, 1.2]
    for name, prog in (("sinusoidal", sinusoidal_torque), ("rotating", rotating_torque)):
        out = args.out / f"regime_map_{name}.png"
        _, grid = regime_map(p, amps, freqs, prog, args.duration, out,
                             title=f"{name} torque, {args.duration:g} s fall of the default torus")
        print(f"{name}: wrote {out}")
        for a, row in zip(amps, grid, strict=True):
            print(f"  amplitude {a:>6g} T_g: " + " ".join(f"{c:>12s}" for c in row))


if __name__ == "__main__":
    main()
