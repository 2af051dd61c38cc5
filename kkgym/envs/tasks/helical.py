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

    UH = 0  # the world horizontal velocity at the previous step (2), m/s
    TURN = 2  # accumulated turning of the horizontal velocity, rad


N_WORK = W.TURN + 1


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
    px = work[i, W.UH]
    py = work[i, W.UH + 1]
    vref = cfg[i, Cfg.V_SCALE]
    dt = cfg[i, Cfg.DT]
    # Turning of the horizontal velocity over the step, in (-pi, pi].
    moving = (px * px + py * py) > 0.0 and (vx * vx + vy * vy) > 0.0
    dphi = math.atan2(px * vy - py * vx, px * vx + py * vy) if moving else 0.0
    h = math.sqrt(vx * vx + vy * vy) / vref
    # The signed turning rate times the horizontal speed, in the sense of the accumulated turning.
    work[i, W.TURN] += dphi
    sense = 1.0 if work[i, W.TURN] >= 0.0 else -1.0
    return wl * sense * dphi / dt * min(h, 1.0)


@jit_inline
def reward(i: int, m: Any, b: Any, cfg: Any, w: Any, work: Any, terms: Any) -> None:
    """The helical task's terms of row i: tilt and effort (kkgym.envs.tasks.regime) and its dense term.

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
    work[i, W.UH] = m.vx
    work[i, W.UH + 1] = m.vy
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
    work[i, W.UH] = m.vx
    work[i, W.UH + 1] = m.vy


SPEC = TaskSpec(
    name="helical",
    summary="induce a helical path: steady turning of the horizontal velocity one way",
    terms=regime.terms("w s (dphi/dt) min(|v_h| / V_SCALE, 1) dt: turning of the horizontal "
                       "velocity in the sense accumulated so far, while moving sideways"),
    reward=reward,
    start=start,
    work=N_WORK,
    success=regime.success_of("helical"),
    end_reward=regime.end_reward_of("helical"),
    classify=True,
    env_id="FallingTorusHelical-v0",
    max_episode_steps=regime.MAX_EPISODE_STEPS,
    defaults=regime.DEFAULTS,
    heuristics=("zero", "random", "rotating:amplitude=0.5,frequency_hz=0.1,frame=world"),
)
