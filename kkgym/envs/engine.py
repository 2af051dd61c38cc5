"""The batch engine behind both environments: arrays, resets, one compiled call per step.

:class:`Engine` owns a batch of N episodes: the records the compiled code reads and writes
(kkgym.envs.records), made once. The single env is an Engine of one row; the vector env an Engine of
N. An episode's draws come from the generator the caller passes (the single env's ``np_random``, or
row i's generator), in Python or, for the vector env's autoresets, in the compiled step
(kkgym.envs.draws).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kkgym.envs import batch
from kkgym.envs.config import V0_BOUND, V_SCALE, W_SCALE, EnvConfig, real_in
from kkgym.envs.draws import compiled_state
from kkgym.envs.integrators import Integrator, compile_ahead
from kkgym.envs.layout import (
    N_CFG,
    N_DIAG,
    N_DRAWS,
    N_FLAGS,
    N_LIMITS,
    N_OBS,
    N_OVERRIDE,
    N_RNG,
    Cfg,
    Draw,
    Info,
    Limit,
    Override,
)
from kkgym.envs.records import Batch, Outcome, Starts
from kkgym.envs.rewards import RewardWeights
from kkgym.envs.threads import _AutoParallel
from kkgym.physics import kernel
from kkgym.physics.params import MemoryMode, TorusParams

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

_U_PARAMS = slice(Draw.PARAMS, Draw.PARAMS + 3)


def config_vector(config: EnvConfig, max_steps: int | None) -> NDArray[np.float64]:
    """The per-row settings (kkgym.envs.layout.Cfg) that follow from the configuration. The torque
    bound and the disturbance's std depend on the episode's torus: each start sets them."""
    c = np.zeros(N_CFG)
    c[Cfg.OU_DECAY] = math.exp(-config.control_dt / config.disturbance_tau)
    c[Cfg.NOISE] = config.obs_noise
    c[Cfg.V_SCALE] = V_SCALE
    c[Cfg.W_SCALE] = W_SCALE
    c[Cfg.RELEASE_HEIGHT] = config.release_height
    c[Cfg.H] = config.h
    c[Cfg.NSUB] = config.substeps
    c[Cfg.DT] = config.control_dt
    c[Cfg.SUCCESS_TILT] = math.radians(config.success_tilt_deg)
    c[Cfg.MAX_TIME] = config.max_episode_time
    c[Cfg.MAX_STEPS] = -1 if max_steps is None else max_steps
    return c


def limits(config: EnvConfig) -> NDArray[np.float64]:
    """The start limits (kkgym.envs.layout.Limit) of the configuration."""
    lim = np.zeros(N_LIMITS)
    lim[Limit.MAX_TILT] = math.radians(config.max_tilt_deg)
    lim[Limit.MAX_OMEGA] = config.max_omega
    lim[Limit.MAX_SPIN] = config.max_spin
    lim[Limit.DISTURBANCE] = config.disturbance
    return lim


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


def torus_kind(params: TorusParams) -> str:
    """The kind of kernel integrator a torus needs (a key of kkgym.physics.kernel.INTEGRATORS)."""
    return kernel.kind_of(params.model.value, params.memory is MemoryMode.ELAPSED)


class Engine:
    """N episodes stepped together. All arrays are owned here and updated in place.

    Args:
        config: the environment's configuration (its task included).
        n: the number of rows.
        weights: the reward terms' weights (default: the task's).
        max_steps: the step limit (max_episode_steps), None for none.
    """

    def __init__(self, config: EnvConfig, n: int, weights: RewardWeights | None = None,
                 max_steps: int | None = None) -> None:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {n!r}")
        self.config = config
        self.task = task = config.spec
        self.weights = weights if weights is not None else RewardWeights.for_task(task)
        if self.weights.task is not task:
            raise ValueError(f"weights are for task {self.weights.task.name!r}, the config's task "
                             f"is {task.name!r}")
        self.n = n = int(n)
        self.n_terms = len(task.step_terms)
        self.params: list[TorusParams] = [config.nominal] * n
        # Whether any row may hold a torus other than the nominal one (else the autoresets'
        # _set_params has nothing to write: every row already holds it).
        self._custom_params = False
        self._nominal_packed = config.nominal.pack()
        self._nominal_bound = config.torque_bound_for(config.nominal)
        self._randomized = config.randomized
        self.batch = Batch(
            b=kernel.new_buffer(n),
            cfg=np.tile(config_vector(config, max_steps), (n, 1)),
            rng=np.zeros((n, N_RNG), dtype=np.uint64),
            ou=np.zeros((n, 3)),
            work=np.zeros((n, task.work)),
            obs=np.zeros((n, N_OBS), dtype=np.float32),
            terms=np.zeros((n, self.n_terms)),
            diag=np.zeros((n, N_DIAG)),
            steps=np.zeros(n, dtype=np.int64),
            weights=self.weights.step_vector(),
            ws=kernel.new_workspace((n + kernel.LANES - 1) // kernel.LANES),
        )
        self.starts = Starts(
            rows=np.zeros(n, dtype=np.int64),
            draws=np.zeros((n, N_DRAWS)),
            over=np.full((n, N_OVERRIDE), np.nan),
            packed=np.tile(self._nominal_packed, (n, 1)),
            bound=np.full(n, self._nominal_bound),
            lim=limits(config),
            states=np.zeros(n, dtype=np.uint64),
            restart=np.zeros(n, dtype=bool),
        )
        self._ended = np.empty(n + 1, dtype=np.int64)
        # The arrays by name (the same objects as in the records).
        self.buf = self.batch.b
        self.cfg = self.batch.cfg
        self.rng = self.batch.rng
        self.ou = self.batch.ou
        self.work = self.batch.work
        self.obs = self.batch.obs
        self.terms = self.batch.terms
        self.diag = self.batch.diag
        self.steps = self.batch.steps
        # The generator each row's compiled draws read (kkgym.envs.draws), kept alive here, and
        # how many rows have no state address (0: their generator is not PCG64, or not set yet).
        self._state_owner: list[np.random.Generator | None] = [None] * n
        self._stateless = n
        self._no_override = np.full((1, N_OVERRIDE), np.nan)
        #: True / False: always / never share the rows among numba's threads; None: decide by
        #: measuring (see :meth:`step_vector`).
        self.parallel: bool | None = None
        self._auto = _AutoParallel(n)
        self._bind()

    def _bind(self) -> None:
        # The integrator of the rows' tori (kkgym.envs.integrators): the nominal torus's kind until
        # a row gets a torus of another kind, then the kind serving both (for good: the general
        # integrators give the same numbers, and switching back would only save their compile).
        self.kind = torus_kind(self.config.nominal)
        self._steps: dict[str, tuple[batch.Bound, batch.Bound, Integrator, Integrator]] = {}
        self._use_kind(self.kind)
        self._start_rows = batch.Bound(batch.start_rows)
        self._outcomes = batch.Bound(batch.outcomes)
        self._finite = batch.Bound(batch.actions_finite)

    def _use_kind(self, kind: str) -> None:
        """Step with the integrators of ``kind`` (compiled at the first step that needs them)."""
        if kind not in self._steps:
            self._steps[kind] = (batch.Bound(batch.step_scalar), batch.Bound(batch.vector_step),
                                 Integrator(kind, False), Integrator(kind, True))
        self.kind = kind
        self._step_scalar, self._vector_step, self._scalar_it, self._vector_it = self._steps[kind]

    def compile_ahead(self, vector: bool) -> bool:
        """On a cold cache, start compiling the integrator of :meth:`step_vector` (``vector``) or
        of :meth:`step` in a second process (kkgym.envs.integrators.compile_ahead), which the first
        such step then loads; returns whether a process was started."""
        return compile_ahead(self._vector_it if vector else self._scalar_it)

    def _note_torus(self, params: TorusParams) -> None:
        """A row now holds ``params``: widen the integrators' kind if it is of another kind."""
        if params is not self.config.nominal:
            kind = kernel.union_kind(self.kind, torus_kind(params))
            if kind != self.kind:
                self._use_kind(kind)

    def set_step_limit(self, max_steps: int | None) -> None:
        """The step limit (max_episode_steps) the episode-end rule applies; None for none."""
        self.cfg[:, Cfg.MAX_STEPS] = -1 if max_steps is None else max_steps

    # ----- the outcome of a step ----------------------------------------------------------------
    def new_outcome(self) -> Outcome:
        """Fresh arrays for a step's outcome (returned to the caller, so never reused): flags
        (kkgym.envs.layout.Flag), rewards and the info block (kkgym.envs.layout.Info); ``ended``
        is the engine's own."""
        n = self.n
        # Rows padded past a multiple of 4 KiB: writes to rows exactly 4 KiB apart (n = 1024 floats)
        # stall on 4K aliasing, 5 times slower here.
        flags = np.empty((N_FLAGS, n + 64), dtype=bool)[:, :n]
        return Outcome(flags, np.empty(n), np.empty((Info.TERMS + self.n_terms, n + 8))[:, :n],
                       self._ended)

    def outcomes(self, restart: NDArray[np.bool_], out: Outcome) -> int:
        """Every row's outcome as it stands (rows in ``restart`` just started) into ``out``;
        returns how many ended."""
        return int(self._outcomes(self.batch, restart, out))

    # ----- reset --------------------------------------------------------------------------------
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
        st = self.starts
        v = st.draws[0]
        gen.random(out=v)  # all N_DRAWS, whatever the options, before they are checked
        params = cfgn.params_from_uniforms(v[_U_PARAMS])
        if "params" in opts:
            params = opts["params"]
            if not isinstance(params, TorusParams):
                raise ValueError(f"options['params'] must be a TorusParams, got {params!r}")
            cfgn.check_episode_params(params)
        over = self._no_override[0].copy()
        if "tilt_deg" in opts:
            over[Override.TILT] = math.radians(_option("tilt_deg", opts["tilt_deg"], 0.0, 90.0))
        if "azimuth_deg" in opts:
            over[Override.AZIMUTH] = math.radians(_option("azimuth_deg", opts["azimuth_deg"]))
        if "spin_angle_deg" in opts:
            over[Override.SPIN_ANGLE] = math.radians(
                _option("spin_angle_deg", opts["spin_angle_deg"]))
        if "omega" in opts:
            over[Override.OMEGA:Override.OMEGA + 3] = _vec3(
                "omega", opts["omega"], cfgn.omega0_bound, "max_omega/max_spin")
        if "velocity" in opts:
            over[Override.VELOCITY:Override.VELOCITY + 3] = _vec3(
                "velocity", opts["velocity"], V0_BOUND, "the observation bounds")
        if "height" in opts:
            over[Override.HEIGHT] = _option("height", opts["height"], 0.0, cfgn.release_height)
        st.rows[0] = i
        st.over[0] = over
        st.packed[0] = self._nominal_packed if params is cfgn.nominal else params.pack()
        st.bound[0] = cfgn.torque_bound_for(params)
        try:
            bad = int(self._start_rows(self.task, self.batch, st, 1))
        finally:
            st.over[0] = np.nan
            st.packed[0] = self._nominal_packed  # the nominal torus for the compiled restarts
            st.bound[0] = self._nominal_bound
        if bad >= 0:
            tilt = math.radians(cfgn.max_tilt_deg) * v[Draw.STATE] if math.isnan(over[Override.TILT]) \
                else over[Override.TILT]
            height = cfgn.release_height if math.isnan(over[Override.HEIGHT]) \
                else over[Override.HEIGHT]
            raise ValueError(
                f"the torus must start above the bottom: height {height!r} m with tilt "
                f"{math.degrees(tilt):.1f} deg puts its lowest point at or below z = 0"
            )
        self.params[i] = params
        self._custom_params |= params is not cfgn.nominal
        self._note_torus(params)

    def _draw_in_python(self, m: int, gens: list[np.random.Generator]) -> list[TorusParams] | None:
        """The draws of the restarts st.rows[:m], each from its own generator gens[i], as
        :meth:`reset_row` draws them; with domain randomization their tori too. Returns the tori
        (None: the nominal one for every row)."""
        st = self.starts
        v = st.draws
        for k, i in enumerate(st.rows[:m].tolist()):
            gens[i].random(out=v[k])
        if not self._randomized:
            return None
        cfgn = self.config
        params = [cfgn.params_from_uniforms(v[k, _U_PARAMS]) for k in range(m)]
        for k, pk in enumerate(params):
            st.packed[k] = pk.pack()
            st.bound[k] = cfgn.torque_bound_for(pk)
        return params

    def _set_params(self, m: int, params: list[TorusParams] | None) -> None:
        """Record the tori of the first m started rows (see :meth:`_draw_in_python`)."""
        if params is None:
            if not self._custom_params:  # every row holds the nominal torus already
                return
            nominal = self.config.nominal
            for i in self.starts.rows[:m].tolist():
                self.params[i] = nominal
        else:
            self._custom_params = True
            for k, i in enumerate(self.starts.rows[:m].tolist()):
                self.params[i] = params[k]
                self._note_torus(params[k])

    def use_generators(self, rows: Any, gens: list[np.random.Generator]) -> None:
        """Note the generators of the listed rows for the compiled draws of their autoresets
        (done when they are set, so that a step need not; a step still checks, by identity)."""
        if self._randomized:  # drawn in Python: the tori are made from the draws
            return
        st = self.starts
        owner = self._state_owner
        for i in rows:
            i = int(i)
            g = gens[i]
            if g is not owner[i]:
                st.states[i] = compiled_state(g)
                owner[i] = g
        self._stateless = int(np.count_nonzero(st.states == 0))

    def _compiled_draws(self, m: int, gens: list[np.random.Generator]) -> bool:
        """Whether the compiled step can draw the restarts st.rows[:m] itself (each row's generator
        is a PCG64 one, its state address noted)."""
        rows = self.starts.rows[:m].tolist()
        owner = self._state_owner
        for i in rows:
            if gens[i] is not owner[i]:
                self.use_generators(rows, gens)
                break
        if not self._stateless:  # every row has its state address
            return True
        states = self.starts.states
        return all(states[i] != 0 for i in rows)

    def _refused(self, k: int, params: list[TorusParams] | None) -> ValueError:
        """The error for restart k, whose torus would start touching the bottom."""
        st = self.starts
        tilt = math.radians(self.config.max_tilt_deg) * st.draws[k, Draw.STATE]
        torus = self.config.nominal if params is None else params[k]
        return ValueError(
            f"row {int(st.rows[k])}: the torus must start above the bottom: height "
            f"{self.config.release_height!r} m with tilt {math.degrees(tilt):.1f} deg puts the "
            f"lowest point of its torus ({torus!r}) at or below z = 0"
        )

    def reset_rows(self, rows: NDArray[np.int64], gens: list[np.random.Generator]) -> None:
        """Start new episodes, without options, in the listed rows (each from its own generator
        gens[i]): the SAME_STEP autoreset of the vector env. The same draws and numbers as
        :meth:`reset_row` row by row, in one compiled call."""
        m = len(rows)
        self.starts.rows[:m] = rows
        params = self._draw_in_python(m, gens)
        bad = int(self._start_rows(self.task, self.batch, self.starts, m))
        self._set_params(m if bad < 0 else bad, params)
        if bad >= 0:
            raise self._refused(bad, params)

    # ----- step ---------------------------------------------------------------------------------
    def step_vector(self, actions: NDArray[np.float32], rows: NDArray[np.int64],
                    gens: list[np.random.Generator], out: Outcome) -> int:
        """The vector env's step in one compiled call (:func:`kkgym.envs.batch.vector_step`).

        Args:
            actions: (N, 3) float32 as check_actions gives them.
            rows: the rows that start new episodes, drawn from their generators ``gens[i]``, instead
                of being stepped (NEXT_STEP's autoreset).
            gens: every row's generator.
            out: the outcome of every row (see :meth:`new_outcome`), and the rows that ended with
                their numerical-error count in out.ended, as vector_step writes them.

        Returns how many rows ended. Raises ValueError, changing nothing, if an action is not
        finite.
        """
        m = rows.size
        params = None
        draw = False
        if m:
            self.starts.rows[:m] = rows
            # Drawn in the compiled step (after its finiteness check), ~1.5 us a row less; with
            # domain randomization the tori are made from the draws in Python.
            draw = not self._randomized and self._compiled_draws(m, gens)
            if not draw:
                if not self._finite(actions):  # before the draws, which change the generators
                    raise_nonfinite(actions)
                params = self._draw_in_python(m, gens)
        auto = self._auto
        par = auto.choose() if self.parallel is None else self.parallel
        timed = self.parallel is None and auto.probing  # only probe steps are timed
        t0 = time.perf_counter() if timed else 0.0
        count = int(self._vector_step(self.task, self._vector_it, self.batch, self.starts, out,
                                      actions, m, draw, par))
        if timed:
            auto.record(par, time.perf_counter() - t0)
        if count == -1:
            raise_nonfinite(actions)
        if m:
            self._set_params(-2 - count if count < -1 else m, params)
        if count < -1:
            raise self._refused(-2 - count, params)
        return count

    def step(self, actions: NDArray[np.float32], out: Outcome) -> None:
        """Advance every FLYING row by one control step with the given (N, 3) float32 actions, in
        one thread, on the kernel's scalar path (the single env's step; the vector env's is
        :meth:`step_vector`), and write every row's outcome into ``out`` (its flags bool, or
        float64 0/1: the single env reads the whole outcome as one float vector).

        Raises ValueError, changing nothing, if an action is NaN or infinite; finite values are
        clipped to [-1, 1] in the compiled step.
        """
        if not self._step_scalar(self.task, self._scalar_it, self.batch, self.starts, out, actions):
            raise_nonfinite(actions)

    # ----- accessors ----------------------------------------------------------------------------
    @property
    def status(self) -> NDArray[np.float64]:
        return self.buf[:, kernel.B_STATUS]

    @property
    def time(self) -> NDArray[np.float64]:
        return self.buf[:, kernel.B_T]

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        # Addresses are not valid in another process or copy; entry points do not pickle.
        state["_state_owner"] = [None] * self.n
        state["_stateless"] = self.n
        state["starts"] = self.starts._replace(states=np.zeros_like(self.starts.states))
        # The step's scratch holds nothing between steps: only its block count travels.
        state["batch"] = self.batch._replace(ws=self.batch.ws[:, :0])
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        # A copy gets new scratch, on a cache line (pickle does not keep an array's alignment).
        self.batch = self.batch._replace(ws=kernel.new_workspace(self.batch.ws.shape[0]))


def raise_nonfinite(actions: Any) -> None:
    raise ValueError(f"action must be finite (NaN and inf are rejected), got {actions!r}")


def check_actions(actions: Any, shape: tuple[int, ...]) -> NDArray[np.float32]:
    """Actions as a C-contiguous, aligned, writeable float32 array of the given shape (NaN/inf are
    caught in the step): exactly the array type the compiled step was compiled for.

    A float32 array of that kind passes through untouched (the hot path). Anything else is
    converted; finite values too large for float32 are clipped to [-1, 1] first, since the step clips
    to that range anyway and float32 would turn them into inf.
    """
    if type(actions) is np.ndarray and actions.dtype == np.float32 and actions.shape == shape:
        f = actions.flags
        if f.c_contiguous and f.aligned and f.writeable:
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
