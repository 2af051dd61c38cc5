"""Time of a first step on a new install: numba compiling with an empty cache, then warm.

    python benchmarks/cold_start.py [--repeats 1] [--only single,vector] [--doc [docs/speed.md]]

Each case runs in a fresh process whose ``NUMBA_CACHE_DIR`` is a new empty folder (cold), then
again in a fresh process on the cache the cold run left (warm):

- ``single``: ``import kkgym``, ``gym.make("FallingTorus-v0")``, ``reset(seed=0)``, one ``step``;
- ``vector``: the same with ``gym.make_vec("FallingTorus-v0", num_envs=1024)``.

Printed: wall-clock seconds and the CPU seconds (user + system) of the process and of the second
process that compiles the integrator meanwhile on a cold cache (kkgym._jit.compile_ahead), per
repeat. The machine's load shows in the wall figures; CPU seconds are the steadier measure of
compile work. ``--doc FILE`` (``--doc`` alone: docs/speed.md) rewrites the table between
``<!-- cold-start:start -->`` and ``<!-- cold-start:end -->`` of FILE (issue 16's targets: cold one env <= 20 s, cold 1024 envs <= 40 s,
warm <= 2 s).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_CASE = {
    "single": (
        "env = gym.make('FallingTorus-v0')\n"
        "env.reset(seed=0)\n"
        "env.step(np.zeros(3, dtype=np.float32))\n"
    ),
    "vector": (
        "env = gym.make_vec('FallingTorus-v0', num_envs=1024)\n"
        "env.reset(seed=0)\n"
        "env.step(np.zeros((1024, 3), dtype=np.float32))\n"
    ),
}

_PROLOGUE = (
    "import resource, sys, time\n"
    "t0 = time.perf_counter()\n"
    "sys.path.insert(0, {root!r})\n"
    "import gymnasium as gym\n"
    "import numpy as np\n"
    "import kkgym\n"
)
_EPILOGUE = (
    "ru = resource.getrusage(resource.RUSAGE_SELF)\n"
    "rc = resource.getrusage(resource.RUSAGE_CHILDREN)\n"  # the compile ahead's second process
    "print('RESULT', time.perf_counter() - t0, ru.ru_utime + ru.ru_stime + rc.ru_utime + rc.ru_stime)\n"
)


def run_case(case: str, cache: Path, root: Path = ROOT) -> tuple[float, float]:
    """(wall s, CPU s) of one fresh process running ``case`` with NUMBA_CACHE_DIR=cache."""
    code = _PROLOGUE.format(root=str(root)) + _CASE[case] + _EPILOGUE
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=str(root), check=True,
                         capture_output=True, text=True).stdout
    line = next(ln for ln in out.splitlines() if ln.startswith("RESULT"))
    _, wall, cpu = line.split()
    return float(wall), float(cpu)


def measure(cases: list[str], repeats: int, root: Path = ROOT) -> dict[str, dict[str, list[float]]]:
    res: dict[str, dict[str, list[float]]] = {}
    for case in cases:
        r: dict[str, list[float]] = {"cold_wall_s": [], "cold_cpu_s": [], "warm_wall_s": [],
                                     "warm_cpu_s": []}
        for _ in range(repeats):
            with tempfile.TemporaryDirectory(prefix="kkgym-cold-") as d:
                w, c = run_case(case, Path(d), root)
                r["cold_wall_s"].append(w)
                r["cold_cpu_s"].append(c)
                w, c = run_case(case, Path(d), root)
                r["warm_wall_s"].append(w)
                r["warm_cpu_s"].append(c)
        res[case] = r
        print(f"[{case}] {json.dumps(r)}", flush=True)
    return res


#: case -> (what the table calls it, cold target s, warm target s).
TARGETS = {"single": ("`gym.make` + reset + step, one env", 20.0, 2.0),
           "vector": ("`make_vec(..., num_envs=1024)` + reset + step", 40.0, 2.0)}


def table(res: dict[str, dict[str, list[float]]], cpu: str) -> str:
    """The cold-start table of ``res`` (range over the repeats, targets, met), measured on ``cpu``."""
    import datetime

    def span(v: list[float]) -> str:
        return f"{min(v):.1f}" if len(v) == 1 else f"{min(v):.1f}–{max(v):.1f}"

    rows = ["| first step | cold (s) | cold, CPU of both processes (s) | warm (s) | target cold / warm "
            "| met |", "|---|---|---|---|---|---|"]
    for case, r in res.items():
        name, cold, warm = TARGETS[case]
        met = max(r["cold_wall_s"]) <= cold and max(r["warm_wall_s"]) <= warm
        rows.append(f"| {name} | {span(r['cold_wall_s'])} | {span(r['cold_cpu_s'])} | "
                    f"{span(r['warm_wall_s'])} | ≤ {cold:g} / ≤ {warm:g} | {'yes' if met else 'no'} |")
    n = len(next(iter(res.values()))["cold_wall_s"])
    rows.append("")
    rows.append(f"`python benchmarks/cold_start.py --repeats {n} --doc docs/speed.md`, "
                f"{datetime.date.today().isoformat()}, {os.cpu_count()} cores ({cpu}); "
                f"each cold run on an empty cache, each warm run on the cache it left.")
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> dict[str, dict[str, list[float]]]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--only", default="single,vector", help="comma-separated cases")
    ap.add_argument("--root", type=Path, default=ROOT, help="the checkout whose kkgym is timed")
    ap.add_argument("--doc", type=Path, nargs="?", default=None, const=ROOT / "docs" / "speed.md",
                    metavar="FILE", help="rewrite this file's cold-start table (FILE omitted: "
                                         "docs/speed.md)")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        raise ValueError(f"--repeats must be >= 1, got {args.repeats}")
    cases = args.only.split(",")
    unknown = [c for c in cases if c not in _CASE]
    if unknown:
        raise ValueError(f"--only must name cases of {sorted(_CASE)}, got {args.only!r}")
    t0 = time.perf_counter()
    res = measure(cases, args.repeats, args.root)
    print(f"({time.perf_counter() - t0:.0f} s)")
    if args.doc is not None:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from env_speed import machine, write_between_markers

        write_between_markers(args.doc, "cold-start", table(res, machine()["cpu"]))
    return res


if __name__ == "__main__":
    main()
