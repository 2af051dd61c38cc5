"""The statistics benchmarks/compare_refs.py reports its speed ratios with."""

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


def test_interval_text_gives_the_interval_only_where_there_is_one() -> None:
    from compare_refs import interval_text

    xs = [float(x) for x in range(1, 16)]
    assert interval_text(xs) == "95 % CI {:.3f}-{:.3f}, ".format(*median_interval(xs))
    assert interval_text(xs[:5]) == ""
