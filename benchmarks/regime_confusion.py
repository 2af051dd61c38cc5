"""Confusion matrix of the path-regime classifier on a held-out labelled synthetic set.

Builds ``make_labelled_set(n_per_class, seed)`` (default seed 2024; the tests use 12345), splits
off a stratified 30 % as the held-out part, classifies it and prints the confusion matrix (rows
true, columns predicted), per-class recall and accuracy, plus the classifier's time per
trajectory. The thresholds are set by reasoning, not fitted (see docs/regimes.md), so the 70 %
part is never used for tuning: "held out" means only that these trajectories were not looked at
while the thresholds were chosen. Exit status 1 if the held-out accuracy is below 0.95.

It then gives the sustained verdicts (``classify_sustained``: the regime must hold in each third of
the record) on the same held-out set, which must never name a wrong regime on the synthetic paths
(a record too short to show that its regime persists may be UNDETERMINED; the simulated falls'
labels are only their programs' intent), and on the paths of issue 14
(``kkgym.regimes.synthetic.FAILURE_PATHS``), none of which may be called chaotic.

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
    classify_sustained,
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


def simulated_falls(n_per_class: int, seed: int) -> list[tuple[Trajectory, Regime]]:
    """Falls of the default torus simulated by kkgym's kernel under open-loop torque programs, each
    labelled with the regime its program is meant to make: zero torque from a random tilt (VERTICAL,
    a steady glide), a sinusoid about one in-plane axis (ZIGZAG), a torque turning in the world's
    horizontal plane (HELICAL), torques that drive the tilt through logistic-map sequences (CHAOTIC)
    and a constant in-plane torque (TUMBLING). Parameters are drawn around the programs of
    tests/regimes/test_simulated_regimes.py; 60 s at 40 Hz, classified after the 5 s transient."""
    import math

    from scipy.interpolate import CubicSpline

    from kkgym.envs.regime_info import TRANSIENT_S, trajectory_of
    from kkgym.physics import TorusParams, make_state, quat_from_tilt, rotation_matrix
    from kkgym.physics.simulate import record

    p = TorusParams()
    umax = 0.01 * p.T_g
    rng = np.random.default_rng(seed)
    out: list[tuple[Trajectory, Regime]] = []

    def fall(prog, tilt: float = 0.0) -> Trajectory:  # type: ignore[no-untyped-def]
        y0 = make_state(quat=quat_from_tilt(tilt, 2 * math.pi * rng.random()), position=(0, 0, 100.0))
        _, ys, _ = record(p, y0, 60.0, 0.025 / 3, 3, torque=prog, land=True)
        return trajectory_of(ys, 0.025, p.D).window(TRANSIENT_S)

    for _ in range(n_per_class):
        out.append((fall(None, tilt=0.5 * rng.random()), Regime.VERTICAL))
        a, f, ax = umax * rng.uniform(0.7, 1.0), rng.uniform(0.4, 0.6), int(rng.integers(2))
        out.append((fall(lambda t, y, a=a, f=f, ax=ax: tuple(
            a * math.sin(2 * math.pi * f * t) if j == ax else 0.0 for j in range(3))), Regime.ZIGZAG))
        a, f = umax * rng.uniform(0.25, 0.35), rng.uniform(0.09, 0.11)
        out.append((fall(lambda t, y, a=a, f=f: tuple(rotation_matrix(y[6:10]).T @ np.array(
            [a * math.cos(2 * math.pi * f * t), a * math.sin(2 * math.pi * f * t), 0.0]))),
            Regime.HELICAL))
        amp, hold = rng.uniform(0.08, 0.12), rng.uniform(0.6, 0.8)
        x = np.empty((2, 200))
        x[:, 0] = rng.uniform(0.05, 0.95, 2)
        for k in range(1, 200):
            x[:, k] = 4.0 * x[:, k - 1] * (1.0 - x[:, k - 1])
        sp = [CubicSpline(hold * np.arange(200), amp * (2.0 * x[j] - 1.0)) for j in range(2)]
        out.append((fall(lambda t, y, sp=sp: (
            *(float(np.clip(p.I1 * s(t, 2) + p.c1 * s(t, 1), -umax, umax)) for s in sp), 0.0)),
            Regime.CHAOTIC))
        a, ph = umax * rng.uniform(0.2, 1.0), 2 * math.pi * rng.random()
        out.append((fall(lambda t, y, a=a, ph=ph: (a * math.cos(ph), a * math.sin(ph), 0.0)),
                    Regime.TUMBLING))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n-per-class", type=int, default=100, help="trajectories per regime")
    parser.add_argument("--seed", type=int, default=2024, help="seed of the labelled set")
    parser.add_argument("--noise", type=float, default=0.0, help="stress test: position noise, in units of D")
    parser.add_argument("--simulated", type=int, default=10,
                        help="simulated falls per regime under open-loop torques (0: none)")
    args = parser.parse_args(argv)
    if args.noise < 0.0:
        parser.error(f"--noise must be >= 0, got {args.noise}")

    t0 = time.perf_counter()
    pairs = make_labelled_set(args.n_per_class, args.seed)
    t_build = time.perf_counter() - t0
    _, held = split(pairs, args.seed + 1)
    n_synthetic = len(held)
    if args.simulated > 0:
        # Nothing is fitted, so every simulated fall is held out.
        held = held + simulated_falls(args.simulated, args.seed + 3)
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
    if args.simulated > 0:
        sim = results[n_synthetic:]
        sim_acc = sum(a is b for a, b in sim) / len(sim)
        print(f"plus {len(sim)} simulated falls of the default torus under open-loop torques "
              f"({args.simulated} per regime): accuracy on them alone {sim_acc:.4f}")
        for r in sorted({a for a, _ in sim}, key=lambda r: r.value):
            got = [b.value for a, b in sim if a is r]
            print(f"  {r.value:10s}: " + ", ".join(f"{v} {got.count(v)}" for v in sorted(set(got))))
    print(f"classify: {1e3 * t_classify / len(held):.1f} ms per trajectory on average")
    print()
    print(format_confusion(labels, matrix))
    ok = accuracy >= TARGET_ACCURACY
    print(f"target accuracy {TARGET_ACCURACY:.2f}: {'met' if ok else 'NOT met'}")

    sustained = [(label, classify_sustained(traj).regime) for traj, label in held]
    synthetic, simulated = sustained[:n_synthetic], sustained[n_synthetic:]
    wrong = [(a, b) for a, b in synthetic if b not in (a, Regime.UNDETERMINED)]
    print()
    print(f"sustained verdicts (each third of the record) on the {n_synthetic} synthetic held-out "
          f"paths: {sum(a is b for a, b in synthetic)} the label, "
          f"{sum(b is Regime.UNDETERMINED and a is not b for a, b in synthetic)} undetermined, "
          f"{len(wrong)} another regime")
    for r in Regime:
        got = [b.value for a, b in synthetic if a is r and b is not r]
        if got:
            print(f"  {r.value:12s} not named: " + ", ".join(
                f"{v} {got.count(v)}" for v in sorted(set(got))))
    if simulated:
        # their labels are what the open-loop programs are meant to make, not what persists
        print(f"on the {len(simulated)} simulated falls (label: the program's intent):")
        for r in sorted({a for a, _ in simulated}, key=lambda r: r.value):
            got = [b.value for a, b in simulated if a is r]
            print(f"  {r.value:10s}: " + ", ".join(f"{v} {got.count(v)}" for v in sorted(set(got))))
    print(f"paths of issue 14 (3 seeds each), whole record after the {synthetic.FAILURE_TRANSIENT:g} s "
          f"transient -> sustained:")
    chaotic = 0
    for name, make in [*synthetic.FAILURE_PATHS.items(), ("sustained chaos (reference)", synthetic.sustained_chaos)]:
        trajs = [make(np.random.default_rng(k)) for k in range(3)]
        whole = [classify(t.window(synthetic.FAILURE_TRANSIENT)).regime.value for t in trajs]
        sus = [classify_sustained(t, transient=synthetic.FAILURE_TRANSIENT).regime for t in trajs]
        if name in synthetic.FAILURE_PATHS:
            chaotic += sum(r is Regime.CHAOTIC for r in sus)
        print(f"  {name:30s} {', '.join(whole):38s} -> {', '.join(r.value for r in sus)}")
    ok = ok and not wrong and chaotic == 0
    print(f"sustained verdicts never wrong and no failure path chaotic: {'yes' if ok else 'NO'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
