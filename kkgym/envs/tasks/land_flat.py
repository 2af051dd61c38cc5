"""Land flat (``FallingTorus-v0``): bring the torus down on one of its faces.

Per control step of length dt (s), with tilt theta (rad):

- ``tilt``     = -w_tilt (1 - cos theta) dt: dense guidance toward flat at every height, so the agent
  learns to level early rather than at the last instant; (1 - cos) is smooth at 0 and saturates.
- ``rate``     = -w_rate ((Omega1^2 + Omega2^2) / (5 rad/s)^2) dt: a level torus that still rocks will
  not be level at contact; this damps the rocking.
- ``effort``   = -w_effort |a|^2 dt: prefer small torques (a is the clipped action in [-1, 1]^3).
- ``terminal`` at contact: +w_terminal if theta <= success_tilt, else
  -w_terminal (theta - success_tilt) / (90 deg - success_tilt). This is the objective; the dense
  terms only shape it (together they are at most ~-1 over a fall, the bonus is 10).

Success: the torus landed with theta <= ``success_tilt_deg``.
"""

from __future__ import annotations

import enum
import math
from typing import Any

from kkgym._jit import jit_inline
from kkgym.envs.layout import Cfg
from kkgym.envs.tasks.base import TaskSpec, Term
from kkgym.physics.state import S


class Terms(enum.IntEnum):
    """The per-step terms, in their column order."""

    TILT = 0
    RATE = 1
    EFFORT = 2
    TERMINAL = 3


@jit_inline
def reward(i: int, m: Any, b: Any, cfg: Any, w: Any, work: Any, terms: Any) -> None:
    """The land-flat terms of row i (the module docstring gives them).

    Args:
        i: the row.
        m: its Motion after the step (kkgym.envs.tasks.base).
        b: the batch buffer; the row's state is b[i, S.*].
        cfg: the per-row settings (kkgym.envs.layout.Cfg).
        w: the per-step terms' weights, in Terms' order.
        work: the task's per-row state (none).
        terms: out: the row's weighted terms of this step, in Terms' order.
    """
    dt = cfg[i, Cfg.DT]
    wsc = cfg[i, Cfg.W_SCALE]
    w12 = (b[i, S.W1] * b[i, S.W1] + b[i, S.W2] * b[i, S.W2]) / (wsc * wsc)
    terms[i, Terms.TILT] = -w[Terms.TILT] * (1.0 - m.cos_tilt) * dt
    terms[i, Terms.RATE] = -w[Terms.RATE] * w12 * dt
    terms[i, Terms.EFFORT] = -w[Terms.EFFORT] * m.effort * dt
    r_term = 0.0
    if success(i, m, b, cfg, work):
        r_term = w[Terms.TERMINAL]
    elif m.landed:
        # Worse the further from flat: -bonus at edge-on.
        st = cfg[i, Cfg.SUCCESS_TILT]
        r_term = -w[Terms.TERMINAL] * (m.tilt - st) / (0.5 * math.pi - st)
    terms[i, Terms.TERMINAL] = r_term


@jit_inline
def success(i: int, m: Any, b: Any, cfg: Any, work: Any) -> bool:
    """Landed, flat within ``success_tilt_deg`` (the arguments are the reward's)."""
    return m.landed and m.tilt <= cfg[i, Cfg.SUCCESS_TILT]


SPEC = TaskSpec(
    name="land_flat",
    summary="land the torus flat on the bottom with small control torques",
    terms=(
        Term("tilt", 2.0, "-w (1 - cos tilt) dt"),
        Term("rate", 0.5, "-w ((Omega1^2 + Omega2^2) / W_SCALE^2) dt"),
        Term("effort", 0.05, "-w |a|^2 dt"),
        Term("terminal", 10.0, "at contact: +w if flat within success_tilt_deg, else -w scaled "
                               "by how far from flat (to -w edge-on)"),
    ),
    reward=reward,
    success=success,
    success_text="land the torus flat: success is a tilt of at most 5° at contact",
    env_id="FallingTorus-v0",
    max_episode_steps=800,
    heuristics=("zero", "random", "pd"),
    target_success=0.95,
)
