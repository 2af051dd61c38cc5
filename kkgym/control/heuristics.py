"""Hand-written controllers for the falling-torus tasks, with stable-baselines3's ``predict`` interface.

Every controller answers ``predict(obs, state=None, episode_start=None, deterministic=True) ->
(action, state)`` on a single observation (13,) or a batch (N, 13), and returns float32 actions in
[-1, 1] of shape (3,) or (N, 3), so :mod:`kkgym.control.evaluate` (and SB3's ``evaluate_policy``)
treat them exactly like a trained policy.

- :class:`ZeroTorque`, :class:`RandomTorque`: the floor any controller must beat.
- :class:`PDLeveler`: closed-loop, from the observation alone; lands the torus flat.
- :class:`SinusoidalTorque`, :class:`RotatingTorque`, :class:`ChaoticTorque`: open-loop torques that
  try to induce the zigzag, helical and chaotic path regimes. They depend on time only, so they keep a
  per-env step counter in ``state`` (an int64 array (N,)), restarted where ``episode_start`` is True.
- :class:`ZigzagTilt`, :class:`SwingOscillator`, :class:`ChaoticTilt`, :class:`ChaotifyingTilt`:
  closed-loop regime inducers.
  They steer the symmetry axis to a tilt target given in the WORLD frame (read from obs[6:12]), with
  PD on the tilt error and spin damping, so the plane of the motion does not turn with the torus's
  spin as a body-fixed torque's does. ZigzagTilt swings the target through a sinusoid in a fixed
  vertical plane; SwingOscillator is time-free (the target opposes the observed horizontal velocity
  along a world axis, and the lag of the glide makes that a limit cycle); ChaoticTilt drives the
  target with a Lorenz system integrated per env (open loop as far as the torus goes: its
  perturbations decay); ChaotifyingTilt folds the measured horizontal velocity through a
  sine (chaos of the closed loop itself, sensitive to the torus's state).

Observation layout (see :class:`kkgym.envs.FallingTorusEnv`): obs[3:6] is the body angular velocity
over 5 rad/s; obs[6:9] is the world vertical in body coordinates.
"""

from __future__ import annotations

import abc
import enum
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

OBS_DIM = 13
ACT_DIM = 3
#: Slices of the observation used here (names for the indices of the env's observation table).
OMEGA = slice(3, 6)
VERTICAL = slice(6, 9)
WORLD_X = slice(9, 12)

Obs = NDArray[np.float32]
Action = NDArray[np.float32]
State = NDArray[np.int64] | None


class Axis(enum.IntEnum):
    """A body axis of the torus: 1 and 2 lie in its plane, 3 is the symmetry axis."""

    AXIS_1 = 0
    AXIS_2 = 1
    AXIS_3 = 2


class Frame(enum.Enum):
    """The frame a rotating torque turns in."""

    BODY = "body"  # the torus's plane (body axes 1, 2): needs no observation
    WORLD = "world"  # the world horizontal plane, mapped to body axes with obs[6:12]


class ChaosSource(enum.Enum):
    """The deterministic chaotic signal behind :class:`ChaoticTorque`."""

    LORENZ = "lorenz"  # the Lorenz (1963) system, integrated alongside the episode
    LOGISTIC = "logistic"  # the logistic map x <- r x (1 - x), one value per control step


class Heuristic(enum.Enum):
    """Names of the heuristics, as accepted by :func:`make_heuristic` and ``kkgym.control.evaluate``."""

    ZERO = "zero"
    RANDOM = "random"
    PD = "pd"
    SINUSOIDAL = "sinusoidal"
    ROTATING = "rotating"
    CHAOTIC = "chaotic"
    ZIGZAG_TILT = "zigzag_tilt"
    SWING = "swing"
    CHAOTIC_TILT = "chaotic_tilt"
    CHAOTIFYING_TILT = "chaotifying_tilt"


def _as_batch(observation: Any) -> tuple[NDArray[np.float32], bool]:
    """The observation as (N, 13) float32, and whether it was a single (13,) observation."""
    obs = np.asarray(observation, dtype=np.float32)
    if obs.ndim == 1 and obs.shape[0] == OBS_DIM:
        return obs[None, :], True
    if obs.ndim == 2 and obs.shape[1] == OBS_DIM:
        return obs, False
    raise ValueError(f"observation must have shape ({OBS_DIM},) or (N, {OBS_DIM}), got {obs.shape}")


def _with_episode_starts(start: NDArray[np.bool_], episode_start: Any) -> NDArray[np.bool_]:
    """The rows restarting now: ``start`` or SB3's ``episode_start`` ((N,) or (1,) bools, or None)."""
    if episode_start is None:
        return start
    n = start.shape[0]
    es = np.asarray(episode_start, dtype=bool).reshape(-1)
    if es.shape not in ((n,), (1,)):
        raise ValueError(f"episode_start must have shape ({n},), got {np.shape(episode_start)}")
    return start | np.broadcast_to(es, (n,))


def _step_counters(n: int, state: Any) -> NDArray[np.int64]:
    """The per-env step counters a time-dependent controller keeps as its ``state`` (None: every
    env at step 0), or ValueError unless they are (n,)."""
    if state is None:
        return np.zeros(n, dtype=np.int64)
    steps = np.array(state, dtype=np.int64).reshape(-1)
    if steps.shape != (n,):
        raise ValueError(f"state must be the step counters returned by the previous call, shape "
                         f"({n},), got shape {np.shape(state)}")
    return steps


def _positive(name: str, value: Any, unit: str = "") -> float:
    """A finite number > 0 (a step, a time scale, a speed), or ValueError naming it."""
    v = _finite(name, value, 0.0)
    if v <= 0.0:
        raise ValueError(f"{name} must be > 0{unit}, got {value!r}")
    return v


def _finite(name: str, value: Any, low: float = -math.inf, high: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and low <= v <= high):
        raise ValueError(f"{name} must be finite and in [{low}, {high}], got {value!r}")
    return v


class Controller(abc.ABC):
    """Base class: shape handling and clipping around :meth:`_act` on a batch."""

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[Action, Any]:
        """Actions for ``observation`` (13,) or (N, 13): float32 in [-1, 1], shape (3,) or (N, 3).

        ``state`` is what the previous call returned (None at the start); ``episode_start`` (N,) bool
        marks the envs whose episode has just begun. ``deterministic`` is accepted for SB3
        compatibility; only :class:`RandomTorque` is stochastic, and it stays so.
        """
        obs, single = _as_batch(observation)
        action, new_state = self._act(obs, state, episode_start)
        action = np.clip(action, -1.0, 1.0).astype(np.float32, copy=False)
        return (action[0] if single else action), new_state

    @abc.abstractmethod
    def _act(self, obs: NDArray[np.float32], state: Any, episode_start: Any) -> tuple[
        NDArray[Any], Any
    ]:
        """Actions (N, 3) for the batch (N, 13), and the next state."""

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={v!r}" for k, v in vars(self).items() if not k.startswith("_"))
        return f"{type(self).__name__}({fields})"


class ZeroTorque(Controller):
    """No control at all: the torus falls under the disturbance alone."""

    def _act(self, obs: NDArray[np.float32], state: Any, episode_start: Any) -> tuple[
        NDArray[Any], Any
    ]:
        return np.zeros((obs.shape[0], ACT_DIM), dtype=np.float32), state


class RandomTorque(Controller):
    """Torques drawn uniformly in [-amplitude, amplitude]^3 at every step (seeded)."""

    def __init__(self, seed: int | None = None, amplitude: float = 1.0) -> None:
        self.seed = seed
        self.amplitude = _finite("amplitude", amplitude, 0.0, 1.0)
        self._rng = np.random.default_rng(seed)

    def _act(self, obs: NDArray[np.float32], state: Any, episode_start: Any) -> tuple[
        NDArray[Any], Any
    ]:
        a = self._rng.uniform(-self.amplitude, self.amplitude, size=(obs.shape[0], ACT_DIM))
        return a.astype(np.float32), state


class PDLeveler(Controller):
    """Proportional-derivative leveling from the observation alone.

    With z_b = obs[6:9] the world vertical in body coordinates, the torus is level when the symmetry
    axis e3 is parallel to ±z_b. The rotation that brings e3 onto s z_b (s = sign z3, so whichever
    face is down counts) is about e3 × s z_b = s (-z2, z1, 0), whose length is sin(tilt). So

        a = (kp s (-z2) - kd Ω1', kp s z1 - kd Ω2', -spin_damping Ω3'),

    with Ω' = obs[3:6] the angular velocity over 5 rad/s, clipped to [-1, 1]. The defaults landed
    200 of 200 held-out episodes flat on FallingTorus-v0; kp = 10, kd = 3, spin_damping = 0.2 only
    75.5 %, because a fast spin turns the error with the body faster than a lightly damped loop
    follows (see ``docs/baselines.md``).
    """

    def __init__(self, kp: float = 10.0, kd: float = 10.0, spin_damping: float = 3.0) -> None:
        self.kp = _finite("kp", kp, 0.0)
        self.kd = _finite("kd", kd, 0.0)
        self.spin_damping = _finite("spin_damping", spin_damping, 0.0)

    def _act(self, obs: NDArray[np.float32], state: Any, episode_start: Any) -> tuple[
        NDArray[Any], Any
    ]:
        z = obs[:, VERTICAL].astype(np.float64)
        return steer_axis(z, obs, self.kp, self.kd, self.spin_damping), state


def steer_axis(n_b: NDArray[np.float64], obs: NDArray[np.float32], kp: float, kd: float,
               spin_damping: float) -> NDArray[np.float64]:
    """The PD law that brings the symmetry axis (either face: s = sign of the vertical's z3) onto
    the unit direction ``n_b`` (N, 3) in body coordinates, damping the angular velocity W =
    obs[3:6]: a = (kp s (-n_b2) - kd W1, kp s n_b1 - kd W2, -spin_damping W3). With n_b the
    vertical it levels (:class:`PDLeveler`); with a world-frame target it tilts
    (:class:`TiltTracker`)."""
    w = obs[:, OMEGA].astype(np.float64)
    s = np.where(obs[:, VERTICAL][:, 2].astype(np.float64) >= 0.0, 1.0, -1.0)
    a = np.empty((obs.shape[0], ACT_DIM))
    a[:, 0] = kp * s * -n_b[:, 1] - kd * w[:, 0]
    a[:, 1] = kp * s * n_b[:, 0] - kd * w[:, 1]
    a[:, 2] = -spin_damping * w[:, 2]
    return a


class OpenLoopTorque(Controller):
    """A torque that depends only on the time since release, t = k control_dt at step k.

    ``state`` is the per-env step counter (N,) int64: None starts every env at 0, and
    ``episode_start[i]`` restarts env i. The action returned is the one for step k (held over
    [k dt, (k + 1) dt)), and the returned state is k + 1.
    """

    def __init__(self, control_dt: float = 0.025) -> None:
        self.control_dt = _positive("control_dt", control_dt)

    def _act(self, obs: NDArray[np.float32], state: Any, episode_start: Any) -> tuple[
        NDArray[Any], Any
    ]:
        n = obs.shape[0]
        steps = _step_counters(n, state)
        if episode_start is not None:
            steps = np.where(_with_episode_starts(np.zeros(n, dtype=bool), episode_start), 0, steps)
        return self.torque(steps), steps + 1

    @abc.abstractmethod
    def torque(self, steps: NDArray[np.int64]) -> NDArray[np.float64]:
        """Actions (N, 3) at the given step counters (N,)."""

    def times(self, steps: NDArray[np.int64]) -> NDArray[np.float64]:
        """Times since release (s) of step counters."""
        return np.asarray(steps, dtype=np.float64) * self.control_dt


class SinusoidalTorque(OpenLoopTorque):
    """a_axis(t) = amplitude sin(2 pi f t + phase) on one body axis, zero on the others.

    Rocking the torus about an in-plane axis at a steady frequency is meant to induce the zigzag
    (planar fluttering) regime.
    """

    def __init__(self, amplitude: float = 1.0, frequency_hz: float = 1.0,
                 axis: Axis | int = Axis.AXIS_1, control_dt: float = 0.025,
                 phase: float = 0.0) -> None:
        super().__init__(control_dt)
        self.amplitude = _finite("amplitude", amplitude, 0.0, 1.0)
        self.frequency_hz = _finite("frequency_hz", frequency_hz, 0.0)
        try:
            self.axis = Axis(axis)
        except ValueError:
            raise ValueError(f"axis must be an Axis (0, 1 or 2), got {axis!r}") from None
        self.phase = _finite("phase", phase)

    def torque(self, steps: NDArray[np.int64]) -> NDArray[np.float64]:
        a = np.zeros((steps.shape[0], ACT_DIM))
        a[:, self.axis] = self.amplitude * np.sin(
            2.0 * math.pi * self.frequency_hz * self.times(steps) + self.phase)
        return a


class RotatingTorque(OpenLoopTorque):
    """A torque of fixed size turning at ``frequency_hz``, meant to make the tilted axis precess
    (the helical regime). Negative f turns the other way.

    - ``Frame.BODY``: a(t) = amplitude (cos 2 pi f t, sin 2 pi f t, 0) in body axes.
    - ``Frame.WORLD``: the torque amplitude (cos 2 pi f t, sin 2 pi f t, 0) in world axes, expressed
      in body axes with the observed orientation (world x = obs[9:12], world y = z x x in body
      coordinates). The clock is still open loop; only the frame change reads the observation.
    """

    def __init__(self, amplitude: float = 1.0, frequency_hz: float = 1.0,
                 control_dt: float = 0.025, frame: Frame | str = Frame.BODY) -> None:
        super().__init__(control_dt)
        self.amplitude = _finite("amplitude", amplitude, 0.0, 1.0)
        self.frequency_hz = _finite("frequency_hz", frequency_hz)
        try:
            self.frame = Frame(frame)
        except ValueError:
            valid = ", ".join(repr(f.value) for f in Frame)
            raise ValueError(f"frame must be one of {valid}, got {frame!r}") from None
        self._obs: NDArray[np.float32] | None = None

    def _act(self, obs: NDArray[np.float32], state: Any, episode_start: Any) -> tuple[
        NDArray[Any], Any
    ]:
        self._obs = obs
        return super()._act(obs, state, episode_start)

    def torque(self, steps: NDArray[np.int64]) -> NDArray[np.float64]:
        phi = 2.0 * math.pi * self.frequency_hz * self.times(steps)
        c, s = self.amplitude * np.cos(phi), self.amplitude * np.sin(phi)
        if self.frame is Frame.WORLD and self._obs is not None:
            z = self._obs[:, VERTICAL].astype(np.float64)
            x = self._obs[:, WORLD_X].astype(np.float64)
            y = np.cross(z, x)
            return c[:, None] * x + s[:, None] * y
        a = np.zeros((steps.shape[0], ACT_DIM))
        a[:, 0] = c
        a[:, 1] = s
        return a


#: Lorenz (1963) parameters and the scales that map its attractor (|x| <~ 20, |y| <~ 27,
#: z in ~[1, 48]) to about [-1, 1].
LORENZ_SIGMA, LORENZ_RHO, LORENZ_BETA = 10.0, 28.0, 8.0 / 3.0
_LORENZ_SCALE = np.array([20.0, 27.0, 24.0])
_LORENZ_CENTRE = np.array([0.0, 0.0, 24.0])
#: Lorenz time units discarded before use, so the signal starts on the attractor.
_LORENZ_TRANSIENT = 20.0
_LORENZ_SUBSTEPS = 10
#: Logistic-map parameter: fully chaotic but below 4, where rounding can land on the fixed point 0.
LOGISTIC_R = 3.99


class ChaoticTorque(OpenLoopTorque):
    """A deterministic but aperiodic open-loop torque, meant to induce the chaotic regime.

    - ``ChaosSource.LORENZ``: the Lorenz system (sigma 10, rho 28, beta 8/3) is integrated alongside
      the episode, ``time_scale`` Lorenz time units per second, by RK4 with 10 substeps per control
      step from a seeded point on the attractor; a = amplitude (x/20, y/27, (z - 24)/24), clipped.
    - ``ChaosSource.LOGISTIC``: three logistic maps x <- 3.99 x (1 - x) from seeded starts, one
      iterate per ``hold_steps`` control steps (held in between); a = amplitude (2x - 1).

    The signal is a function of the step counter only (computed once, extended on demand), so every
    episode with the same seed sees the same torque sequence.
    """

    def __init__(self, amplitude: float = 1.0, seed: int = 0,
                 source: ChaosSource | str = ChaosSource.LORENZ, control_dt: float = 0.025,
                 time_scale: float = 1.0, hold_steps: int = 1) -> None:
        super().__init__(control_dt)
        self.amplitude = _finite("amplitude", amplitude, 0.0, 1.0)
        self.seed = int(seed)
        try:
            self.source = ChaosSource(source)
        except ValueError:
            valid = ", ".join(repr(s.value) for s in ChaosSource)
            raise ValueError(f"source must be one of {valid}, got {source!r}") from None
        self.time_scale = _positive("time_scale", time_scale)
        if isinstance(hold_steps, bool) or not isinstance(hold_steps, (int, np.integer)) \
                or hold_steps < 1:
            raise ValueError(f"hold_steps must be an integer >= 1, got {hold_steps!r}")
        self.hold_steps = int(hold_steps)
        rng = np.random.default_rng(self.seed)
        if self.source is ChaosSource.LORENZ:
            x = np.array([1.0, 1.0, 20.0]) + rng.normal(0.0, 1.0, 3)
            h = 0.01
            for _ in range(int(_LORENZ_TRANSIENT / h)):
                x = _lorenz_rk4(x, h)
            self._x = x
        else:
            self._x = rng.uniform(0.05, 0.95, 3)
        self._signal = np.zeros((0, ACT_DIM))

    def _extend(self, n: int) -> None:
        """Compute the signal up to step n - 1 (at least doubling, so extension is amortised)."""
        old = self._signal.shape[0]
        new = max(n, 2 * old, 1024)
        out = np.empty((new - old, ACT_DIM))
        x = self._x
        if self.source is ChaosSource.LORENZ:
            h = self.control_dt * self.time_scale / _LORENZ_SUBSTEPS
            for k in range(new - old):
                out[k] = (x - _LORENZ_CENTRE) / _LORENZ_SCALE
                for _ in range(_LORENZ_SUBSTEPS):
                    x = _lorenz_rk4(x, h)
        else:
            for k in range(new - old):
                out[k] = 2.0 * x - 1.0
                if (old + k + 1) % self.hold_steps == 0:
                    x = LOGISTIC_R * x * (1.0 - x)
        self._x = x
        self._signal = np.concatenate([self._signal, np.clip(out, -1.0, 1.0)])

    def torque(self, steps: NDArray[np.int64]) -> NDArray[np.float64]:
        if steps.size and int(steps.max()) >= self._signal.shape[0]:
            self._extend(int(steps.max()) + 1)
        return self.amplitude * self._signal[steps]


def _lorenz(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """The Lorenz vector field at one point (3,) or at each row of (N, 3)."""
    x0, x1, x2 = x[..., 0], x[..., 1], x[..., 2]
    return np.stack([LORENZ_SIGMA * (x1 - x0), x0 * (LORENZ_RHO - x2) - x1,
                     x0 * x1 - LORENZ_BETA * x2], axis=-1)


def _lorenz_rk4(x: NDArray[np.float64], h: float) -> NDArray[np.float64]:
    """One RK4 step of the Lorenz system, of one point (3,) or of each row of (N, 3)."""
    k1 = _lorenz(x)
    k2 = _lorenz(x + 0.5 * h * k1)
    k3 = _lorenz(x + 0.5 * h * k2)
    k4 = _lorenz(x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


# ----- closed-loop regime inducers ---------------------------------------------------------------
def _world_frame(obs: NDArray[np.float32]) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                                    NDArray[np.float64]]:
    """World x, y, z axes in body coordinates (N, 3) each, from obs[9:12] and obs[6:9]."""
    z = obs[:, VERTICAL].astype(np.float64)
    x = obs[:, WORLD_X].astype(np.float64)
    return x, np.cross(z, x), z


def world_horizontal_velocity(obs: NDArray[np.float32]) -> NDArray[np.float64]:
    """World-frame horizontal velocity (N, 2) in units of the observation's 0.25 m/s."""
    x, y, _ = _world_frame(obs)
    v = obs[:, 0:3].astype(np.float64)
    return np.stack([(x * v).sum(axis=1), (y * v).sum(axis=1)], axis=1)


class TiltTracker(Controller):
    """Closed loop: steer the symmetry axis (either face up) to a target direction given in the
    world frame, a unit vector n with horizontal part h = :meth:`target` (N, 2) and vertical part
    sqrt(1 - |h|^2).

    With n expressed in body coordinates (n_b = h_x x_b + h_y y_b + n_z z_b, from the observed world
    axes x_b = obs[9:12], z_b = obs[6:9], y_b = z_b x x_b), the rotation that brings s e3 onto n
    (s = sign z_b3) is about s e3 x n_b = s (-n_b2, n_b1, 0), of length sin(error), so

        a = (kp s (-n_b2) - kd W1, kp s n_b1 - kd W2, -spin_damping W3),     W = obs[3:6],

    the leveling law of :class:`PDLeveler` with the vertical replaced by the target (h = 0 levels).
    The error is measured in the world frame, so the spin of the torus about e3 does not turn the
    target with it. ``state`` is the per-env step counter, as for :class:`OpenLoopTorque` (t = k dt);
    subclasses may keep more per-env state.
    """

    def __init__(self, kp: float = 10.0, kd: float = 10.0, spin_damping: float = 3.0,
                 control_dt: float = 0.025) -> None:
        self.kp = _finite("kp", kp, 0.0)
        self.kd = _finite("kd", kd, 0.0)
        self.spin_damping = _finite("spin_damping", spin_damping, 0.0)
        self.control_dt = _positive("control_dt", control_dt)

    def _steps(self, n: int, state: Any, episode_start: Any) -> tuple[NDArray[np.int64],
                                                                      NDArray[np.bool_]]:
        steps = _step_counters(n, state)
        start = np.full(n, state is None)
        if episode_start is not None:
            start = _with_episode_starts(start, episode_start)
            steps = np.where(start, 0, steps)
        return steps, start

    def _advance(self, obs: NDArray[np.float32], state: Any, episode_start: Any) -> tuple[
        NDArray[np.float64], Any
    ]:
        """The target (N, 2) for this call and the state to return (here: step counters)."""
        steps, start = self._steps(obs.shape[0], state, episode_start)
        return self.target(steps, start, obs), steps + 1

    def _act(self, obs: NDArray[np.float32], state: Any, episode_start: Any) -> tuple[
        NDArray[Any], Any
    ]:
        h, new_state = self._advance(obs, state, episode_start)
        x, y, z = _world_frame(obs)
        hz = np.sqrt(np.clip(1.0 - (h * h).sum(axis=1), 0.0, 1.0))
        nb = h[:, :1] * x + h[:, 1:2] * y + hz[:, None] * z
        return steer_axis(nb, obs, self.kp, self.kd, self.spin_damping), new_state

    @abc.abstractmethod
    def target(self, steps: NDArray[np.int64], start: NDArray[np.bool_],
               obs: NDArray[np.float32]) -> NDArray[np.float64]:
        """Horizontal part (N, 2) of the target axis, |h| < 1, at step ``steps`` (``start`` marks
        the envs whose episode begins at this call)."""


class ZigzagTilt(TiltTracker):
    """Swing the tilt through amplitude_deg sin(2 pi f t) in the world-fixed vertical plane at
    ``heading_deg`` from world x: the torus glides toward its lower edge, so its path swings in
    that plane (the zigzag regime). Defaults: 10 deg at 0.2 Hz, 11 swings in a 55 s record, lateral
    amplitude about 1.4 D.
    """

    def __init__(self, amplitude_deg: float = 10.0, frequency_hz: float = 0.2,
                 heading_deg: float = 0.0, kp: float = 10.0, kd: float = 10.0,
                 spin_damping: float = 3.0, control_dt: float = 0.025) -> None:
        super().__init__(kp, kd, spin_damping, control_dt)
        self.amplitude_deg = _finite("amplitude_deg", amplitude_deg, 0.0, 60.0)
        self.frequency_hz = _finite("frequency_hz", frequency_hz, 0.0)
        self.heading_deg = _finite("heading_deg", heading_deg, -360.0, 360.0)

    def target(self, steps: NDArray[np.int64], start: NDArray[np.bool_],
               obs: NDArray[np.float32]) -> NDArray[np.float64]:
        t = steps.astype(np.float64) * self.control_dt
        m = math.sin(math.radians(self.amplitude_deg)) * np.sin(2.0 * math.pi * self.frequency_hz * t)
        psi = math.radians(self.heading_deg)
        return np.stack([m * math.cos(psi), m * math.sin(psi)], axis=1)


class SwingOscillator(TiltTracker):
    """A time-free zigzag: the tilt target opposes the observed world horizontal velocity along the
    world axis at ``heading_deg``, h = -sin(amplitude_deg) tanh(v_along / v0) along it, and zero
    across it. The torus tilts against its sideways motion, the glide reverses after a lag, and the
    loop (PD tilt response, then the glide's) settles into a limit cycle in that vertical plane.
    Being a function of the observation alone, it is a policy an MLP can represent. Defaults
    (15 deg, v0 = 0.01 m/s, soft kp = 2, kd = 6): about 0.55 Hz swings, amplitude about 0.5 D.
    """

    def __init__(self, amplitude_deg: float = 15.0, v0: float = 0.01, heading_deg: float = 0.0,
                 kp: float = 2.0, kd: float = 6.0, spin_damping: float = 3.0,
                 control_dt: float = 0.025) -> None:
        super().__init__(kp, kd, spin_damping, control_dt)
        self.amplitude_deg = _finite("amplitude_deg", amplitude_deg, 0.0, 60.0)
        self.v0 = _positive("v0", v0, " m/s")
        self.heading_deg = _finite("heading_deg", heading_deg, -360.0, 360.0)

    def target(self, steps: NDArray[np.int64], start: NDArray[np.bool_],
               obs: NDArray[np.float32]) -> NDArray[np.float64]:
        psi = math.radians(self.heading_deg)
        e = np.array([math.cos(psi), math.sin(psi)])
        v_along = 0.25 * world_horizontal_velocity(obs) @ e  # m/s
        m = -math.sin(math.radians(self.amplitude_deg)) * np.tanh(v_along / self.v0)
        return m[:, None] * e[None, :]


class ChaoticTilt(TiltTracker):
    """Drive the world-frame tilt target with the Lorenz system (sigma 10, rho 28, beta 8/3), one
    copy per env integrated alongside its episode by RK4 (``time_scale`` Lorenz time units per
    second, 10 substeps per control step): h = sin(amplitude_deg) clip((x / 20, y / 27), -1, 1).

    ``state`` is the per-env Lorenz point (N, 3) float64. Each episode (``state`` None, or
    ``episode_start``) starts from its own point on the attractor, drawn from the controller's
    seeded generator; so, as for :class:`RandomTorque`, the draws are shared by the rows of a batch
    in the order their episodes start. Defaults: 20 deg, 1.5 Lorenz units per second.

    Its paths are chaotic, its closed loop is not: the target ignores the torus, so perturbing the
    torus does not diverge (largest Lyapunov exponent about -0.7 /s; :class:`ChaotifyingTilt`
    is chaotic by state feedback).
    """

    def __init__(self, amplitude_deg: float = 20.0, time_scale: float = 1.5, seed: int = 0,
                 kp: float = 10.0, kd: float = 10.0, spin_damping: float = 3.0,
                 control_dt: float = 0.025) -> None:
        super().__init__(kp, kd, spin_damping, control_dt)
        self.amplitude_deg = _finite("amplitude_deg", amplitude_deg, 0.0, 60.0)
        self.time_scale = _positive("time_scale", time_scale)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
            raise ValueError(f"seed must be an integer, got {seed!r}")
        self.seed = int(seed)
        self._rng = np.random.default_rng(self.seed)
        # Start points: 1000 samples 0.05 Lorenz units apart, past a transient, on the attractor.
        x = np.array([[1.0, 1.0, 20.0]])
        for _ in range(int(_LORENZ_TRANSIENT / 0.01)):
            x = _lorenz_rk4(x, 0.01)
        pool = np.empty((1000, 3))
        for k in range(pool.shape[0]):
            for _ in range(5):
                x = _lorenz_rk4(x, 0.01)
            pool[k] = x[0]
        self._pool = pool

    def _advance(self, obs: NDArray[np.float32], state: Any, episode_start: Any) -> tuple[
        NDArray[np.float64], Any
    ]:
        n = obs.shape[0]
        if state is None:
            x = np.empty((n, 3))
            start = np.ones(n, dtype=bool)
        else:
            x = np.array(state, dtype=np.float64)
            if x.shape != (n, 3) or not np.isfinite(x).all():
                raise ValueError(
                    f"state must be the Lorenz points returned by the previous call, finite, shape "
                    f"({n}, 3), got shape {np.shape(state)}"
                )
            start = np.zeros(n, dtype=bool)
        start = _with_episode_starts(start, episode_start)
        if start.any():
            x[start] = self._pool[self._rng.integers(0, self._pool.shape[0], int(start.sum()))]
        h_target = np.clip((x[:, :2] - _LORENZ_CENTRE[:2]) / _LORENZ_SCALE[:2], -1.0, 1.0)
        h = self.control_dt * self.time_scale / _LORENZ_SUBSTEPS
        for _ in range(_LORENZ_SUBSTEPS):
            x = _lorenz_rk4(x, h)
        return math.sin(math.radians(self.amplitude_deg)) * h_target, x

    def target(self, steps: NDArray[np.int64], start: NDArray[np.bool_],
               obs: NDArray[np.float32]) -> NDArray[np.float64]:
        raise NotImplementedError("ChaoticTilt keeps its Lorenz points in state; see _advance")


class ChaotifyingTilt(TiltTracker):
    """Chaos by state feedback (chaotification): the tilt target is a folded function of the
    torus's own measured world horizontal velocity v (m/s),

        h = sin(amplitude_deg) (sin(v_x / epsilon), sin(v_y / epsilon)),

    steered by the :class:`TiltTracker` law. This is the anticontrol of Wang & Chen (Int. J.
    Bifurcation Chaos 10, 2000): a bounded feedback u = A sin(x / epsilon) of a state x stretches
    (gain A / epsilon) and folds (the sine) the closed loop's trajectories, so that an otherwise
    regular system becomes chaotic. Here the loop is tilt -> glide -> lateral velocity -> tilt
    target: a change of v by pi epsilon (2.4 cm/s) turns the target from one side to the other.

    The torque is a function of the observation alone (no internal oscillator, no clock), so
    perturbing the torus is what diverges: the largest Lyapunov exponent of the closed loop is
    about 1.7 /s (``docs/baselines.md``), against about -0.7 /s for :class:`ChaoticTilt`, whose
    Lorenz target ignores the torus (its twins converge onto the same forced path). Defaults
    (14 deg, epsilon = 7.5 mm/s, chosen on seeds 5000-6199, not the held-out ones): lateral
    motion of about 1 D with a broad band around 0.3 Hz.
    """

    def __init__(self, amplitude_deg: float = 14.0, epsilon: float = 0.0075, kp: float = 10.0,
                 kd: float = 10.0, spin_damping: float = 3.0, control_dt: float = 0.025) -> None:
        super().__init__(kp, kd, spin_damping, control_dt)
        self.amplitude_deg = _finite("amplitude_deg", amplitude_deg, 0.0, 60.0)
        self.epsilon = _positive("epsilon", epsilon, " m/s")

    def target(self, steps: NDArray[np.int64], start: NDArray[np.bool_],
               obs: NDArray[np.float32]) -> NDArray[np.float64]:
        v = 0.25 * world_horizontal_velocity(obs)  # m/s
        return math.sin(math.radians(self.amplitude_deg)) * np.sin(v / self.epsilon)


_FACTORIES: dict[Heuristic, type[Controller]] = {
    Heuristic.ZERO: ZeroTorque,
    Heuristic.RANDOM: RandomTorque,
    Heuristic.PD: PDLeveler,
    Heuristic.SINUSOIDAL: SinusoidalTorque,
    Heuristic.ROTATING: RotatingTorque,
    Heuristic.CHAOTIC: ChaoticTorque,
    Heuristic.ZIGZAG_TILT: ZigzagTilt,
    Heuristic.SWING: SwingOscillator,
    Heuristic.CHAOTIC_TILT: ChaoticTilt,
    Heuristic.CHAOTIFYING_TILT: ChaotifyingTilt,
}


def make_heuristic(name: Heuristic | str, **kwargs: Any) -> Controller:
    """A heuristic by name (``Heuristic`` or its value, e.g. ``"pd"``), with constructor kwargs."""
    try:
        h = Heuristic(name)
    except ValueError:
        valid = ", ".join(repr(x.value) for x in Heuristic)
        raise ValueError(f"unknown heuristic {name!r}; valid names: {valid}") from None
    return _FACTORIES[h](**kwargs)


__all__ = [
    "Axis",
    "ChaosSource",
    "ChaoticTilt",
    "ChaoticTorque",
    "ChaotifyingTilt",
    "Controller",
    "Frame",
    "Heuristic",
    "OpenLoopTorque",
    "PDLeveler",
    "RandomTorque",
    "RotatingTorque",
    "SinusoidalTorque",
    "SwingOscillator",
    "TiltTracker",
    "ZeroTorque",
    "ZigzagTilt",
    "make_heuristic",
    "world_horizontal_velocity",
]
