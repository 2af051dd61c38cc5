"""Which of the kernel's integrators a compiled step calls: chosen in Python, fixed when compiled.

An :class:`Integrator` names one entry of :data:`kkgym.physics.kernel.INTEGRATORS` (the kind of
rows it serves: ``"paper-fixed"``, ``"paper"``, ``"kirchhoff"`` or ``"any"``) and one of its two
paths (the scalar path of a single env, or a vector step's block path). Passed to a compiled
function it is typed as an :class:`IntegratorType` keyed by both, so numba compiles one
specialization per integrator, holding that integrator's physics alone: a default single env
compiles neither the Kirchhoff model nor the block path, a default vector env not the Kirchhoff
model nor the block step for ELAPSED memory (issue 16: a first step compiles only what it needs).
The Engine picks the integrator from its rows' tori (:meth:`kkgym.envs.engine.Engine.integrator`).
As with tasks (kkgym.envs.tasks.dispatch) the value passed carries no data, and the type, keyed by
name, is the same in every process, so the compiled step is found in the cache.
"""

from __future__ import annotations

from typing import Any

from numba import types
from numba.extending import overload

from kkgym import _jit
from kkgym._jit import register_marker
from kkgym.physics import kernel

#: The argument types every integrator is compiled for (b, rows, start, cnt, h, nsub, land, ws: as
#: :func:`kkgym.physics.kernel.advance_chunk`'s), on either path: :func:`compile_ahead` compiles
#: this, and tests/robustness/test_cache.py checks that a cold first step, single and vector,
#: finds it in the cache and compiles no other signature.
SIGNATURE = (types.float64[:, ::1], types.int64[::1], types.int64, types.int64, types.float64,
             types.int64, types.boolean, types.float64[::1])


class Integrator:
    """One of the kernel's integrators (a key of :data:`kkgym.physics.kernel.INTEGRATORS`), on the
    scalar path or (``vector``) the vector step's path."""

    __slots__ = ("kind", "vector")

    def __init__(self, kind: str, vector: bool) -> None:
        if kind not in kernel.INTEGRATORS:
            raise ValueError(f"kind must be one of {sorted(kernel.INTEGRATORS)}, got {kind!r}")
        self.kind = kind
        self.vector = bool(vector)

    def __repr__(self) -> str:
        return f"Integrator({self.kind!r}, vector={self.vector})"

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, Integrator) and other.kind == self.kind
                and other.vector == self.vector)

    def __hash__(self) -> int:
        return hash((self.kind, self.vector))

    def __reduce__(self) -> tuple[Any, ...]:
        return (Integrator, (self.kind, self.vector))


class IntegratorType(types.Type):
    """The numba type of an :class:`Integrator`: one per (kind, path)."""

    def __init__(self, kind: str, vector: bool) -> None:
        self.kind = kind
        self.vector = vector
        super().__init__(name=f"Integrator({kind}{', vector' if vector else ''})")


register_marker(Integrator, IntegratorType, lambda val: IntegratorType(val.kind, val.vector))


def function(it: Integrator) -> Any:
    """The kernel's compiled function that is ``it``."""
    return kernel.INTEGRATORS[it.kind][1 if it.vector else 0]


def compile_ahead(it: Integrator) -> bool:
    """On a cold cache, start compiling ``it`` in a second process (kkgym._jit.compile_ahead)
    while this one compiles the step around it: the envs call this when they are made, and the
    step's compile waits for it where it needs the integrator. The integrator is about a third of a
    first step's compile (7 of 23 s for one env, 15 of 43 s for a vector env of 1024, 2 cores).
    Returns whether a process was started."""
    return _jit.compile_ahead(function(it), SIGNATURE, __name__, "_compile_here", it.kind,
                              "vector" if it.vector else "scalar")


def _compile_here(kind: str, path: str) -> None:
    """:func:`compile_ahead`'s second process: compile (and so cache) the integrator."""
    function(Integrator(kind, path == "vector")).compile(SIGNATURE)


def integrate(it: Integrator, b: Any, rows: Any, start: int, cnt: int, h: float, nsub: int,
              land: bool, ws: Any) -> None:
    """The integrator's advance of rows[start:start + cnt] (compiled code only).

    Args:
        it: the integrator (typed as its IntegratorType).
        b, rows, start, cnt, h, nsub, land, ws: as kkgym.physics.kernel.advance_chunk's.
    """
    raise NotImplementedError("integrate is called from compiled code only")


@overload(integrate, inline="always")
def _integrate(it: Any, b: Any, rows: Any, start: Any, cnt: Any, h: Any, nsub: Any, land: Any,
               ws: Any) -> Any:
    """The implementation of :func:`integrate` for these argument types: a call of the kernel's
    function for the integrator's kind and path."""
    if not isinstance(it, IntegratorType):
        return None
    fn = function(Integrator(it.kind, it.vector))
    _jit.await_ahead(fn)  # a compile of fn under way in a second process: load it when it is done

    def impl(it: Any, b: Any, rows: Any, start: Any, cnt: Any, h: Any, nsub: Any, land: Any,
             ws: Any) -> None:
        fn(b, rows, start, cnt, h, nsub, land, ws)

    return impl
