"""The in-step Gaussian draws: the ziggurat normals and the Ornstein-Uhlenbeck disturbance they drive.

Every statistic is computed from fixed keys (deterministic), and tolerances are several standard
errors of the statistic, so a wrong table, a wrong tail or a biased sign would fail them.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numba as nb
import numpy as np
import pytest
from scipy import stats

import kkgym  # noqa: F401 (registers the ids)
from kkgym.envs import noise
from kkgym.envs.layout import Cfg


@nb.njit(cache=False)
def _draw(key: np.uint64, n: int) -> tuple[np.ndarray, np.uint64]:
    out = np.empty(n)
    c = np.uint64(0)
    for i in range(n):
        out[i], c = noise.normal_zig(key, c)
    return out, c


N = 1_000_000


@pytest.fixture(scope="module")
def draws() -> np.ndarray:
    return _draw(np.uint64(2026), N)[0]


def test_ziggurat_is_standard_normal_by_kolmogorov_smirnov(draws: np.ndarray) -> None:
    # Critical value of the KS statistic at the 0.1 % level: 1.95 / sqrt(n).
    assert stats.kstest(draws, "norm").statistic < 1.95 / math.sqrt(N)


def test_ziggurat_moments(draws: np.ndarray) -> None:
    se = 1.0 / math.sqrt(N)
    assert abs(draws.mean()) < 5 * se
    assert abs(draws.var() - 1.0) < 5 * math.sqrt(2.0) * se
    assert abs(stats.skew(draws)) < 5 * math.sqrt(6.0) * se
    assert abs(stats.kurtosis(draws)) < 5 * math.sqrt(24.0) * se


@pytest.mark.parametrize("x", [0.5, 1.0, 2.0, noise.ZIGGURAT_R, 4.0])
def test_ziggurat_tail_fractions(draws: np.ndarray, x: float) -> None:
    # Beyond the ziggurat's base strip (R) the samples come from the separate tail method.
    p = 2.0 * stats.norm.sf(x)
    frac = float(np.mean(np.abs(draws) > x))
    assert abs(frac - p) < 5 * math.sqrt(p * (1 - p) / N)


def test_ziggurat_signs_are_symmetric_per_layer(draws: np.ndarray) -> None:
    # The same fraction of negatives in every band of |z|: the sign bit is not tied to the layer.
    edges = np.quantile(np.abs(draws), np.linspace(0, 1, 11))
    band = np.digitize(np.abs(draws), edges[1:-1])
    for b in range(10):
        neg = draws[band == b] < 0
        assert abs(neg.mean() - 0.5) < 5 * 0.5 / math.sqrt(neg.size)


def test_ziggurat_streams_of_different_keys_are_uncorrelated() -> None:
    a = _draw(np.uint64(7), 200_000)[0]
    b = _draw(np.uint64(8), 200_000)[0]
    assert abs(np.corrcoef(a, b)[0, 1]) < 5 / math.sqrt(a.size)
    # and a stream is not correlated with itself one draw later
    assert abs(np.corrcoef(a[:-1], a[1:])[0, 1]) < 5 / math.sqrt(a.size)


def test_ziggurat_layers_have_equal_area_and_the_top_one_closes() -> None:
    k, w, f = noise._ZK, noise._ZW, noise._ZF
    x = w * 2.0**52  # layer edges x_i; x_255 = R, decreasing upward
    assert x[255] == pytest.approx(noise.ZIGGURAT_R, rel=1e-15)
    r = noise.ZIGGURAT_R
    area = r * math.exp(-0.5 * r * r) + math.sqrt(0.5 * math.pi) * math.erfc(r / math.sqrt(2.0))
    # Layer i (1..255) is the rectangle of width x_i between heights f(x_i) and f(x_{i-1}) (f_0 = 1:
    # the top layer reaches x = 0); the base strip (0) has the same area with its tail.
    layers = x[1:] * (f[:-1] - f[1:])
    np.testing.assert_allclose(layers, area, rtol=1e-9)
    assert x[0] * f[255] == pytest.approx(area, rel=1e-12)
    # Fast acceptance in layer i: |x| below the next layer's width, x_{i-1} / x_i of the range.
    np.testing.assert_allclose(k[2:] / 2.0**52, x[1:-1] / x[2:], rtol=1e-12)
    assert np.all(np.diff(x[1:]) > 0) and k[1] == 0


def test_ou_disturbance_has_its_stationary_std_and_correlation() -> None:
    # Zero actions: the body torque held over a step is the disturbance alone. Over the batch it has
    # the OU process's stationary std (sigma = disturbance x torque bound, truncated at 4 sigma) and
    # lag-one correlation exp(-dt / tau).
    n = 1024
    env = gym.make_vec("FallingTorus-v0", num_envs=n, parallel=False)
    env.reset(seed=11)
    e = env.unwrapped._engine  # type: ignore[attr-defined]
    sigma = e.cfg[:, Cfg.OU_SIGMA][:, None]
    zero = np.zeros((n, 3), dtype=np.float32)
    ws = []
    for _ in range(6):
        env.step(zero)
        ws.append(e.ou[:, 0:3] / sigma)
    ws = np.array(ws)  # (steps, n, 3): the disturbance after each step
    m = ws[0].size
    trunc_std = math.sqrt(stats.truncnorm.var(-noise.NOISE_CLIP, noise.NOISE_CLIP))
    for z in ws:
        assert abs(z.std() - trunc_std) < 5 / math.sqrt(2 * m)
        assert np.abs(z).max() <= noise.NOISE_CLIP
    rho = float(e.cfg[0, Cfg.OU_DECAY])
    lag1 = np.mean([np.corrcoef(ws[t].ravel(), ws[t + 1].ravel())[0, 1] for t in range(5)])
    assert abs(lag1 - rho) < 5 * (1 - rho * rho) / math.sqrt(m)
    env.close()
