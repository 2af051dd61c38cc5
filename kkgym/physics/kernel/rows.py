"""The row integrator: RK4 with substeps, step subdivision where the dynamics get fast, and
contact located inside the step, for one row of a batch buffer at a time (:func:`_row_integrator`,
one body for every model), and the builds of it for each model of the registry
(kkgym.physics.kernel.models): :data:`STEPS`, :data:`ROWS`, and :func:`advance_row` over rows of
any model.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from kkgym._jit import jit_inline, jit_rows
from kkgym.physics.kernel.common import (
    _MODEL,
    _R,
    B_P,
    B_STATUS,
    B_T,
    B_U,
    CONTACT_ITERS,
    CONTACT_TOL,
    FLYING,
    LANDED,
    MAX_SUBDIVISION,
    NUMERICAL_ERROR,
    Params,
    ParamVec,
    Vec,
    _clearance,
    _finite,
    _load_row,
    _r,
    _rk4_of,
    _subdivision,
)
from kkgym.physics.kernel.models import MODELS, ModelEntry
from kkgym.physics.state import N_STATE


def _row_integrator(hot: Callable[..., Vec], step: Callable[..., Vec], load: Callable[..., ParamVec],
                    rates: Callable[[ParamVec], tuple[float, float, float, float]]
                    ) -> Callable[[NDArray[np.float64], int, float, int, bool], None]:
    """The body of :func:`advance_row` for one model: its RK4 step at the hot site (``hot``: the
    step of every substep, inlined or called) and in the contact search (``step``: a compiled
    function that is called, not inlined: the model's ``STEPS[...].call``), its parameter loader
    and its rate coefficients (compile-time constants of the closure). One body serves every
    model, and each compiled function holds only its own model's arithmetic: compiling both
    models' inlined right-hand sides into one function took five times as long."""

    def advance_model_row(b: NDArray[np.float64], i: int, h: float, nsub: int,
                          land: bool) -> None:
        p = load(b, i)
        rc = rates(p)
        u0 = b[i, B_U]
        u1 = b[i, B_U + 1]
        u2 = b[i, B_U + 2]
        t = b[i, B_T]
        v = _load_row(b, i)
        status = FLYING
        if not (math.isfinite(t) and _finite(v)):
            b[i, B_STATUS] = NUMERICAL_ERROR
            return
        # The lowest point is at least z - R - r above the bottom: far from it, skip the exact test.
        near = p[_R] + p[_r]
        for _ in range(nsub):
            k = _subdivision(v, rc, h)
            while status == FLYING:
                if k > MAX_SUBDIVISION:
                    status = NUMERICAL_ERROR
                    break
                # Try the substep as k steps of h/k. The rate bound is read at the start of each step;
                # a step that ends where the bound asks for finer steps (the torus spun up, or drag
                # grew from rest) is not trusted: the substep is redone with twice as many steps.
                hk = h / k
                w = v
                tw = t
                redo = False
                for _i in range(k):
                    wn = hot(tw, w, p, u0, u1, u2, hk)
                    if _subdivision(wn, rc, hk) > 1:
                        redo = True
                        break
                    if land and wn[12] <= near and _clearance(wn, p) <= 0.0:
                        # Contact inside this step: the root of g(s) = clearance after an RK4 step of
                        # length s from the state before, by the Illinois variant of regula falsi
                        # (superlinear, and it keeps the bracket: g(lo) > 0 >= g(hi)), falling back
                        # to bisection where the secant point is not strictly inside the bracket.
                        # g(0) > 0: the step started above the bottom (flying). The contact state is
                        # the one at hi, touching or just past contact, as bisection gave it, in
                        # ~8 RK4 steps instead of ~53.
                        lo = 0.0
                        glo = _clearance(w, p)
                        hi = hk
                        ghi = _clearance(wn, p)
                        side = 0
                        tol = CONTACT_TOL * hk
                        for _b in range(CONTACT_ITERS):
                            if hi - lo <= tol or ghi == 0.0:
                                break
                            mid = hi - ghi * ((hi - lo) / (ghi - glo))
                            if not (lo < mid < hi):
                                mid = 0.5 * (lo + hi)
                                if mid <= lo or mid >= hi:
                                    break
                            g = _clearance(step(tw, w, p, u0, u1, u2, mid), p)
                            if g <= 0.0:
                                hi = mid
                                ghi = g
                                if side < 0:  # hi moved twice running: halve the stale end's value
                                    glo *= 0.5
                                side = -1
                            else:
                                lo = mid
                                glo = g
                                if side > 0:
                                    ghi *= 0.5
                                side = 1
                        w = step(tw, w, p, u0, u1, u2, hi)
                        tw += hi
                        status = LANDED
                        break
                    w = wn
                    tw += hk
                if redo:
                    k *= 2
                    continue
                v = w
                t = tw
                break
            if status != FLYING:
                break
        # Non-finite values propagate through every later stage (and make the step check above ask for
        # ever finer steps), so one test per call suffices; the row then keeps the state it had when
        # the call began.
        if status == NUMERICAL_ERROR or not _finite(v):
            b[i, B_STATUS] = NUMERICAL_ERROR
            return
        for j in range(N_STATE):
            b[i, j] = v[j]
        b[i, B_T] = t
        b[i, B_STATUS] = status

    return advance_model_row



def _rk4_call_of(rk4: Callable[..., Vec]) -> Callable[..., Vec]:
    """The RK4 step ``rk4`` as a function call (jit_rows of this is one compiled copy that its
    callers call; the block path inlines the whole RK4 step in its lane loop instead,
    kkgym.physics.kernel.blocks._block_step_of, where the lanes are vectorised)."""

    def rk4_call(t: float, y: Vec, p: Params, u0: float, u1: float, u2: float, h: float) -> Vec:
        return rk4(t, y, p, u0, u1, u2, h)

    return rk4_call


def _rhs_call_of(f: Callable[..., Vec]) -> Callable[..., Vec]:
    """The right-hand side ``f`` as a function call (jit_rows of this: one compiled copy)."""

    def rhs_call(t: float, y: Vec, p: Params, u0: float, u1: float, u2: float) -> Vec:
        return f(t, y, p, u0, u1, u2)

    return rhs_call


class Steps(NamedTuple):
    """One model's RK4 steps, each ``step(t, y, p, u0, u1, u2, h) -> y`` (the same IEEE
    operations in the same order, so the same numbers)."""

    #: The step with the right-hand side inlined at its four stages (jit_inline: inlined where it
    #: is used; the block path's lane loop holds it whole).
    inline: Callable[..., Vec]
    #: :attr:`inline` as a function call: the row integrator's uses share one compiled copy
    #: (inlined at each, the scalar path took twice as long to compile, ~16 s more of a first
    #: step's CPU, and ran no faster).
    call: Callable[..., Vec]
    #: The step calling one compiled copy of the right-hand side at its four stages, for the envs'
    #: row integrator (the entry's ``lean_env_row``; else None): inlining the right-hand side at
    #: the four stages made a first step compile ~4 s longer, for ~1 us of a single env's ~27 us.
    lean: Callable[..., Vec] | None


class Rows(NamedTuple):
    """One model's row integrators, each ``row(b, i, h, nsub, land)`` (:func:`_row_integrator`)."""

    #: The envs' (kkgym.envs.integrators, through kkgym.physics.kernel.INTEGRATORS).
    env: Callable[..., None]
    #: The kernel's own API's (:func:`advance_row`, hence advance, advance_parallel and the
    #: ``"any"`` integrators): the same function as :attr:`env` unless the entry is
    #: ``lean_env_row``.
    api: Callable[..., None]


def _steps_of(m: ModelEntry) -> Steps:
    inline = jit_inline(_rk4_of(m.rhs))
    lean = jit_rows(_rk4_of(jit_rows(_rhs_call_of(m.rhs)))) if m.lean_env_row else None
    return Steps(inline, jit_rows(_rk4_call_of(inline)), lean)


def _rows_of(m: ModelEntry, steps: Steps) -> Rows:
    # The paper model's two builds: the envs' calls the RK4 step everywhere, and that step calls
    # one compiled right-hand side (lean): their first step compiles in about half the CPU time.
    # The kernel's own API inlines it at the hot site, the step tried in every substep (the
    # contact search keeps the call): ~10 % faster per step, for long simulations, at ~8 s more
    # CPU on the first call that compiles it. The same IEEE operations in the same order either
    # way, so the same numbers (tests/envs/test_integrators.py).
    hot = steps.inline if m.inline_hot else steps.call
    api = jit_rows(_row_integrator(hot, steps.call, m.load_params, m.rate_coefficients))
    if steps.lean is None:
        return Rows(api, api)
    env = jit_rows(_row_integrator(steps.lean, steps.lean, m.load_params, m.rate_coefficients))
    return Rows(env, api)


#: Each model's RK4 steps, by its name (kkgym.physics.kernel.models.MODELS).
STEPS: dict[str, Steps] = {m.name: _steps_of(m) for m in MODELS}
#: Each model's row integrators, by its name.
ROWS: dict[str, Rows] = {m.name: _rows_of(m, STEPS[m.name]) for m in MODELS}


def _by_model(models: tuple[ModelEntry, ...]) -> Callable[..., None]:
    """``advance_row`` over rows of ``models`` (compiled): the first model's (its ``api`` row
    integrator) for rows whose packed P.MODEL is its code, the rest's for the others (the last
    takes every other value); with the two models of the registry, one test of P.MODEL."""
    first = ROWS[models[0].name].api
    if len(models) == 1:
        return first
    code = models[0].code
    rest = _by_model(models[1:])

    def advance_row(b: NDArray[np.float64], i: int, h: float, nsub: int, land: bool) -> None:
        """Advance row i of a batch buffer in place by nsub substeps of h, or until contact (any
        model: the row's packed P.MODEL chooses)."""
        if b[i, B_P + _MODEL] != code:
            rest(b, i, h, nsub, land)
        else:
            first(b, i, h, nsub, land)

    return jit_rows(advance_row)


advance_row = _by_model(MODELS)
