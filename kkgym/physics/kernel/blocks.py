"""The vectorised block path, for rows of the model that has one (the registry's ``BLOCK_MODEL``:
the paper model): rows stepped LANES at a time through a small lane-minor workspace, with the
same numbers as the row integrator (kkgym.physics.kernel.rows) gives each row alone.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from kkgym._jit import jit_inline, jit_rows
from kkgym.physics.kernel.common import (
    _R,
    _TAU,
    B_P,
    B_STATUS,
    B_T,
    B_U,
    NUMERICAL_ERROR,
    Params,
    Vec,
    _clearance,
    _finite,
    _load_row,
    _r,
    _rk4_of,
    _step_x,
)
from kkgym.physics.kernel.models import BLOCK_MODEL
from kkgym.physics.kernel.rows import STEPS
from kkgym.physics.params import N_PAPER_PARAMS
from kkgym.physics.state import N_STATE

# ----- the vectorised block path -------------------------------------------------------------------
# Rows are stepped LANES at a time through a small workspace laid out lane-minor (quantity j of lane
# l at ws[j * LANES + l]), so the loop over lanes is one LLVM turns into AVX2 code: every access is
# at a compile-time offset from one pointer, so no aliasing checks are needed. Each substep, each
# lane takes the k RK4 steps advance_row would take (k from the same rate bound, up to BLOCK_K);
# lanes needing fewer idle while the others finish. A lane leaves the block path at the first
# substep where it needs more than BLOCK_K steps, where a step ends needing a finer one, or where
# a step ends touching the bottom: it is then finished by the row integrator from the state at the
# start of that substep (which locates the contact). Both paths do the same IEEE operations in the
# same order, so every row gets bit for bit what advance_row alone gives it (tests/physics/
# test_block_path.py checks this, fallbacks included).
LANES = 8
#: Most RK4 steps per substep on the block path.
BLOCK_K = 4
_WT = N_STATE  # time
_WP = _WT + 1  # packed params of the paper model, N_PAPER_PARAMS rows
_WU = _WP + N_PAPER_PARAMS  # torque, 3 rows
_WRC = _WU + 3  # rate coefficients of _subdivision, 4 rows
_WNEAR = _WRC + 4  # R + r: below this height contact is possible (the exact test is made there)
_WACT = _WNEAR + 1  # 1.0 while the lane is on the block path
_WFAIL = _WACT + 1  # the substep at which it left (nsub if it never did)
_WY0 = _WFAIL + 1  # state at the start of the substep, N_STATE rows
_WT0 = _WY0 + N_STATE  # time at the start of the substep
_WK = _WT0 + 1  # RK4 steps this substep
_WHK = _WK + 1  # their length, h / k
_WROWS = _WHK + 1
#: Floats of scratch space a block needs.
WORKSPACE = _WROWS * LANES
#: Fewer rows than this in a block are stepped by advance_row directly (a block costs LANES rows).
MIN_BLOCK_ROWS = 4


@jit_rows
def _lane_state(ws: NDArray[np.float64], o: int) -> Vec:
    W = LANES
    return (ws[o], ws[o + W], ws[o + 2 * W], ws[o + 3 * W], ws[o + 4 * W], ws[o + 5 * W],
            ws[o + 6 * W], ws[o + 7 * W], ws[o + 8 * W], ws[o + 9 * W], ws[o + 10 * W],
            ws[o + 11 * W], ws[o + 12 * W])


@jit_rows
def _lane_p(ws: NDArray[np.float64], L: int) -> Params:
    W = LANES
    o = _WP * W + L
    return (ws[o], ws[o + W], ws[o + 2 * W], ws[o + 3 * W], ws[o + 4 * W], ws[o + 5 * W],
            ws[o + 6 * W], ws[o + 7 * W], ws[o + 8 * W], ws[o + 9 * W], ws[o + 10 * W],
            ws[o + 11 * W], ws[o + 12 * W], ws[o + 13 * W], ws[o + 14 * W], ws[o + 15 * W],
            ws[o + 16 * W])


@jit_rows
def _lane_rc(ws: NDArray[np.float64], L: int) -> tuple[float, float, float, float]:
    W = LANES
    r = _WRC * W + L
    return (ws[r], ws[r + W], ws[r + 2 * W], ws[r + 3 * W])


@jit_rows
def _block_begin(ws: NDArray[np.float64], h: float, s: float) -> int:
    """Start substep s: per lane, k as advance_row computes it, h / k, and the state to go back to.
    Returns the largest k among the lanes still on the path (0 if none)."""
    W = LANES
    for L in range(W):
        y = _lane_state(ws, L)
        x = _step_x(y, _lane_rc(ws, L), h)
        # _subdivision's k, as a float: 1, ceil(x), or more than BLOCK_K (also for NaN).
        kf = 1.0 if x <= 1.0 else (math.ceil(x) if x <= BLOCK_K else BLOCK_K + 1.0)
        act = ws[_WACT * W + L] > 0.0
        stay = act and kf <= BLOCK_K
        ws[_WK * W + L] = kf
        ws[_WHK * W + L] = h / kf
        for j in range(N_STATE):
            ws[(_WY0 + j) * W + L] = y[j]
        ws[_WT0 * W + L] = ws[_WT * W + L]
        ws[_WACT * W + L] = 1.0 if stay else 0.0
        f = _WFAIL * W + L
        ws[f] = s if (act and not stay) else ws[f]
    kmax = 0.0
    for L in range(W):
        if ws[_WACT * W + L] > 0.0 and ws[_WK * W + L] > kmax:
            kmax = ws[_WK * W + L]
    return int(kmax)


#: The block model's RK4 step (its right-hand side read per lane: ELAPSED memory allowed).
_rk4 = STEPS[BLOCK_MODEL.name].inline
#: Its RK4 step of its right-hand side for FIXED memory, for :data:`_block_step_fixed`.
assert BLOCK_MODEL.rhs_fixed is not None  # the registry checks it
_rk4_fixed = jit_inline(_rk4_of(BLOCK_MODEL.rhs_fixed))
_rate_coefficients = BLOCK_MODEL.rate_coefficients
_load_params = BLOCK_MODEL.load_params



def _block_step_of(rk4: Callable[..., Vec]) -> Callable[..., None]:
    """``step(ws, m, s, land)``: RK4 step m of the current substep s in every lane with k > m (the
    others are unchanged), the RK4 step ``rk4`` (a compile-time constant of the closure).

    Lane-outer: the whole RK4 step of a lane is one iteration of the lane loop, which LLVM
    vectorises, with the state and the slopes in registers. Stage-outer instead (one copy of the
    right-hand side, the slopes kept in the workspace) compiles ~2 s faster (3.1 against 5.3 s by
    numba's pass timings) but cost +4.8 % of the 1024-env step's instructions
    (``benchmarks/instructions.py``). With the loop's helpers (:func:`_lane_state`, ``_axpy``, ...)
    compiled once and inlined by LLVM (the note above kkgym.physics.kernel.common._load), this step
    compiles faster than the stage-outer one did with helpers inlined by numba (7.0 s; docs/robustness.md,
    "The compile cache")."""

    def step(ws: NDArray[np.float64], m: float, s: float, land: bool) -> None:
        W = LANES
        for L in range(W):
            y = _lane_state(ws, L)
            p = _lane_p(ws, L)
            t = ws[_WT * W + L]
            hk = ws[_WHK * W + L]
            u = _WU * W + L
            wn = rk4(t, y, p, ws[u], ws[u + W], ws[u + 2 * W], hk)
            x = _step_x(wn, _lane_rc(ws, L), hk)
            on = ws[_WACT * W + L] > 0.0 and m < ws[_WK * W + L]
            # Below R + r contact is possible: the lane stays only while its exact clearance is
            # positive (where advance_row would go on too); at contact the scalar path redoes the
            # substep and locates it.
            good = x <= 1.0 and not (land and wn[12] <= ws[_WNEAR * W + L]
                                     and _clearance(wn, p) <= 0.0)
            keep = on and good
            fail = on and not good
            for j in range(N_STATE):
                ws[j * W + L] = wn[j] if keep else (ws[(_WY0 + j) * W + L] if fail else y[j])
            ws[_WT * W + L] = t + hk if keep else (ws[_WT0 * W + L] if fail else t)
            ws[_WACT * W + L] = 0.0 if fail else ws[_WACT * W + L]
            f = _WFAIL * W + L
            ws[f] = s if fail else ws[f]

    return step


#: The block step for blocks with an ELAPSED-memory lane (the added-mass factor per lane and stage).
_block_step = jit_rows(_block_step_of(_rk4))
#: ... for blocks whose lanes all have FIXED memory (the default torus).
_block_step_fixed = jit_rows(_block_step_of(_rk4_fixed))


def _block_integrator(row: Callable[..., None], any_memory: bool,
                      step_any: Callable[..., None]) -> Callable[..., None]:
    """The block path for rows of the block model (the paper model): ``advance_block`` with
    ``row`` (the scalar path that finishes the lanes that leave the block path) and, when
    ``any_memory``, ``step_any`` (:func:`_block_step`) for blocks with an ELAPSED-memory lane. Without
    ``any_memory`` such a block is stepped row by row on ``row`` (the same numbers) and only
    :func:`_block_step_fixed` is compiled in: compile only what the rows need (issue 16)."""

    def advance_block(b: NDArray[np.float64], rows: NDArray[np.int64], start: int, cnt: int,
                      h: float, nsub: int, land: bool, ws: NDArray[np.float64]) -> None:
        """Rows rows[start:start + cnt] (cnt <= LANES, all FLYING) by nsub substeps, as row."""
        fixed = True
        for L in range(cnt):
            fixed = fixed and b[rows[start + L], B_P + _TAU] >= 0.0
        if not (fixed or any_memory):
            for L in range(cnt):
                row(b, rows[start + L], h, nsub, land)
            return
        W = LANES
        for L in range(W):
            i = rows[start + L] if cnt > L else rows[start]  # idle lanes copy lane 0 (and are ignored)
            for j in range(N_STATE):
                ws[j * W + L] = b[i, j]
            t = b[i, B_T]
            ws[_WT * W + L] = t
            for j in range(N_PAPER_PARAMS):
                ws[(_WP + j) * W + L] = b[i, B_P + j]
            for j in range(3):
                ws[(_WU + j) * W + L] = b[i, B_U + j]
            rc = _rate_coefficients(_load_params(b, i))
            for j in range(4):
                ws[(_WRC + j) * W + L] = rc[j]
            ws[_WNEAR * W + L] = b[i, B_P + _R] + b[i, B_P + _r]
            ok = cnt > L and math.isfinite(t) and _finite(_load_row(b, i))
            ws[_WACT * W + L] = 1.0 if ok else 0.0
            ws[_WFAIL * W + L] = float(nsub) if ok else 0.0
        for s in range(nsub):
            kmax = _block_begin(ws, h, float(s))
            if kmax == 0:
                break
            for m in range(kmax):
                if fixed:
                    _block_step_fixed(ws, float(m), float(s), land)
                else:
                    step_any(ws, float(m), float(s), land)
        for L in range(cnt):
            i = rows[start + L]
            fail = int(ws[_WFAIL * W + L])
            v = _lane_state(ws, L)
            t = ws[_WT * W + L]
            if fail >= nsub:
                if _finite(v):
                    for j in range(N_STATE):
                        b[i, j] = v[j]
                    b[i, B_T] = t
                else:  # as advance_row: the row keeps the state it had when the call began
                    b[i, B_STATUS] = NUMERICAL_ERROR
                continue
            if fail == 0:
                row(b, i, h, nsub, land)
                continue
            # Finish on the scalar path from the start of substep `fail`; after a numerical error the
            # row gets back the state it had when the call began, as advance_row would leave it.
            y0 = _load_row(b, i)
            t0 = b[i, B_T]
            for j in range(N_STATE):
                b[i, j] = v[j]
            b[i, B_T] = t
            row(b, i, h, nsub - fail, land)
            if b[i, B_STATUS] == NUMERICAL_ERROR:
                for j in range(N_STATE):
                    b[i, j] = y0[j]
                b[i, B_T] = t0

    return advance_block


#: Bytes of a cache line: where :func:`new_workspace` starts each block's scratch.
CACHE_LINE = 64


def new_workspace(blocks: int) -> NDArray[np.float64]:
    """Zeroed scratch for ``blocks`` blocks, (blocks, WORKSPACE) float64, each row starting on a
    cache line (:data:`CACHE_LINE` bytes).

    The block path's lane loops read and write LANES consecutive floats (one 64-byte line) per
    variable; NumPy starts a large array 16 bytes past a line, which splits every one of those
    accesses over two lines (the 1024-row block path, measured in-process and interleaved: 3-10 %
    slower). numba's own arrays (kkgym.physics.kernel.advance_rows') are 32-byte aligned, which
    measured as fast as 64.
    """
    if not isinstance(blocks, (int, np.integer)) or blocks < 0:
        raise ValueError(f"blocks must be an integer >= 0, got {blocks!r}")
    n = int(blocks) * WORKSPACE
    flat = np.zeros(n + CACHE_LINE // 8)
    start = (-flat.ctypes.data % CACHE_LINE) // 8
    return flat[start:start + n].reshape(int(blocks), WORKSPACE)
