"""env_speed.py a-d of this checkout against another git ref, measured in the same run.

    python benchmarks/compare_refs.py --base main [--repeats 5] [--inner 1] [--only abcd] [--quick]

The base ref is exported (``git archive``) into a temporary folder; each tree runs its own
``benchmarks/env_speed.py`` (so each imports its own kkgym), with its own numba cache, warmed once
before timing. Repeats are interleaved (base, new, then new, base, ...), one fresh process per
figure, so that a change of load on a shared machine falls on both; ``--inner K`` makes each
process's figure the best of K runs, as ``env_speed.py`` itself reports them (one process is often
slowed as a whole on a shared VM). Printed per benchmark: the median figure of each tree, and the
paired speed ratio new / base (> 1: the new code is faster) with its median, a distribution-free
95 % confidence interval for that median (order statistics of the paired ratios, by the binomial
distribution: no assumption on how the noise is spread), and its min and max.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # this checkout's kkgym (its median interval), not another install
    sys.path.insert(1, str(ROOT))

#: benchmark -> (figure, True when larger is faster).
FIGURES = {
    "a": ("falling_torus_us", False),
    "b": ("falling_torus_env_steps_per_s", True),
    "c": ("kernel_us_per_control_step", False),
    "d": ("falling_torus_fps", True),
}
#: The same figure over its same-process baseline (Pendulum, CartPole, solve_ivp, Pendulum PPO):
#: less sensitive to the machine's load.
RELATIVE = {"a": ("ratio", False), "b": ("ratio", True), "c": ("speedup", True), "d": ("ratio", True)}


def export(ref: str, dest: Path) -> Path:
    """The tree of ``ref`` (of this repository) written into ``dest``."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", ref], check=True,
                             capture_output=True).stdout
    dest.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryFile() as f:
        f.write(archive)
        f.seek(0)
        with tarfile.open(fileobj=f) as t:
            t.extractall(dest, filter="data")
    return dest


def median_interval(values: list[float], level: float = 0.95) -> tuple[float, float]:
    """A distribution-free confidence interval for the median of ``values``: the order statistics
    of :func:`kkgym.regimes.median_interval` (one implementation for the package and the
    benchmarks). Needs n >= 6 at level 0.95; smaller samples, for which no order statistics
    reach the level, raise ValueError.
    """
    if not 0.0 < level < 1.0:
        raise ValueError(f"level={level!r} is out of range: it must be in (0, 1)")
    from kkgym.regimes import median_interval as order_statistics_interval

    _, lo, hi = order_statistics_interval(values, float(level))
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ValueError(f"{len(values)} values are too few for a {level:.0%} interval of the median")
    return lo, hi


def interval_text(values: list[float]) -> str:
    """``"95 % CI lo-hi, "`` for the median of ``values`` (median_interval), or ``""`` when there
    are too few of them for one."""
    return "95 % CI {:.3f}-{:.3f}, ".format(*median_interval(values)) if len(values) >= 6 else ""


def run(tree: Path, bench: str, quick: bool, cache: Path, inner: int = 1) -> dict[str, Any]:
    """One figure of ``tree``'s env_speed.py in a fresh process, the best of ``inner`` runs."""
    code = (
        "import json, sys\n"
        f"sys.path.insert(0, {str(tree / 'benchmarks')!r})\n"
        "import env_speed as E\n"
        "import kkgym\n"
        f"assert kkgym.__file__.startswith({str(tree)!r}), kkgym.__file__\n"
        f"print('RESULT', json.dumps(E.bench_{bench}({quick!r}, {inner!r})))\n"
    )
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), KKGYM_CACHE_DIR=str(cache))
    out = subprocess.run([sys.executable, "-c", code], cwd=str(tree), env=env, check=True,
                         capture_output=True, text=True).stdout
    line = next(ln for ln in out.splitlines() if ln.startswith("RESULT "))
    return dict(json.loads(line[len("RESULT "):]))


def speed(value: float, larger_is_faster: bool) -> float:
    return value if larger_is_faster else 1.0 / value


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", default="main", help="git ref to compare against (default main)")
    ap.add_argument("--base-dir", type=Path, default=None,
                    help="an exported tree to use instead of exporting --base")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--inner", type=int, default=1,
                    help="runs per process; its figure is their best (default 1)")
    ap.add_argument("--only", default="abcd")
    ap.add_argument("--quick", action="store_true", help="env_speed's quick figures")
    ap.add_argument("--out", type=Path, default=None, help="write the raw figures here (JSON)")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error(f"--repeats={args.repeats} is out of range: it must be at least 1")
    if args.inner < 1:
        ap.error(f"--inner={args.inner} is out of range: it must be at least 1")
    with tempfile.TemporaryDirectory(prefix="kkgym-compare-") as tmp:
        t = Path(tmp)
        base = args.base_dir or export(args.base, t / "base")
        trees = {"base": base, "new": ROOT}
        caches = {k: t / f"cache-{k}" for k in trees}
        for k, tree in trees.items():  # compile once, untimed
            for b in args.only:
                run(tree, b, True, caches[k])
        raw: dict[str, dict[str, list[dict[str, Any]]]] = {b: {"base": [], "new": []} for b in args.only}
        t0 = time.perf_counter()
        for r in range(args.repeats):
            order = ("base", "new") if r % 2 == 0 else ("new", "base")
            for b in args.only:
                for k in order:
                    raw[b][k].append(run(trees[k], b, args.quick, caches[k], args.inner))
            print(f"repeat {r + 1}/{args.repeats} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    print(f"new = {ROOT}, base = {args.base_dir or args.base}; {args.repeats} interleaved repeats, "
          f"each the best of {args.inner} run(s)")
    for b in args.only:
        for what, (key, up) in (("absolute", FIGURES[b]), ("over its baseline", RELATIVE[b])):
            old = [x[key] for x in raw[b]["base"]]
            new = [x[key] for x in raw[b]["new"]]
            ratios = [speed(n, up) / speed(o, up) for o, n in zip(old, new, strict=True)]
            ci = interval_text(ratios)
            print(f"{b}. {key} ({what}): base {statistics.median(old):.4g} "
                  f"new {statistics.median(new):.4g}; speed new/base median "
                  f"{statistics.median(ratios):.3f} [{ci}min {min(ratios):.3f}, max {max(ratios):.3f}]")
    if args.out is not None:
        args.out.write_text(json.dumps(raw, indent=1))
    return raw


if __name__ == "__main__":
    main()
