"""A short soak (benchmarks/soak.py runs the million-step version): ~50k steps after a warm-up must
not grow the process's resident memory by more than a few MB. A memory test, not a timing test.

5 MB over 50k steps is 100 bytes per step: a leak of one small Python object per step (an info
dict, an array view) would break it, while the allocator's own step-wise growth (measured: 0.1 MB
per 100k steps) stays far below it.
"""

from __future__ import annotations

import gc
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import kkgym  # noqa: F401  (registers the ids)

BOUND_MB = 5.0
STATUS = Path("/proc/self/status")


def rss_mb() -> float:
    gc.collect()
    for line in STATUS.read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status")


pytestmark = pytest.mark.skipif(not STATUS.exists(), reason="needs /proc/self/status (Linux)")


def test_fifty_thousand_single_env_steps_do_not_grow_memory() -> None:
    env = gym.make("FallingTorus-v0")
    env.reset(seed=0)
    rng = np.random.default_rng(0)

    def run(n: int) -> int:
        ended = 0
        for a in rng.uniform(-1, 1, (n, 3)).astype(np.float32):
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
                ended += 1
        return ended

    run(5_000)  # warm-up: compilation, caches, allocator pools
    before = rss_mb()
    assert run(50_000) >= 100  # many episodes, so resets are soaked too
    growth = rss_mb() - before
    assert growth < BOUND_MB, f"RSS grew by {growth:.2f} MB over 50k steps"


def test_fifty_thousand_vector_env_steps_do_not_grow_memory() -> None:
    env = gym.make_vec("FallingTorus-v0", num_envs=64, parallel=False)
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    for _ in range(100):
        env.step(rng.uniform(-1, 1, (64, 3)).astype(np.float32))
    before = rss_mb()
    ended = 0
    for _ in range(800):  # 51,200 env-steps, auto-resets included
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, (64, 3)).astype(np.float32))
        ended += int((term | trunc).sum())
    growth = rss_mb() - before
    assert ended >= 64
    assert growth < BOUND_MB, f"RSS grew by {growth:.2f} MB over 51k env-steps"
