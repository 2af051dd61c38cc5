"""The named records the compiled step reads and writes, in place of long argument lists.

Each is a NamedTuple of arrays. :class:`Batch` and :class:`Starts` are owned by an
:class:`~kkgym.envs.engine.Engine` and made once with it; an :class:`Outcome` is made of arrays
allocated the same way every step. So a record's numba type never changes, which is what lets the
engine call the compiled functions through entry points fixed for those types
(kkgym.envs.batch.Bound). Column layouts are in :mod:`kkgym.envs.layout`.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray


class Batch(NamedTuple):
    """N episodes: everything a step reads and writes, one row per env."""

    b: NDArray[np.float64]  # (N, B_WIDTH) the physics buffer (kkgym.physics.kernel.Column)
    cfg: NDArray[np.float64]  # (N, N_CFG) per-row settings, Cfg
    rng: NDArray[np.uint64]  # (N, N_RNG) in-step generator, Rng
    ou: NDArray[np.float64]  # (N, 3) disturbance torque now, N m
    work: NDArray[np.float64]  # (N, task.work) the task's own state
    obs: NDArray[np.float32]  # (N, N_OBS) observations, Obs
    terms: NDArray[np.float64]  # (N, n) the task's per-step reward terms of the last step
    diag: NDArray[np.float64]  # (N, N_DIAG) what the last step measured, Diag
    steps: NDArray[np.int64]  # (N,) steps of the episode so far
    weights: NDArray[np.float64]  # (n,) the per-step terms' weights
    ws: NDArray[np.float64]  # (blocks, kernel.WORKSPACE) the kernel's scratch, one row per block


class Starts(NamedTuple):
    """What episode starts read: the first m entries describe the m rows to start."""

    rows: NDArray[np.int64]  # (N,) the rows to start
    draws: NDArray[np.float64]  # (N, N_DRAWS) their uniform draws, Draw
    over: NDArray[np.float64]  # (N, N_OVERRIDE) overrides of the draws (NaN: none), Override
    packed: NDArray[np.float64]  # (N, N_PARAMS) their tori, TorusParams.pack()
    bound: NDArray[np.float64]  # (N,) their torque bounds, N m
    lim: NDArray[np.float64]  # (N_LIMITS,) the start limits, Limit
    states: NDArray[np.uint64]  # (N,) per env row, its numpy BitGenerator's state address (0: none)
    restart: NDArray[np.bool_]  # (N,) scratch: the rows started this step


class Outcome(NamedTuple):
    """A step's outcome per row (kkgym.envs.row.outcome). The vector env returns fresh arrays
    every step, so it makes one every step; ``ended`` is the engine's scratch."""

    flags: NDArray[Any]  # (N_FLAGS, N) Flag: bool; float64 0/1 in the single env
    rewards: NDArray[np.float64]  # (N,)
    info: NDArray[np.float64]  # (Info.TERMS + n, N) Info
    ended: NDArray[np.int64]  # (N + 1,) the rows that ended, first; at [N], how many numerically
