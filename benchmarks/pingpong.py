"""Benchmark b's 1024-env step (or a's single-env step, or c's kernel step) of this checkout
against another git ref, in alternating blocks.

    python benchmarks/pingpong.py --base da4aac7 [--bench a|b|c] [--new REF] [--pairs 8] [--blocks 60]

compare_refs.py times each figure in a fresh process, seconds apart; on a shared virtual machine
the speed changes by tens of percent within seconds, and a whole process can run slow, so its
paired ratios spread from 0.6 to 1.6 and a 5 % question stays open. Here each tree runs in a
long-lived worker process (its own kkgym, its own numba cache, warmed before timing), and the two
workers take turns: a block of ``--steps`` steps of ``gym.make_vec("FallingTorus-v0", 1024)``
(env_speed.py b's env, actions and warm-up; with ``--bench a``, steps of a's single env, reset
when an episode ends; with ``--bench c``, control steps of c's kernel call on one state) in one,
then a block in the other, in the order ABBA BAAB ..., the idle worker blocked on a pipe meanwhile. Adjacent blocks are a few
milliseconds apart, so a change of the machine's speed falls on both. The block pairs give a
speed ratio new / base per block; each worker pair gives the median of its blocks' ratios; and
``--pairs`` fresh worker pairs (new processes, new memory layout) give the figure printed: the
median over pairs with a distribution-free 95 % interval (compare_refs.median_interval), and the
median over all blocks. The minimum block time of each tree is printed too.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from compare_refs import ROOT, export, interval_text

WORKER = r"""
import json, sys, time
sys.path.insert(0, {tree!r})
import numpy as np
import kkgym
assert kkgym.__file__.startswith({tree!r}), kkgym.__file__
{setup}
print("ready", flush=True)
for line in sys.stdin:
    steps = int(line)
    if steps <= 0:
        break
    t0 = time.perf_counter()
    for _ in range(steps):
        {step}
    print(json.dumps((time.perf_counter() - t0) / steps), flush=True)
"""

#: Per benchmark: the worker's setup (env_speed.py's, warmed up), the statement a step times, the
#: default steps per block (a block of ~50-100 ms), and what a step is.
BENCHES = {
    "a": (r"""
import gymnasium as gym
env = gym.make("FallingTorus-v0")
env.reset(seed=0)
acts = np.random.default_rng(0).uniform(-1, 1, (4096, 3)).astype(np.float32)
for a in acts[:200]:
    if any(env.step(a)[2:4]):
        env.reset()
""", "if any(env.step(acts[_ % 4096])[2:4]): env.reset()", 20_000, "single-env step"),
    "b": (r"""
import gymnasium as gym
n = 1024
env = gym.make_vec("FallingTorus-v0", num_envs=n)
env.reset(seed=0)
a = np.random.default_rng(0).uniform(-1, 1, (n, 3)).astype(np.float32)
for _ in range(20):
    env.step(a)
""", "env.step(a)", 100, "1024-env step"),
    "c": (r"""
from kkgym.envs.config import EnvConfig
from kkgym.physics import TorusParams, kernel, make_state, quat_from_tilt
from kkgym.physics.simulate import make_buffer
u = np.array([6e-6, -4e-6, 2e-6])
y0 = make_state((0.01, -0.02, -0.1), (0.8, -0.5, 3.0), quat_from_tilt(0.6, 0.3), (0, 0, 1.0))
h, nsub = EnvConfig().control_dt / EnvConfig().substeps, EnvConfig().substeps
step = kernel.fast_advance()
buf = make_buffer(TorusParams(), y0, torque=u)
for _ in range(20000):
    step(buf, h, nsub, False)
""", "step(buf, h, nsub, False)", 60_000, "control step of kernel.fast_advance"),
}


class Worker:
    """One tree's benchmark (BENCHES) in its own process, stepping a block when told."""

    def __init__(self, tree: Path, cache: Path, bench: str = "b") -> None:
        env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), KKGYM_CACHE_DIR=str(cache))
        setup, step = BENCHES[bench][:2]
        code = WORKER.format(tree=str(tree), setup=setup, step=step)
        self.p = subprocess.Popen([sys.executable, "-c", code],
                                  cwd=str(tree), env=env, stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE, text=True)
        assert self.p.stdout is not None and self.p.stdin is not None
        self.out, self.inp = self.p.stdout, self.p.stdin
        if self.out.readline().strip() != "ready":
            raise RuntimeError(f"the worker of {tree} did not start (exit code {self.p.wait()})")

    def block(self, steps: int) -> float:
        """Seconds per step over ``steps`` steps."""
        self.inp.write(f"{steps}\n")
        self.inp.flush()
        return float(json.loads(self.out.readline()))

    def close(self) -> None:
        self.inp.write("0\n")
        self.inp.flush()
        self.p.wait(timeout=60)


def one_pair(trees: dict[str, Path], caches: dict[str, Path], blocks: int,
             steps: int, bench: str = "b") -> dict[str, list[float]]:
    """Block times of both trees, alternating ABBA BAAB ... in fresh workers."""
    workers = {k: Worker(trees[k], caches[k], bench) for k in trees}
    times: dict[str, list[float]] = {k: [] for k in trees}
    try:
        for i in range(blocks):
            order = ("base", "new") if (i % 4) in (0, 3) else ("new", "base")
            for k in order:
                times[k].append(workers[k].block(steps))
    finally:
        for w in workers.values():
            w.close()
    return times


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", default="main", help="git ref to compare against (default main)")
    ap.add_argument("--base-dir", type=Path, default=None,
                    help="an exported tree to use instead of exporting --base")
    ap.add_argument("--new", default=None,
                    help="git ref to measure instead of this checkout (to find which commit changed it)")
    ap.add_argument("--pairs", type=int, default=8, help="fresh worker pairs (default 8)")
    ap.add_argument("--blocks", type=int, default=60, help="blocks per tree and pair (default 60)")
    ap.add_argument("--bench", choices=sorted(BENCHES), default="b",
                    help="env_speed.py's benchmark a (the single-env step), b (the 1024-env step, "
                         "default) or c (the kernel's control step of one state)")
    ap.add_argument("--steps", type=int, default=None,
                    help="steps per block (default 20000 for a, 100 for b, 60000 for c)")
    ap.add_argument("--out", type=Path, default=None, help="write the block times here (JSON)")
    ap.add_argument("--keep", type=Path, default=None,
                    help="keep the exported trees and their caches in this folder, one per commit, "
                         "and reuse them in later runs (a run then starts warm)")
    args = ap.parse_args(argv)
    if args.steps is None:
        args.steps = BENCHES[args.bench][2]
    for name in ("pairs", "blocks", "steps"):
        if getattr(args, name) < 1:
            ap.error(f"--{name}={getattr(args, name)} is out of range: it must be at least 1")
    with tempfile.TemporaryDirectory(prefix="kkgym-pingpong-") as tmp:
        t = args.keep or Path(tmp)

        def tree_of(ref: str) -> Path:
            # Named by the commit, so that a kept tree is reused only for the same code (a branch
            # name moves).
            sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short=12", f"{ref}^{{commit}}"],
                                 check=True, capture_output=True, text=True).stdout.strip()
            dest = t / f"tree-{sha}"
            return dest if args.keep is not None and dest.is_dir() else export(ref, dest)

        trees = {"base": args.base_dir or tree_of(args.base),
                 "new": ROOT if args.new is None else tree_of(args.new)}
        caches = {k: t / f"cache-{trees[k].name}" for k in trees}
        for k in trees:  # compile once, untimed
            Worker(trees[k], caches[k], args.bench).close()
        t0 = time.perf_counter()
        runs = []
        for p in range(args.pairs):
            runs.append(one_pair(trees, caches, args.blocks, args.steps, args.bench))
            print(f"pair {p + 1}/{args.pairs} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    per_pair = [statistics.median(o / n for o, n in zip(r["base"], r["new"], strict=True))
                for r in runs]
    every = [o / n for r in runs for o, n in zip(r["base"], r["new"], strict=True)]
    what = BENCHES[args.bench][3]
    print(f"new = {args.new or ROOT}, base = {args.base_dir or args.base}; {args.pairs} worker pairs, "
          f"{args.blocks} alternating blocks of {args.steps} steps each ({what})")
    print("speed new/base per pair (median of its block ratios): "
          + " ".join(f"{x:.3f}" for x in per_pair))
    ci = interval_text(per_pair)
    print(f"{args.bench}. speed new/base: median over pairs {statistics.median(per_pair):.3f} [{ci}"
          f"min {min(per_pair):.3f}, max {max(per_pair):.3f}]; median over all "
          f"{len(every)} blocks {statistics.median(every):.3f}")
    for k in ("base", "new"):
        ts = [x for r in runs for x in r[k]]
        print(f"   {k}: us per step, min {min(ts) * 1e6:.4g}, median {statistics.median(ts) * 1e6:.4g}")
    if args.out is not None:
        args.out.write_text(json.dumps(runs))
    return {"per_pair": per_pair, "blocks": every}


if __name__ == "__main__":
    main()
