"""Confusion matrix of the path-regime classifier on a held-out labelled synthetic set.

Builds ``make_labelled_set(n_per_class, seed)`` (default seed 2024; the tests use 12345), splits
off a stratified 30 % as the held-out part, classifies it and prints the confusion matrix (rows
true, columns predicted), per-class recall and accuracy, plus the classifier's time per
trajectory. The thresholds are set by reasoning, not fitted (see docs/regimes.md), so the 70 %
part is never used for tuning: "held out" means only that these trajectories were not looked at
while the thresholds were chosen. Exit status 1 if the held-out accuracy is below 0.95.

``--noise SIGMA`` is a stress test, off by default: white noise of SIGMA * D is added to every
position and the velocity is recomputed by central differences (np.gradient), as for measured
tracks; the classifier is meant for smooth (simulated or filtered) data, so expect it to degrade.

Usage: ``python benchmarks/regime_confusion.py [--n-per-class N] [--seed S] [--noise SIGMA]``
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from kkgym.regimes import (
    Regime,
    Trajectory,
    classify,
    confusion,
    format_confusion,
    make_labelled_set,
)

HELD_OUT_FRACTION = 0.3
TARGET_ACCURACY = 0.95


def split(
    pairs: list[tuple[Trajectory, Regime]], seed: int
) -> tuple[list[tuple[Trajectory, Regime]], list[tuple[Trajectory, Regime]]]:
    """Stratified split into (rest, held_out), HELD_OUT_FRACTION of each class held out."""
    rng = np.random.default_rng(seed)
    rest: list[tuple[Trajectory, Regime]] = []
    held: list[tuple[Trajectory, Regime]] = []
    for regime in Regime:
        group = [p for p in pairs if p[1] is regime]
        order = rng.permutation(len(group))
        n_held = round(HELD_OUT_FRACTION * len(group))
        held += [group[k] for k in order[:n_held]]
        rest += [group[k] for k in order[n_held:]]
    return rest, held


def add_noise(traj: Trajectory, sigma: float, rng: np.random.Generator) -> Trajectory:
    """Positions plus white noise of sigma * D (m), velocities by central differences."""
    pos = traj.position + rng.normal(0.0, sigma * traj.D, traj.position.shape)
    vel = np.gradient(pos, traj.t, axis=0) if traj.n_samples > 1 else traj.velocity
    return Trajectory(t=traj.t, position=pos, velocity=vel, quat=traj.quat, D=traj.D)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n-per-class", type=int, default=100, help="trajectories per regime")
    parser.add_argument("--seed", type=int, default=2024, help="seed of the labelled set")
    parser.add_argument("--noise", type=float, default=0.0, help="stress test: position noise, in units of D")
    args = parser.parse_args(argv)
    if args.noise < 0.0:
        parser.error(f"--noise must be >= 0, got {args.noise}")

    t0 = time.perf_counter()
    pairs = make_labelled_set(args.n_per_class, args.seed)
    t_build = time.perf_counter() - t0
    _, held = split(pairs, args.seed + 1)
    if args.noise > 0.0:
        rng = np.random.default_rng(args.seed + 2)
        held = [(add_noise(traj, args.noise, rng), label) for traj, label in held]

    t0 = time.perf_counter()
    results = [(label, classify(traj).regime) for traj, label in held]
    t_classify = time.perf_counter() - t0
    labels, matrix = confusion(results)
    accuracy = float(np.trace(matrix) / matrix.sum())

    n_samples = [traj.n_samples for traj, _ in held]
    print(
        f"labelled set: {args.n_per_class} per class x {len(Regime)} regimes, seed {args.seed} "
        f"(built in {t_build:.1f} s); held out {len(held)} ({HELD_OUT_FRACTION:.0%}), "
        f"{min(n_samples)}-{max(n_samples)} samples each"
        + (f"; position noise {args.noise:g} D" if args.noise > 0.0 else "")
    )
    print(f"classify: {1e3 * t_classify / len(held):.1f} ms per trajectory on average")
    print()
    print(format_confusion(labels, matrix))
    ok = accuracy >= TARGET_ACCURACY
    print(f"target accuracy {TARGET_ACCURACY:.2f}: {'met' if ok else 'NOT met'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
