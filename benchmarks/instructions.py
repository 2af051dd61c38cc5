"""Instructions per 1024-env step of this checkout against another git ref, counted by cachegrind.

    python benchmarks/instructions.py --base da4aac7 [--steps 200] [--cpu haswell]

Wall-clock figures on a shared virtual machine vary by 2x from one minute to the next (env_speed
and compare_refs show it), so a 5 % difference in the vector step cannot be seen in them. An
instruction count can: valgrind's cachegrind counts every instruction the process executes, the
same on every run. Each tree (``--base`` exported by ``git archive``, and this checkout) steps
``gym.make_vec("FallingTorus-v0", num_envs=1024, parallel=False)`` with fixed random actions, in
one thread; the count of a run of 40 steps is subtracted from that of 40 + ``--steps`` steps, so
imports, compiling and loading drop out. Printed: instructions per step of each tree (all of the
process: compiled step, Python, NumPy) and the ratio new / base.

Limits: an instruction count is a proxy, not a time. It is blind to memory stalls and alignment
(an access split over two cache lines costs time, not instructions), and valgrind cannot run
AVX-512 code, so both trees are compiled for ``--cpu`` (NUMBA_CPU_NAME; default haswell, AVX2)
into caches of their own rather than for this machine's CPU. Needs ``valgrind`` on the PATH;
takes a few minutes per tree.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from compare_refs import ROOT, export

WARM = 40
_STEPS = """
import sys
sys.path.insert(0, {root!r})
import numpy as np, gymnasium as gym, kkgym
assert kkgym.__file__.startswith({root!r}), kkgym.__file__
env = gym.make_vec("FallingTorus-v0", num_envs=1024, parallel=False)
env.reset(seed=0)
a = np.random.default_rng(0).uniform(-1, 1, (1024, 3)).astype(np.float32)
for _ in range({steps}):
    env.step(a)
"""


def _env(cache: Path, cpu: str) -> dict[str, str]:
    # One BLAS thread: OpenBLAS's idle workers spin for a while after a call, and their
    # instructions would count.
    return dict(os.environ, KKGYM_CACHE_DIR=str(cache), NUMBA_CPU_NAME=cpu, NUMBA_CPU_FEATURES="",
                NUMBA_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")


def count(tree: Path, steps: int, cache: Path, cpu: str, out: Path) -> int:
    """Instructions of a process that takes ``steps`` steps in ``tree`` (valgrind's cachegrind)."""
    subprocess.run(["valgrind", "--tool=cachegrind", "--cache-sim=no",
                    f"--cachegrind-out-file={out}", sys.executable, "-c",
                    _STEPS.format(root=str(tree), steps=steps)],
                   cwd=str(tree), env=_env(cache, cpu), check=True, capture_output=True)
    m = re.search(r"^summary:\s+(\d+)", out.read_text(), re.MULTILINE)
    if m is None:
        raise RuntimeError(f"no summary line in {out}")
    return int(m.group(1))


def per_step(tree: Path, steps: int, cache: Path, cpu: str, tmp: Path) -> float:
    # Compile natively first (compiling under valgrind would take hours), for the same CPU name.
    subprocess.run([sys.executable, "-c", _STEPS.format(root=str(tree), steps=1)], cwd=str(tree),
                   env=_env(cache, cpu), check=True, capture_output=True)
    short = count(tree, WARM, cache, cpu, tmp / "short.out")
    long = count(tree, WARM + steps, cache, cpu, tmp / "long.out")
    return (long - short) / steps


def main(argv: list[str] | None = None) -> dict[str, float]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", default="main", help="git ref to compare against (default main)")
    ap.add_argument("--steps", type=int, default=200, help="steps counted after the first 40")
    ap.add_argument("--cpu", default="haswell", help="NUMBA_CPU_NAME both trees are compiled for")
    args = ap.parse_args(argv)
    if args.steps < 1:
        raise ValueError(f"--steps must be >= 1, got {args.steps}")
    if shutil.which("valgrind") is None:
        raise SystemExit("benchmarks/instructions.py needs valgrind (apt install valgrind)")
    with tempfile.TemporaryDirectory(prefix="kkgym-instructions-") as tmp:
        t = Path(tmp)
        trees = {"base": export(args.base, t / "base"), "new": ROOT}
        res = {k: per_step(tree, args.steps, t / f"cache-{k}", args.cpu, t)
               for k, tree in trees.items()}
    print(f"new = {ROOT}, base = {args.base}; steps {WARM}..{WARM + args.steps} of 1024 envs, "
          f"serial, compiled for {args.cpu}")
    print(f"instructions per step: base {res['base']:.4g}, new {res['new']:.4g}; "
          f"new / base {res['new'] / res['base']:.4f}")
    return res


if __name__ == "__main__":
    main()
