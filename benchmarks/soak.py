"""Soak test: a million environment steps, watching the process's resident memory.

    python benchmarks/soak.py [--quick] [--bound-mb 20] [--out benchmarks/results/soak.json]

Runs, one after the other in this process:

a. ``single``: ``gym.make("FallingTorus-v0")`` (the registered wrappers included), random actions,
   ``reset()`` at every episode end, 1,000,000 steps;
b. ``vector``: ``gym.make_vec("FallingTorus-v0", num_envs=1024)`` with random actions and its own
   auto-reset, 1000 steps = 1,024,000 env-steps;
c. ``regime``: ``gym.make("FallingTorusZigzag-v0")``, 1,000,000 steps: the regime tasks record
   every state of an episode and run the path classifier at its end, the likeliest place for a leak.

Each run warms up first (compilation, caches, the allocator's pools), then measures the resident
set size (VmRSS from /proc/self/status; ``resource`` or psutil where there is no /proc) at intervals
after a ``gc.collect()``. Growth is the last sample minus the first. The script prints the figures,
writes them as JSON, and exits with status 1 if any run grew by more than ``--bound-mb`` (20 MB by
default: several times what the allocator's own noise can explain, while a leak of even 20 bytes
per step would show as 20 MB over a million steps).
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def rss_mb() -> float:
    """Resident set size of this process, MB (VmRSS; psutil or ru_maxrss when /proc is missing)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    try:
        import psutil  # type: ignore[import-not-found]

        return float(psutil.Process().memory_info().rss) / 2**20
    except ImportError:
        import resource

        # A peak, not the current value, but it still catches growth. kB on Linux, bytes on macOS.
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return peak / (2**20 if sys.platform == "darwin" else 1024.0)


def measured_rss() -> float:
    gc.collect()
    return rss_mb()


def soak(step_chunk: Callable[[int], int], total: int, warmup: int, samples: int,
         unit: int = 1) -> dict[str, Any]:
    """Run ``step_chunk(k)`` (k calls, returns episodes ended) for ``warmup`` then ``total`` calls,
    sampling RSS ``samples`` times. ``unit`` env-steps per call (the vector env's batch)."""
    step_chunk(warmup)
    trace = [(0, measured_rss())]
    chunk = max(1, total // samples)
    done = episodes = 0
    busy = 0.0
    while done < total:
        k = min(chunk, total - done)
        t0 = time.perf_counter()
        episodes += step_chunk(k)
        busy += time.perf_counter() - t0
        done += k
        trace.append((done * unit, measured_rss()))
    rss = np.array([r for _, r in trace])
    steps = np.array([s for s, _ in trace], dtype=np.float64)
    slope = float(np.polyfit(steps, rss, 1)[0]) * 1e6 if len(trace) > 2 else float("nan")
    return {
        "env_steps": total * unit,
        "warmup_env_steps": warmup * unit,
        "episodes_ended": episodes,
        "rss_start_mb": float(rss[0]),
        "rss_end_mb": float(rss[-1]),
        "rss_peak_mb": float(rss.max()),
        "growth_mb": float(rss[-1] - rss[0]),
        "max_growth_mb": float(rss.max() - rss[0]),
        "slope_mb_per_million_steps": slope,
        "env_steps_per_s": total * unit / busy,
        "seconds": busy,
        "trace": [[int(s), round(r, 3)] for s, r in trace],
    }


def single_env(env_id: str, seed: int = 0, **kw: Any) -> Callable[[int], int]:
    """A step_chunk over one gym.make env with random actions and resets at episode ends."""
    import gymnasium as gym

    env = gym.make(env_id, **kw)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)

    def run(k: int) -> int:
        ended = 0
        acts = rng.uniform(-1.0, 1.0, (k, 3)).astype(np.float32)
        for a in acts:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
                ended += 1
        return ended

    return run


def vector_env(n: int, parallel: bool, seed: int = 0) -> Callable[[int], int]:
    import gymnasium as gym

    env = gym.make_vec("FallingTorus-v0", num_envs=n, parallel=parallel)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    acts = np.empty((n, 3), dtype=np.float32)

    def run(k: int) -> int:
        ended = 0
        for _ in range(k):
            acts[:] = rng.uniform(-1.0, 1.0, (n, 3))
            _, _, term, trunc, _ = env.step(acts)
            ended += int(np.count_nonzero(term | trunc))
        return ended

    return run


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="a tenth of the steps (a smoke run)")
    ap.add_argument("--single-steps", type=int, default=1_000_000)
    ap.add_argument("--vector-envs", type=int, default=1024)
    ap.add_argument("--vector-steps", type=int, default=1000)
    ap.add_argument("--regime-steps", type=int, default=1_000_000)
    ap.add_argument("--parallel", action="store_true",
                    help="step the vector env on numba's threads (default off: shared cores)")
    ap.add_argument("--bound-mb", type=float, default=20.0,
                    help="fail if any run's RSS grows by more than this after its warm-up")
    ap.add_argument("--samples", type=int, default=20, help="RSS samples per run")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "soak.json")
    args = ap.parse_args(argv)
    scale = 10 if args.quick else 1

    import gymnasium
    import numba

    import kkgym

    runs: dict[str, dict[str, Any]] = {}
    single_steps = args.single_steps // scale
    runs["single"] = soak(single_env("FallingTorus-v0"), single_steps, 20_000 // scale,
                          args.samples)
    vec_steps = args.vector_steps // scale
    runs["vector"] = soak(vector_env(args.vector_envs, args.parallel), vec_steps,
                          max(1, 50 // scale), args.samples, unit=args.vector_envs)
    runs["vector"]["num_envs"] = args.vector_envs
    runs["vector"]["parallel"] = args.parallel
    regime_steps = args.regime_steps // scale
    # Warm-up over a few whole 1200-step episodes, so the classifier has run before measuring.
    runs["regime"] = soak(single_env("FallingTorusZigzag-v0"), regime_steps, 6_000, args.samples)

    ok = all(r["growth_mb"] <= args.bound_mb for r in runs.values())
    result = {
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "machine": {"platform": platform.platform(), "cpu_count": os.cpu_count(),
                    "python": platform.python_version(), "numpy": np.__version__,
                    "numba": numba.__version__, "gymnasium": gymnasium.__version__,
                    "kkgym": kkgym.__version__},
        "rss_source": "/proc/self/status VmRSS" if Path("/proc/self/status").exists()
        else "psutil or ru_maxrss",
        "bound_mb": args.bound_mb,
        "quick": args.quick,
        "passed": ok,
        "runs": runs,
    }
    print(f"{'run':8s} {'env-steps':>10s} {'episodes':>9s} {'RSS start':>10s} {'growth':>8s} "
          f"{'max':>7s} {'MB/1M':>7s} {'steps/s':>10s}")
    for name, r in runs.items():
        print(f"{name:8s} {r['env_steps']:10d} {r['episodes_ended']:9d} {r['rss_start_mb']:8.1f}MB "
              f"{r['growth_mb']:+6.2f}MB {r['max_growth_mb']:+5.2f}MB "
              f"{r['slope_mb_per_million_steps']:+7.2f} {r['env_steps_per_s']:10.0f}")
    print(f"bound {args.bound_mb} MB growth per run: {'passed' if ok else 'FAILED'}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
