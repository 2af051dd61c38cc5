"""Speed of the physics kernel (issue "Physics core" targets).

Measures
  (i)   batch throughput: substeps per second, serial ``advance`` and ``advance_parallel`` (all
        threads), N = 1024 and 8192 rows, in M substeps/s and per core;
  (ii)  one control step of a single state called from Python (``kernel.fast_advance()``'s
        dispatcher-free entry point, and ``advance``), substeps = 1, 4, 5, 8, 10 at h = 5 ms, in us;
  (iii) a baseline in the same process: a plain numpy RK4 over ``rhs_py`` (the same right-hand
        side), per substep, and the kernel's speed-up over it;
  (iv)  the Kirchhoff model (``TorusParams(model="kirchhoff")``, docs/physics.md §10) on the same
        states: serial batch throughput at N = 1024 and one control step of 3 substeps, and its
        cost ratio against the paper model measured alongside (each substep may take more RK4
        steps: the model's own step subdivision is part of its cost).

Every figure is the best and the median of 5 repetitions (each repetition times a block of calls
with time.perf_counter after a warm-up). Targets: >= 5 M substeps/s per core on a batch;
< 2 us for one control step (all substeps) of a single state.
Writes benchmarks/results/kernel_speed.json.

Usage: ``python benchmarks/kernel_speed.py [--quick]``
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
import numpy as np

from kkgym.physics import kernel, simulate
from kkgym.physics.params import TorusParams
from kkgym.physics.state import make_state, quat_from_tilt

H = 0.005  # s
REPEATS = 5
TARGET_BATCH_PER_CORE = 5e6  # substeps / s / core
TARGET_SINGLE_US = 2.0  # us per control step
RESULTS = Path(__file__).resolve().parent / "results" / "kernel_speed.json"


def states(n: int, seed: int = 0) -> np.ndarray:
    """n typical flying states: moderate spin (no step subdivision), high up, tilted."""
    rng = np.random.default_rng(seed)
    return np.stack([
        make_state(velocity=rng.normal(0.0, 0.05, 3), omega=rng.normal(0.0, 1.0, 3),
                   quat=quat_from_tilt(rng.uniform(0, 1), rng.uniform(0, 6)),
                   position=(0.0, 0.0, 1e6)) for _ in range(n)])


def repeat(fn: Callable[[], None], reset: Callable[[], None] | None = None) -> list[float]:
    """Times of REPEATS runs of fn (s), each after reset (untimed)."""
    out = []
    for _ in range(REPEATS):
        if reset is not None:
            reset()
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def batch_throughput(n: int, nsub: int, parallel: bool,
                     params: TorusParams | None = None) -> dict[str, Any]:
    params = TorusParams() if params is None else params
    y = states(n)
    b = simulate.make_buffer(params, y)
    fresh = b.copy()
    adv = kernel.advance_parallel if parallel else kernel.advance
    adv(b, H, 2, False)  # warm-up (compilation is cached, this loads it)

    def reset() -> None:
        b[:] = fresh

    times = repeat(lambda: adv(b, H, nsub, False), reset)
    assert np.all(b[:, kernel.B_STATUS] == kernel.FLYING)
    cores = numba.get_num_threads() if parallel else 1
    rates = [n * nsub / t for t in times]
    best, med = max(rates), statistics.median(rates)
    return {"n": n, "substeps_per_call": nsub, "parallel": parallel, "threads": cores,
            "M_substeps_per_s_best": best / 1e6, "M_substeps_per_s_median": med / 1e6,
            "M_substeps_per_s_per_core_best": best / cores / 1e6,
            "M_substeps_per_s_per_core_median": med / cores / 1e6}


def single_step(nsub: int, calls: int, fast: bool,
                params: TorusParams | None = None) -> dict[str, Any]:
    params = TorusParams() if params is None else params
    b = simulate.make_buffer(params, states(1))
    fresh = b.copy()
    adv = kernel.fast_advance() if fast else kernel.advance
    h, land = float(H), True
    adv(b, h, nsub, land)

    def run() -> None:
        for _ in range(calls):
            adv(b, h, nsub, land)

    def reset() -> None:
        b[:] = fresh

    times = repeat(run, reset)
    assert b[0, kernel.B_STATUS] == kernel.FLYING
    per_call = [t / calls * 1e6 for t in times]
    return {"substeps": nsub, "entry": "fast_advance" if fast else "advance", "calls": calls,
            "us_per_step_best": min(per_call), "us_per_step_median": statistics.median(per_call),
            "us_per_substep_median": statistics.median(per_call) / nsub}


def numpy_rk4_baseline(nsteps: int) -> dict[str, Any]:
    """Plain numpy RK4 of the same right-hand side (rhs_py), one state, per substep."""
    params = TorusParams()
    p = params.pack()
    u = np.zeros(3)
    y0 = states(1)[0]

    def run() -> None:
        y = y0.copy()
        t = 0.0
        for _ in range(nsteps):
            k1 = kernel.rhs_py(t, y, p, u)
            k2 = kernel.rhs_py(t + H / 2, y + H / 2 * k1, p, u)
            k3 = kernel.rhs_py(t + H / 2, y + H / 2 * k2, p, u)
            k4 = kernel.rhs_py(t + H, y + H * k3, p, u)
            y = y + H / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            y[6:10] /= np.linalg.norm(y[6:10])
            t += H

    run()
    times = repeat(run)
    per = [t / nsteps * 1e6 for t in times]
    return {"us_per_substep_best": min(per), "us_per_substep_median": statistics.median(per)}


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer substeps (a smoke run)")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    scale = 0.1 if args.quick else 1.0

    batch = []
    for n in (1024, 8192):
        nsub = max(1, round(scale * 4e6 / n))  # ~4 M substeps per timed call
        for parallel in (False, True):
            batch.append(batch_throughput(n, nsub, parallel))
    single = []
    for nsub in (1, 4, 5, 8, 10):
        for fast in (True, False):
            single.append(single_step(nsub, max(100, int(scale * 20000)), fast))
    base = numpy_rk4_baseline(max(100, int(scale * 5000)))
    models = {"paper": TorusParams(), "kirchhoff": TorusParams(model="kirchhoff"),
              "kirchhoff_disk": TorusParams(model="kirchhoff", circulation="disk")}
    kirch: dict[str, Any] = {}
    for name, mp in models.items():
        kb = batch_throughput(1024, max(1, round(scale * 2e6 / 1024)), False, mp)
        ks = single_step(3, max(100, int(scale * 20000)), True, mp)
        kirch[name] = {"batch_M_substeps_per_s_median": kb["M_substeps_per_s_median"],
                       "single_3_substeps_us_median": ks["us_per_step_median"]}
    for name in ("kirchhoff", "kirchhoff_disk"):
        kirch[name]["cost_ratio_batch"] = (kirch["paper"]["batch_M_substeps_per_s_median"]
                                           / kirch[name]["batch_M_substeps_per_s_median"])
        kirch[name]["cost_ratio_single"] = (kirch[name]["single_3_substeps_us_median"]
                                            / kirch["paper"]["single_3_substeps_us_median"])

    serial_1024 = next(r for r in batch if r["n"] == 1024 and not r["parallel"])
    kernel_us_per_substep = 1.0 / serial_1024["M_substeps_per_s_median"]
    fast10 = next(r for r in single if r["substeps"] == 10 and r["entry"] == "fast_advance")
    best_batch_per_core = max(r["M_substeps_per_s_per_core_median"] for r in batch)
    worst_fast_us = max(r["us_per_step_median"] for r in single if r["entry"] == "fast_advance")
    result: dict[str, Any] = {
        "machine": {"platform": platform.platform(), "processor": platform.processor(),
                    "cpu_count": os.cpu_count(), "numba_threads": numba.get_num_threads(),
                    "numba": numba.__version__, "numpy": np.__version__},
        "h": H, "repeats": REPEATS,
        "batch": batch, "single": single, "numpy_rk4_baseline": base, "models": kirch,
        "speedup_vs_numpy": {
            "batch_serial_1024": base["us_per_substep_median"] / kernel_us_per_substep,
            "single_fast_advance_10_substeps": base["us_per_substep_median"]
            / fast10["us_per_substep_median"],
        },
        "targets": {
            "batch_M_substeps_per_s_per_core": TARGET_BATCH_PER_CORE / 1e6,
            "batch_met": best_batch_per_core >= TARGET_BATCH_PER_CORE / 1e6,
            "single_us_per_control_step": TARGET_SINGLE_US,
            "single_met_all_substeps": worst_fast_us < TARGET_SINGLE_US,
            "single_met_by_substeps": {
                str(r["substeps"]): r["us_per_step_median"] < TARGET_SINGLE_US
                for r in single if r["entry"] == "fast_advance"},
        },
    }

    print(f"kernel speed, h = {H} s, best / median of {REPEATS}; "
          f"{os.cpu_count()} CPUs, numba threads = {numba.get_num_threads()}")
    print("\n(i) batch throughput")
    print(f"{'N':>6} {'mode':>9} {'threads':>7} {'M substeps/s':>22} {'per core':>22}")
    for r in batch:
        mode = "parallel" if r["parallel"] else "serial"
        print(f"{r['n']:>6} {mode:>9} {r['threads']:>7} "
              f"{r['M_substeps_per_s_best']:>10.2f} / {r['M_substeps_per_s_median']:<9.2f} "
              f"{r['M_substeps_per_s_per_core_best']:>10.2f} / "
              f"{r['M_substeps_per_s_per_core_median']:<9.2f}")
    print("\n(ii) one control step of a single state, us per call")
    print(f"{'substeps':>8} {'fast_advance':>20} {'advance':>20}")
    for nsub in (1, 4, 5, 8, 10):
        f = next(r for r in single if r["substeps"] == nsub and r["entry"] == "fast_advance")
        a = next(r for r in single if r["substeps"] == nsub and r["entry"] == "advance")
        print(f"{nsub:>8} {f['us_per_step_best']:>9.3f} / {f['us_per_step_median']:<8.3f} "
              f"{a['us_per_step_best']:>9.3f} / {a['us_per_step_median']:<8.3f}")
    print("\n(iii) numpy RK4 over rhs_py: "
          f"{base['us_per_substep_best']:.2f} / {base['us_per_substep_median']:.2f} us per "
          "substep; "
          f"kernel speed-up: batch serial x{result['speedup_vs_numpy']['batch_serial_1024']:.0f}, "
          f"single (fast_advance, 10 substeps) "
          f"x{result['speedup_vs_numpy']['single_fast_advance_10_substeps']:.0f}")
    print("\n(iv) models, median: serial batch N = 1024 (M substeps/s), one control step of 3 "
          "substeps (fast_advance, us), cost against the paper model")
    for name, r in kirch.items():
        ratio = "" if name == "paper" else (f"   x{r['cost_ratio_batch']:.2f} batch, "
                                            f"x{r['cost_ratio_single']:.2f} single")
        print(f"{name:>15}: {r['batch_M_substeps_per_s_median']:7.2f} M/s "
              f"{r['single_3_substeps_us_median']:7.3f} us{ratio}")
    t = result["targets"]
    print(f"\ntarget >= {TARGET_BATCH_PER_CORE / 1e6:g} M substeps/s per core on a batch: "
          f"{'MET' if t['batch_met'] else 'NOT MET'} (best median {best_batch_per_core:.2f})")
    print(f"target < {TARGET_SINGLE_US:g} us per control step (fast_advance, every substep count): "
          f"{'MET' if t['single_met_all_substeps'] else 'NOT MET'} "
          f"(worst median {worst_fast_us:.3f} us); by substeps: {t['single_met_by_substeps']}")

    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"\nwrote {args.out}")
    return result


if __name__ == "__main__":
    main()
