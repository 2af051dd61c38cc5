"""The registry of physics models: one :class:`ModelEntry` per model, in :data:`MODELS`. The
integrators (kkgym.physics.kernel.rows, .blocks, .dispatch) are built from these entries: each
model gets its RK4 steps, its row integrators, its keys of ``INTEGRATORS`` and its branch of
``advance_row`` and ``rhs``, holding only its own arithmetic.

A model is one module here (``paper.py``, ``kirchhoff.py``) and one entry below; how to add one:
the docstring of :mod:`kkgym.physics.kernel` and docs/physics.md §10.9.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from kkgym.physics.kernel.common import load_params, load_params_all
from kkgym.physics.kernel.models import kirchhoff, paper
from kkgym.physics.params import N_PAPER_PARAMS, Model


class ModelEntry(NamedTuple):
    """What the integrators are built from for one model (each function a compiled one)."""

    #: ``TorusParams.model``'s value (kkgym.physics.params.Model), and the kind of its rows
    #: (the key of kkgym.physics.kernel.INTEGRATORS).
    name: str
    #: Its packed ``P.MODEL``: the entry's position in :data:`MODELS`, as a float.
    code: float
    #: ``rhs(t, y, p, u0, u1, u2) -> dy/dt``, the state a 13-tuple, p the tuple ``load_params``
    #: gives (jit_inline: the RK4 steps inline it).
    rhs: Callable[..., Any]
    #: ``rate_coefficients(p) -> (rc0, rc1, rc2, rc3)`` of the subdivision's rate bound
    #: (kkgym.physics.kernel.common._subdivision), jit_rows.
    rate_coefficients: Callable[..., Any]
    #: ``load_params(b, i)``: row i's packed parameters as the tuple ``rhs`` reads (the paper
    #: model's N_PAPER_PARAMS, or all N_PARAMS), jit_rows (kkgym.physics.kernel.common).
    load_params: Callable[..., Any]
    #: The kernel's own row integrator (``advance_row``) inlines the RK4 step at its hot site
    #: (~10 % faster, ~8 s more compile); else it calls one compiled copy.
    inline_hot: bool
    #: The envs' row integrator is its own lean build, whose RK4 step calls one compiled copy of
    #: ``rhs`` at its four stages (half the compile); else it is the kernel's own.
    lean_env_row: bool
    #: ``rhs`` promising FIXED memory, for the vectorised block path; None: the model's rows take
    #: the scalar path only. At most one model has it, and it must read only the first
    #: N_PAPER_PARAMS parameters (the block path's workspace holds those).
    rhs_fixed: Callable[..., Any] | None = None


#: Every model, in the order of their packed codes.
MODELS: tuple[ModelEntry, ...] = (
    ModelEntry(Model.PAPER.value, 0.0, paper.rhs, paper.rate_coefficients, load_params,
               inline_hot=True, lean_env_row=True, rhs_fixed=paper.rhs_fixed),
    ModelEntry(Model.KIRCHHOFF.value, 1.0, kirchhoff.rhs, kirchhoff.rate_coefficients,
               load_params_all, inline_hot=False, lean_env_row=False),
)

if [m.code for m in MODELS] != [float(k) for k in range(len(MODELS))]:
    raise ImportError("kernel.models.MODELS: each entry's code must be its position")
if sorted(m.name for m in MODELS) != sorted(m.value for m in Model):
    raise ImportError("kernel.models.MODELS must have one entry per kkgym.physics.params.Model")
_BLOCK = [m for m in MODELS if m.rhs_fixed is not None]
if len(_BLOCK) != 1 or _BLOCK[0].load_params is not load_params or N_PAPER_PARAMS != 17:
    raise ImportError("kernel.models.MODELS: exactly one model has the block path, and it reads "
                      "the first N_PAPER_PARAMS (17) parameters")
#: The model of the vectorised block path (kkgym.physics.kernel.blocks).
BLOCK_MODEL: ModelEntry = _BLOCK[0]


def entry(name: str) -> ModelEntry:
    """The entry of the model called ``name`` (``TorusParams.model``'s value)."""
    for m in MODELS:
        if m.name == name:
            return m
    raise ValueError(f"model must be one of {[m.name for m in MODELS]}, got {name!r}")
