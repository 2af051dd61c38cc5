"""The compiled physics kernel: the right-hand sides of the physics models (the paper's model, (1),
(2), (8), (9) and the kinematics; Kirchhoff's equations with the torus's own added mass,
docs/physics.md §10, rows whose packed P.MODEL is 1), and a fixed-step RK4 integrator with
substeps, quaternion renormalisation, step subdivision where the dynamics get fast, and landing
located inside the substep.

One implementation serves one state and a batch: :func:`advance` steps the rows of an (N, B_WIDTH)
batch buffer in one thread, :func:`advance_parallel` the same under ``prange``; every row gets the
numbers :func:`advance_row` gives it alone. The single env calls :func:`advance` with N = 1.

This package is the kernel's public face: every name below is importable from it (``from
kkgym.physics import kernel``). Which module holds what:

- ``common.py``: what all share: the status codes, the integration constants (STEP_ANGLE, ...),
  the state as a 13-tuple and its helpers, the RK4 step's shape (``_rk4_of``), the subdivision's
  rate bound, the clearance, the batch buffer's layout (:class:`Column`, ``B_*``, ``load_params``).
- ``models/paper.py``, ``models/kirchhoff.py``: one model each: its right-hand side ``rhs`` and
  its ``rate_coefficients`` (the paper model also ``rhs_fixed``, for the block path).
- ``models/__init__.py``: the registry, :data:`MODELS`: one :class:`ModelEntry` per model (its
  name, packed code, functions, and how its integrators are built).
- ``rows.py``: the row integrator (``_row_integrator``: RK4 substeps, subdivision, contact
  location), each model's RK4 steps and row integrators (``STEPS``, ``ROWS``), and
  :func:`advance_row` over rows of any model.
- ``blocks.py``: the vectorised block path of the block model (the paper model): LANES, the
  workspace, the lane-outer block step (``_block_step_of``), ``_block_integrator``,
  :func:`new_workspace`.
- ``dispatch.py``: :data:`INTEGRATORS` by kind of rows (:func:`kind_of`, :func:`union_kind`), the
  batch drivers (:func:`advance`, :func:`advance_parallel`, :func:`fast_advance`, ...) and
  :func:`rhs`, each built from the registry.

How to add a model variant (one module + one registry entry):

1. Write ``models/<name>.py`` with ``rhs(t, y, p, u0, u1, u2) -> dy/dt`` (``@jit_inline``; the state
   a 13-tuple, p the tuple of packed parameters) and ``rate_coefficients(p)`` (``@jit_rows``, the
   four constants of the subdivision's rate bound, common._step_x), as paper.py and kirchhoff.py.
   Any parameters of its own go into kkgym.physics.params (P, TorusParams and its pack).
2. Add its value to kkgym.physics.params.Model, and have ``TorusParams.pack`` write its code (its
   position in MODELS) into P.MODEL.
3. Append its ``ModelEntry`` to ``MODELS`` in ``models/__init__.py`` (``load_params_all`` as its
   loader if it reads parameters past the paper model's 17). That builds its RK4 steps, its
   row integrators, its kind of ``INTEGRATORS`` (its name: the envs then compile for it, through
   ``kind_of``) and its branch of :func:`advance_row` and :func:`rhs`. Its rows take the scalar
   path (the block path is the paper model's).
4. The envs' observation bounds: ``EnvConfig.reachable`` gives every model but the paper's the
   Kirchhoff model's energy bound (``_kirchhoff_bounds``); make sure it holds for the new model, or
   give it its own. Test it as tests/physics/test_kirchhoff.py tests the Kirchhoff model.

Parameter vectors are :meth:`kkgym.physics.params.TorusParams.pack` rows, indices in
:class:`kkgym.physics.params.P`; state indices are :class:`kkgym.physics.state.S`.
"""

from kkgym.physics.kernel.blocks import (
    BLOCK_K,
    CACHE_LINE,
    LANES,
    MIN_BLOCK_ROWS,
    WORKSPACE,
    new_workspace,
)
from kkgym.physics.kernel.common import (
    B_P,
    B_STATUS,
    B_T,
    B_U,
    B_WIDTH,
    B_Y,
    CONTACT_ITERS,
    CONTACT_TOL,
    FLYING,
    LANDED,
    MAX_SUBDIVISION,
    NUMERICAL_ERROR,
    STEP_ANGLE,
    STEP_DECAY,
    Column,
    Params,
    ParamVec,
    Vec,
    clearance,
    load_params,
    load_params_all,
    new_buffer,
    row_clearance,
)
from kkgym.physics.kernel.dispatch import (
    INTEGRATORS,
    advance,
    advance_chunk,
    advance_listed,
    advance_parallel,
    advance_rows,
    advance_scalar,
    fast_advance,
    flying_rows,
    kind_of,
    rhs,
    rhs_py,
    union_kind,
)
from kkgym.physics.kernel.models import MODELS, ModelEntry
from kkgym.physics.kernel.models.paper import added_mass_factor
from kkgym.physics.kernel.rows import advance_row

__all__ = [
    "BLOCK_K",
    "B_P",
    "B_STATUS",
    "B_T",
    "B_U",
    "B_WIDTH",
    "B_Y",
    "CACHE_LINE",
    "CONTACT_ITERS",
    "CONTACT_TOL",
    "FLYING",
    "INTEGRATORS",
    "LANDED",
    "LANES",
    "MAX_SUBDIVISION",
    "MIN_BLOCK_ROWS",
    "MODELS",
    "NUMERICAL_ERROR",
    "STEP_ANGLE",
    "STEP_DECAY",
    "WORKSPACE",
    "Column",
    "ModelEntry",
    "ParamVec",
    "Params",
    "Vec",
    "added_mass_factor",
    "advance",
    "advance_chunk",
    "advance_listed",
    "advance_parallel",
    "advance_row",
    "advance_rows",
    "advance_scalar",
    "clearance",
    "fast_advance",
    "flying_rows",
    "kind_of",
    "load_params",
    "load_params_all",
    "new_buffer",
    "new_workspace",
    "rhs",
    "rhs_py",
    "row_clearance",
    "union_kind",
]
