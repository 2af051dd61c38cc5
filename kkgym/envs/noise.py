"""Randomness inside a step: a counter-based generator per row.

The disturbance and the observation noise of row i are drawn from (key, counter) pairs: output
``counter`` of SplitMix64 seeded with the row's key (``rng[i, Rng.KEY]``, drawn at each episode's
start from the env's seeded numpy generator, so ``reset(seed=...)`` fixes everything). Rows are
independent and reproducible whatever the batch around them. The disturbance's normals are drawn by
the ziggurat (:func:`normal_zig`), the rest (the disturbance's initial value, observation noise) by
Box-Muller (:func:`normal`); both are truncated at NOISE_CLIP standard deviations, so that the
observation bounds hold for every reachable state.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from kkgym._jit import jit

#: Disturbance and observation noise are Gaussian truncated at this many standard deviations.
NOISE_CLIP = 4.0

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


@jit
def _splitmix(x: np.uint64) -> np.uint64:
    z = x + _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@jit
def _uniform(key: np.uint64, ctr: np.uint64) -> float:
    """A uniform in (0, 1) from (key, counter): output ctr of SplitMix64 seeded with key (one
    mixing of key + (ctr + 1) x golden gamma), 53 random bits, never exactly 0."""
    z = _splitmix(key + ctr * _GOLDEN)
    return ((z >> np.uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)


@jit
def normal(key: np.uint64, ctr: np.uint64) -> float:
    """A standard normal (Box-Muller on two counter-based uniforms at 2 ctr, 2 ctr + 1)."""
    c2 = ctr * np.uint64(2)
    u1 = _uniform(key, c2)
    u2 = _uniform(key, c2 + np.uint64(1))
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


#: Where the ziggurat's tail begins.
ZIGGURAT_R = 3.6541528853610088


def _ziggurat_tables() -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Marsaglia and Tsang's 256-layer ziggurat for the standard normal (J. Stat. Softw. 5(8), 2000),
    for 52-bit magnitudes as numpy's generator uses it: layer 0 is the base strip with the tail
    beyond R; k[i] is the acceptance threshold, w[i] = x_i / 2^52, f[i] = exp(-x_i^2 / 2)."""
    m1 = 2.0**52
    dn = ZIGGURAT_R
    tn = dn
    # The area of each layer: the base strip R f(R) plus the tail beyond R.
    vn = dn * math.exp(-0.5 * dn * dn) + math.sqrt(0.5 * math.pi) * math.erfc(dn / math.sqrt(2.0))
    k = np.zeros(256, dtype=np.int64)
    w = np.zeros(256)
    f = np.zeros(256)
    q = vn / math.exp(-0.5 * dn * dn)
    k[0] = int((dn / q) * m1)
    w[0] = q / m1
    w[255] = dn / m1
    f[0] = 1.0
    f[255] = math.exp(-0.5 * dn * dn)
    for i in range(254, 0, -1):
        dn = math.sqrt(-2.0 * math.log(vn / dn + math.exp(-0.5 * dn * dn)))
        k[i + 1] = int((dn / tn) * m1)
        tn = dn
        f[i] = math.exp(-0.5 * dn * dn)
        w[i] = dn / m1
    return k, w, f


_ZK, _ZW, _ZF = _ziggurat_tables()
_MASK52 = np.uint64(0x000FFFFFFFFFFFFF)


@jit
def normal_zig(key: np.uint64, ctr: np.uint64) -> tuple[float, np.uint64]:
    """A standard normal by the ziggurat (:func:`_ziggurat_tables`) on the counter-based outputs
    c = ctr, ctr + 1, ...: one output and no transcendental function 99 % of the time (8 bits pick
    the layer, 1 the sign, 52 the magnitude); the wedges and the tail (Marsaglia's exponential
    method) draw further outputs. Returns the normal and the next unused counter."""
    c = ctr
    while True:
        r = _splitmix(key + c * _GOLDEN)
        c += np.uint64(1)
        idx = int(r & np.uint64(0xFF))
        neg = (r & np.uint64(0x100)) != np.uint64(0)
        rabs = np.int64((r >> np.uint64(9)) & _MASK52)  # < 2^52: signed converts in one instruction
        x = float(rabs) * _ZW[idx]
        if neg:
            x = -x
        if rabs < _ZK[idx]:
            return x, c
        if idx == 0:  # the tail |x| > R
            while True:
                xx = -math.log1p(-_uniform(key, c)) / ZIGGURAT_R
                yy = -math.log1p(-_uniform(key, c + np.uint64(1)))
                c += np.uint64(2)
                if yy + yy > xx * xx:
                    return (-(ZIGGURAT_R + xx) if neg else ZIGGURAT_R + xx), c
        # a wedge: accept under the density
        u = _uniform(key, c)
        c += np.uint64(1)
        if (_ZF[idx - 1] - _ZF[idx]) * u + _ZF[idx] < math.exp(-0.5 * x * x):
            return x, c


@jit
def clip(x: float, lim: float) -> float:
    """x clipped to [-lim, lim]."""
    if x > lim:
        return lim
    if x < -lim:
        return -lim
    return x


@jit
def tnormal(key: np.uint64, ctr: np.uint64) -> float:
    """A standard normal truncated (clipped) at +-NOISE_CLIP."""
    return clip(normal(key, ctr), NOISE_CLIP)
