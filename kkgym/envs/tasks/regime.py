"""What the regime tasks (zigzag, helical, chaotic) share, and :func:`regime_task`, which builds
each one's TaskSpec from what differs: its regime (which is also its name), its dense ``task`` term
(a compiled function of its module), its per-row state, its heuristics and its bonus.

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

import enum
import math
from collections.abc import Callable, Mapping
from typing import Any

from kkgym._jit import jit_inline
from kkgym.envs.layout import Cfg
from kkgym.envs.tasks.base import EpisodeEnd, TaskSpec, Term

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
#: The success rate a published policy of a regime task must reach: issue #6's target, the task's
#: regime in >= 90 % of the episodes.
TARGET_SUCCESS = 0.90


class Terms(enum.IntEnum):
    """The per-step terms of every regime task, in their column order."""

    TILT = 0
    EFFORT = 1
    TASK = 2


#: The first two work columns of every regime task: its world horizontal velocity (a running mean,
#: or the last step's value, as the task's dense term uses them), set to the initial one by
#: :func:`start`. A task's own columns follow (its module's Work enum).
VH = 0

#: Averaging time of the running mean horizontal velocity, s: a steady glide equals its mean and
#: earns nothing; an oscillation faster than this does.
MEAN_S = 4.0


def terms(task_doc: str, regime_bonus: float) -> tuple[Term, ...]:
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


def reward_of(dense: Any) -> Any:
    """The compiled ``reward`` of a regime task whose dense ``task`` term, per second, is
    ``dense(i, vx, vy, cfg, w_task, work)`` (compiled; it updates the task's work columns).

    The reward writes row i's terms: tilt and effort (above) and the dense term times dt."""

    @jit_inline
    def reward(i: int, m: Any, b: Any, cfg: Any, w: Any, work: Any, terms: Any) -> None:
        """A regime task's terms of row i: tilt, effort and its dense term.

        Args:
            i: the row.
            m: its Motion after the step (kkgym.envs.tasks.base).
            b: the batch buffer; the row's state is b[i, S.*].
            cfg: the per-row settings (kkgym.envs.layout.Cfg).
            w: the per-step terms' weights, in Terms' order.
            work: the task's per-row state.
            terms: out: the row's weighted terms of this step, in Terms' order.
        """
        dt = cfg[i, Cfg.DT]
        terms[i, Terms.TILT] = tilt_term(w[Terms.TILT], m.tilt, dt)
        terms[i, Terms.TASK] = dense(i, m.vx, m.vy, cfg, w[Terms.TASK], work) * dt
        terms[i, Terms.EFFORT] = effort_term(w[Terms.EFFORT], m.effort, dt)

    return reward


@jit_inline
def start(i: int, m: Any, b: Any, cfg: Any, work: Any) -> None:
    """Row i's work columns at the start of an episode: the horizontal velocity (VH) its initial
    one.

    Args:
        i: the row.
        m: the Motion of its initial state.
        b: the batch buffer.
        cfg: the per-row settings.
        work: the task's per-row state, zeroed before this runs.
    """
    work[i, VH] = m.vx
    work[i, VH + 1] = m.vy


def regime_task(regime: str, *, env_id: str, summary: str, task_doc: str, dense: Any, work: int,
                heuristics: tuple[str, ...], regime_bonus: float = 10.0) -> TaskSpec:
    """The TaskSpec of the regime task that asks for ``regime`` (also its name).

    Args:
        regime: the regime the classifier's sustained verdict must name (kkgym.regimes.Regime).
        env_id: the registered id.
        summary: one line on what the task asks.
        task_doc: the formula of its dense ``task`` term (the term's doc).
        dense: its dense term per second, compiled (see :func:`reward_of`).
        work: its per-row state's columns (at least the 2 of VH).
        heuristics: the controller specs shown beside its trained policies.
        regime_bonus: the ``regime`` term's weight.
    """
    if isinstance(work, bool) or not isinstance(work, int) or work < VH + 2:
        raise ValueError(f"regime task {regime!r}: work must be an integer >= {VH + 2} (its first "
                         f"columns hold the horizontal velocity), got {work!r}")
    return TaskSpec(
        name=regime,
        summary=summary,
        terms=terms(task_doc, regime_bonus),
        reward=reward_of(dense),
        start=start,
        work=work,
        success=success_of(regime),
        success_text=f"induce a {regime} path: success is the path classifier naming the path "
                     f"`{regime}`",
        end_reward=end_reward_of(regime),
        classify=True,
        regime=regime,
        env_id=env_id,
        max_episode_steps=MAX_EPISODE_STEPS,
        defaults=DEFAULTS,
        heuristics=heuristics,
        target_success=TARGET_SUCCESS,
    )
