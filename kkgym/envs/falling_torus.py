"""FallingTorus-v0: land a torus flat on the bottom of a fluid column with small control torques."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from kkgym.envs import row
from kkgym.envs.config import V_SCALE, W_SCALE, EnvConfig, Range
from kkgym.envs.engine import RESET_OPTIONS, Engine, check_actions
from kkgym.envs.layout import N_FLAGS, N_OBS, STEP_INFO_KEYS, Cfg, Diag, Flag, Info
from kkgym.envs.records import Outcome
from kkgym.envs.tasks import EpisodeEnd, TaskSpec
from kkgym.physics import kernel
from kkgym.physics.params import TorusParams
from kkgym.physics.state import N_STATE, S

ObsType = NDArray[np.float32]
ActType = NDArray[np.float32]


class FallingTorusEnv(gym.Env[ObsType, ActType]):
    """
    ## Description

    A rigid solid torus (default: centre-line diameter D = 5 cm, tube d = 1 cm, density 1.2 times
    the fluid's) is released in water and falls to the bottom. Its motion follows the
    Kelvin–Kirchhoff momentum equation and Euler's equations of Ershkov, Leshchenko & Giniyatullin
    (see ``docs/physics.md``): added mass and a Stokes-layer memory term, gravity and buoyancy,
    viscous torques from Johnson & Wu / Goren & O'Neill, quadratic form drag, and a lateral
    Magnus-like force when the body rotates. The agent applies small torques about the body axes
    to make the torus **land flat** (``task="land_flat"``, FallingTorus-v0). A random
    Ornstein–Uhlenbeck torque (standing in for wake-induced torques) disturbs it, so this is a
    robust-control problem rather than an open-loop one. Other tasks (``"zigzag"``, ``"helical"``,
    ``"chaotic"``) reward inducing a path regime instead.

    With ``params=TorusParams(model="kirchhoff")`` (or a ``"kirchhoff*"`` preset) the torus follows
    Kirchhoff's equations with its own anisotropic added mass instead (docs/physics.md §10): the
    Munk moment turns it broadside, there is no Magnus-like force, and quasi-steady drag,
    circulation and rocking damping make it fall steadily, spiral, zigzag, tumble or tumble
    chaotically without control (the ``kirchhoff_spiral``, ``kirchhoff_tumbling`` and
    ``kirchhoff_chaotic`` presets). The disturbance torque then stands for the unmodelled part of
    the wake's torques: the fluctuations of vortex shedding about the quasi-steady forces.

    ## Action Space

    ``Box(-1, 1, (3,), float32)``: control torque about body axes 1, 2 (in the torus's plane) and 3
    (the symmetry axis), as a fraction of ``max_torque`` (default 1 % of the torque scale
    T_g = m_f |Γ - 1| g D of the episode's torus, about 1.2e-5 N m for the default one; with domain
    randomization the bound scales with each torus, unless ``max_torque`` fixes it in N m). Finite out-of-range values are
    clipped; NaN or infinite actions raise ``ValueError``. The torque is held over the control step.

    ## Observation Space

    ``Box(low, high, (13,), float32)``, each entry a physical quantity over a fixed scale:

    | index | observation                                        | unit  | scale          |
    |-------|----------------------------------------------------|-------|----------------|
    | 0-2   | body-frame velocity U = (v1, v2, v3)               | m/s   | 0.25 m/s       |
    | 3-5   | body-frame angular velocity Ω = (Ω1, Ω2, Ω3)       | rad/s | 5 rad/s        |
    | 6-8   | world vertical ẑ in body coordinates (row 3 of R)  | -     | 1              |
    | 9-11  | world x axis in body coordinates (row 1 of R)      | -     | 1              |
    | 12    | height of the centre above the bottom              | m     | release_height |

    Rows 6-11 determine the orientation continuously (no quaternion sign flips); cos(tilt) = |obs[8]|.
    ``high`` is derived from the configuration (``EnvConfig.observation_bounds``, ``reachable``):
    the speed and the angular velocities grow at most linearly over ``max_episode_time`` and never
    beyond where drag or viscous damping balances the largest force or torque (the default torus:
    0.35 m/s, 20 rad/s in-plane), so no reachable state leaves it. ``low`` is ``-high`` but for
    the height, whose bound is 0.
    Optional Gaussian observation noise (``obs_noise``, in scaled units) is truncated at 4 sigma.

    ## Rewards

    Land flat, per step of length dt = ``control_dt`` (details in ``kkgym.envs.rewards``):
    ``tilt`` = -2 (1 - cos θ) dt, ``rate`` = -0.5 (|Ω12| / 5 rad/s)² dt, ``effort`` = -0.05 |a|² dt,
    and at contact ``terminal`` = +10 if θ ≤ ``success_tilt_deg`` (5°), else
    -10 (θ - 5°)/(85°). Each term is in ``info`` as ``reward_<name>`` at every step.

    ## Starting State

    Released from rest at ``release_height`` (default 1 m, centre height) with tilt uniform in
    [0, ``max_tilt_deg``] (default 60°), uniform azimuth and spin angle, in-plane angular velocity
    uniform in a disc of radius ``max_omega`` (0.5 rad/s), spin Ω3 uniform in ±``max_spin`` (3 rad/s).
    With domain randomization, Γ, ε = d/D and D are drawn uniformly from their ranges at every reset.
    ``reset(options=...)`` can set any of: ``tilt_deg``, ``azimuth_deg``, ``spin_angle_deg``,
    ``omega`` (3, rad/s), ``velocity`` (3, m/s), ``height`` (m), ``params`` (a TorusParams).
    Mid-episode, ``set_state(state)`` re-seats the torus at a given state (13,) and keeps the
    episode's time, step count and disturbance (used by the twin runs of Lyapunov exponents).

    ## Episode End

    - Termination: the lowest point of the torus touches the bottom (z - R sin θ - r = 0, located
      inside the integrator substep). ``info`` then has ``success`` (θ ≤ ``success_tilt_deg``),
      ``tilt_at_landing_deg``, ``landing_speed`` (m/s) and ``fall_time`` (s).
    - Truncation: ``max_episode_steps`` at registration (800 steps = 20 s for FallingTorus-v0), or
      ``max_episode_time`` seconds inside the env; or a numerical failure of the integrator, with
      ``info["numerical_error"] = True`` and the last finite observation (never a NaN).

    ## Arguments

    | argument          | type                  | default      | meaning                                    |
    |-------------------|-----------------------|--------------|--------------------------------------------|
    | params            | TorusParams or str    | "default"    | the torus, fluid and model, or a preset name |
    | task              | str or Task           | "land_flat"  | "land_flat", "zigzag", "helical", "chaotic" |
    | control_dt        | float, s              | 0.025        | control step (render_fps = 1/control_dt)   |
    | substeps          | int                   | 3            | RK4 substeps per control step (h = 8.3 ms) |
    | release_height    | float, m              | 1.0          | initial height of the centre               |
    | max_tilt_deg      | float, deg            | 60           | initial tilt drawn in [0, max]             |
    | max_omega         | float, rad/s          | 0.5          | initial in-plane angular velocity bound    |
    | max_spin          | float, rad/s          | 3.0          | initial spin Ω3 drawn in ±max_spin         |
    | max_torque        | float or None, N m    | None         | torque bound; None: torque_fraction × T_g of the episode's torus |
    | torque_fraction   | float                 | 0.01         | torque bound as a fraction of T_g          |
    | disturbance       | float                 | 0.2          | OU torque std as a fraction of max_torque  |
    | disturbance_tau   | float, s              | 0.5          | OU correlation time                        |
    | obs_noise         | float                 | 0.0          | observation noise std, scaled units        |
    | gamma_range       | (float, float) or None| None         | Γ drawn uniformly at reset                 |
    | eps_range         | (float, float) or None| None         | ε = d/D drawn uniformly at reset           |
    | D_range           | (float, float) or None| None         | D (m) drawn uniformly at reset             |
    | max_episode_time  | float, s              | 20           | internal time limit and bound horizon      |
    | success_tilt_deg  | float, deg            | 5            | flat enough to count as success            |
    | render_mode       | str or None           | None         | "rgb_array" or "human"                     |

    Invalid values raise ``ValueError`` naming the argument, its value and the valid range.

    ## Vectorized environment

    ``gym.make_vec("FallingTorus-v0", num_envs=N)`` gives :class:`kkgym.envs.FallingTorusVectorEnv`:
    one compiled call steps the whole batch, eight rows at a time through the vectorised kernel (and
    on all cores from N ≥ 64 when timing shows that threads pay), with the same numbers as N single
    envs seeded seed, seed + 1, ...

    ## Version History

    - v0: initial version.
    """

    # Gymnasium declares metadata as a plain class dict; instances copy it before changing it.
    metadata: dict[str, Any] = {"render_modes": ["rgb_array", "human"], "render_fps": 40}  # noqa: RUF012

    def __init__(
        self,
        params: TorusParams | str = "default",
        task: TaskSpec | str = "land_flat",
        control_dt: float = 0.025,
        substeps: int = 3,
        release_height: float = 1.0,
        max_tilt_deg: float = 60.0,
        max_omega: float = 0.5,
        max_spin: float = 3.0,
        max_torque: float | None = None,
        torque_fraction: float = 0.01,
        disturbance: float = 0.2,
        disturbance_tau: float = 0.5,
        obs_noise: float = 0.0,
        gamma_range: Range | None = None,
        eps_range: Range | None = None,
        D_range: Range | None = None,
        max_episode_time: float = 20.0,
        success_tilt_deg: float = 5.0,
        render_mode: str | None = None,
    ) -> None:
        self.config = EnvConfig(
            params=params, task=task, control_dt=control_dt, substeps=substeps,
            release_height=release_height, max_tilt_deg=max_tilt_deg, max_omega=max_omega,
            max_spin=max_spin, max_torque=max_torque, torque_fraction=torque_fraction,
            disturbance=disturbance, disturbance_tau=disturbance_tau, obs_noise=obs_noise,
            gamma_range=gamma_range, eps_range=eps_range, D_range=D_range,
            max_episode_time=max_episode_time, success_tilt_deg=success_tilt_deg,
            render_mode=render_mode,
        )
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.config.control_dt}
        self.action_space = spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)
        high = self.config.observation_bounds()
        self.observation_space = spaces.Box(self.config.observation_low(), high, (N_OBS,),
                                            dtype=np.float32)
        self._engine = Engine(self.config, 1)
        # On a cold cache, its integrator compiles in a second process while reset and step compile
        # the rest here (kkgym.envs.integrators.compile_ahead).
        self._engine.compile_ahead(vector=False)
        self._task = self.config.spec
        # The step's outcome, written by the compiled step: the reward, the flags and the info block
        # of the one row, as float64 (one conversion to Python floats per step).
        self._out = np.zeros(_OUT + Info.TERMS + self._engine.n_terms)
        self._out_views = _views(self._out)
        step_terms = tuple("reward_" + t.name for t in self._task.step_terms)
        self._step_keys = STEP_INFO_KEYS + step_terms
        self._end_terms = tuple(("reward_" + t.name, self._engine.weights[t.name])
                                for t in self._task.end_terms)
        self._end_zeros = {k: 0.0 for k, _ in self._end_terms}
        self._reset_terms = dict.fromkeys(step_terms, 0.0)
        self._step_limit: int | None = None
        self._needs_reset = True
        self._path: list[NDArray[np.float64]] = []
        self._record = render_mode is not None or self._task.classify
        self._renderer: Any = None

    # ----- Gymnasium API ------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: Mapping[str, Any] | None = None
    ) -> tuple[ObsType, dict[str, Any]]:
        super().reset(seed=seed)
        e = self._engine
        e.reset_row(0, self.np_random, options)
        self._needs_reset = False
        # gym.make's TimeLimit truncates at the registered step limit; knowing it here lets the env
        # give the end-of-episode info (and the end-of-episode terms) on that last step too.
        limit = self.spec.max_episode_steps if self.spec is not None else None
        if limit != self._step_limit:
            e.set_step_limit(limit)
            self._step_limit = limit
        self._path = [e.buf[0, :N_STATE].copy()] if self._record else []
        if self.render_mode == "human":
            self.render()
        d = e.diag[0].tolist()
        info: dict[str, Any] = {
            "tilt_deg": math.degrees(d[Diag.TILT]), "height": e.buf[0, S.Z].item(),
            "clearance": d[Diag.CLEARANCE], "time": 0.0, **self._reset_terms, **self._end_zeros,
        }
        return e.obs[0].copy(), info

    def step(self, action: ActType) -> tuple[ObsType, float, bool, bool, dict[str, Any]]:
        if self._needs_reset:
            raise RuntimeError("call reset() before step(), and again after an episode ends")
        a = check_actions(action, (3,))
        e = self._engine
        e.step(a.reshape(1, 3), self._out_views)
        v = self._out.tolist()
        reward = v[0]
        terminated = v[_TERMINATED] != 0.0
        truncated = v[_TRUNCATED] != 0.0
        info = dict(zip(self._step_keys, v[_STEP_INFO:], strict=True))
        if self._end_terms:
            info.update(self._end_zeros)
        if self._record:
            self._path.append(e.buf[0, :N_STATE].copy())
        if v[_DONE] != 0.0:
            reward = self._episode_end(v, info, reward)
            self._needs_reset = True
        if self.render_mode == "human":
            self.render()
        return e.obs[0].copy(), reward, terminated, truncated, info

    def _episode_end(self, v: list[float], info: dict[str, Any], reward: float) -> float:
        """The end-of-episode infos (and terms) of the episode that ended this step; returns the
        reward with the end-of-episode terms added."""
        landed = v[_LANDED] != 0.0
        info["landed"] = landed
        regime = self._classify().value if self._task.classify else ""
        end = EpisodeEnd(landed, info["tilt_deg"], info["time"], regime, self.config)
        if self._task.compiled_success:
            success = v[_SUCCESS] != 0.0  # the step's
        else:
            success = bool(self._task.success(end))
        info["success"] = success
        info["is_success"] = success
        if landed:
            info["tilt_at_landing_deg"] = v[_OUT + Info.LANDING_TILT]
            info["landing_speed"] = v[_OUT + Info.LANDING_SPEED]
            info["fall_time"] = v[_OUT + Info.FALL_TIME]
        if self._task.classify:
            info["regime"] = regime
        if self._end_terms:
            values = self._task.end_reward(end)  # type: ignore[misc]
            for key, weight in self._end_terms:
                r = weight * float(values[key[len("reward_"):]])
                info[key] = r
                reward += r
        if v[_NUMERICAL] != 0.0:
            info["numerical_error"] = True
        return reward

    def _classify(self) -> Any:
        from kkgym.envs.regime_info import classify_path

        return classify_path(np.asarray(self._path), self.config.control_dt, self._engine.params[0].D)

    def set_state(self, state: ArrayLike) -> ObsType:
        """Re-seat the torus mid-episode at ``state`` (13,), as :attr:`state` returns it: U (m/s),
        Ω (rad/s), q = (w, x, y, z) body -> world, position (m). Like Gymnasium MuJoCo's
        ``set_state``; twin runs for Lyapunov exponents (:func:`kkgym.regimes.lyapunov_exponent`)
        use it to renormalise a perturbed copy.

        Kept: the episode's time, step count, torus, torque bound, disturbance torque, random
        streams and reward bookkeeping; the last entry of :attr:`path` becomes the new state. The
        quaternion is renormalised (unless unit to rounding: ``set_state(state)`` changes nothing,
        bit for bit). Returns the observation of the new state without observation
        noise: nothing is drawn, so a twin env stays in step with the original's random streams.

        Raises:
            RuntimeError: before ``reset()``, or after the episode ended.
            ValueError: ``state`` is not 13 finite numbers; |q| differs from 1 by more than 1e-6;
                the torus would touch the bottom; or |U|, the rotational energy or the height
                exceed what the observation bounds allow at this time of the episode (they bound
                every reachable state, so the observation stays inside ``observation_space``).
        """
        if self._needs_reset:
            raise RuntimeError("call reset() before set_state(), and again after an episode ends")
        try:
            y = np.array(state, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"state must be 13 finite numbers, got {state!r}") from None
        if y.shape != (N_STATE,) or not np.all(np.isfinite(y)):
            raise ValueError(f"state must be 13 finite numbers (shape ({N_STATE},)), got {state!r}")
        qn = float(np.linalg.norm(y[6:10]))
        if abs(qn - 1.0) > 1e-6:
            raise ValueError(f"state[6:10] must be a unit quaternion (|q| = 1 within 1e-6), got "
                             f"|q| = {qn!r}")
        if abs(qn - 1.0) > 1e-15:  # a state read from ``state`` is unit to rounding: kept as is
            y[6:10] /= qn
        e = self._engine
        p = self.torus
        t = e.buf[0, kernel.B_T].item()
        # The envelope the observation bounds are built from (EnvConfig.reachable): a state
        # within it at time t stays within the bounds for the rest of the episode.
        v_max, w12_max, w3_max = self.config.reachable(t, p)
        speed = float(np.linalg.norm(y[0:3]))
        if speed > v_max * (1.0 + 1e-9):
            raise ValueError(f"state: |U| = {speed!r} m/s exceeds the observation bound "
                             f"{v_max!r} m/s at t = {t!r} s; valid range [0, {v_max!r}]")
        w12 = math.hypot(float(y[3]), float(y[4]))
        if w12 > w12_max * (1.0 + 1e-9):
            raise ValueError(f"state: |(Omega1, Omega2)| = {w12!r} rad/s exceeds the observation "
                             f"bound {w12_max!r} rad/s at t = {t!r} s; valid range [0, {w12_max!r}]")
        if abs(float(y[5])) > w3_max * (1.0 + 1e-9):
            raise ValueError(f"state: |Omega3| = {abs(float(y[5]))!r} rad/s exceeds the observation "
                             f"bound {w3_max!r} rad/s at t = {t!r} s; valid range [0, {w3_max!r}]")
        z_max = self.config.release_height + v_max * t
        if y[12] > z_max * (1.0 + 1e-9):
            raise ValueError(f"state: height {y[12]!r} m exceeds the observation bound {z_max!r} m "
                             f"at t = {t!r} s")
        c = float(kernel.clearance(y, e.buf[0, kernel.B_P:]))
        if not c > 0.0:
            raise ValueError(f"state puts the lowest point of the torus at {c!r} m, at or below the "
                             f"bottom; valid: clearance > 0")
        e.buf[0, :N_STATE] = y
        quiet = e.cfg[0:1].copy()
        quiet[0, Cfg.NOISE] = 0.0  # no draw: the random streams stay where they were
        row.observe(0, e.buf, quiet, e.rng, e.obs)
        e.diag[0, Diag.TILT] = row.motion(0, e.buf, 0.0).tilt
        e.diag[0, Diag.CLEARANCE] = c
        e.diag[0, Diag.SPEED] = speed
        if self._path:
            self._path[-1] = y.copy()
        return e.obs[0].copy()

    # ----- accessors ----------------------------------------------------------------------------
    @property
    def state(self) -> NDArray[np.float64]:
        """The physical state (13,): U (m/s), Ω (rad/s), q, position (m); see kkgym.physics.state.S."""
        return self._engine.buf[0, :N_STATE].copy()

    @property
    def torus(self) -> TorusParams:
        """The torus of the current episode (after domain randomization)."""
        return self._engine.params[0]

    @property
    def dt(self) -> float:
        """Control step, s (= substeps x integrator substep)."""
        return self.config.control_dt

    @property
    def path(self) -> NDArray[np.float64]:
        """States recorded so far this episode (M, 13) (kept when rendering or on regime tasks)."""
        return np.asarray(self._path)

    # ----- rendering ----------------------------------------------------------------------------
    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self._renderer is None:
            from kkgym.envs.rendering import TorusRenderer

            self._renderer = TorusRenderer(human=self.render_mode == "human")
        frame = self._renderer.draw(
            self.path if self._path else self.state[None], self.torus, self.config.release_height,
            self._engine.buf[0, kernel.B_T].item(),
        )
        return frame if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict[str, Any]:
        s = self.__dict__.copy()
        s["_renderer"] = None  # matplotlib figures do not pickle; a new one is made on demand
        del s["_out_views"]  # views do not survive pickling: made anew from _out
        return s

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._out_views = _views(self._out)


def _views(out: NDArray[np.float64]) -> Outcome:
    """The flags, reward and info block the compiled step writes, as views of ``out``."""
    return Outcome(out[_FLAGS:_OUT].reshape(N_FLAGS, 1), out[0:1], out[_OUT:].reshape(-1, 1),
                   np.zeros(2, dtype=np.int64))


# Positions in the step's outcome vector (FallingTorusEnv._out): the reward, the flags, the info block.
_FLAGS = 1
_OUT = _FLAGS + N_FLAGS
_TERMINATED = _FLAGS + Flag.TERMINATED
_TRUNCATED = _FLAGS + Flag.TRUNCATED
_NUMERICAL = _FLAGS + Flag.NUMERICAL
_LANDED = _FLAGS + Flag.LANDED
_DONE = _FLAGS + Flag.DONE
_SUCCESS = _FLAGS + Flag.SUCCESS
_STEP_INFO = _OUT + Info.TILT_DEG

__all__ = ["RESET_OPTIONS", "V_SCALE", "W_SCALE", "FallingTorusEnv"]
