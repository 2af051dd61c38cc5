"""The batch engine behind both environments: arrays, resets, one compiled call per step.

:class:`Engine` owns a batch of N episodes: the physics buffer, the per-row configuration, the
counter-based generator keys, the observation, reward-term and diagnostic arrays. The single env is an
Engine of one row; the vector env an Engine of N. Initial conditions are drawn in Python, per row,
from the generator the caller passes (the single env's ``np_random``, or row i's generator).
"""

from __future__ import annotations

import ctypes
import math
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kkgym.envs import core as C
from kkgym.envs.config import V0_BOUND, V_SCALE, W_SCALE, EnvConfig, Task, real_in
from kkgym.envs.rewards import RewardWeights
from kkgym.physics import kernel as K
from kkgym.physics.params import TorusParams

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


_capsule_pointer = ctypes.pythonapi.PyCapsule_GetPointer
_capsule_pointer.restype = ctypes.c_void_p
_capsule_pointer.argtypes = [ctypes.py_object, ctypes.c_char_p]

#: An episode's draws: ten uniforms, three for the torus, six for the initial state, and one
#: scaled to the 53-bit key of the in-step generator (the layout kkgym.envs.core reads).
_DRAWS = C.N_DRAWS
_U_PARAMS = slice(C.U_PARAMS, C.U_PARAMS + 3)
_U_STATE = slice(C.U_STATE, C.U_STATE + 6)
_U_KEY = C.U_KEY
_KEY_SCALE = C.KEY_SCALE


class _AutoParallel:
    """Chooses between the serial and the threaded batch step by timing both.

    Threads pay only on idle cores: when other processes keep the cores busy, a threaded step
    waits for the slowest thread's time slice (measured on this project's 2-core machine: 7 ms
    instead of 0.4 ms at 1024 envs). Both paths give the same numbers, so choosing by measurement
    changes speed only, never results. Below MIN_ROWS rows the serial step is used; otherwise each
    path is timed over PROBE steps, the faster is used, and both are timed again after 64, 256 and
    1024 steps, then every REPROBE steps: the load on a machine changes, and on a virtual machine
    an idle core can take milliseconds to wake for many steps (seen here: the threaded step at 8 ms
    for its first 30 steps, then 0.4 ms), so a first timing alone can pick the wrong path.
    """

    MIN_ROWS = 64
    PROBE = 8
    FIRST_REPROBE = 64
    REPROBE = 2000

    def __init__(self, n: int) -> None:
        self.enabled = n >= self.MIN_ROWS and (numba_threads() > 1)
        self.best: dict[bool, float] = {}
        self.samples: dict[bool, list[float]] = {False: [], True: []}
        self.current = False
        self.count = 0
        self.next_probe = self.FIRST_REPROBE  # the step count of the next re-timing

    def choose(self) -> bool:
        if not self.enabled:
            return False
        self.count += 1
        for mode in (True, False):  # probe each path until it has PROBE samples
            if len(self.samples[mode]) < self.PROBE:
                return mode
        if self.count >= self.next_probe:  # time both again
            self.next_probe = self.count + min(3 * self.count, self.REPROBE)
            self.samples = {False: [], True: []}
            self.best = {}
            return True
        return self.current

    @property
    def probing(self) -> bool:
        """Whether a path still lacks its PROBE timings (the steps to time)."""
        return self.enabled and len(self.best) < 2

    def record(self, mode: bool, seconds: float) -> None:
        s = self.samples[mode]
        if len(s) < self.PROBE:
            s.append(seconds)
            if len(s) == self.PROBE:
                self.best[mode] = sorted(s)[self.PROBE // 2]  # the median: robust to a hiccup
                if len(self.best) == 2:
                    self.current = self.best[True] < self.best[False]


def numba_threads() -> int:
    import numba

    return int(numba.get_num_threads())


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
        self._nominal_bound = config.torque_bound_for(config.nominal)
        self._lim = self._limits()
        self._randomized = config.randomized
        # Scratch and constant inputs of the autoreset's compiled start (one row per env).
        self._draws = np.empty((self.n, _DRAWS))
        self._is_flat = config.task is Task.LAND_FLAT
        # The compiled draws of the autoreset: per row, the addresses of its generator's
        # next_double and state, and the generator they belong to (see _point_at).
        self._gen_ptrs = np.zeros((self.n, 2), dtype=np.int64)
        self._ptr_owner: list[np.random.Generator | None] = [None] * self.n
        self._no_ptrs = np.zeros((0, 2), dtype=np.int64)
        self._packed = np.empty((self.n, self._nominal_packed.shape[0]))
        self._bounds = np.empty(self.n)
        self._no_override = np.full((self.n, C.N_OVERRIDE), np.nan)
        self._nominal_rows = np.tile(self._nominal_packed, (self.n, 1))
        self._nominal_bounds = np.full(self.n, self._nominal_bound)
        #: True / False: always / never share the rows among numba's threads; None: decide by
        #: measuring (see :meth:`step`).
        self.parallel: bool | None = None
        self._auto = _AutoParallel(self.n)
        self._step_serial = C.FastCall("step_batch")
        self._start_one = C.FastCall("start_rows")
        self._start_many = C.FastCall("start_from_draws")
        self._vector_step = C.FastCall("vector_step")
        self._finite = C.FastCall("actions_finite")

    # ----- reset --------------------------------------------------------------------------------
    def _limits(self) -> NDArray[np.float64]:
        c = self.config
        lim = np.zeros(C.N_LIMITS)
        lim[C.L_MAX_TILT] = math.radians(c.max_tilt_deg)
        lim[C.L_MAX_OMEGA] = c.max_omega
        lim[C.L_MAX_SPIN] = c.max_spin
        lim[C.L_HEIGHT] = c.release_height
        lim[C.L_DISTURBANCE] = c.disturbance
        return lim

    def _draw(self, gen: np.random.Generator) -> tuple[TorusParams, NDArray[np.float64], int]:
        """One episode's draws, ten uniforms in one call whatever the options (so an option changes
        only itself): three for the torus, six for the initial state, one for the 53-bit key of the
        in-step generator."""
        v = gen.random(_DRAWS)
        return (self.config.params_from_uniforms(v[_U_PARAMS]), v[_U_STATE],
                int(v[_U_KEY] * _KEY_SCALE))

    def reset_row(self, i: int, gen: np.random.Generator,
                  options: Mapping[str, Any] | None = None) -> None:
        """Draw row i's torus and initial state from ``gen`` (overridden by ``options``), start it.
        A refused start (bad option, or a torus that would start touching the bottom) raises
        ValueError and leaves the row as it was."""
        cfgn = self.config
        if options is not None and not isinstance(options, Mapping):
            raise ValueError(f"options must be a mapping (dict) or None, got {options!r}")
        opts = dict(options or {})
        unknown = set(opts) - set(RESET_OPTIONS)
        if unknown:
            raise ValueError(
                f"unknown reset option(s) {sorted(unknown)}; valid options: {sorted(RESET_OPTIONS)}"
            )
        params, u, key = self._draw(gen)
        if "params" in opts:
            params = opts["params"]
            if not isinstance(params, TorusParams):
                raise ValueError(f"options['params'] must be a TorusParams, got {params!r}")
            cfgn.check_episode_params(params)
        over = np.full((1, C.N_OVERRIDE), np.nan)
        if "tilt_deg" in opts:
            over[0, C.O_TILT] = math.radians(_option("tilt_deg", opts["tilt_deg"], 0.0, 90.0))
        if "azimuth_deg" in opts:
            over[0, C.O_AZIMUTH] = math.radians(_option("azimuth_deg", opts["azimuth_deg"]))
        if "spin_angle_deg" in opts:
            over[0, C.O_SPIN_ANGLE] = math.radians(_option("spin_angle_deg", opts["spin_angle_deg"]))
        if "omega" in opts:
            over[0, C.O_OMEGA:C.O_OMEGA + 3] = _vec3("omega", opts["omega"], cfgn.omega0_bound,
                                                     "max_omega/max_spin")
        if "velocity" in opts:
            over[0, C.O_VELOCITY:C.O_VELOCITY + 3] = _vec3(
                "velocity", opts["velocity"], V0_BOUND, "the observation bounds")
        if "height" in opts:
            over[0, C.O_HEIGHT] = _option("height", opts["height"], 0.0, cfgn.release_height)
        packed = self._nominal_packed if params is cfgn.nominal else params.pack()
        bad = int(self._start_one(  # type: ignore[call-overload]
            np.array([i], dtype=np.int64), u.reshape(1, 6), np.array([key], dtype=np.uint64), over,
            packed[None, :], np.array([cfgn.torque_bound_for(params)]), self._lim, self.buf,
            self.cfg, self.rng, self.work, self.obs, self.terms, self.diag, self.steps))
        if bad >= 0:
            tilt = math.radians(cfgn.max_tilt_deg) * u[0] if math.isnan(over[0, C.O_TILT]) \
                else over[0, C.O_TILT]
            height = cfgn.release_height if math.isnan(over[0, C.O_HEIGHT]) else over[0, C.O_HEIGHT]
            raise ValueError(
                f"the torus must start above the bottom: height {height!r} m with tilt "
                f"{math.degrees(tilt):.1f} deg puts its lowest point at or below z = 0"
            )
        self.params[i] = params

    def _restart_inputs(self, rows: NDArray[np.int64], gens: list[np.random.Generator]) -> tuple[
        NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], list[TorusParams] | None
    ]:
        """Draws for new episodes, without options, in the listed rows, each from its own generator
        gens[i] exactly as :meth:`reset_row` draws them: the (m, N_DRAWS) uniforms, the packed tori,
        the torque bounds, and the tori (None: the nominal one for every row)."""
        m = len(rows)
        v = self._draws[:m]
        for k, i in enumerate(rows.tolist()):
            gens[i].random(out=v[k])  # as _draw, without an allocation
        if not self._randomized:
            return v, self._nominal_rows[:m], self._nominal_bounds[:m], None
        cfgn = self.config
        params = [cfgn.params_from_uniforms(v[k, _U_PARAMS]) for k in range(m)]
        packed = self._packed[:m]
        bound = self._bounds[:m]
        for k, pk in enumerate(params):
            packed[k] = pk.pack()
            bound[k] = cfgn.torque_bound_for(pk)
        return v, packed, bound, params

    def _set_params(self, rows: NDArray[np.int64], params: list[TorusParams] | None,
                    count: int) -> None:
        """Record the tori of the first ``count`` started rows (see :meth:`_restart_inputs`)."""
        if params is None:
            nominal = self.config.nominal
            for i in rows[:count].tolist():
                self.params[i] = nominal
        else:
            for k in range(count):
                self.params[int(rows[k])] = params[k]

    def _point_at(self, i: int, gen: np.random.Generator) -> None:
        """Row i's generator for the compiled draws: the addresses of its BitGenerator's
        next_double and state, read from its bitgen_t (numpy/random/bitgen.h: state, next_uint64,
        next_uint32, next_double, next_raw), the struct its ``capsule`` holds (~2 us; the ctypes
        interface takes ~13 us the first time). The generator itself is kept (in ``_ptr_owner``) so
        that the addresses stay valid, and compared by identity so that a replaced generator is
        pointed at anew; a pickled or copied Engine drops them (see __getstate__)."""
        bitgen = _capsule_pointer(gen.bit_generator.capsule, b"BitGenerator")
        fields = (ctypes.c_void_p * 5).from_address(bitgen)
        next_double, state = fields[3], fields[0]
        if not (bitgen and next_double and state):
            raise RuntimeError(f"row {i}: the generator's BitGenerator has no next_double/state")
        self._gen_ptrs[i, 0] = next_double
        self._gen_ptrs[i, 1] = state
        self._ptr_owner[i] = gen

    def point_at(self, rows: Any, gens: list[np.random.Generator]) -> None:
        """Point the compiled draws at the generators of the listed rows (done when they are set,
        so that a step does not; a step still checks, by identity, and points where needed)."""
        if not self._randomized:
            for i in rows:
                self._point_at(int(i), gens[int(i)])

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_ptr_owner"] = [None] * self.n  # addresses are not valid in another process or copy
        state["_gen_ptrs"] = np.zeros_like(self._gen_ptrs)
        return state

    def _refused(self, rows: NDArray[np.int64], k: int, draws: NDArray[np.float64],
                 params: list[TorusParams] | None) -> ValueError:
        """The error for restart k, whose torus would start touching the bottom."""
        tilt = math.radians(self.config.max_tilt_deg) * draws[k, C.U_STATE]
        torus = self.config.nominal if params is None else params[k]
        return ValueError(
            f"row {int(rows[k])}: the torus must start above the bottom: height "
            f"{self.config.release_height!r} m with tilt {math.degrees(tilt):.1f} deg puts the "
            f"lowest point of its torus ({torus!r}) at or below z = 0"
        )

    def reset_rows(self, rows: NDArray[np.int64], gens: list[np.random.Generator]) -> None:
        """Start new episodes, without options, in the listed rows (each from its own generator
        gens[i]): the SAME_STEP autoreset of the vector env. The same draws and numbers as
        :meth:`reset_row` row by row, in one compiled call."""
        rows = np.ascontiguousarray(rows, dtype=np.int64)
        v, packed, bound, params = self._restart_inputs(rows, gens)
        bad = int(self._start_many(  # type: ignore[call-overload]
            rows, v, self._no_override, packed, bound, self._lim, self.buf, self.cfg, self.rng,
            self.work, self.obs, self.terms, self.diag, self.steps))
        self._set_params(rows, params, len(rows) if bad < 0 else bad)
        if bad >= 0:
            raise self._refused(rows, bad, v, params)

    def step_vector(self, actions: NDArray[np.float32], rows: NDArray[np.int64],
                    gens: list[np.random.Generator], restart: NDArray[np.bool_],
                    max_steps: int, flags: NDArray[np.bool_], rewards: NDArray[np.float64],
                    info: NDArray[np.float64], ended_rows: NDArray[np.int64]) -> int:
        """The vector env's step in one compiled call (:func:`kkgym.envs.core.vector_step`): rows
        (flagged in ``restart``) start new episodes drawn from their generators instead of being
        stepped, every other FLYING row is stepped, and the outcome of every row goes into flags
        (terminated, truncated, numerical, landed, success, done), rewards and the info block.
        Returns how many rows ended (their indices and numerical-error count in ended_rows, as
        :func:`kkgym.envs.core.vector_step` writes them). Raises ValueError, changing nothing, if
        an action is not finite."""
        m = rows.size
        if self._randomized:  # the tori are made from the draws in Python
            if m and not self._finite(actions):  # before the draws, which change the generators
                raise_nonfinite(actions)
            v, packed, bound, params = self._restart_inputs(rows, gens)
            ptrs = self._no_ptrs
        else:  # drawn in the compiled step (after its finiteness check), ~1.5 us a row less
            owner = self._ptr_owner
            for i in rows.tolist():
                if gens[i] is not owner[i]:
                    self._point_at(i, gens[i])
            v, packed, bound, params = self._draws[:m], self._nominal_rows[:m], \
                self._nominal_bounds[:m], None
            ptrs = self._gen_ptrs
        auto = self._auto
        par = auto.choose() if self.parallel is None else self.parallel
        timed = self.parallel is None and auto.probing  # only probe steps are timed
        t0 = time.perf_counter() if timed else 0.0
        c = self.config
        ended = int(self._vector_step(  # type: ignore[call-overload]
            par, self.buf, actions, self.cfg, self.rng, self.work, self.obs, self.terms, self.diag,
            self.steps, rows, v, self._no_override, packed, bound, self._lim, restart,
            c.max_episode_time, max_steps, c.success_tilt_deg, self._is_flat, flags, rewards, info,
            ended_rows, ptrs))
        if timed:
            auto.record(par, time.perf_counter() - t0)
        if ended == -1:
            raise_nonfinite(actions)
        if m:
            self._set_params(rows, params, -2 - ended if ended < -1 else m)
        if ended < -1:
            raise self._refused(rows, -2 - ended, v, params)
        return ended

    # ----- step ---------------------------------------------------------------------------------
    def step(self, actions: NDArray[np.float32]) -> None:
        """Advance every FLYING row by one control step with the given (N, 3) float32 actions, in
        one thread: the single env's step (the vector env's is :meth:`step_vector`).

        Raises ValueError, changing nothing, if an action is NaN or infinite; finite values are
        clipped to [-1, 1] in the compiled step.
        """
        if not self._step_serial(
                self.buf, actions, self.cfg, self.rng, self.work, self.obs, self.terms, self.diag):
            raise_nonfinite(actions)
        self.steps += 1  # rows not FLYING too; a row is restarted (steps = 0) before it is read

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
