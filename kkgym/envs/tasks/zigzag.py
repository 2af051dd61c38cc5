"""Zigzag (``FallingTorusZigzag-v0``): induce a planar back-and-forth path.

The dense ``task`` term, per second, with f = v_h - <v_h>_4s the fluctuation of the horizontal
velocity about its 4 s running mean (kkgym.envs.tasks.regime):
w (min(|f_along|, 1) - min(|f_across|, 1) - 0.5 min(|<v_h>|, 1)) along / across a running principal
axis of f (averaged over 30 s): back-and-forth motion on one line, without drift. A steady glide
earns nothing (its fluctuation is zero), which an earlier version that rewarded |v_along| did not
ensure: PPO learned to glide instead of zigzag. With the axis averaged over 2.5 s, it turned with an
elliptic swing and paid it as planar: PPO learned ellipses that the classifier called undetermined.

Success: the path is classified ``zigzag``.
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

    VMEAN = regime.VH  # running mean of the world horizontal velocity (2), m/s
    AXIS = 2  # running principal direction of the fluctuation, as a doubled-angle vector (2)


N_WORK = Work.AXIS + 2
#: Averaging time of the principal axis, s.
AXIS_S = 30.0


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
    vref = cfg[i, Cfg.V_SCALE]
    dt = cfg[i, Cfg.DT]
    mx, my, fx, fy = regime.fluctuation(i, vx, vy, dt, work, Work.VMEAN)
    # The axis is the leading eigenvector of the running mean of the outer product of the
    # fluctuation's direction, kept as a doubled-angle vector, averaged over AXIS_S: an axis that
    # followed the motion within seconds (2.5 s before) turned along with an elliptic or precessing
    # swing and paid it as planar, which PPO exploited (planarity ~0.56, classified undetermined).
    n2 = fx * fx + fy * fy
    if n2 > 0.0:
        aa = min(1.0, dt / AXIS_S)
        work[i, Work.AXIS] = (1.0 - aa) * work[i, Work.AXIS] + aa * (fx * fx - fy * fy) / n2
        work[i, Work.AXIS + 1] = (1.0 - aa) * work[i, Work.AXIS + 1] + aa * 2.0 * fx * fy / n2
    ang = 0.5 * math.atan2(work[i, Work.AXIS + 1], work[i, Work.AXIS])
    ex = math.cos(ang)
    ey = math.sin(ang)
    along = (fx * ex + fy * ey) / vref
    across = (-fx * ey + fy * ex) / vref
    drift = math.sqrt(mx * mx + my * my) / vref
    return wl * (min(abs(along), 1.0) - min(abs(across), 1.0) - 0.5 * min(drift, 1.0))


SPEC = regime.regime_task(
    "zigzag",
    env_id="FallingTorusZigzag-v0",
    summary="induce a zigzag path: planar back-and-forth motion without drift",
    task_doc="w (|f_along| - |f_across| - |<v_h>| / 2) dt, each over V_SCALE, capped at 1: planar "
             "oscillation of the horizontal velocity about its mean",
    dense=dense,
    work=N_WORK,
    heuristics=("zero", "random", "sinusoidal:amplitude=1,frequency_hz=0.5", "zigzag_tilt",
                "swing"),
)
