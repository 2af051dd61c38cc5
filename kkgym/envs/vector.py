"""FallingTorusVectorEnv: N falling tori stepped by one compiled call (gymnasium.vector.VectorEnv)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from kkgym.envs.config import EnvConfig
from kkgym.envs.engine import Engine
from kkgym.envs.layout import N_OBS, STEP_INFO_KEYS, Flag, Info
from kkgym.envs.tasks import EpisodeEnd
from kkgym.physics.state import N_STATE

# The rows of the outcome read at every step, as plain ints: NumPy indexes with an IntEnum member
# by a slower path than with an int (0.27 against 0.11 us each, and more after the compiled step
# has evicted the interpreter's data from the caches).
_TERMINATED, _TRUNCATED, _NUMERICAL, _LANDED, _DONE, _SUCCESS = (int(f) for f in (
    Flag.TERMINATED, Flag.TRUNCATED, Flag.NUMERICAL, Flag.LANDED, Flag.DONE, Flag.SUCCESS))
_LANDING_TILT, _LANDING_SPEED, _FALL_TIME, _TILT_DEG, _TIME = (int(f) for f in (
    Info.LANDING_TILT, Info.LANDING_SPEED, Info.FALL_TIME, Info.TILT_DEG, Info.TIME))


def _exact(f: Any) -> bool:
    """Whether an array with these flags is the layout the compiled step takes as it is."""
    return bool(f.c_contiguous and f.aligned and f.writeable)


class FallingTorusVectorEnv(VectorEnv[NDArray[np.float32], NDArray[np.float32], NDArray[Any]]):
    """A batch of ``num_envs`` :class:`~kkgym.envs.FallingTorusEnv` episodes, stepped together.

    Takes every argument of the single env, plus ``num_envs``, ``max_episode_steps`` (truncation,
    passed by ``gym.make_vec`` from the registration), ``autoreset_mode`` (NEXT_STEP, the
    Gymnasium default, or SAME_STEP; declared in ``metadata["autoreset_mode"]``) and ``parallel``
    (share the rows among numba's threads: True, False, or None, the default: from 64 envs on, time
    both the serial and the threaded step and use the faster, re-checking after 64, 256 and 1024
    steps and then every 2000, since threads pay only on idle cores; both give the same numbers).

    Row i seeded with ``seed + i`` produces exactly the numbers of a single env reset with
    ``seed + i`` and given the same actions (the step is one compiled function over rows; a single env
    is a batch of one). ``infos`` follows Gymnasium's vector convention: an array per key with a
    boolean ``_key`` mask; the end-of-episode keys (``success``, ``tilt_at_landing_deg``,
    ``landing_speed``, ``fall_time``, ``numerical_error``, ``regime``) are set only where an episode
    ended. With SAME_STEP, the last observation of an ended episode is in ``infos["final_obs"]``.
    The masks of the per-step keys (all True) and the land-flat task's zero ``reward_regime`` are
    read-only arrays shared from step to step; everything else is the step's own.
    """

    # Gymnasium declares metadata as a plain class dict; instances copy it before changing it.
    metadata: dict[str, Any] = {  # noqa: RUF012
        "render_modes": [],
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        max_episode_steps: int | None = 800,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        parallel: bool | None = None,
        **env_kwargs: Any,
    ) -> None:
        if "render_mode" in env_kwargs and env_kwargs["render_mode"] is not None:
            raise ValueError(
                f"render_mode must be None for the vector env (render a single env instead), "
                f"got {env_kwargs['render_mode']!r}"
            )
        env_kwargs.pop("render_mode", None)
        self.config = EnvConfig(**env_kwargs)
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool)
            or not isinstance(max_episode_steps, (int, np.integer))
            or max_episode_steps < 1
        ):
            raise ValueError(f"max_episode_steps must be None or an integer >= 1, got {max_episode_steps!r}")
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(
                f"autoreset_mode must be NEXT_STEP or SAME_STEP, got {autoreset_mode!r}"
            ) from None
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode must be NEXT_STEP or SAME_STEP, got {autoreset_mode!r}")
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode,
                         "render_fps": 1.0 / self.config.control_dt}
        self.max_episode_steps = max_episode_steps
        self._engine = Engine(self.config, num_envs, max_steps=max_episode_steps)
        self._engine.compile_ahead(vector=True)  # on a cold cache (as FallingTorusEnv's)
        self._task = self.config.spec
        self.num_envs = self._engine.n
        if parallel is not None:
            if not isinstance(parallel, (bool, np.bool_)):
                raise ValueError(f"parallel must be None, True or False, got {parallel!r}")
            self._engine.parallel = bool(parallel)
        self.parallel = parallel
        self.render_mode = None
        high = self.config.observation_bounds()
        self.single_observation_space = spaces.Box(self.config.observation_low(), high, (N_OBS,),
                                                   dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._gens: list[np.random.Generator] = [np.random.default_rng() for _ in range(self.num_envs)]
        self._engine.use_generators(range(self.num_envs), self._gens)
        self._done = np.zeros(self.num_envs, dtype=bool)
        self._no_rows = np.zeros(self.num_envs, dtype=bool)  # never written: copied when stored
        self._all_rows = np.ones(self.num_envs, dtype=bool)  # never written
        self._none = np.zeros(0, dtype=np.int64)
        task = self._task
        self._step_keys = STEP_INFO_KEYS + tuple("reward_" + t.name for t in task.step_terms)
        # The info block's rows TILT_DEG.. are the per-step keys, one each (zipped at every step).
        if len(self._step_keys) != Info.TERMS + self._engine.n_terms - Info.TILT_DEG:
            raise RuntimeError(f"the info block's per-step rows do not match {self._step_keys}")
        # Read once here, not at every step: whether success is the step's flag; and the
        # EpisodeEnd is built only for a Python success rule or end-of-episode terms.
        self._compiled_success = task.compiled_success
        self._python_end = not self._compiled_success or bool(task.end_terms)
        self._end_terms = tuple(("reward_" + t.name, self._engine.weights[t.name])
                                for t in task.end_terms)
        ones = np.ones(self.num_envs, dtype=bool)
        ones.flags.writeable = False
        zeros = np.zeros(self.num_envs)
        zeros.flags.writeable = False
        per_step = self._step_keys + tuple(k for k, _ in self._end_terms)
        self._constant_infos: dict[str, Any] = dict.fromkeys(per_step)  # key order
        self._constant_infos.update({**{k: zeros for k, _ in self._end_terms},
                                     **{"_" + k: ones for k in per_step}})
        self._restart_rows = self._none  # rows to restart at the next step (NEXT_STEP)
        self._started = False
        self._record = task.classify
        self._paths: list[list[NDArray[np.float64]]] = [[] for _ in range(self.num_envs)]

    # ----- reset --------------------------------------------------------------------------------
    def reset(
        self, *, seed: int | Sequence[int | None] | None = None,
        options: Mapping[str, Any] | None = None,
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        """Reset all rows, or those in ``options["reset_mask"]``. ``seed``: an int s seeds row i with
        s + i (as Gymnasium's vector envs do); a list gives one seed (or None) per row."""
        if options is not None and not isinstance(options, Mapping):
            raise ValueError(f"options must be a mapping (dict) or None, got {options!r}")
        opts = dict(options or {})
        mask = opts.pop("reset_mask", None)
        if mask is None:
            rows = np.arange(self.num_envs)
        else:
            m = np.asarray(mask)
            if m.shape != (self.num_envs,) or m.dtype != np.bool_:
                raise ValueError(
                    f"options['reset_mask'] must be a bool array of shape ({self.num_envs},), "
                    f"got {mask!r}"
                )
            rows = np.flatnonzero(m)
        if seed is not None:
            if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
                seeds: list[int | None] = [int(seed) + i for i in range(self.num_envs)]
            else:
                seeds = list(seed)  # type: ignore[arg-type]
                if len(seeds) != self.num_envs:
                    raise ValueError(f"seed must be an int or {self.num_envs} seeds, got {len(seeds)}")
            for i in rows:
                if seeds[i] is not None:
                    self._gens[i] = np.random.default_rng(seeds[i])
            self._engine.use_generators(rows, self._gens)
        for i in rows:
            self._reset_row(int(i), opts)
        self._done[rows] = False
        self._restart_rows = np.flatnonzero(self._done) if self._done.any() else self._none
        self._started = True
        out = self._engine.new_outcome()
        self._engine.outcomes(self._all_rows, out)
        return self._engine.obs.copy(), self._infos(out.info, None, out.flags)

    def _reset_row(self, i: int, opts: Mapping[str, Any] | None) -> None:
        self._engine.reset_row(i, self._gens[i], opts)
        if self._record:
            self._paths[i] = [self._engine.buf[i, :N_STATE].copy()]

    def _autoreset(self, rows: NDArray[np.int64]) -> None:
        """New episodes in the given rows, drawn from each row's generator (as reset() would)."""
        self._engine.reset_rows(rows, self._gens)
        if self._record:
            for i in rows.tolist():
                self._paths[i] = [self._engine.buf[i, :N_STATE].copy()]

    # ----- step ---------------------------------------------------------------------------------
    def step(self, actions: Any) -> tuple[
        NDArray[np.float32], NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], dict[str, Any]
    ]:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        e = self._engine
        shape = (self.num_envs, 3)
        if not (type(actions) is np.ndarray and actions.dtype == np.float32
                and actions.shape == shape and _exact(actions.flags)):
            # The compiled step checks for NaN/inf (raising, with nothing changed) and clips to
            # [-1, 1]; other dtypes are checked here first, since float32 would turn huge finite
            # values into inf. What passes is exactly the array type the step was compiled for.
            a = np.asarray(actions)
            if a.dtype.kind not in "biuf":
                raise ValueError(f"actions must be a real numeric array, got dtype {a.dtype}")
            if a.shape != shape:
                raise ValueError(f"actions must have shape {shape}, got {np.shape(actions)}")
            if not np.isfinite(a).all():
                raise ValueError(f"actions must be finite (NaN and inf are rejected), got {actions!r}")
            actions = np.ascontiguousarray(np.clip(a, -1.0, 1.0), dtype=np.float32)
        a32 = actions

        next_step = self.autoreset_mode is AutoresetMode.NEXT_STEP
        # NEXT_STEP: the rows that ended last step start their new episode now instead of being
        # stepped (their infos then describe the new episode).
        rows = self._restart_rows
        restart = self._done if rows.size else self._no_rows
        out = e.new_outcome()
        ended = e.step_vector(a32, rows, self._gens, out)
        flags, rewards, info_block, ended_rows = out
        terminated, truncated = flags[_TERMINATED], flags[_TRUNCATED]
        done = flags[_DONE]
        if self._record:
            for i in rows.tolist():
                self._paths[i] = [e.buf[i, :N_STATE].copy()]
            for i in np.flatnonzero(~restart).tolist():
                self._paths[i].append(e.buf[i, :N_STATE].copy())
        infos = self._infos(info_block, done if ended else None, flags, int(ended_rows[-1]))
        if ended and self._end_terms:
            values = self._task.end_reward(self._end)  # type: ignore[misc]
            for key, weight in self._end_terms:
                r = np.where(done, weight * values[key[len("reward_"):]], 0.0)
                infos[key] = r
                rewards += r
        obs = e.obs.copy()
        if not next_step and ended:
            infos["final_obs"] = np.where(done[:, None], obs, 0.0).astype(np.float32)
            infos["_final_obs"] = done.copy()
            self._autoreset(ended_rows[:ended].copy())
            obs = e.obs.copy()
        if next_step and ended:
            self._done = done  # this step's own array: nothing else writes it
            self._restart_rows = ended_rows[:ended].copy()
        else:
            self._done = self._no_rows.copy()
            self._restart_rows = self._none
        return obs, rewards, terminated, truncated, infos

    def _infos(self, block: NDArray[np.float64], done: NDArray[np.bool_] | None,
               flags: NDArray[np.bool_], n_numerical: int = -1) -> dict[str, Any]:
        """Gymnasium's vector infos: the per-step keys for every row; where rows ended (``done``,
        None when none did), the end-of-episode keys with their masks, ``success`` and
        ``is_success`` (the task's success rule: the step's flag where it is compiled), and the
        classifier's ``regime`` on tasks that classify. The masks that are the same every step
        (all True, and the zero end-of-episode terms) are shared read-only arrays, built once.
        ``n_numerical``: how many ended in a numerical error (-1: count them here)."""
        e = self._engine
        infos: dict[str, Any] = self._constant_infos.copy()
        # strict=False: the lengths are checked in __init__ (strict costs ~1.5 us a step, warm).
        infos.update(zip(self._step_keys, block[_TILT_DEG:], strict=False))
        if done is not None:
            landed = flags[_LANDED]
            numerical = flags[_NUMERICAL]
            landed_mask = landed.copy()
            landed_mask.flags.writeable = False
            done_mask = done.copy()
            done_mask.flags.writeable = False
            infos.update({
                "landed": landed, "_landed": done_mask,
                "tilt_at_landing_deg": block[_LANDING_TILT], "_tilt_at_landing_deg": landed_mask,
                "landing_speed": block[_LANDING_SPEED], "_landing_speed": landed_mask,
                "fall_time": block[_FALL_TIME], "_fall_time": landed_mask,
            })
            if n_numerical > 0 or (n_numerical < 0 and numerical.any()):
                infos["numerical_error"] = numerical & done
                infos["_numerical_error"] = infos["numerical_error"].copy()
            regimes: Any = ""
            if self._record:
                from kkgym.envs.regime_info import classify_path

                regimes = np.full(self.num_envs, "", dtype=object)
                for i in np.flatnonzero(done):
                    regimes[i] = classify_path(
                        np.asarray(self._paths[i]), self.config.control_dt, e.params[i].D
                    ).value
                infos["regime"] = regimes
                infos["_regime"] = done.copy()
            if self._python_end:
                self._end = EpisodeEnd(landed, block[_TILT_DEG], block[_TIME], regimes, self.config)
            if self._compiled_success:
                success = flags[_SUCCESS]  # the step's, where rows ended
            else:
                success = np.asarray(self._task.success(self._end), dtype=bool) & done
            infos["success"] = success
            infos["_success"] = done_mask
            infos["is_success"] = success
            infos["_is_success"] = done_mask
        return infos

    # ----- accessors ----------------------------------------------------------------------------
    @property
    def states(self) -> NDArray[np.float64]:
        """Physical states (num_envs, 13); see kkgym.physics.state.S."""
        return self._engine.buf[:, :N_STATE].copy()

    def close_extras(self, **kwargs: Any) -> None:
        pass
