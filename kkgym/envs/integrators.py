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

from kkgym._jit import register_marker
from kkgym.physics import kernel as K


class Integrator:
    """One of the kernel's integrators (a key of :data:`kkgym.physics.kernel.INTEGRATORS`), on the
    scalar path or (``vector``) the vector step's path."""

    __slots__ = ("kind", "vector")

    def __init__(self, kind: str, vector: bool) -> None:
        if kind not in K.INTEGRATORS:
            raise ValueError(f"kind must be one of {sorted(K.INTEGRATORS)}, got {kind!r}")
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
    fn = K.INTEGRATORS[it.kind][1 if it.vector else 0]

    def impl(it: Any, b: Any, rows: Any, start: Any, cnt: Any, h: Any, nsub: Any, land: Any,
             ws: Any) -> None:
        fn(b, rows, start, cnt, h, nsub, land, ws)

    return impl
