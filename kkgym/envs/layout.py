"""Every column layout of the environments' arrays, one named enum each (the physics layer has its
own: the state :class:`kkgym.physics.state.S`, the parameters :class:`kkgym.physics.params.P`, the
batch buffer :class:`kkgym.physics.kernel.Column`).

A member names the first column of its quantity; quantities of several columns say how many. The
arrays, one row per env (N rows), are owned by :class:`kkgym.envs.engine.Engine`:

- ``cfg`` (N, N_CFG) float64, :class:`Cfg`: per-row settings;
- ``rng`` (N, N_RNG) uint64, :class:`Rng`: the in-step generator of each row (kkgym.envs.noise);
- ``ou`` (N, 3) float64: the disturbance torque now, N m (body axes);
- ``obs`` (N, N_OBS) float32, :class:`Obs`;
- ``diag`` (N, N_DIAG) float64, :class:`Diag`: what a step measured, for the infos;
- ``terms`` (N, n) float64: the task's reward terms of the step, in the order the task declares
  them (kkgym.envs.tasks); ``work`` (N, m) float64: the task's own per-row state (its layout is the
  task's, declared in its module);
- the outcome of a step: ``flags`` (N_FLAGS, N) bool, :class:`Flag`; ``info`` (N_INFO + n, N)
  float64, :class:`Info`.

An episode's start reads ``draws`` (:class:`Draw`), ``over`` (:class:`Override`) and the limits
``lim`` (:class:`Limit`).
"""

from __future__ import annotations

import enum


class Cfg(enum.IntEnum):
    """Columns of the per-row settings ``cfg``."""

    MAX_TORQUE = 0  # torque bound of the episode's torus, N m per axis (set at each start)
    OU_SIGMA = 1  # stationary std of each disturbance component, N m (set at each start)
    OU_DECAY = 2  # exp(-control_dt / disturbance_tau), -
    NOISE = 3  # observation noise std, scaled units
    V_SCALE = 4  # observation scale of the velocity, m/s
    W_SCALE = 5  # observation scale of the angular velocity, rad/s
    RELEASE_HEIGHT = 6  # the start height of the centre and the observation scale of heights, m
    H = 7  # integrator substep, s
    NSUB = 8  # substeps per control step
    DT = 9  # control step, s
    SUCCESS_TILT = 10  # flat enough at contact, rad
    MAX_TIME = 11  # the env's time limit, s
    MAX_STEPS = 12  # the step limit (max_episode_steps), or -1 for none


N_CFG = len(Cfg)


class Rng(enum.IntEnum):
    """Columns of ``rng``: the counter-based generator of a row (kkgym.envs.noise)."""

    KEY = 0  # drawn at each start from the row's numpy generator
    COUNTER = 1  # the next unused counter


N_RNG = len(Rng)


class Obs(enum.IntEnum):
    """Columns of the observation (each a quantity over its scale; see the env docstring)."""

    VELOCITY = 0  # body-frame velocity U / V_SCALE, 3 columns
    OMEGA = 3  # body-frame angular velocity / W_SCALE, 3 columns
    VERTICAL = 6  # world z axis in body coordinates (row 3 of R), 3 columns
    X_AXIS = 9  # world x axis in body coordinates (row 1 of R), 3 columns
    HEIGHT = 12  # height of the centre / RELEASE_HEIGHT


N_OBS = Obs.HEIGHT + 1


class Diag(enum.IntEnum):
    """Columns of ``diag``: what a step (or a start) measured."""

    TILT = 0  # rad
    CLEARANCE = 1  # height of the lowest point above the bottom, m
    SPEED = 2  # |U|, m/s
    EFFORT = 3  # |a|^2 of the clipped action, -
    SUCCESS = 4  # 1 where the task's compiled success rule holds after the step, else 0


N_DIAG = len(Diag)


class Flag(enum.IntEnum):
    """Rows of ``flags``, a step's outcome per row."""

    TERMINATED = 0  # landed
    TRUNCATED = 1  # a numerical error, the time limit or the step limit
    NUMERICAL = 2  # the integrator failed
    LANDED = 3  # the episode ended touching the bottom
    DONE = 4  # terminated or truncated
    SUCCESS = 5  # the episode ended and the task's compiled success rule holds (else False)


N_FLAGS = len(Flag)


class Info(enum.IntEnum):
    """Rows of the info block: the end-of-episode infos (0 where a row did not land), then the
    per-step ones, the task's reward terms last (``TERMS + k`` for per-step term k)."""

    LANDING_TILT = 0  # deg
    LANDING_SPEED = 1  # m/s
    FALL_TIME = 2  # s
    TILT_DEG = 3
    HEIGHT = 4  # m
    CLEARANCE = 5  # m
    TIME = 6  # s
    TERMS = 7


#: The names of the per-step rows TILT_DEG .. TIME in the infos (the terms follow as reward_<name>).
STEP_INFO_KEYS = ("tilt_deg", "height", "clearance", "time")


class Draw(enum.IntEnum):
    """Columns of an episode's uniform draws (the engine draws N_DRAWS per start, in one call)."""

    PARAMS = 0  # the torus: gamma, eps, D of the randomization ranges, 3 columns
    STATE = 3  # the initial state: tilt, azimuth, spin angle, |Omega12|, its angle, Omega3; 6
    KEY = 9  # the in-step generator's key, times KEY_SCALE


N_DRAWS = Draw.KEY + 1
KEY_SCALE = 9007199254740992.0  # 2^53: the key has 53 random bits


class Override(enum.IntEnum):
    """Columns of the per-start overrides (reset options): NaN draws, a number replaces the draw."""

    TILT = 0  # rad
    AZIMUTH = 1  # rad
    SPIN_ANGLE = 2  # rad
    OMEGA = 3  # body frame, rad/s, 3 columns
    VELOCITY = 6  # body frame, m/s, 3 columns
    HEIGHT = 9  # m


N_OVERRIDE = Override.HEIGHT + 1


class Limit(enum.IntEnum):
    """Entries of ``lim``, the start limits of the EnvConfig."""

    MAX_TILT = 0  # rad
    MAX_OMEGA = 1  # rad/s, in-plane
    MAX_SPIN = 2  # rad/s, about the symmetry axis
    DISTURBANCE = 3  # OU std as a fraction of the episode's torque bound


N_LIMITS = len(Limit)
