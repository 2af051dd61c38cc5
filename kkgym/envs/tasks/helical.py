"""Helical (``FallingTorusHelical-v0``): induce a spiralling path.

The dense ``task`` term, per second: w s (dphi/dt) min(|v_h| / V_SCALE, 1), dphi the turning of the
world horizontal velocity v_h over the step and s the sense of the accumulated turning: steady
turning one way while moving sideways.

Success: the path is classified ``helical``.
"""

from __future__ import annotations

import enum
import math
from typing import Any

from kkgym._jit import jit
from kkgym.envs.layout import Cfg
from kkgym.envs.tasks import regime


class Work(enum.IntEnum):
    """The task's per-row state."""

    UH = regime.VH  # the world horizontal velocity at the previous step (2), m/s
    TURN = 2  # accumulated turning of the horizontal velocity, rad


N_WORK = Work.TURN + 1


@jit
def dense(i: int, vx: float, vy: float, cfg: Any, wl: float, work: Any) -> float:
    """The ``task`` term per second (updating the row's work columns).

    Args:
        i: the row.
        vx, vy: its world horizontal velocity after the step, m/s.
        cfg: the per-row settings (V_SCALE, DT).
        wl: the term's weight.
        work: the task's per-row state (Work).
    """
    px = work[i, Work.UH]
    py = work[i, Work.UH + 1]
    vref = cfg[i, Cfg.V_SCALE]
    dt = cfg[i, Cfg.DT]
    # Turning of the horizontal velocity over the step, in (-pi, pi].
    moving = (px * px + py * py) > 0.0 and (vx * vx + vy * vy) > 0.0
    dphi = math.atan2(px * vy - py * vx, px * vx + py * vy) if moving else 0.0
    h = math.sqrt(vx * vx + vy * vy) / vref
    # The signed turning rate times the horizontal speed, in the sense of the accumulated turning.
    work[i, Work.TURN] += dphi
    sense = 1.0 if work[i, Work.TURN] >= 0.0 else -1.0
    work[i, Work.UH] = vx  # the previous step's, at the next step
    work[i, Work.UH + 1] = vy
    return wl * sense * dphi / dt * min(h, 1.0)


SPEC = regime.regime_task(
    "helical",
    env_id="FallingTorusHelical-v0",
    summary="induce a helical path: steady turning of the horizontal velocity one way",
    task_doc="w s (dphi/dt) min(|v_h| / V_SCALE, 1) dt: turning of the horizontal velocity in the "
             "sense accumulated so far, while moving sideways",
    dense=dense,
    work=N_WORK,
    heuristics=("zero", "random", "rotating:amplitude=0.5,frequency_hz=0.1,frame=world"),
)
