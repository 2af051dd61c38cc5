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

from kkgym._jit import jit, jit_inline
from kkgym.envs.layout import Cfg
from kkgym.envs.tasks import regime
from kkgym.envs.tasks.base import TaskSpec


class T(enum.IntEnum):
    """The per-step terms, in their column order."""

    TILT = 0
    EFFORT = 1
    TASK = 2


class W(enum.IntEnum):
    """The task's per-row state."""

    VMEAN = 0  # running mean of the world horizontal velocity (2), m/s
    AXIS = 2  # running principal direction of the fluctuation, as a doubled-angle vector (2)


N_WORK = W.AXIS + 2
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
        work: the task's per-row state (W).
    """
    vref = cfg[i, Cfg.V_SCALE]
    dt = cfg[i, Cfg.DT]
    mx, my, fx, fy = regime.fluctuation(i, vx, vy, dt, work, W.VMEAN)
    # The axis is the leading eigenvector of the running mean of the outer product of the
    # fluctuation's direction, kept as a doubled-angle vector, averaged over AXIS_S: an axis that
    # followed the motion within seconds (2.5 s before) turned along with an elliptic or precessing
    # swing and paid it as planar, which PPO exploited (planarity ~0.56, classified undetermined).
    n2 = fx * fx + fy * fy
    if n2 > 0.0:
        aa = min(1.0, dt / AXIS_S)
        work[i, W.AXIS] = (1.0 - aa) * work[i, W.AXIS] + aa * (fx * fx - fy * fy) / n2
        work[i, W.AXIS + 1] = (1.0 - aa) * work[i, W.AXIS + 1] + aa * 2.0 * fx * fy / n2
    ang = 0.5 * math.atan2(work[i, W.AXIS + 1], work[i, W.AXIS])
    ex = math.cos(ang)
    ey = math.sin(ang)
    along = (fx * ex + fy * ey) / vref
    across = (-fx * ey + fy * ex) / vref
    drift = math.sqrt(mx * mx + my * my) / vref
    return wl * (min(abs(along), 1.0) - min(abs(across), 1.0) - 0.5 * min(drift, 1.0))


@jit_inline
def reward(i: int, m: Any, b: Any, cfg: Any, w: Any, work: Any, terms: Any) -> None:
    """The zigzag task's terms of row i: tilt and effort (kkgym.envs.tasks.regime) and its dense term.

    Args:
        i: the row.
        m: its Motion after the step (kkgym.envs.tasks.base).
        b: the batch buffer; the row's state is b[i, S.*].
        cfg: the per-row settings (kkgym.envs.layout.Cfg).
        w: the per-step terms' weights, in T's order.
        work: the task's per-row state (W).
        terms: out: the row's weighted terms of this step, in T's order.
    """
    dt = cfg[i, Cfg.DT]
    terms[i, T.TILT] = regime.tilt_term(w[T.TILT], m.tilt, dt)
    terms[i, T.TASK] = dense(i, m.vx, m.vy, cfg, w[T.TASK], work) * dt
    terms[i, T.EFFORT] = regime.effort_term(w[T.EFFORT], m.effort, dt)


@jit_inline
def start(i: int, m: Any, b: Any, cfg: Any, work: Any) -> None:
    """Row i's work columns at the start of an episode.

    Args:
        i: the row.
        m: the Motion of its initial state.
        b: the batch buffer.
        cfg: the per-row settings.
        work: the task's per-row state (W), zeroed before this runs.
    """
    work[i, W.VMEAN] = m.vx
    work[i, W.VMEAN + 1] = m.vy


SPEC = TaskSpec(
    name="zigzag",
    summary="induce a zigzag path: planar back-and-forth motion without drift",
    terms=regime.terms("w (|f_along| - |f_across| - |<v_h>| / 2) dt, each over V_SCALE, capped "
                       "at 1: planar oscillation of the horizontal velocity about its mean"),
    reward=reward,
    start=start,
    work=N_WORK,
    success=regime.success_of("zigzag"),
    end_reward=regime.end_reward_of("zigzag"),
    classify=True,
    env_id="FallingTorusZigzag-v0",
    max_episode_steps=regime.MAX_EPISODE_STEPS,
    defaults=regime.DEFAULTS,
    heuristics=("zero", "random", "sinusoidal:amplitude=1,frequency_hz=0.5", "zigzag_tilt",
                "swing"),
)
