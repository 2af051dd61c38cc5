"""The statistics benchmarks/compare_refs.py reports its speed ratios with, and pingpong.py's workers."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binom

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from compare_refs import median_interval


@pytest.mark.parametrize("n", [6, 7, 10, 15, 21, 25, 41, 100])
def test_median_interval_is_the_tightest_order_statistics_with_95_percent_coverage(n: int) -> None:
    xs = list(np.random.default_rng(n).permutation(np.arange(100.0, 100.0 + n)))
    lo, hi = median_interval(xs)
    k = int(lo - 100.0) + 1  # lo is the k-th smallest value
    assert hi == 100.0 + n - k  # symmetric: the k-th largest
    # [x_(k), x_(n+1-k)] covers the median with chance 1 - 2 P(Binomial(n, 1/2) <= k - 1) ...
    assert 1.0 - 2.0 * binom.cdf(k - 1, n, 0.5) >= 0.95
    # ... and the next tighter interval would not reach 95 %.
    assert 1.0 - 2.0 * binom.cdf(k, n, 0.5) < 0.95


def test_median_interval_covers_the_true_median_about_95_percent_of_the_time() -> None:
    rng = np.random.default_rng(0)
    hits = [lo <= 0.0 <= hi for lo, hi in (median_interval(list(rng.standard_cauchy(25)))
                                          for _ in range(4000))]
    assert 0.94 <= np.mean(hits) <= 0.975  # exact coverage at n = 25 is 0.957


@pytest.mark.parametrize(("values", "level", "match"), [
    ([1.0, 2.0, 3.0, 4.0, 5.0], 0.95, "5 values are too few"),
    ([1.0] * 10, 1.0, r"level=1\.0 is out of range"),
    ([1.0] * 10, 0.0, r"level=0\.0 is out of range"),
])
def test_median_interval_refuses_what_it_cannot_answer(values: list[float], level: float,
                                                       match: str) -> None:
    with pytest.raises(ValueError, match=match):
        median_interval(values, level)


def test_the_benchmarks_interval_is_the_packages() -> None:
    """One implementation: compare_refs (and pingpong through it) use kkgym.regimes'."""
    from kkgym.regimes import median_interval as package_interval

    for n in range(6, 60):
        xs = list(np.random.default_rng(n).normal(size=n))
        assert median_interval(xs) == package_interval(xs)[1:]


def test_interval_text_gives_the_interval_only_where_there_is_one() -> None:
    from compare_refs import interval_text

    xs = [float(x) for x in range(1, 16)]
    assert interval_text(xs) == "95 % CI {:.3f}-{:.3f}, ".format(*median_interval(xs))
    assert interval_text(xs[:5]) == ""


def test_every_pingpong_benchmark_is_a_worker_that_parses() -> None:
    from pingpong import BENCHES, WORKER

    assert set(BENCHES) == {"a", "b", "c"}
    for setup, step, steps, _ in BENCHES.values():
        compile(WORKER.format(tree="/x", setup=setup, step=step), "<worker>", "exec")
        assert steps >= 1


@pytest.mark.parametrize("bench", ["a", "c"])
def test_a_pingpong_worker_times_blocks_of_this_checkout(bench: str) -> None:
    from compare_refs import ROOT
    from pingpong import Worker

    from kkgym._jit import cache_folder

    folder = cache_folder()
    if folder is None:
        pytest.skip("caching is off on this machine")
    w = Worker(ROOT, folder.parent, bench)  # the tests' own cache: warm, or filled for them
    try:
        times = [w.block(5) for _ in range(3)]
    finally:
        w.close()
    assert all(0.0 < t < 1.0 for t in times), times  # seconds per step
