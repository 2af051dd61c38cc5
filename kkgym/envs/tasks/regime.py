"""What the regime tasks (zigzag, helical, chaotic) share.

Each rewards inducing a path regime: a mild ``tilt`` penalty beyond 45 degrees (so that the agent does
not simply tumble), ``effort`` = -w |a|^2 dt, a dense ``task`` term of its own on the world
horizontal velocity v_h (scaled by V_SCALE, capped at 1), and at the end of the episode ``regime``:
+w when the classifier's sustained verdict on the path after the 5 s release transient
(``info["regime"]``, kkgym.envs.regime_info.classify_path: the regime that holds in each third of
the rest, kkgym.regimes.classify_sustained, so a transient, a decaying or a changing motion does
not earn it) is the task's regime. That verdict is the objective, and the success; the dense terms
only point toward it.

Registration: released from 10 m and run 60 s, so a path shows many oscillations (a fall of the
default torus settles near 0.16 m/s; 60 s is about 10 m), with a 20 Hz control step (the regimes'
time scales are seconds), a nearly flat and nearly still release, and no disturbance by default:
with no restoring torque in the model, a wake-like random torque alone makes an uncontrolled torus
wander into zigzag-like or helical paths (2 % of the torque bound did in 11 of 40 seeded 60 s falls,
5 % in 12 of 40, besides tumbling), and the tasks are about what the agent does. Zero torque then
gives vertical or undetermined paths (31 and 9 of 40).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from kkgym._jit import jit_inline
from kkgym.envs.tasks.base import EpisodeEnd, Term

#: Registration defaults of every regime task.
DEFAULTS: dict[str, Any] = {
    "release_height": 10.0,
    "max_episode_time": 60.0,
    "control_dt": 0.05,
    "substeps": 6,
    "max_tilt_deg": 5.0,
    "max_omega": 0.02,
    "max_spin": 0.1,
    "disturbance": 0.0,
}
MAX_EPISODE_STEPS = 1200

#: Averaging time of the running mean horizontal velocity, s: a steady glide equals its mean and
#: earns nothing; an oscillation faster than this does.
MEAN_S = 4.0


def terms(task_doc: str, regime_bonus: float = 10.0) -> tuple[Term, ...]:
    """The terms of a regime task: tilt, effort, its dense ``task`` term, and ``regime``."""
    return (
        Term("tilt", 1.0, "-w max(0, tilt - 45 deg) dt"),
        Term("effort", 0.05, "-w |a|^2 dt"),
        Term("task", 1.0, task_doc),
        Term("regime", regime_bonus, "at the end: +w when the path's sustained verdict is "
                                     "the task's regime", at_end=True),
    )


@jit_inline
def tilt_term(w_tilt: float, tilt: float, dt: float) -> float:
    """The ``tilt`` term: a mild penalty past 45 degrees."""
    return -w_tilt * max(0.0, tilt - 0.25 * math.pi) * dt


@jit_inline
def effort_term(w_effort: float, effort: float, dt: float) -> float:
    return -w_effort * effort * dt


@jit_inline
def fluctuation(i: int, vx: float, vy: float, dt: float, work: Any,
                col: int) -> tuple[float, float, float, float]:
    """Update the running mean (over MEAN_S) of the horizontal velocity and return it with the
    fluctuation about it: (mx, my, fx, fy), m/s. A steady or slowly turning glide has no
    fluctuation, so it cannot be mistaken for an oscillation.

    Args:
        i: the row.
        vx, vy: its world horizontal velocity now, m/s.
        dt: the control step, s.
        work: the task's per-row state, holding the mean in work[i, col:col + 2].
        col: where.
    """
    am = dt / MEAN_S
    mx = (1.0 - am) * work[i, col] + am * vx
    my = (1.0 - am) * work[i, col + 1] + am * vy
    work[i, col] = mx
    work[i, col + 1] = my
    return mx, my, vx - mx, vy - my


def success_of(regime: str) -> Callable[[EpisodeEnd], Any]:
    """The success rule of a regime task: the sustained verdict is ``regime``."""
    def success(end: EpisodeEnd) -> Any:
        return end.regime == regime

    success.__doc__ = f"The path's sustained verdict is {regime!r}."
    return success


def end_reward_of(regime: str) -> Callable[[EpisodeEnd], Mapping[str, Any]]:
    """The ``regime`` term's value at the end of an episode (1 or 0, times its weight)."""
    def end_reward(end: EpisodeEnd) -> Mapping[str, Any]:
        return {"regime": end.regime == regime}

    return end_reward
