"""The compiled half of an environment step, shared by the single and the vector env.

One call does, for every row of a batch: torque = clipped action x bound + disturbance; the physics
kernel's substeps (:func:`kkgym.physics.kernel.advance_row`, the very code the tests validate); the
Ornstein-Uhlenbeck disturbance update; the observation; and the reward terms. The single env is a
batch of one, so its numbers are the vector env's numbers by construction.

Randomness inside a step (disturbance, observation noise) comes from a counter-based generator
(SplitMix64 of a per-episode key and a counter): reproducible, independent per row, and the key is
drawn from the env's ``np_random`` at reset, so ``reset(seed=...)`` fixes everything. The
disturbance's normals are drawn by the ziggurat (:func:`normal_zig`), the rest (the disturbance's
initial value, observation noise) by Box-Muller (:func:`normal`).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from llvmlite import ir
from numba.extending import intrinsic
from numpy.typing import NDArray

from kkgym._jit import jit, jit_inline, jit_parallel, jit_rows
from kkgym.physics import kernel as K

# ----- per-env configuration vector (float64) ---------------------------------------------------
C_MAX_TORQUE = 0  # N m per axis
C_OU_DECAY = 1  # exp(-dt / tau_d)
C_OU_SIGMA = 2  # stationary std of each disturbance component, N m
C_NOISE = 3  # observation noise std, scaled units
C_V_SCALE = 4  # m/s
C_W_SCALE = 5  # rad/s
C_Z_SCALE = 6  # m
C_H = 7  # substep, s
C_NSUB = 8  # substeps per control step
C_DT = 9  # control step, s
C_TASK = 10  # task id, see TASK_IDS
C_W_TILT = 11  # reward weights, see kkgym.envs.rewards
C_W_RATE = 12
C_W_EFFORT = 13
C_BONUS = 14
C_SUCCESS_TILT = 15  # rad
C_W_LATERAL = 16
N_CFG = 17

# ----- per-env work vector (float64) -------------------------------------------------------------
W_OU = 0  # disturbance torque now, 3 columns, N m
W_UH = 3  # previous world horizontal velocity (2), for the regime rewards
W_TURN = 5  # accumulated turning of the horizontal velocity, rad
W_TURN_EMA = 6  # chaotic: length of the lateral swing since the last reversal, m
W_AXIS = 7  # running principal direction of the lateral velocity (2)
W_VMEAN = 9  # running mean of the world horizontal velocity over MEAN_S (2), m/s
W_SPEC = 11  # chaotic: windowed spectrum of the lateral fluctuation, N_SPEC bins (re, im each)
N_SPEC = 24
SPEC_WINDOW_S = 10.0  # chaotic: the spectrum's exponential window, s
SPEC_LINES = 4  # chaotic: strongest bins (with their neighbours) not paid as broadband
N_WORK = W_SPEC + 2 * N_SPEC

# ----- diagnostics per step (float64) ------------------------------------------------------------
D_TILT = 0  # rad
D_CLEARANCE = 1  # m
D_SPEED = 2  # |U|, m/s
D_HSPEED = 3  # horizontal speed in the world frame, m/s
D_EFFORT = 4  # |a|^2 of the clipped action, -
N_DIAG = 5

# ----- reward terms ------------------------------------------------------------------------------
R_TILT = 0
R_RATE = 1
R_EFFORT = 2
R_TASK = 3  # the regime tasks' dense term (0 for land-flat)
R_TERMINAL = 4
R_TOTAL = 5
N_TERMS = 6
TERM_NAMES = ("tilt", "rate", "effort", "task", "terminal")

#: Averaging time of the running mean horizontal velocity of the zigzag and chaotic tasks, s: a
#: steady glide equals its mean and earns nothing; an oscillation faster than this does.
MEAN_S = 4.0

TASK_LAND_FLAT = 0
TASK_ZIGZAG = 1
TASK_HELICAL = 2
TASK_CHAOTIC = 3

OBS_DIM = 13
NOISE_CLIP = 4.0

# kkgym._jit's decorators (see there why each exists). Per-row helpers taking arrays are inlined
# into their (_jit_rows) callers: inlined there, they add no call and, without NRT, no reference
# counting.
_jit = jit
_jit_parallel = jit_parallel
_jit_rows = jit_rows
_jit_inline = jit_inline

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


@_jit
def _splitmix(x: np.uint64) -> np.uint64:
    z = x + _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@_jit
def _uniform(key: np.uint64, ctr: np.uint64) -> float:
    """A uniform in (0, 1) from (key, counter): output ctr of SplitMix64 seeded with key (one
    mixing of key + (ctr + 1) x golden gamma), 53 random bits, never exactly 0."""
    z = _splitmix(key + ctr * _GOLDEN)
    return ((z >> np.uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)


@_jit
def normal(key: np.uint64, ctr: np.uint64) -> float:
    """A standard normal (Box-Muller on two counter-based uniforms at 2 ctr, 2 ctr + 1)."""
    c2 = ctr * np.uint64(2)
    u1 = _uniform(key, c2)
    u2 = _uniform(key, c2 + np.uint64(1))
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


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


#: Where the ziggurat's tail begins.
ZIGGURAT_R = 3.6541528853610088
_ZK, _ZW, _ZF = _ziggurat_tables()
_MASK52 = np.uint64(0x000FFFFFFFFFFFFF)


@_jit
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


@_jit
def _clip(x: float, lim: float) -> float:
    if x > lim:
        return lim
    if x < -lim:
        return -lim
    return x


@_jit
def _tnormal(key: np.uint64, ctr: np.uint64) -> float:
    """A standard normal truncated (clipped) at +-NOISE_CLIP, so the observation bounds hold."""
    return _clip(normal(key, ctr), NOISE_CLIP)


@_jit_rows
def _observe_row(b: NDArray[np.float64], i: int, cfg: NDArray[np.float64],
                 rng: NDArray[np.uint64], obs: NDArray[np.float32]) -> None:
    """Scaled observation of row i (see the env docstring), with truncated Gaussian noise."""
    qw = b[i, 6]
    qx = b[i, 7]
    qy = b[i, 8]
    qz = b[i, 9]
    vs = 1.0 / cfg[i, C_V_SCALE]
    ws = 1.0 / cfg[i, C_W_SCALE]
    sig = cfg[i, C_NOISE]
    o = (
        b[i, 0] * vs, b[i, 1] * vs, b[i, 2] * vs,
        b[i, 3] * ws, b[i, 4] * ws, b[i, 5] * ws,
        # World z and x axes in body coordinates: rows 3 and 1 of R(q); continuous in q.
        2.0 * (qx * qz - qw * qy), 2.0 * (qy * qz + qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy),
        1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy - qw * qz), 2.0 * (qx * qz + qw * qy),
        b[i, 12] / cfg[i, C_Z_SCALE],
    )
    for j in range(OBS_DIM):
        x = o[j]
        if sig > 0.0:
            x += sig * _tnormal(rng[i, 0], rng[i, 1])
            rng[i, 1] += np.uint64(1)
        obs[i, j] = x


@_jit_rows
def _row_finite(b: NDArray[np.float64], i: int) -> bool:
    for j in range(K.B_STATUS):  # noqa: SIM110 (numba compiles no generator expressions)
        if not math.isfinite(b[i, j]):
            return False
    return True


@_jit_rows
def _tilt_cos(b: NDArray[np.float64], i: int) -> float:
    """cos of the tilt of row i's symmetry axis from the vertical, in [0, 1] (|R_33|)."""
    qx = b[i, 7]
    qy = b[i, 8]
    c = abs(1.0 - 2.0 * (qx * qx + qy * qy))
    return c if c < 1.0 else 1.0


@_jit_rows
def _world_hvel(b: NDArray[np.float64], i: int) -> tuple[float, float]:
    """World-frame horizontal velocity (R U)_x, (R U)_y of row i, m/s."""
    qw = b[i, 6]
    qx = b[i, 7]
    qy = b[i, 8]
    qz = b[i, 9]
    v1 = b[i, 0]
    v2 = b[i, 1]
    v3 = b[i, 2]
    vx = (1.0 - 2.0 * (qy * qy + qz * qz)) * v1 + 2.0 * (qx * qy - qw * qz) * v2 \
        + 2.0 * (qx * qz + qw * qy) * v3
    vy = 2.0 * (qx * qy + qw * qz) * v1 + (1.0 - 2.0 * (qx * qx + qz * qz)) * v2 \
        + 2.0 * (qy * qz - qw * qx) * v3
    return vx, vy


@_jit_rows
def reset_row(b: NDArray[np.float64], i: int, cfg: NDArray[np.float64], rng: NDArray[np.uint64],
              work: NDArray[np.float64], obs: NDArray[np.float32]) -> None:
    """Start an episode in row i, whose state, params and rng key are already set."""
    sig = cfg[i, C_OU_SIGMA]
    for j in range(3):
        work[i, W_OU + j] = sig * _tnormal(rng[i, 0], rng[i, 1])
        rng[i, 1] += np.uint64(1)
    vx, vy = _world_hvel(b, i)
    work[i, W_UH] = vx
    work[i, W_UH + 1] = vy
    work[i, W_TURN] = 0.0
    work[i, W_TURN_EMA] = 0.0
    work[i, W_AXIS] = 0.0
    work[i, W_AXIS + 1] = 0.0
    work[i, W_VMEAN] = vx
    work[i, W_VMEAN + 1] = vy
    for k in range(2 * N_SPEC):
        work[i, W_SPEC + k] = 0.0
    b[i, K.B_T] = 0.0
    b[i, K.B_STATUS] = K.FLYING
    for j in range(3):
        b[i, K.B_U + j] = 0.0
    _observe_row(b, i, cfg, rng, obs)


@_jit_inline
def _torque_row(i: int, b: NDArray[np.float64], a: NDArray[np.float32], cfg: NDArray[np.float64],
                work: NDArray[np.float64], diag: NDArray[np.float64]) -> None:
    """Row i's body torque for this step (clipped action x bound + disturbance) into the buffer."""
    tmax = cfg[i, C_MAX_TORQUE]
    effort = 0.0
    for j in range(3):
        aj = _clip(float(a[i, j]), 1.0)
        effort += aj * aj
        b[i, K.B_U + j] = aj * tmax + work[i, W_OU + j]
    diag[i, D_EFFORT] = effort


@_jit_inline
def _finish_row(i: int, b: NDArray[np.float64], cfg: NDArray[np.float64],
                rng: NDArray[np.uint64], work: NDArray[np.float64], obs: NDArray[np.float32],
                terms: NDArray[np.float64], diag: NDArray[np.float64]) -> None:
    """After the physics: row i's disturbance update, observation, diagnostics and reward terms."""
    if b[i, K.B_STATUS] == K.NUMERICAL_ERROR and not _row_finite(b, i):
        # Only reachable by writing a non-finite state into the buffer: keep the last observation
        # and report no reward rather than compute from NaN.
        for j in range(N_TERMS):
            terms[i, j] = 0.0
        return

    # Disturbance: exact OU update over one control step, truncated like its stationary law.
    dec = cfg[i, C_OU_DECAY]
    sig = cfg[i, C_OU_SIGMA]
    kick = sig * math.sqrt(1.0 - dec * dec)
    lim = NOISE_CLIP * sig
    # Three normals by the ziggurat (the polar method's logarithms were ~15 % of the step).
    z0, c = normal_zig(rng[i, 0], rng[i, 1])
    z1, c = normal_zig(rng[i, 0], c)
    z2, c = normal_zig(rng[i, 0], c)
    rng[i, 1] = c
    work[i, W_OU] = _clip(work[i, W_OU] * dec + kick * z0, lim)
    work[i, W_OU + 1] = _clip(work[i, W_OU + 1] * dec + kick * z1, lim)
    work[i, W_OU + 2] = _clip(work[i, W_OU + 2] * dec + kick * z2, lim)

    _observe_row(b, i, cfg, rng, obs)

    ctilt = _tilt_cos(b, i)
    tilt = math.acos(ctilt)
    speed = math.sqrt(b[i, 0] * b[i, 0] + b[i, 1] * b[i, 1] + b[i, 2] * b[i, 2])
    vx, vy = _world_hvel(b, i)
    hspeed = math.sqrt(vx * vx + vy * vy)
    effort = diag[i, D_EFFORT]
    diag[i, D_TILT] = tilt
    diag[i, D_CLEARANCE] = K.row_clearance(b, i)
    diag[i, D_SPEED] = speed
    diag[i, D_HSPEED] = hspeed

    dt = cfg[i, C_DT]
    wsc = cfg[i, C_W_SCALE]
    w12 = (b[i, 3] * b[i, 3] + b[i, 4] * b[i, 4]) / (wsc * wsc)
    task = int(cfg[i, C_TASK])
    r_task = 0.0
    if task == TASK_LAND_FLAT:
        r_tilt = -cfg[i, C_W_TILT] * (1.0 - ctilt) * dt
        r_rate = -cfg[i, C_W_RATE] * w12 * dt
    else:
        # Regime tasks: keep the torus from tumbling (a mild tilt penalty past 45 degrees).
        r_tilt = -cfg[i, C_W_TILT] * max(0.0, tilt - 0.25 * math.pi) * dt
        r_rate = 0.0
        r_task = _regime_reward(task, vx, vy, cfg, work, i) * dt
    work[i, W_UH] = vx
    work[i, W_UH + 1] = vy
    r_eff = -cfg[i, C_W_EFFORT] * effort * dt
    r_term = 0.0
    if b[i, K.B_STATUS] == K.LANDED and task == TASK_LAND_FLAT:
        st = cfg[i, C_SUCCESS_TILT]
        if tilt <= st:
            r_term = cfg[i, C_BONUS]
        else:
            # Worse the further from flat: -bonus at edge-on.
            r_term = -cfg[i, C_BONUS] * (tilt - st) / (0.5 * math.pi - st)
    terms[i, R_TILT] = r_tilt
    terms[i, R_RATE] = r_rate
    terms[i, R_EFFORT] = r_eff
    terms[i, R_TASK] = r_task
    terms[i, R_TERMINAL] = r_term
    terms[i, R_TOTAL] = r_tilt + r_rate + r_eff + r_task + r_term


@_jit
def _regime_reward(task: int, vx: float, vy: float, cfg: NDArray[np.float64],
                   work: NDArray[np.float64], i: int) -> float:
    """Dense per-second reward of the regime tasks (see kkgym.envs.rewards for the definitions)."""
    px = work[i, W_UH]
    py = work[i, W_UH + 1]
    vref = cfg[i, C_V_SCALE]
    dt = cfg[i, C_DT]
    wl = cfg[i, C_W_LATERAL]
    # Turning of the horizontal velocity over the step, in (-pi, pi].
    moving = (px * px + py * py) > 0.0 and (vx * vx + vy * vy) > 0.0
    dphi = math.atan2(px * vy - py * vx, px * vx + py * vy) if moving else 0.0
    h = math.sqrt(vx * vx + vy * vy) / vref
    if task == TASK_HELICAL:
        # Steady turning one way while moving sideways: the signed turning rate times the horizontal
        # speed, in the sense of the accumulated turning so far.
        work[i, W_TURN] += dphi
        sense = 1.0 if work[i, W_TURN] >= 0.0 else -1.0
        return wl * sense * dphi / dt * min(h, 1.0)
    # Fluctuation of the horizontal velocity about its running mean (zigzag and chaotic): a steady
    # or slowly turning glide has none, so it cannot be mistaken for the oscillation asked for.
    am = dt / MEAN_S
    mx = (1.0 - am) * work[i, W_VMEAN] + am * vx
    my = (1.0 - am) * work[i, W_VMEAN + 1] + am * vy
    work[i, W_VMEAN] = mx
    work[i, W_VMEAN + 1] = my
    fx = vx - mx
    fy = vy - my
    if task == TASK_ZIGZAG:
        # Planar oscillation: the fluctuation along a running principal axis of the fluctuation,
        # minus the fluctuation across it and half the mean drift. The axis is the leading
        # eigenvector of the running mean of the outer product of the fluctuation's direction, kept
        # as a doubled-angle vector, averaged over 30 s: an axis that followed the motion within
        # seconds (2.5 s before) turned along with an elliptic or precessing swing and paid it as
        # planar, which PPO exploited (planarity ~0.56, classified undetermined).
        n2 = fx * fx + fy * fy
        if n2 > 0.0:
            aa = min(1.0, dt / 30.0)
            work[i, W_AXIS] = (1.0 - aa) * work[i, W_AXIS] + aa * (fx * fx - fy * fy) / n2
            work[i, W_AXIS + 1] = (1.0 - aa) * work[i, W_AXIS + 1] + aa * 2.0 * fx * fy / n2
        ang = 0.5 * math.atan2(work[i, W_AXIS + 1], work[i, W_AXIS])
        ex = math.cos(ang)
        ey = math.sin(ang)
        along = (fx * ex + fy * ey) / vref
        across = (-fx * ey + fy * ex) / vref
        drift = math.sqrt(mx * mx + my * my) / vref
        return wl * (min(abs(along), 1.0) - min(abs(across), 1.0) - 0.5 * min(drift, 1.0))
    # CHAOTIC: broadband lateral motion, the classifier's spectral criterion made dense. The
    # fluctuation u = fx + i fy feeds N_SPEC exponentially windowed (SPEC_WINDOW_S) Fourier bins
    # at +-0.1 ... +-1.2 Hz (0.1 Hz apart, about the window's resolution), P_k = |z_k|^2. The
    # reward is the power outside the 4 strongest bins and their same-sign neighbours, over
    # max(total, (0.2 v_scale)^2): a periodic or two-frequency path (planar or circular, a helix
    # with uneven turning) puts its power in a few bins and earns about nothing however large, a
    # small one earns little, and a chaotic one keeps a share of its power spread over many bins.
    # The bins are read back from the work array rather than copied (no allocation per step).
    lam = math.exp(-dt / SPEC_WINDOW_S)
    tot = 0.0
    for k in range(N_SPEC):
        f = (0.1 + 0.1 * (k // 2)) * (1.0 if k % 2 == 0 else -1.0)
        c = math.cos(2.0 * math.pi * f * dt)
        sn = math.sin(2.0 * math.pi * f * dt)
        zr = work[i, W_SPEC + 2 * k]
        zi = work[i, W_SPEC + 2 * k + 1]
        nr = lam * (c * zr - sn * zi) + (1.0 - lam) * fx
        ni = lam * (sn * zr + c * zi) + (1.0 - lam) * fy
        work[i, W_SPEC + 2 * k] = nr
        work[i, W_SPEC + 2 * k + 1] = ni
        tot += nr * nr + ni * ni
    removed = 0.0
    taken = 0  # bit k: bin k already counted among the lines
    for _ in range(SPEC_LINES):
        best = -1
        pbest = -1.0
        for k in range(N_SPEC):
            if (taken >> k) & 1 == 0:
                pk = work[i, W_SPEC + 2 * k] ** 2 + work[i, W_SPEC + 2 * k + 1] ** 2
                if pk > pbest:
                    pbest = pk
                    best = k
        if best < 0:
            break
        for d in (-2, 0, 2):  # the neighbours at the same sign of frequency
            kk = best + d
            if 0 <= kk < N_SPEC and (taken >> kk) & 1 == 0:
                removed += work[i, W_SPEC + 2 * kk] ** 2 + work[i, W_SPEC + 2 * kk + 1] ** 2
                taken |= 1 << kk
    resid = max(0.0, tot - removed)
    p0 = (0.2 * vref) ** 2
    return wl * resid / max(tot, p0)


@_jit_rows
def actions_finite(actions: NDArray[np.float32]) -> bool:
    """True when every entry of the (N, 3) C-contiguous actions is finite: no float32 has all
    exponent bits set (a max over the bits, which compiles to vector code; isfinite per entry with
    an early exit does not)."""
    bits = actions.view(np.uint32)
    top = np.uint32(0)
    for i in range(bits.shape[0]):
        for j in range(bits.shape[1]):
            top = max(top, bits[i, j] & _EXPONENT32)
    return top != _EXPONENT32


_EXPONENT32 = np.uint32(0x7F800000)


@_jit_rows
def _step_chunk(rows: NDArray[np.int64], start: int, cnt: int, b: NDArray[np.float64],
                actions: NDArray[np.float32], cfg: NDArray[np.float64], rng: NDArray[np.uint64],
                work: NDArray[np.float64], obs: NDArray[np.float32], terms: NDArray[np.float64],
                diag: NDArray[np.float64], ws: NDArray[np.float64]) -> None:
    """One control step of rows[start:start + cnt] (at most one kernel block of them)."""
    for k in range(start, start + cnt):
        _torque_row(rows[k], b, actions, cfg, work, diag)
    i0 = rows[start]
    K.advance_chunk(b, rows, start, cnt, cfg[i0, C_H], int(cfg[i0, C_NSUB]), True, ws)
    for k in range(start, start + cnt):
        _finish_row(rows[k], b, cfg, rng, work, obs, terms, diag)


@_jit_rows
def _step_rows(b: NDArray[np.float64], actions: NDArray[np.float32], cfg: NDArray[np.float64],
               rng: NDArray[np.uint64], work: NDArray[np.float64], obs: NDArray[np.float32],
               terms: NDArray[np.float64], diag: NDArray[np.float64]) -> None:
    """One control step of every FLYING row, row by row on the scalar path."""
    for i in range(b.shape[0]):
        if b[i, K.B_STATUS] == K.FLYING:
            _torque_row(i, b, actions, cfg, work, diag)
            K.advance_row(b, i, cfg[i, C_H], int(cfg[i, C_NSUB]), True)
            _finish_row(i, b, cfg, rng, work, obs, terms, diag)


@_jit
def _step_flying(b: NDArray[np.float64], actions: NDArray[np.float32], cfg: NDArray[np.float64],
                 rng: NDArray[np.uint64], work: NDArray[np.float64], obs: NDArray[np.float32],
                 terms: NDArray[np.float64], diag: NDArray[np.float64]) -> None:
    """:func:`step_batch` once the actions are known to be finite."""
    if b.shape[0] < K.MIN_BLOCK_ROWS:  # the single env: no block, no allocation
        _step_rows(b, actions, cfg, rng, work, obs, terms, diag)
        return
    rows = K.flying_rows(b)
    m = rows.shape[0]
    ws = np.empty(K.WORKSPACE)
    for c in range(0, m, K.LANES):
        _step_chunk(rows, c, min(K.LANES, m - c), b, actions, cfg, rng, work, obs, terms, diag, ws)


@_jit
def step_batch(b: NDArray[np.float64], actions: NDArray[np.float32], cfg: NDArray[np.float64],
               rng: NDArray[np.uint64], work: NDArray[np.float64], obs: NDArray[np.float32],
               terms: NDArray[np.float64], diag: NDArray[np.float64]) -> bool:
    """One control step of every FLYING row: b (N, B_WIDTH), actions (N, 3), cfg (N, N_CFG),
    rng (N, 2) uint64 (key, counter), work (N, N_WORK), obs (N, 13) float32, terms (N, N_TERMS),
    diag (N, N_DIAG). Rows not FLYING are left alone. The substep and substep count are the batch's
    (an Engine's rows share them). Returns False, changing nothing, when an action is not finite
    (the caller raises)."""
    if not actions_finite(actions):
        return False
    _step_flying(b, actions, cfg, rng, work, obs, terms, diag)
    return True


# ----- the vector env's per-step outcome -----------------------------------------------------------
#: Rows of the info block written by :func:`outcomes`: the vector env's per-step infos, then the
#: end-of-episode ones (0 where a row did not land this step).
I_TILT_DEG = 0
I_HEIGHT = 1
I_CLEARANCE = 2
I_TIME = 3
I_TERMS = 4  # the five reward terms, in TERM_NAMES order
I_LANDING_TILT = I_TERMS + 5  # deg
I_LANDING_SPEED = I_LANDING_TILT + 1  # m/s
I_FALL_TIME = I_LANDING_SPEED + 1  # s
N_INFO = I_FALL_TIME + 1
#: Rows of the flags written by :func:`outcomes`.
F_TERMINATED = 0
F_TRUNCATED = 1
F_NUMERICAL = 2
F_LANDED = 3
F_SUCCESS = 4
F_DONE = 5
N_FLAGS = 6


@_jit_inline
def _outcome_row(i: int, restart: bool, b: NDArray[np.float64], terms: NDArray[np.float64],
                 diag: NDArray[np.float64], steps: NDArray[np.int64], max_time: float,
                 max_steps: int, success_tilt_deg: float, is_flat: bool, flags: NDArray[np.bool_],
                 rewards: NDArray[np.float64], info: NDArray[np.float64]) -> bool:
    """Row i's outcome (see :func:`outcomes`); returns whether its episode ended."""
    st = b[i, K.B_STATUS]
    tilt_deg = math.degrees(diag[i, D_TILT])
    term = False
    trunc = False
    num = False
    if restart:
        rewards[i] = 0.0
    else:
        term = st == K.LANDED
        num = st == K.NUMERICAL_ERROR
        trunc = (num or b[i, K.B_T] >= max_time - 1e-9) and not term
        if max_steps >= 0 and steps[i] >= max_steps:
            trunc = True
        rewards[i] = terms[i, R_TOTAL]
    end = term or trunc
    land = end and st == K.LANDED
    flags[F_TERMINATED, i] = term
    flags[F_TRUNCATED, i] = trunc
    flags[F_NUMERICAL, i] = num
    flags[F_LANDED, i] = land
    flags[F_SUCCESS, i] = land and is_flat and tilt_deg <= success_tilt_deg
    flags[F_DONE, i] = end
    info[I_TILT_DEG, i] = tilt_deg
    info[I_HEIGHT, i] = b[i, K.B_Y + 12]
    info[I_CLEARANCE, i] = diag[i, D_CLEARANCE]
    info[I_TIME, i] = b[i, K.B_T]
    for j in range(5):
        info[I_TERMS + j, i] = terms[i, j]
    info[I_LANDING_TILT, i] = tilt_deg if land else 0.0
    info[I_LANDING_SPEED, i] = diag[i, D_SPEED] if land else 0.0
    info[I_FALL_TIME, i] = b[i, K.B_T] if land else 0.0
    return end


@_jit_rows
def outcomes(b: NDArray[np.float64], terms: NDArray[np.float64], diag: NDArray[np.float64],
             steps: NDArray[np.int64], restart: NDArray[np.bool_], max_time: float,
             max_steps: int, success_tilt_deg: float, is_flat: bool, flags: NDArray[np.bool_],
             rewards: NDArray[np.float64], info: NDArray[np.float64]) -> int:
    """After a batch step, per row: the flags (N_FLAGS, N): terminated (landed), truncated (a
    numerical error, the time limit, or max_steps when >= 0: Gymnasium's TimeLimit truncates at
    the step limit even when the episode also terminated), numerical, landed and success (where
    the episode ended), done (terminated or truncated); the reward; and the info block (N_INFO, N).
    Rows in ``restart`` were not stepped (NEXT_STEP autoreset): all False, reward 0. Returns how
    many rows ended."""
    ended = 0
    for i in range(b.shape[0]):
        if _outcome_row(i, restart[i], b, terms, diag, steps, max_time, max_steps,
                        success_tilt_deg, is_flat, flags, rewards, info):
            ended += 1
    return ended


# ----- episode starts ----------------------------------------------------------------------------
# Columns of the per-row override array of start_rows: NaN means "draw it", a number replaces the draw.
O_TILT = 0  # rad
O_AZIMUTH = 1  # rad
O_SPIN_ANGLE = 2  # rad
O_OMEGA = 3  # body frame, 3, rad/s
O_VELOCITY = 6  # body frame, 3, m/s
O_HEIGHT = 9  # m
N_OVERRIDE = 10
# Columns of the start limits (from the EnvConfig).
L_MAX_TILT = 0  # rad
L_MAX_OMEGA = 1  # rad/s, in-plane
L_MAX_SPIN = 2  # rad/s, about the symmetry axis
L_HEIGHT = 3  # release height, m
L_DISTURBANCE = 4  # OU std as a fraction of the torque bound
N_LIMITS = 5


@_jit
def _tilt_quat(tilt: float, azimuth: float, spin_angle: float) -> tuple[float, float, float, float]:
    """q = q_z(azimuth) (x) q_y(tilt) (x) q_z(spin_angle) (kkgym.physics.state.quat_from_tilt)."""
    ca, sa = math.cos(0.5 * azimuth), math.sin(0.5 * azimuth)
    ct, st = math.cos(0.5 * tilt), math.sin(0.5 * tilt)
    cs, ss = math.cos(0.5 * spin_angle), math.sin(0.5 * spin_angle)
    w, x, y, z = ca * ct, -sa * st, ca * st, sa * ct
    return (w * cs - z * ss, x * cs + y * ss, y * cs - x * ss, w * ss + z * cs)


@_jit
def _pick(override: float, drawn: float) -> float:
    return drawn if math.isnan(override) else override


@_jit_rows
def start_rows(rows: NDArray[np.int64], u: NDArray[np.float64], keys: NDArray[np.uint64],
               over: NDArray[np.float64], packed: NDArray[np.float64], bound: NDArray[np.float64],
               lim: NDArray[np.float64], b: NDArray[np.float64], cfg: NDArray[np.float64],
               rng: NDArray[np.uint64], work: NDArray[np.float64], obs: NDArray[np.float32],
               terms: NDArray[np.float64], diag: NDArray[np.float64],
               steps: NDArray[np.int64]) -> int:
    """Start an episode in each listed row k -> rows[k]: the initial state from the six uniforms
    u[k] (or the overrides over[k], NaN = draw), torus packed[k], torque bound bound[k], generator
    key keys[k]. Returns -1, or the first k whose torus would start touching the bottom (that row
    and the ones after it are left unchanged)."""
    for k in range(rows.shape[0]):
        i = rows[k]
        tilt = _pick(over[k, O_TILT], lim[L_MAX_TILT] * u[k, 0])
        azimuth = _pick(over[k, O_AZIMUTH], 2.0 * math.pi * u[k, 1])
        spin_angle = _pick(over[k, O_SPIN_ANGLE], 2.0 * math.pi * u[k, 2])
        r = lim[L_MAX_OMEGA] * math.sqrt(u[k, 3])
        phi = 2.0 * math.pi * u[k, 4]
        w1 = _pick(over[k, O_OMEGA], r * math.cos(phi))
        w2 = _pick(over[k, O_OMEGA + 1], r * math.sin(phi))
        w3 = _pick(over[k, O_OMEGA + 2], lim[L_MAX_SPIN] * (2.0 * u[k, 5] - 1.0))
        v1 = _pick(over[k, O_VELOCITY], 0.0)
        v2 = _pick(over[k, O_VELOCITY + 1], 0.0)
        v3 = _pick(over[k, O_VELOCITY + 2], 0.0)
        height = _pick(over[k, O_HEIGHT], lim[L_HEIGHT])
        q = _tilt_quat(tilt, azimuth, spin_angle)
        y = (v1, v2, v3, w1, w2, w3, q[0], q[1], q[2], q[3], 0.0, 0.0, height)
        # The kernel's own contact test, so a start accepted here is one the first step does not
        # "land" at once.
        c = K._clearance(y, packed[k])
        if not c > 0.0:
            return k
        for j in range(13):
            b[i, K.B_Y + j] = y[j]
        for j in range(packed.shape[1]):
            b[i, K.B_P + j] = packed[k, j]
        cfg[i, C_MAX_TORQUE] = bound[k]
        cfg[i, C_OU_SIGMA] = lim[L_DISTURBANCE] * bound[k]
        rng[i, 0] = keys[k]
        rng[i, 1] = np.uint64(0)
        steps[i] = 0
        for j in range(N_TERMS):
            terms[i, j] = 0.0
        reset_row(b, i, cfg, rng, work, obs)
        diag[i, D_TILT] = tilt
        diag[i, D_CLEARANCE] = c
        diag[i, D_SPEED] = math.sqrt(v1 * v1 + v2 * v2 + v3 * v3)
        diag[i, D_HSPEED] = 0.0
        diag[i, D_EFFORT] = 0.0
    return -1


#: Columns of an episode's ten uniform draws (kkgym.envs.engine draws them): three for the torus,
#: six for the initial state (start_rows' u), one scaled by KEY_SCALE to the in-step generator's
#: 53-bit key.
U_PARAMS = 0
U_STATE = 3
U_KEY = 9
N_DRAWS = 10
KEY_SCALE = 9007199254740992.0  # 2^53


@intrinsic
def _call_next_double(typingctx: object, fn: object, state: object) -> object:
    """next_double(state) of a numpy BitGenerator, given the addresses of that C function and of
    its state (the bitgen_t fields kkgym.envs.engine reads): what Generator.random draws per
    element."""
    def codegen(context: object, builder: ir.IRBuilder, sig: object, args: list[ir.Value]) -> ir.Value:
        i8p = ir.IntType(8).as_pointer()
        f = builder.inttoptr(args[0], ir.FunctionType(ir.DoubleType(), [i8p]).as_pointer())
        return builder.call(f, [builder.inttoptr(args[1], i8p)])
    return nb.types.float64(nb.types.int64, nb.types.int64), codegen


@_jit
def start_from_draws(rows: NDArray[np.int64], draws: NDArray[np.float64],
                     over: NDArray[np.float64], packed: NDArray[np.float64],
                     bound: NDArray[np.float64], lim: NDArray[np.float64], b: NDArray[np.float64],
                     cfg: NDArray[np.float64], rng: NDArray[np.uint64], work: NDArray[np.float64],
                     obs: NDArray[np.float32], terms: NDArray[np.float64],
                     diag: NDArray[np.float64], steps: NDArray[np.int64]) -> int:
    """:func:`start_rows` from each row's N_DRAWS uniforms (the initial-state ones and the key);
    returns as it does."""
    m = rows.shape[0]
    keys = np.empty(m, dtype=np.uint64)
    for k in range(m):
        keys[k] = np.uint64(draws[k, U_KEY] * KEY_SCALE)  # truncation, as int() in Python
    return start_rows(rows, draws[:, U_STATE:U_STATE + 6], keys, over, packed, bound, lim, b, cfg,
                      rng, work, obs, terms, diag, steps)


@_jit_rows
def _step_chunk_out(rows: NDArray[np.int64], start: int, cnt: int, b: NDArray[np.float64],
                    actions: NDArray[np.float32], cfg: NDArray[np.float64],
                    rng: NDArray[np.uint64], work: NDArray[np.float64], obs: NDArray[np.float32],
                    terms: NDArray[np.float64], diag: NDArray[np.float64],
                    ws: NDArray[np.float64], steps: NDArray[np.int64], max_time: float,
                    max_steps: int, success_tilt_deg: float, is_flat: bool,
                    flags: NDArray[np.bool_], rewards: NDArray[np.float64],
                    info: NDArray[np.float64]) -> None:
    """:func:`_step_chunk`, then each row's step count and outcome, by the thread that stepped it
    (so its rows stay in that core's cache)."""
    _step_chunk(rows, start, cnt, b, actions, cfg, rng, work, obs, terms, diag, ws)
    for k in range(start, start + cnt):
        i = rows[k]
        steps[i] += 1
        _outcome_row(i, False, b, terms, diag, steps, max_time, max_steps, success_tilt_deg,
                     is_flat, flags, rewards, info)


@_jit
def _step_out(rows: NDArray[np.int64], b: NDArray[np.float64], actions: NDArray[np.float32],
              cfg: NDArray[np.float64], rng: NDArray[np.uint64], work: NDArray[np.float64],
              obs: NDArray[np.float32], terms: NDArray[np.float64], diag: NDArray[np.float64],
              steps: NDArray[np.int64], max_time: float, max_steps: int, success_tilt_deg: float,
              is_flat: bool, flags: NDArray[np.bool_], rewards: NDArray[np.float64],
              info: NDArray[np.float64]) -> None:
    """:func:`_step_chunk_out` over the listed rows, in one thread."""
    m = rows.shape[0]
    ws = np.empty(K.WORKSPACE)
    for c in range(0, m, K.LANES):
        _step_chunk_out(rows, c, min(K.LANES, m - c), b, actions, cfg, rng, work, obs, terms, diag,
                        ws, steps, max_time, max_steps, success_tilt_deg, is_flat, flags, rewards,
                        info)


# parallel=True: it holds the threaded loop, and a compiled caller of a parallel function must be
# parallel itself (kkgym._jit, rule 1: else its cache entry can lose the threading layer's hook).
@_jit_parallel
def vector_step(par: bool, b: NDArray[np.float64], actions: NDArray[np.float32],
                cfg: NDArray[np.float64], rng: NDArray[np.uint64], work: NDArray[np.float64],
                obs: NDArray[np.float32], terms: NDArray[np.float64], diag: NDArray[np.float64],
                steps: NDArray[np.int64], rows: NDArray[np.int64], draws: NDArray[np.float64],
                over: NDArray[np.float64], packed: NDArray[np.float64], bound: NDArray[np.float64],
                lim: NDArray[np.float64], restart: NDArray[np.bool_], max_time: float,
                max_steps: int, success_tilt_deg: float, is_flat: bool, flags: NDArray[np.bool_],
                rewards: NDArray[np.float64], info: NDArray[np.float64],
                ended_rows: NDArray[np.int64], gen_ptrs: NDArray[np.int64]) -> int:
    """The vector env's whole step in one call (from Python each call and each array argument
    costs about a microsecond; a 1024-env step has ~400 us in all). The rows listed in ``rows``
    (those flagged in ``restart``: NEXT_STEP's autoreset) are held out of the step, then started
    as :func:`start_rows` starts them, from their draws (N_DRAWS uniforms per row), overrides,
    packed tori and torque bounds (where gen_ptrs has N rows, the draws are made here: row i's
    N_DRAWS uniforms from the BitGenerator whose next_double and state addresses are gen_ptrs[i],
    the very numbers its Generator's random(N_DRAWS) gives; otherwise they are given); every other
    FLYING row is stepped (shared among threads when ``par``); every row's step count advances;
    and every row's outcome is written as :func:`outcomes` writes it, flags (N_FLAGS, N). The same
    numbers as step_batch, start_rows and outcomes called in turn. Returns the number e of rows
    that ended, their indices in ended_rows[:e] and the number of them that ended in a numerical
    error in ended_rows[N]; -1 when an action is not finite (nothing is changed); -2 - k when
    restart k would start touching the bottom (the step is done and the restarts before k are
    started)."""
    if not actions_finite(actions):
        return -1
    m = rows.shape[0]
    for k in range(m):
        b[rows[k], K.B_STATUS] = K.LANDED  # not FLYING: left alone by the step
    fly = K.flying_rows(b)
    if par:  # the blocks of rows shared among threads: the same numbers as _step_out
        nfly = fly.shape[0]
        nblk = (nfly + K.LANES - 1) // K.LANES
        wss = np.empty((nblk, K.WORKSPACE))
        for c in nb.prange(nblk):
            s = c * K.LANES
            _step_chunk_out(fly, s, min(K.LANES, nfly - s), b, actions, cfg, rng, work, obs,
                            terms, diag, wss[c], steps, max_time, max_steps, success_tilt_deg,
                            is_flat, flags, rewards, info)
    else:
        _step_out(fly, b, actions, cfg, rng, work, obs, terms, diag, steps, max_time, max_steps,
                  success_tilt_deg, is_flat, flags, rewards, info)
    n = b.shape[0]
    nf = fly.shape[0]
    j = 0
    for i in range(n):  # the rows not stepped count the step too (restarts are then set to 0)
        if j < nf and fly[j] == i:
            j += 1
        else:
            steps[i] += 1
    if m > 0:
        if gen_ptrs.shape[0] == n:
            for k in range(m):
                i = rows[k]
                for j in range(N_DRAWS):
                    draws[k, j] = _call_next_double(gen_ptrs[i, 0], gen_ptrs[i, 1])  # type: ignore[call-arg]
        bad = start_from_draws(rows, draws, over, packed, bound, lim, b, cfg, rng, work, obs,
                               terms, diag, steps)
        if bad >= 0:
            return -2 - bad
    j = 0
    for i in range(n):
        if j < nf and fly[j] == i:
            j += 1
        else:
            _outcome_row(i, restart[i], b, terms, diag, steps, max_time, max_steps,
                         success_tilt_deg, is_flat, flags, rewards, info)
    ended = 0
    numerical = 0
    for i in range(n):
        ended_rows[ended] = i
        ended += flags[F_DONE, i]
        numerical += flags[F_NUMERICAL, i]
    ended_rows[n] = numerical
    return ended


class FastCall:
    """Calls one of this module's compiled functions through the entry point compiled for the
    argument types of its first call, skipping numba's dispatch, which costs about 1-2 us per array
    argument. Every call through one FastCall must pass arguments of the same numba types as the
    first, layout included: the entry point does not check, so a strided array where the first
    call passed a contiguous one is misread. Call sites pass arrays they own, allocated the same
    way each time (np.ascontiguousarray where a slice could be either)."""

    def __init__(self, name: str) -> None:
        self.name = name
        self._entry: object = None

    def __call__(self, *args: object) -> object:
        entry = self._entry
        if entry is None:
            fn = globals()[self.name]
            sig = tuple(nb.typeof(a) for a in args)
            fn.compile(sig)
            entry = self._entry = fn.overloads[sig].entry_point
        return entry(*args)  # type: ignore[operator]

    def __getstate__(self) -> dict[str, object]:
        return {"name": self.name, "_entry": None}  # an entry point does not pickle
