"""The batch engine behind both environments: arrays, resets, one compiled call per step.

:class:`Engine` owns a batch of N episodes: the physics buffer, the per-row configuration, the
counter-based generator keys, the observation, reward-term and diagnostic arrays. The single env is an
Engine of one row; the vector env an Engine of N. Initial conditions are drawn in Python, per row,
from the generator the caller passes (the single env's ``np_random``, or row i's generator).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kkgym.envs import core as C
from kkgym.envs.config import V0_BOUND, V_SCALE, W_SCALE, EnvConfig, Task, real_in
from kkgym.envs.rewards import RewardWeights
from kkgym.physics import kernel as K
from kkgym.physics.params import TorusParams
from kkgym.physics.state import N_STATE

TASK_IDS = {
    Task.LAND_FLAT: C.TASK_LAND_FLAT,
    Task.ZIGZAG: C.TASK_ZIGZAG,
    Task.HELICAL: C.TASK_HELICAL,
    Task.CHAOTIC: C.TASK_CHAOTIC,
}

#: Keys ``reset(options=...)`` accepts, with their units.
RESET_OPTIONS = {
    "tilt_deg": "initial tilt of the symmetry axis from the vertical, degrees in [0, 90]",
    "azimuth_deg": "direction the axis leans toward, degrees from world +x",
    "spin_angle_deg": "rotation about the symmetry axis, degrees",
    "omega": "body-frame angular velocity (3,), rad/s",
    "velocity": "body-frame velocity (3,), m/s",
    "height": "height of the centre above the bottom, m",
    "params": "a TorusParams for this episode (replaces the randomized draw)",
}


def config_vector(config: EnvConfig, weights: RewardWeights) -> NDArray[np.float64]:
    """The per-row float64 configuration read by :mod:`kkgym.envs.core`."""
    c = np.zeros(C.N_CFG)
    c[C.C_MAX_TORQUE] = config.torque_bound
    c[C.C_OU_DECAY] = math.exp(-config.control_dt / config.disturbance_tau)
    c[C.C_OU_SIGMA] = config.disturbance * config.torque_bound
    c[C.C_NOISE] = config.obs_noise
    c[C.C_V_SCALE] = V_SCALE
    c[C.C_W_SCALE] = W_SCALE
    c[C.C_Z_SCALE] = config.release_height
    c[C.C_H] = config.h
    c[C.C_NSUB] = config.substeps
    c[C.C_DT] = config.control_dt
    c[C.C_TASK] = TASK_IDS[config.task]  # type: ignore[index]
    c[C.C_W_TILT] = weights.tilt
    c[C.C_W_RATE] = weights.rate
    c[C.C_W_EFFORT] = weights.effort
    c[C.C_BONUS] = weights.landing_bonus
    c[C.C_SUCCESS_TILT] = math.radians(config.success_tilt_deg)
    c[C.C_W_LATERAL] = weights.lateral
    return c


def _option(name: str, value: Any, lo: float = -math.inf, hi: float = math.inf) -> float:
    return real_in(f"options[{name!r}]", value, lo, hi)


def _vec3(name: str, value: Any, bound: float, why: str) -> tuple[float, float, float]:
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        v = np.full(1, np.nan)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"options[{name!r}] must be 3 finite numbers, got {value!r}")
    n = float(np.linalg.norm(v))
    if n > bound * (1.0 + 1e-12):
        raise ValueError(
            f"options[{name!r}] must have norm <= {bound!r} (set by {why}), got {value!r} (norm {n!r})"
        )
    return (float(v[0]), float(v[1]), float(v[2]))


def tilt_quat(tilt: float, azimuth: float, spin_angle: float) -> tuple[float, float, float, float]:
    """:func:`kkgym.physics.state.quat_from_tilt` in plain floats (resets are a hot path in the
    vector env): q = q_z(azimuth) (x) q_y(tilt) (x) q_z(spin_angle)."""
    ca, sa = math.cos(0.5 * azimuth), math.sin(0.5 * azimuth)
    ct, st = math.cos(0.5 * tilt), math.sin(0.5 * tilt)
    cs, ss = math.cos(0.5 * spin_angle), math.sin(0.5 * spin_angle)
    w, x, y, z = ca * ct, -sa * st, ca * st, sa * ct
    return (w * cs - z * ss, x * cs + y * ss, y * cs - x * ss, w * ss + z * cs)


class Engine:
    """N episodes stepped together. All arrays are owned here and updated in place."""

    def __init__(self, config: EnvConfig, n: int, weights: RewardWeights | None = None) -> None:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {n!r}")
        self.config = config
        self.weights = weights if weights is not None else RewardWeights.for_task(config.task)  # type: ignore[arg-type]
        self.n = int(n)
        self.buf = K.new_buffer(self.n)
        self.cfg = np.tile(config_vector(config, self.weights), (self.n, 1))
        self.rng = np.zeros((self.n, 2), dtype=np.uint64)
        self.work = np.zeros((self.n, C.N_WORK))
        self.obs = np.zeros((self.n, C.OBS_DIM), dtype=np.float32)
        self.terms = np.zeros((self.n, C.N_TERMS))
        self.diag = np.zeros((self.n, C.N_DIAG))
        self.steps = np.zeros(self.n, dtype=np.int64)
        self.params: list[TorusParams] = [config.nominal] * self.n
        self._nominal_packed = config.nominal.pack()
        self.parallel = self.n >= 64
        self._fast: Any = None

    def __getstate__(self) -> dict[str, Any]:
        s = self.__dict__.copy()
        s["_fast"] = None  # a compiled entry point does not pickle; it is looked up again on use
        return s

    # ----- reset --------------------------------------------------------------------------------
    def reset_row(self, i: int, gen: np.random.Generator,
                  options: Mapping[str, Any] | None = None) -> None:
        """Draw row i's torus and initial state from ``gen`` (overridden by ``options``), start it."""
        cfgn = self.config
        if options is not None and not isinstance(options, Mapping):
            raise ValueError(f"options must be a mapping (dict) or None, got {options!r}")
        opts = dict(options or {})
        unknown = set(opts) - set(RESET_OPTIONS)
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {sorted(unknown)}; valid options: {sorted(RESET_OPTIONS)}"
            )
        # The draws happen in a fixed order whatever the options, so an option changes only itself.
        params = cfgn.sample_params(gen)
        u = gen.random(6).tolist()
        key = int(gen.integers(0, 2**63 - 1, dtype=np.int64))
        if "params" in opts:
            params = opts["params"]
            if not isinstance(params, TorusParams):
                raise ValueError(f"options['params'] must be a TorusParams, got {params!r}")
            cfgn.check_episode_params(params)
        tilt = math.radians(cfgn.max_tilt_deg) * u[0]
        azimuth = 2.0 * math.pi * u[1]
        spin_angle = 2.0 * math.pi * u[2]
        r = cfgn.max_omega * math.sqrt(u[3])
        phi = 2.0 * math.pi * u[4]
        omega: Any = (r * math.cos(phi), r * math.sin(phi), cfgn.max_spin * (2.0 * u[5] - 1.0))
        velocity: Any = (0.0, 0.0, 0.0)
        height = cfgn.release_height
        if "tilt_deg" in opts:
            tilt = math.radians(_option("tilt_deg", opts["tilt_deg"], 0.0, 90.0))
        if "azimuth_deg" in opts:
            azimuth = math.radians(_option("azimuth_deg", opts["azimuth_deg"]))
        if "spin_angle_deg" in opts:
            spin_angle = math.radians(_option("spin_angle_deg", opts["spin_angle_deg"]))
        if "omega" in opts:
            omega = _vec3("omega", opts["omega"], cfgn.omega0_bound, "max_omega/max_spin")
        if "velocity" in opts:
            velocity = _vec3("velocity", opts["velocity"], V0_BOUND, "the observation bounds")
        if "height" in opts:
            height = _option("height", opts["height"], 0.0, cfgn.release_height)
        packed = self._nominal_packed if params is cfgn.nominal else params.pack()
        q = tilt_quat(tilt, azimuth, spin_angle)
        state = (*velocity, *omega, *q, 0.0, 0.0, height)
        # Validate before writing anything, so a refused reset leaves the row as it was; with the
        # kernel's own contact test, so a start it accepts is one the first step does not "land".
        clearance = K.clearance(np.array(state), packed)
        if not clearance > 0.0:
            raise ValueError(
                f"the torus must start above the bottom: height {height!r} m with tilt "
                f"{math.degrees(tilt):.1f} deg puts its lowest point at or below z = 0"
            )
        b = self.buf
        b[i, K.B_Y:K.B_Y + N_STATE] = state
        b[i, K.B_P:] = packed
        bound = cfgn.torque_bound_for(params)
        self.cfg[i, C.C_MAX_TORQUE] = bound
        self.cfg[i, C.C_OU_SIGMA] = cfgn.disturbance * bound
        self.params[i] = params
        self.rng[i, 0] = key
        self.rng[i, 1] = 0
        self.steps[i] = 0
        self.terms[i] = 0.0
        C.reset_row(self.buf, i, self.cfg, self.rng, self.work, self.obs)
        self.diag[i] = (tilt, clearance, math.sqrt(sum(x * x for x in velocity)), 0.0, 0.0)

    # ----- step ---------------------------------------------------------------------------------
    def step(self, actions: NDArray[np.float32]) -> None:
        """Advance every FLYING row by one control step with the given (N, 3) float32 actions.

        Raises ValueError, changing nothing, if an action is NaN or infinite; finite values are
        clipped to [-1, 1] in the compiled step.
        """
        if self.parallel:
            if not C.actions_finite(actions):
                raise_nonfinite(actions)
            C.step_batch_parallel(self.buf, actions, self.cfg, self.rng, self.work, self.obs,
                                  self.terms, self.diag)
        else:
            f = self._fast
            if f is None:
                f = self._fast = C.fast_step_batch()
            if not f(self.buf, actions, self.cfg, self.rng, self.work, self.obs, self.terms,
                     self.diag):
                raise_nonfinite(actions)
        self.steps += 1

    @property
    def status(self) -> NDArray[np.float64]:
        return self.buf[:, K.B_STATUS]

    @property
    def time(self) -> NDArray[np.float64]:
        return self.buf[:, K.B_T]


def raise_nonfinite(actions: Any) -> None:
    raise ValueError(f"action must be finite (NaN and inf are rejected), got {actions!r}")


def check_actions(actions: Any, shape: tuple[int, ...]) -> NDArray[np.float32]:
    """Actions as a C-contiguous float32 array of the given shape (NaN/inf are caught in the step).

    A float32 array of the right shape passes through untouched (the hot path). Anything else is
    converted; finite values too large for float32 are clipped to [-1, 1] first, since the step clips
    to that range anyway and float32 would turn them into inf.
    """
    if (type(actions) is np.ndarray and actions.dtype == np.float32 and actions.shape == shape
            and actions.flags.c_contiguous):
        return actions
    arr = np.asarray(actions)
    if arr.dtype.kind not in "biuf":  # strings, complex numbers and objects are not torques
        raise ValueError(f"action must be a real numeric array of shape {shape}, got {actions!r}")
    raw = arr.astype(np.float64, copy=False)
    if raw.shape != shape:
        raise ValueError(f"action must have shape {shape}, got {raw.shape}")
    if not np.isfinite(raw).all():
        raise_nonfinite(actions)
    return np.ascontiguousarray(np.clip(raw, -1.0, 1.0), dtype=np.float32)
