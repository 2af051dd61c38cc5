"""One row of a batch, compiled: an episode's start and a control step, for the single and the
vector env alike (the single env is a batch of one, so its numbers are the vector env's).

A control step of row i, in the order :func:`step_rows` takes it:

1. :func:`torque`: the clipped action times the torque bound, plus the disturbance;
2. the physics kernel's substeps (kkgym.physics.kernel: the very code the tests validate);
3. :func:`finish`: the disturbance's update (:func:`disturb`), the observation (:func:`observe`),
   what the step measured (:func:`motion`), the task's reward terms and its compiled success rule
   (kkgym.envs.tasks);
4. :func:`outcome`: the step count, the episode-end rule (terminated, truncated), success where
   the episode ended, the reward and the infos.

Arrays and their columns: :mod:`kkgym.envs.records` and :mod:`kkgym.envs.layout`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kkgym._jit import jit, jit_inline, jit_rows
from kkgym.envs.integrators import integrate
from kkgym.envs.layout import KEY_SCALE, Cfg, Diag, Draw, Flag, Info, Limit, Obs, Override, Rng
from kkgym.envs.noise import NOISE_CLIP, clip, normal_zig, tnormal
from kkgym.envs.records import Batch, Outcome, Starts
from kkgym.envs.tasks.base import Motion
from kkgym.envs.tasks.dispatch import task_reward, task_start, task_success
from kkgym.physics import kernel
from kkgym.physics.kernel import Column
from kkgym.physics.kernel.common import _clearance
from kkgym.physics.state import N_STATE, S, rotation


# ----- a control step, in order ----------------------------------------------------------------
@jit_inline
def step_rows(task: Any, rows: NDArray[np.int64], start: int, cnt: int, s: Batch,
              actions: NDArray[np.float32], it: Any, ws: NDArray[np.float64],
              out: Outcome) -> None:
    """One control step of the rows rows[start:start + cnt] (all FLYING).

    Args:
        task: the task (its compiled reward is inlined).
        rows, start, cnt: the rows stepped.
        s: the batch.
        actions: (N, 3) float32, finite (clipped to [-1, 1] here).
        it: the kernel's integrator of these rows (a kkgym.envs.integrators.Integrator: the
            scalar or the block path, for the kind of torus the rows hold).
        ws: the kernel's scratch space for one block (kkgym.physics.kernel.WORKSPACE floats).
        out: the step's outcome, by row.
    """
    for k in range(start, start + cnt):
        torque(rows[k], s, actions)
    i0 = rows[start]  # an Engine's rows share the substep
    integrate(it, s.b, rows, start, cnt, s.cfg[i0, Cfg.H], int(s.cfg[i0, Cfg.NSUB]), True, ws)
    for k in range(start, start + cnt):
        i = rows[k]
        finish(task, i, s)
        s.steps[i] += 1
        outcome(i, False, s, out)


@jit_inline
def torque(i: int, s: Batch, actions: NDArray[np.float32]) -> None:
    """Row i's body torque for this step (held over it): clipped action x bound + disturbance."""
    tmax = s.cfg[i, Cfg.MAX_TORQUE]
    effort = 0.0
    for j in range(3):
        aj = clip(float(actions[i, j]), 1.0)
        effort += aj * aj
        s.b[i, Column.U + j] = aj * tmax + s.ou[i, j]
    s.diag[i, Diag.EFFORT] = effort


@jit_inline
def finish(task: Any, i: int, s: Batch) -> None:
    """After the physics: row i's disturbance update, observation, diagnostics and reward terms."""
    b = s.b
    if b[i, Column.STATUS] == kernel.NUMERICAL_ERROR and not _row_finite(b, i):
        # Only reachable by writing a non-finite state into the buffer: keep the last observation
        # and report no reward rather than compute from NaN.
        for k in range(s.terms.shape[1]):
            s.terms[i, k] = 0.0
        s.diag[i, Diag.SUCCESS] = 0.0
        return
    disturb(i, s.cfg, s.rng, s.ou)
    observe(i, b, s.cfg, s.rng, s.obs)
    m = motion(i, b, s.diag[i, Diag.EFFORT])
    s.diag[i, Diag.TILT] = m.tilt
    s.diag[i, Diag.CLEARANCE] = kernel.row_clearance(b, i)
    s.diag[i, Diag.SPEED] = m.speed
    task_reward(task, i, m, b, s.cfg, s.weights, s.work, s.terms)
    s.diag[i, Diag.SUCCESS] = 1.0 if task_success(task, i, m, b, s.cfg, s.work) else 0.0


@jit_inline
def disturb(i: int, cfg: NDArray[np.float64], rng: NDArray[np.uint64],
            ou: NDArray[np.float64]) -> None:
    """Row i's disturbance torque: its exact Ornstein-Uhlenbeck update over one control step,
    truncated like its stationary law.

    Args:
        i: the row.
        cfg: the per-row settings (OU_DECAY, OU_SIGMA).
        rng: the rows' in-step generators (kkgym.envs.noise).
        ou: the disturbance torques, N m, updated.
    """
    dec = cfg[i, Cfg.OU_DECAY]
    sig = cfg[i, Cfg.OU_SIGMA]
    kick = sig * math.sqrt(1.0 - dec * dec)
    lim = NOISE_CLIP * sig
    # Three normals by the ziggurat (the polar method's logarithms were ~15 % of the step).
    z0, c = normal_zig(rng[i, Rng.KEY], rng[i, Rng.COUNTER])
    z1, c = normal_zig(rng[i, Rng.KEY], c)
    z2, c = normal_zig(rng[i, Rng.KEY], c)
    rng[i, Rng.COUNTER] = c
    ou[i, 0] = clip(ou[i, 0] * dec + kick * z0, lim)
    ou[i, 1] = clip(ou[i, 1] * dec + kick * z1, lim)
    ou[i, 2] = clip(ou[i, 2] * dec + kick * z2, lim)


@jit_rows
def observe(i: int, b: NDArray[np.float64], cfg: NDArray[np.float64], rng: NDArray[np.uint64],
            obs: NDArray[np.float32]) -> None:
    """Row i's scaled observation (kkgym.envs.layout.Obs), with truncated Gaussian noise.

    Args:
        i: the row.
        b: the batch buffer.
        cfg: the per-row settings (scales, NOISE).
        rng: the rows' in-step generators.
        obs: out, float32.
    """
    r00, r01, r02, _, _, _, r20, r21, r22 = rotation(b[i, S.QW], b[i, S.QX], b[i, S.QY], b[i, S.QZ])
    vs = 1.0 / cfg[i, Cfg.V_SCALE]
    ws = 1.0 / cfg[i, Cfg.W_SCALE]
    sig = cfg[i, Cfg.NOISE]
    o = (
        b[i, S.V1] * vs, b[i, S.V2] * vs, b[i, S.V3] * vs,
        b[i, S.W1] * ws, b[i, S.W2] * ws, b[i, S.W3] * ws,
        # World z and x axes in body coordinates: rows 3 and 1 of R(q); continuous in q.
        r20, r21, r22, r00, r01, r02,
        b[i, S.Z] / cfg[i, Cfg.RELEASE_HEIGHT],
    )
    for j in range(Obs.HEIGHT + 1):
        x = o[j]
        if sig > 0.0:
            x += sig * tnormal(rng[i, Rng.KEY], rng[i, Rng.COUNTER])
            rng[i, Rng.COUNTER] += np.uint64(1)
        obs[i, j] = x


@jit_inline
def motion(i: int, b: NDArray[np.float64], effort: float) -> Motion:
    """What row i's state shows (kkgym.envs.tasks.base.Motion)."""
    r00, r01, r02, r10, r11, r12, _, _, r22 = rotation(b[i, S.QW], b[i, S.QX], b[i, S.QY],
                                                       b[i, S.QZ])
    c = abs(r22)  # cos of the tilt of the symmetry axis, either face down
    c = c if c < 1.0 else 1.0
    v1 = b[i, S.V1]
    v2 = b[i, S.V2]
    v3 = b[i, S.V3]
    return Motion(math.acos(c), c, r00 * v1 + r01 * v2 + r02 * v3, r10 * v1 + r11 * v2 + r12 * v3,
                  math.sqrt(v1 * v1 + v2 * v2 + v3 * v3), effort, b[i, Column.STATUS] == kernel.LANDED)


@jit_rows
def _row_finite(b: NDArray[np.float64], i: int) -> bool:
    for j in range(Column.STATUS):  # noqa: SIM110 (numba compiles no generator expressions)
        if not math.isfinite(b[i, j]):
            return False
    return True


@jit_inline
def outcome(i: int, restart: bool, s: Batch, out: Outcome) -> bool:
    """The episode-end rule, and row i's reward and infos; returns whether its episode ended.

    Terminated: the torus touched the bottom. Truncated (unless terminated): a numerical error or
    the env's time limit; and the step limit when there is one, even at contact (Gymnasium's
    TimeLimit truncates at the step limit whatever else happened). A row just started
    (``restart``: NEXT_STEP's autoreset) neither ends nor earns. Success: the episode ended and
    the task's compiled success rule held after its last step (always False for a task whose rule
    is Python). The reward is the sum of the task's terms, in their order.
    """
    b = s.b
    st = b[i, Column.STATUS]
    tilt_deg = math.degrees(s.diag[i, Diag.TILT])
    term = False
    trunc = False
    num = False
    terms = s.terms
    flags = out.flags
    rewards = out.rewards
    info = out.info
    if restart:
        rewards[i] = 0.0
    else:
        term = st == kernel.LANDED
        num = st == kernel.NUMERICAL_ERROR
        trunc = (num or b[i, Column.T] >= s.cfg[i, Cfg.MAX_TIME] - 1e-9) and not term
        max_steps = s.cfg[i, Cfg.MAX_STEPS]
        if max_steps >= 0.0 and s.steps[i] >= max_steps:
            trunc = True
        r = terms[i, 0]
        for k in range(1, terms.shape[1]):
            r += terms[i, k]
        rewards[i] = r
    end = term or trunc
    land = end and st == kernel.LANDED
    flags[Flag.TERMINATED, i] = term
    flags[Flag.TRUNCATED, i] = trunc
    flags[Flag.NUMERICAL, i] = num
    flags[Flag.LANDED, i] = land
    flags[Flag.DONE, i] = end
    flags[Flag.SUCCESS, i] = end and s.diag[i, Diag.SUCCESS] != 0.0
    info[Info.TILT_DEG, i] = tilt_deg
    info[Info.HEIGHT, i] = b[i, S.Z]
    info[Info.CLEARANCE, i] = s.diag[i, Diag.CLEARANCE]
    info[Info.TIME, i] = b[i, Column.T]
    info[Info.LANDING_TILT, i] = tilt_deg if land else 0.0
    info[Info.LANDING_SPEED, i] = s.diag[i, Diag.SPEED] if land else 0.0
    info[Info.FALL_TIME, i] = b[i, Column.T] if land else 0.0
    for k in range(terms.shape[1]):
        info[Info.TERMS + k, i] = terms[i, k]
    return end


# ----- an episode's start ----------------------------------------------------------------------
@jit_inline
def start_row(task: Any, k: int, s: Batch, st: Starts) -> bool:
    """Start an episode in row st.rows[k] from its draws, overrides, torus and torque bound; False
    (the row unchanged) when the torus would start touching the bottom."""
    i = st.rows[k]
    u = st.draws
    o = st.over
    lim = st.lim
    d = Draw.STATE
    tilt = _pick(o[k, Override.TILT], lim[Limit.MAX_TILT] * u[k, d])
    azimuth = _pick(o[k, Override.AZIMUTH], 2.0 * math.pi * u[k, d + 1])
    spin_angle = _pick(o[k, Override.SPIN_ANGLE], 2.0 * math.pi * u[k, d + 2])
    r = lim[Limit.MAX_OMEGA] * math.sqrt(u[k, d + 3])
    phi = 2.0 * math.pi * u[k, d + 4]
    w1 = _pick(o[k, Override.OMEGA], r * math.cos(phi))
    w2 = _pick(o[k, Override.OMEGA + 1], r * math.sin(phi))
    w3 = _pick(o[k, Override.OMEGA + 2], lim[Limit.MAX_SPIN] * (2.0 * u[k, d + 5] - 1.0))
    v1 = _pick(o[k, Override.VELOCITY], 0.0)
    v2 = _pick(o[k, Override.VELOCITY + 1], 0.0)
    v3 = _pick(o[k, Override.VELOCITY + 2], 0.0)
    height = _pick(o[k, Override.HEIGHT], s.cfg[i, Cfg.RELEASE_HEIGHT])
    q = _tilt_quat(tilt, azimuth, spin_angle)
    y = (v1, v2, v3, w1, w2, w3, q[0], q[1], q[2], q[3], 0.0, 0.0, height)
    # The kernel's own contact test, so a start accepted here is one the first step does not
    # "land" at once.
    c = _clearance(y, st.packed[k])
    if not c > 0.0:
        return False
    b = s.b
    for j in range(N_STATE):
        b[i, Column.Y + j] = y[j]
    for j in range(st.packed.shape[1]):
        b[i, Column.P + j] = st.packed[k, j]
    cfg = s.cfg
    cfg[i, Cfg.MAX_TORQUE] = st.bound[k]
    cfg[i, Cfg.OU_SIGMA] = lim[Limit.DISTURBANCE] * st.bound[k]
    key = np.uint64(u[k, Draw.KEY] * KEY_SCALE)  # truncation, as int() in Python
    s.rng[i, Rng.KEY] = key
    s.rng[i, Rng.COUNTER] = np.uint64(0)
    s.steps[i] = 0
    for j in range(s.terms.shape[1]):
        s.terms[i, j] = 0.0
    # The disturbance's initial value, from its stationary law.
    sig = cfg[i, Cfg.OU_SIGMA]
    for j in range(3):
        s.ou[i, j] = sig * tnormal(key, s.rng[i, Rng.COUNTER])
        s.rng[i, Rng.COUNTER] += np.uint64(1)
    for j in range(s.work.shape[1]):
        s.work[i, j] = 0.0
    task_start(task, i, motion(i, b, 0.0), b, cfg, s.work)
    b[i, Column.T] = 0.0
    b[i, Column.STATUS] = kernel.FLYING
    for j in range(3):
        b[i, Column.U + j] = 0.0
    observe(i, b, cfg, s.rng, s.obs)
    s.diag[i, Diag.TILT] = tilt
    s.diag[i, Diag.CLEARANCE] = c
    s.diag[i, Diag.SPEED] = math.sqrt(v1 * v1 + v2 * v2 + v3 * v3)
    s.diag[i, Diag.EFFORT] = 0.0
    s.diag[i, Diag.SUCCESS] = 0.0
    return True


@jit
def _tilt_quat(tilt: float, azimuth: float, spin_angle: float) -> tuple[float, float, float, float]:
    """q = q_z(azimuth) (x) q_y(tilt) (x) q_z(spin_angle) (kkgym.physics.state.quat_from_tilt)."""
    ca, sa = math.cos(0.5 * azimuth), math.sin(0.5 * azimuth)
    ct, st = math.cos(0.5 * tilt), math.sin(0.5 * tilt)
    cs, ss = math.cos(0.5 * spin_angle), math.sin(0.5 * spin_angle)
    w, x, y, z = ca * ct, -sa * st, ca * st, sa * ct
    return (w * cs - z * ss, x * cs + y * ss, y * cs - x * ss, w * ss + z * cs)


@jit
def _pick(override: float, drawn: float) -> float:
    return drawn if math.isnan(override) else override
