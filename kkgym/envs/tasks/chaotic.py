"""Chaotic (``FallingTorusChaotic-v0``): induce a chaotic path, broadband lateral motion.

The dense ``task`` term is the classifier's spectral criterion made dense. The fluctuation f of the
horizontal velocity about its 4 s running mean (kkgym.envs.tasks.regime), as the complex signal
f_x + i f_y, feeds N_SPEC = 24 exponentially windowed (10 s) Fourier bins at +-0.1, +-0.2, ...,
+-1.2 Hz, P_k = |z_k|^2; the term is w (sum P_k - the 4 largest P_k and their same-sign neighbours)
/ max(sum P_k, (0.05 m/s)^2), per second. A periodic or two-frequency path, planar or circular, puts
its power in a few bins and earns about nothing however large (< 0.05 per second: the window's
leakage); a small swing earns little; a Lorenz-driven one spreads its power and earns 5-10 times
more (tests/envs/test_chaotic_reward.py). It replaces a series of interval statistics that PPO gamed:
paying the size of f (slow loops), irregular reversals of any size (1.5 Hz jitter), reversals above
a speed threshold (circles at the threshold), and irregular reversal intervals of sizeable swings
(loops with a varying turning rate, quasi-periodic, classified helical; best 14.5 % chaotic from
scratch). The ``regime`` bonus is 50, not 10: with the 10 s window the dense term alone does not
certify chaos either (PPO's late policies earn more of it than the inducer while classified helical
or undetermined), so the classifier's verdict has to dominate the return. Even so PPO does not keep
a chaotic policy: it finds one and loses it within ~0.1-0.9M steps, so the published policy is the
best periodic evaluation of its run (``train.py`` keeps it, ``agents.publish --best``;
docs/baselines.md, "Chaotic"). That policy earned the bonus with a decaying chirp that the
whole-record verdict called chaotic; under the sustained verdict (issue 14) it earns it in no
episode, and PPO retrained on the sustained-verdict bonus learns not to tumble (0 % at every
periodic evaluation of a 4M-step run: the policy shipped now).

Success: the path's sustained verdict (kkgym.envs.tasks.regime) is ``chaotic``.
"""

from __future__ import annotations

import enum
import math
from typing import Any

from kkgym._jit import jit
from kkgym.envs.layout import Cfg
from kkgym.envs.tasks import regime

#: Fourier bins of the spectrum, their exponential window (s), and how many of the strongest bins
#: (with their neighbours) are not paid as broadband.
N_SPEC = 24
SPEC_WINDOW_S = 10.0
SPEC_LINES = 4


class Work(enum.IntEnum):
    """The task's per-row state."""

    VMEAN = regime.VH  # running mean of the world horizontal velocity (2), m/s
    SPEC = 2  # the windowed spectrum of the fluctuation, N_SPEC bins (re, im each)


N_WORK = Work.SPEC + 2 * N_SPEC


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
    _, _, fx, fy = regime.fluctuation(i, vx, vy, dt, work, Work.VMEAN)
    # The fluctuation u = fx + i fy feeds N_SPEC exponentially windowed (SPEC_WINDOW_S) Fourier bins
    # at +-0.1 ... +-1.2 Hz (0.1 Hz apart, about the window's resolution), P_k = |z_k|^2. The reward
    # is the power outside the 4 strongest bins and their same-sign neighbours, over
    # max(total, (0.2 v_scale)^2): a periodic or two-frequency path (planar or circular, a helix
    # with uneven turning) puts its power in a few bins and earns about nothing however large, a
    # small one earns little, and a chaotic one keeps a share of its power spread over many bins.
    # The bins are read back from the work array rather than copied (no allocation per step).
    lam = math.exp(-dt / SPEC_WINDOW_S)
    tot = 0.0
    for k in range(N_SPEC):
        f = (0.1 + 0.1 * (k // 2)) * (1.0 if k % 2 == 0 else -1.0)
        c = math.cos(2.0 * math.pi * f * dt)
        sn = math.sin(2.0 * math.pi * f * dt)
        zr = work[i, Work.SPEC + 2 * k]
        zi = work[i, Work.SPEC + 2 * k + 1]
        nr = lam * (c * zr - sn * zi) + (1.0 - lam) * fx
        ni = lam * (sn * zr + c * zi) + (1.0 - lam) * fy
        work[i, Work.SPEC + 2 * k] = nr
        work[i, Work.SPEC + 2 * k + 1] = ni
        tot += nr * nr + ni * ni
    removed = 0.0
    taken = 0  # bit k: bin k already counted among the lines
    for _ in range(SPEC_LINES):
        best = -1
        pbest = -1.0
        for k in range(N_SPEC):
            if (taken >> k) & 1 == 0:
                pk = work[i, Work.SPEC + 2 * k] ** 2 + work[i, Work.SPEC + 2 * k + 1] ** 2
                if pk > pbest:
                    pbest = pk
                    best = k
        if best < 0:
            break
        for d in (-2, 0, 2):  # the neighbours at the same sign of frequency
            kk = best + d
            if 0 <= kk < N_SPEC and (taken >> kk) & 1 == 0:
                removed += work[i, Work.SPEC + 2 * kk] ** 2 + work[i, Work.SPEC + 2 * kk + 1] ** 2
                taken |= 1 << kk
    resid = max(0.0, tot - removed)
    p0 = (0.2 * vref) ** 2
    return wl * resid / max(tot, p0)


SPEC = regime.regime_task(
    "chaotic",
    env_id="FallingTorusChaotic-v0",
    summary="induce a chaotic path: broadband lateral motion",
    task_doc="w (share of the fluctuation's power outside its 4 strongest spectral lines) dt",
    dense=dense,
    work=N_WORK,
    heuristics=("zero", "random", "chaotic:amplitude=0.05", "chaotic_tilt", "chaotifying_tilt"),
    regime_bonus=50.0,
)
