"""The integrators by kind of rows, built from the registry (kkgym.physics.kernel.models): the
scalar path of each model and the vectorised block path of the block model, chosen per chunk of
LANES rows (:data:`INTEGRATORS`, :func:`kind_of`, :func:`union_kind`), the batch drivers
(:func:`advance`, :func:`advance_parallel`, ...) and the right-hand side of one state
(:func:`rhs`).
"""

from __future__ import annotations

from collections.abc import Callable

import numba as nb
import numpy as np
from numpy.typing import NDArray

from kkgym._jit import jit, jit_parallel, jit_rows, njit
from kkgym.physics.kernel.blocks import (
    LANES,
    MIN_BLOCK_ROWS,
    WORKSPACE,
    _block_integrator,
    _block_step,
    _block_step_fixed,
)
from kkgym.physics.kernel.common import (
    _MODEL,
    B_P,
    B_STATUS,
    FLYING,
    _load,
    _store,
)
from kkgym.physics.kernel.models import BLOCK_MODEL, MODELS, ModelEntry, entry
from kkgym.physics.kernel.rows import ROWS, advance_row
from kkgym.physics.state import N_STATE


def _listed_integrator(row: Callable[..., None]) -> Callable[..., None]:
    """``integrate(b, rows, start, cnt, h, nsub, land, ws)``: ``row`` (the scalar path) of each of
    rows[start:start + cnt] (all FLYING) in turn; ws is unused (:func:`advance_chunk`'s scratch)."""

    def integrate(b: NDArray[np.float64], rows: NDArray[np.int64], start: int, cnt: int,
                  h: float, nsub: int, land: bool, ws: NDArray[np.float64]) -> None:
        for k in range(start, start + cnt):
            row(b, rows[k], h, nsub, land)

    return integrate


def _chunk_integrator(row: Callable[..., None], block: Callable[..., None],
                      any_model: bool) -> Callable[..., None]:
    """``integrate(b, rows, start, cnt, h, nsub, land, ws)`` over rows[start:start + cnt]
    (cnt <= LANES, all FLYING): on ``block`` (the vectorised block path) when there are at least
    MIN_BLOCK_ROWS of them, else on ``row`` (the scalar path) one by one. With ``any_model`` the
    rows may be of any model, and a chunk holding a row of another model than the block model's
    takes the scalar path. ws is a
    scratch array of WORKSPACE floats."""

    def integrate(b: NDArray[np.float64], rows: NDArray[np.int64], start: int, cnt: int,
                  h: float, nsub: int, land: bool, ws: NDArray[np.float64]) -> None:
        scalar = cnt < MIN_BLOCK_ROWS
        if any_model:
            for k in range(start, start + cnt):
                scalar = scalar or b[rows[k], B_P + _MODEL] != _BLOCK_CODE
        if scalar:
            for k in range(start, start + cnt):
                row(b, rows[k], h, nsub, land)
        else:
            block(b, rows, start, cnt, h, nsub, land, ws)

    return integrate


# Each integrator family compiles only its rows' code (issue 16: a first step compiles what it
# needs). The block path exists for the block model only; "fixed" promises FIXED memory in every row.
_block_row = ROWS[BLOCK_MODEL.name].env
_BLOCK_CODE = BLOCK_MODEL.code
#: Rows of any model, either memory: the general block path (the rows' P.MODEL and TAU choose).
_advance_block = jit_rows(_block_integrator(advance_row, True, _block_step))
#: ... of the block model, FIXED memory (the default torus): only _block_step_fixed compiled in.
_advance_block_fixed = jit_rows(_block_integrator(_block_row, False, _block_step_fixed))
#: ... of the block model, either memory.
_advance_block_model = jit_rows(_block_integrator(_block_row, True, _block_step))

#: :func:`_listed_integrator` of :func:`advance_row`: rows of any model on the scalar path.
advance_listed = jit_rows(_listed_integrator(advance_row))
#: :func:`_chunk_integrator` over rows of any model: the kernel's own (advance, advance_parallel).
advance_chunk = jit_rows(_chunk_integrator(advance_row, _advance_block, True))
advance_chunk.__doc__ = _chunk_integrator.__doc__


def _integrators() -> dict[str, tuple[Callable[..., None], Callable[..., None]]]:
    out: dict[str, tuple[Callable[..., None], Callable[..., None]]] = {}
    for m in MODELS:
        row = ROWS[m.name].env
        listed = jit_rows(_listed_integrator(row))
        if m is BLOCK_MODEL:
            out[m.name + "-fixed"] = (listed, jit_rows(_chunk_integrator(
                row, _advance_block_fixed, False)))
            out[m.name] = (listed, jit_rows(_chunk_integrator(row, _advance_block_model, False)))
        else:
            out[m.name] = (listed, listed)
    out["any"] = (advance_listed, advance_chunk)
    return out


#: Integrators by the kind of rows they serve (Engine picks one by its tori, see :func:`kind_of`):
#: kind -> (scalar path, the path of a vector step). Each is integrate(b, rows, start, cnt, h,
#: nsub, land, ws) as :func:`advance_chunk`, and each gives every row the numbers advance_row gives
#: it (tests/physics/test_block_path.py). The kinds: each model's name, the block model's also with
#: "-fixed" (FIXED memory in every row), and "any".
INTEGRATORS: dict[str, tuple[Callable[..., None], Callable[..., None]]] = _integrators()


def kind_of(model: str, elapsed_memory: bool) -> str:
    """The key of :data:`INTEGRATORS` serving rows of one torus: its model's name
    (``TorusParams.model``'s value) and whether its memory is ELAPSED."""
    m = entry(model)
    return m.name + "-fixed" if m is BLOCK_MODEL and not elapsed_memory else m.name


def _model_of(kind: str) -> ModelEntry | None:
    return None if kind == "any" else entry(kind.removesuffix("-fixed"))


def union_kind(a: str, b: str) -> str:
    """The key of :data:`INTEGRATORS` serving rows of both kinds."""
    if a == b:
        return a
    ma, mb = _model_of(a), _model_of(b)
    if ma is None or ma is not mb:
        return "any"
    return ma.name  # the block model, FIXED memory and either


@jit
def flying_rows(b: NDArray[np.float64]) -> NDArray[np.int64]:
    """Indices of the FLYING rows of a batch buffer, in order."""
    n = b.shape[0]
    rows = np.empty(n, dtype=np.int64)
    m = 0
    for i in range(n):  # branch-free: every row is written, only FLYING ones are kept
        rows[m] = i
        m += b[i, B_STATUS] == FLYING
    return rows[:m]


@jit
def advance_rows(b: NDArray[np.float64], rows: NDArray[np.int64], h: float, nsub: int,
                 land: bool) -> None:
    """:func:`advance` of the listed rows (each FLYING, each listed once), in one thread."""
    m = rows.shape[0]
    ws = np.empty(WORKSPACE)
    for c in range(0, m, LANES):
        advance_chunk(b, rows, c, min(LANES, m - c), h, nsub, land, ws)


@jit
def advance(b: NDArray[np.float64], h: float, nsub: int, land: bool) -> None:
    """Advance a batch buffer b (N, B_WIDTH) in place by nsub RK4 substeps of h seconds.

    Rows whose status is not FLYING on entry are left alone. A row that touches the bottom (when
    ``land``) stops at the contact state and time with status LANDED; one whose state turns
    non-finite, or would need more than MAX_SUBDIVISION steps per substep, gets NUMERICAL_ERROR and
    keeps the state and time it had when the call began. Every row gets exactly the numbers
    :func:`advance_row` gives it alone (N = 1 is the single-state case); rows are stepped LANES at a
    time on the vectorised block path where that is faster.
    """
    if b.shape[0] < MIN_BLOCK_ROWS:  # no block: spare the two small allocations
        advance_scalar(b, h, nsub, land)
        return
    advance_rows(b, flying_rows(b), h, nsub, land)


@jit_rows
def advance_scalar(b: NDArray[np.float64], h: float, nsub: int, land: bool) -> None:
    """:func:`advance` by :func:`advance_row` alone, one row after another: the reference the block
    path is tested against, bit for bit."""
    for i in range(b.shape[0]):
        if b[i, B_STATUS] == FLYING:
            advance_row(b, i, h, nsub, land)


@jit_parallel
def advance_parallel(b: NDArray[np.float64], h: float, nsub: int, land: bool) -> None:
    """:func:`advance` with the blocks of rows shared among threads: same per-row code, same
    numbers. (The prange loop is here, not in a callee: a compiled caller of a parallel function
    must be parallel itself, kkgym._jit rule 1.)"""
    rows = flying_rows(b)
    m = rows.shape[0]
    nblk = (m + LANES - 1) // LANES
    for c in nb.prange(nblk):
        ws = np.empty(WORKSPACE)
        advance_chunk(b, rows, c * LANES, min(LANES, m - c * LANES), h, nsub, land, ws)



def fast_advance() -> Callable[[NDArray[np.float64], float, int, bool], None]:
    """:func:`advance` without numba's type dispatch and without releasing the GIL (together about
    0.5 us of a call's overhead), for calls on a single state. Arguments must be exactly
    (C-contiguous float64 2-D, float, int, bool)."""
    sig = (nb.float64[:, ::1], nb.float64, nb.int64, nb.boolean)
    _advance_holding_gil.compile(sig)  # type: ignore[attr-defined]
    return _advance_holding_gil.overloads[sig].entry_point  # type: ignore[attr-defined, no-any-return]


# Compiled without nogil: for a call of a microsecond, releasing and retaking the GIL is ~0.1 us.
@njit(error_model="numpy")
def _advance_holding_gil(b: NDArray[np.float64], h: float, nsub: int, land: bool) -> None:
    advance(b, h, nsub, land)


def _rhs_of(models: tuple[ModelEntry, ...]) -> Callable[..., None]:
    """:func:`rhs` over ``models``: the first model's right-hand side where p is a paper-model
    vector (shorter than P.MODEL) or its packed P.MODEL is the first's code, the rest's else."""
    f = models[0].rhs
    if len(models) == 1:
        def rhs(t: float, y: NDArray[np.float64], p: NDArray[np.float64], u: NDArray[np.float64],
                out: NDArray[np.float64]) -> None:
            _store(f(t, _load(y), p, u[0], u[1], u[2]), out)

        return rhs
    code = models[0].code
    rest = jit_rows(_rhs_of(models[1:]))

    def rhs_any(t: float, y: NDArray[np.float64], p: NDArray[np.float64], u: NDArray[np.float64],
                out: NDArray[np.float64]) -> None:
        """dy/dt at (t, y) for one state (13,), params (N_PARAMS,), torque (3,) N m, into ``out``
        (13,): the right-hand side of the model p[P.MODEL] names (the paper model's for a p of
        the paper model's N_PAPER_PARAMS)."""
        if p.shape[0] > _MODEL and p[_MODEL] != code:
            rest(t, y, p, u, out)
        else:
            _store(f(t, _load(y), p, u[0], u[1], u[2]), out)

    return rhs_any


#: ``rhs(t, y, p, u, out)``: dy/dt at (t, y) for one state (13,), params (N_PARAMS,), torque (3,)
#: N m, into ``out`` (13,), of the model p[P.MODEL] names.
rhs = jit_rows(_rhs_of(MODELS))


def rhs_py(t: float, y: NDArray[np.float64], p: NDArray[np.float64],
           u: NDArray[np.float64]) -> NDArray[np.float64]:
    """The kernel's right-hand side as a plain function returning dy/dt (for solve_ivp and tests)."""
    out = np.empty(N_STATE)
    rhs(float(t), np.ascontiguousarray(y, dtype=np.float64), p, u, out)
    return out
