"""The compiled calls an Engine makes: one per step, reset or outcome, each over the rows of a batch.

- :func:`step_scalar`: the single env's step (the kernel's scalar path: what a single env compiles);
- :func:`vector_step`: the vector env's whole step in one call (NEXT_STEP restarts, the block path,
  shared among threads when asked, the outcome of every row);
- :func:`start_rows`: episode starts; :func:`outcomes`: every row's outcome as it stands.

Each takes the task (its compiled reward is inlined: one specialization per task, compiled when a
process first steps that task) and the engine's records (kkgym.envs.records). :func:`bind` gives
the engine an entry point fixed for its records' types.
"""

from __future__ import annotations

from typing import Any

import numba as nb
import numpy as np
from numpy.typing import NDArray

from kkgym._jit import jit_parallel, jit_rows
from kkgym.envs.draws import next_double
from kkgym.envs.layout import N_DRAWS, Flag
from kkgym.envs.records import Batch, Outcome, Starts
from kkgym.envs.row import outcome, start_row, step_rows
from kkgym.physics import kernel
from kkgym.physics.kernel import Column


@jit_rows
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


@jit_rows
def step_scalar(task: Any, it: Any, s: Batch, st: Starts, out: Outcome,
                actions: NDArray[np.float32]) -> bool:
    """One control step of every FLYING row on the kernel's scalar path (kkgym.envs.row.step_rows),
    in one thread; every other row's step count and outcome too.

    Args:
        task: the task.
        it: the integrator of the rows' tori, its scalar path (kkgym.envs.integrators.Integrator:
            one specialization per kind, holding only that kind's physics).
        s: the batch.
        st: its starts (``st.rows`` is used as scratch).
        out: the outcome, every row's.
        actions: (N, 3) float32.

    Returns False, changing nothing, when an action is not finite.
    """
    if not actions_finite(actions):
        return False
    b = s.b
    rows = st.rows
    m = 0
    for i in range(b.shape[0]):
        rows[m] = i
        m += b[i, Column.STATUS] == kernel.FLYING
    if m > 0:
        step_rows(task, rows, 0, m, s, actions, it, s.ws[0], out)
    j = 0
    for i in range(b.shape[0]):
        if j < m and rows[j] == i:
            j += 1
        else:
            s.steps[i] += 1
            outcome(i, False, s, out)
    return True


@jit_rows
def _step_block(task: Any, it: Any, rows: NDArray[np.int64], start: int, cnt: int, s: Batch,
                actions: NDArray[np.float32], ws: NDArray[np.float64], out: Outcome) -> None:
    """:func:`kkgym.envs.row.step_rows` of one kernel block of rows, on the block path (the
    arguments are step_rows')."""
    step_rows(task, rows, start, cnt, s, actions, it, ws, out)


@jit_rows
def start_rows(task: Any, s: Batch, st: Starts, m: int) -> int:
    """Start an episode in each of the rows st.rows[:m] (kkgym.envs.row.start_row).

    Args:
        task: the task.
        s: the batch.
        st: the starts: rows, draws, overrides, tori and torque bounds of the first m.
        m: how many.

    Returns -1, or the first k whose torus would start touching the bottom (that row and the ones
    after it are left unchanged).
    """
    for k in range(m):
        if not start_row(task, k, s, st):
            return k
    return -1


@jit_parallel
def vector_step(task: Any, it: Any, s: Batch, st: Starts, out: Outcome,
                actions: NDArray[np.float32], m: int, draw: bool, par: bool) -> int:
    """The vector env's whole step in one call (from Python each call and each argument costs;
    a 1024-env step has ~400 us in all).

    Args:
        task: the task.
        it: the integrator of the rows' tori, its vector path (kkgym.envs.integrators.Integrator:
            the block path where the kind has one).
        s: the batch.
        st: its starts. The rows st.rows[:m] (NEXT_STEP's autoreset) are held out of the step and
            started from their draws st.draws[:m] ...
        out: every row's outcome (kkgym.envs.row.outcome), and the rows that ended in
            out.ended[:count], how many of them ended in a numerical error at out.ended[N].
        actions: (N, 3) float32.
        m: how many rows start.
        draw: ... drawn here when True (row i's N_DRAWS uniforms from its numpy BitGenerator, whose
            state is at st.states[i]: what its Generator.random(N_DRAWS) gives), else given.
        par: share the blocks of rows among numba's threads (the same numbers).

    Returns how many rows ended; -1 when an action is not finite (nothing is changed); -2 - k when
    restart k would start touching the bottom (the step is done and the restarts before k are
    started).
    """
    if not actions_finite(actions):
        return -1
    b = s.b
    rows = st.rows
    restart = st.restart
    n = b.shape[0]
    for i in range(n):
        restart[i] = False
    for k in range(m):
        restart[rows[k]] = True
        b[rows[k], Column.STATUS] = kernel.LANDED  # not FLYING: left alone by the step
    fly = kernel.flying_rows(b)
    nf = fly.shape[0]
    nblk = (nf + kernel.LANES - 1) // kernel.LANES
    if par:
        for c in nb.prange(nblk):
            _step_block(task, it, fly, c * kernel.LANES, min(kernel.LANES, nf - c * kernel.LANES), s,
                        actions, s.ws[c], out)
    else:
        for c in range(nblk):
            _step_block(task, it, fly, c * kernel.LANES, min(kernel.LANES, nf - c * kernel.LANES), s,
                        actions, s.ws[0], out)
    j = 0
    for i in range(n):  # the rows not stepped count the step too (restarts are then set to 0)
        if j < nf and fly[j] == i:
            j += 1
        else:
            s.steps[i] += 1
    if m > 0:
        if draw:
            for k in range(m):
                state = st.states[rows[k]]
                for d in range(N_DRAWS):
                    st.draws[k, d] = next_double(state)
        bad = start_rows(task, s, st, m)
        if bad >= 0:
            return -2 - bad
    j = 0
    for i in range(n):
        if j < nf and fly[j] == i:
            j += 1
        else:
            outcome(i, restart[i], s, out)
    count = 0
    numerical = 0
    flags = out.flags
    ended = out.ended
    for i in range(n):
        ended[count] = i
        count += flags[Flag.DONE, i]
        numerical += flags[Flag.NUMERICAL, i]
    ended[n] = numerical
    return count


@jit_rows
def outcomes(s: Batch, restart: NDArray[np.bool_], out: Outcome) -> int:
    """Every row's outcome as it stands (kkgym.envs.row.outcome; the rows in ``restart`` just
    started). Returns how many rows ended."""
    count = 0
    for i in range(s.b.shape[0]):
        count += outcome(i, restart[i], s, out)
    return count


class Bound:
    """A compiled function called through the entry point of one signature: numba's dispatch
    (which types every argument, ~0.2-0.5 us per array) is skipped. The signature is that of the
    first call's arguments, compiled then; every later call must pass arguments of exactly those
    types, which the engine guarantees by construction: the task and its records
    (kkgym.envs.records, made once, never replaced), arrays it allocates the same way each time,
    and actions made C-contiguous, aligned, writeable float32 of the env's shape
    (kkgym.envs.engine.check_actions) whatever the caller passed."""

    def __init__(self, fn: Any) -> None:
        self.fn = fn
        self.sig: tuple[Any, ...] | None = None
        self._entry: Any = None

    def __call__(self, *args: Any) -> Any:
        entry = self._entry
        if entry is None:
            self.sig = tuple(nb.typeof(a) for a in args)
            self.fn.compile(self.sig)
            entry = self._entry = self.fn.overloads[self.sig].entry_point
        return entry(*args)

    def __getstate__(self) -> dict[str, Any]:
        return {"fn": self.fn, "sig": None, "_entry": None}  # an entry point does not pickle
