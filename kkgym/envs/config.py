"""Validated configuration of the falling-torus environments, and what follows from it.

:class:`EnvConfig` holds every constructor argument of :class:`~kkgym.envs.FallingTorusEnv` (and of
the vector env) as a frozen dataclass, validated on construction: a typo'd keyword is a ``TypeError``
from the dataclass, a bad value a ``ValueError`` naming the argument, its value and the valid range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kkgym.envs.layout import N_OBS
from kkgym.envs.noise import NOISE_CLIP
from kkgym.envs.tasks import TaskSpec, as_task
from kkgym.envs.tasks.registry import DEFAULT_TASK
from kkgym.physics.params import Model, TorusParams, preset

Range = tuple[float, float]

#: Observation scales (observation = quantity / scale): documented in the env docstring.
V_SCALE = 0.25  # m/s, about the settling speed of the default torus plus margin
W_SCALE = 5.0  # rad/s


def _num(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def real_in(name: str, value: Any, lo: float = -math.inf, hi: float = math.inf) -> float:
    """``value`` as a float if it is a real number in [lo, hi]; else ValueError naming ``name``."""
    v = _num(name, value)
    if not lo <= v <= hi:
        raise ValueError(f"{name} must lie in [{lo}, {hi}], got {value!r}")
    return v


def _positive(name: str, value: Any) -> float:
    v = _num(name, value)
    if not v > 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}; valid range (0, inf)")
    return v


def _nonneg(name: str, value: Any) -> float:
    v = _num(name, value)
    if v < 0.0:
        raise ValueError(f"{name} must be >= 0, got {value!r}; valid range [0, inf)")
    return v


def _range(name: str, value: Any, lo: float, hi: float) -> Range | None:
    if value is None:
        return None
    try:
        a, b = value
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be None or a (low, high) pair, got {value!r}") from None
    a = _num(f"{name}[0]", a)
    b = _num(f"{name}[1]", b)
    if not (lo <= a <= b <= hi):
        raise ValueError(
            f"{name} must satisfy {lo} <= low <= high <= {hi}, got {value!r}"
        )
    return (a, b)


@dataclass(frozen=True)
class EnvConfig:
    """Every argument of the falling-torus environments (units SI unless the name says otherwise).

    See the Arguments table of :class:`kkgym.envs.FallingTorusEnv` for the meaning of each field.
    """

    params: TorusParams | str = "default"
    task: TaskSpec | str = DEFAULT_TASK
    control_dt: float = 0.025
    substeps: int = 3
    release_height: float = 1.0
    max_tilt_deg: float = 60.0
    max_omega: float = 0.5
    max_spin: float = 3.0
    max_torque: float | None = None
    torque_fraction: float = 0.01
    disturbance: float = 0.2
    disturbance_tau: float = 0.5
    obs_noise: float = 0.0
    gamma_range: Range | None = None
    eps_range: Range | None = None
    D_range: Range | None = None
    max_episode_time: float = 20.0
    success_tilt_deg: float = 5.0
    render_mode: str | None = None
    _nominal: TorusParams = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        p = self.params
        if isinstance(p, str):
            p = preset(p)
        elif not isinstance(p, TorusParams):
            raise ValueError(f"params must be a TorusParams or a preset name, got {p!r}")
        object.__setattr__(self, "_nominal", p)
        if not isinstance(self.task, (str, TaskSpec)):
            raise ValueError(f"task must be a Task or its name, got {self.task!r}")
        object.__setattr__(self, "task", as_task(self.task))  # ValueError naming the valid ones
        _positive("control_dt", self.control_dt)
        if (
            isinstance(self.substeps, bool)
            or not isinstance(self.substeps, (int, np.integer))
            or not 1 <= self.substeps <= 10_000
        ):
            raise ValueError(f"substeps must be an integer in [1, 10000], got {self.substeps!r}")
        _positive("release_height", self.release_height)
        # With eps_range or D_range set the nominal torus is never released; the corners are
        # checked below instead.
        lowest = p.R + p.r if self.D_range is None and self.eps_range is None else 0.0
        if not self.release_height > lowest:
            raise ValueError(
                f"release_height must be > R + r = {lowest!r} m (the torus must start above the "
                f"bottom), got {self.release_height!r}"
            )
        t = _num("max_tilt_deg", self.max_tilt_deg)
        if not 0.0 <= t <= 90.0:
            raise ValueError(f"max_tilt_deg must lie in [0, 90], got {self.max_tilt_deg!r}")
        _nonneg("max_omega", self.max_omega)
        _nonneg("max_spin", self.max_spin)
        if self.max_torque is not None:
            _nonneg("max_torque", self.max_torque)
        _nonneg("torque_fraction", self.torque_fraction)
        _nonneg("disturbance", self.disturbance)
        _positive("disturbance_tau", self.disturbance_tau)
        _nonneg("obs_noise", self.obs_noise)
        object.__setattr__(self, "gamma_range", _range("gamma_range", self.gamma_range, 1e-3, 1e3))
        object.__setattr__(self, "eps_range", _range("eps_range", self.eps_range, 0.0, 1.0))
        object.__setattr__(self, "D_range", _range("D_range", self.D_range, 0.0, 1e3))
        if self.gamma_range is not None and self.gamma_range[0] <= 1.0 <= self.gamma_range[1]:
            raise ValueError(
                f"gamma_range must not contain 1 (a neutrally buoyant torus does not fall), "
                f"got {self.gamma_range!r}"
            )
        _positive("max_episode_time", self.max_episode_time)
        s = _num("success_tilt_deg", self.success_tilt_deg)
        if not 0.0 < s <= 90.0:
            raise ValueError(f"success_tilt_deg must lie in (0, 90], got {self.success_tilt_deg!r}")
        if self.render_mode not in (None, "rgb_array", "human"):
            raise ValueError(
                f"render_mode must be None, 'rgb_array' or 'human', got {self.render_mode!r}"
            )
        # Every corner of the randomization box must be a valid torus, and start above the bottom.
        for c in self.corner_params():
            if not self.release_height > c.R + c.r:
                raise ValueError(
                    f"release_height must be > R + r = {c.R + c.r!r} m for every randomized torus, "
                    f"got {self.release_height!r}"
                )

    # ----- derived ----------------------------------------------------------------------------
    @property
    def spec(self) -> TaskSpec:
        """The task (``task`` after validation, always a TaskSpec)."""
        return self.task  # type: ignore[return-value]

    @property
    def nominal(self) -> TorusParams:
        """The torus before domain randomization."""
        return self._nominal

    @property
    def randomized(self) -> bool:
        return any(r is not None for r in (self.gamma_range, self.eps_range, self.D_range))

    @property
    def torque_bound(self) -> float:
        """Maximum control torque per body axis for the nominal torus, N m."""
        return self.torque_bound_for(self.nominal)

    def torque_bound_for(self, params: TorusParams) -> float:
        """Maximum control torque per body axis for an episode's torus, N m: ``max_torque`` when
        given, else torque_fraction * T_g of that torus, so that the actuator scales with the body
        under domain randomization (a fixed bound would spin a small torus up without limit)."""
        if self.max_torque is not None:
            return float(self.max_torque)
        return self.torque_fraction * params.T_g

    @property
    def h(self) -> float:
        """Integrator substep, s."""
        return self.control_dt / self.substeps

    def sample_params(self, rng: np.random.Generator) -> TorusParams:
        """A torus drawn uniformly from the randomization ranges (always three draws, in order)."""
        return self.params_from_uniforms(rng.random(3))

    def params_from_uniforms(self, u: Any) -> TorusParams:
        """The torus at uniforms u (3,) in [0, 1) of the randomization ranges (gamma, eps, D)."""
        p = self.nominal
        if not self.randomized:
            return p
        gamma = p.gamma if self.gamma_range is None else _lerp(self.gamma_range, u[0])
        eps = p.eps if self.eps_range is None else _lerp(self.eps_range, u[1])
        D = p.D if self.D_range is None else _lerp(self.D_range, u[2])
        return p.replace(gamma=gamma, D=D, d=eps * D)

    def corner_params(self) -> list[TorusParams]:
        """The tori at the corners of the randomization box (validated), or just the nominal one."""
        p = self.nominal
        gs = (p.gamma,) if self.gamma_range is None else self.gamma_range
        es = (p.eps,) if self.eps_range is None else self.eps_range
        Ds = (p.D,) if self.D_range is None else self.D_range
        out = []
        for g in gs:
            for e in es:
                for D in Ds:
                    try:
                        out.append(p.replace(gamma=g, D=D, d=e * D))
                    except ValueError as err:
                        given = [n for n in ("gamma_range", "eps_range", "D_range")
                                 if getattr(self, n) is not None]
                        raise ValueError(
                            f"{' / '.join(given)} reach an invalid torus at the corner gamma={g!r}, "
                            f"eps={e!r}, D={D!r}: {err}"
                        ) from None
        return out

    def observation_bounds(self) -> NDArray[np.float32]:
        """Upper bounds of the scaled observation that no reachable state exceeds (the lower bounds
        are their negatives, except the height's: :meth:`observation_low`).

        The speed, in-plane and spin rates are those of :meth:`reachable` at the episode's time
        limit, worst case over the randomization box; the centre rises at most at the speed bound;
        the truncated noise goes on top.
        """
        t = self.max_episode_time + self.control_dt
        v_max, w12_max, w3_max = self.reachable(t)
        noise = NOISE_CLIP * self.obs_noise
        z_max = (self.release_height + v_max * t) / self.release_height
        hi = np.empty(N_OBS, dtype=np.float64)
        hi[0:3] = v_max / V_SCALE
        hi[3:5] = w12_max / W_SCALE
        hi[5] = w3_max / W_SCALE
        hi[6:12] = 1.0
        hi[12] = z_max
        hi = hi * (1.0 + 1e-6) + noise + 1e-6
        return hi.astype(np.float32)

    def observation_low(self) -> NDArray[np.float32]:
        """Lower bounds of the scaled observation: ``-observation_bounds()``, except the height's,
        which is 0 (the centre is at least r above the bottom until contact ends the episode) less
        the truncated noise."""
        lo = -self.observation_bounds()
        noise = NOISE_CLIP * self.obs_noise
        lo[12] = -(noise + 1e-6) if noise > 0.0 else 0.0
        return lo

    def reachable(self, t: float, params: TorusParams | None = None) -> tuple[float, float, float]:
        """Bounds on (|U| m/s, |(Omega1, Omega2)| rad/s, |Omega3| rad/s) at time ``t`` (s) of any
        episode: of a torus ``params``, or (None) of every torus of the randomization box.

        From any start the env allows (|U0| <= V0_BOUND, |Omega0| <= :attr:`omega0_bound`) and any
        torque it applies (per axis, the bound u = torque bound x (1 + NOISE_CLIP x disturbance)):

        - Speed. In (1), dU/dt = f - A Omega x U, the A Omega x U term only turns U, so
          d|U|/dt = U.f / |U|. Gravity, buoyancy and circulation give at most
          G = (|Gamma - 1| + |k_circ|) g, the drag takes DAX |v3|^3 + DIP |U_ip|^3 >= k |U|^3,
          k = min(DAX, DIP) / sqrt(2) (DAX, DIP the kernel's drag rates), and both are divided by
          Gamma + 1/2 + B_U delta >= Gamma + 1/2. So |U| <= |U0| + a t with a = G / (Gamma + 1/2), and
          |U| never rises above max(|U0|, sqrt(G / k)), the speed where the least drag balances the
          largest force (a torus falling edge-on comes within 2^(1/4) of it).
        - Rates. With I1 = I2 the gyroscopic terms do not change |(Omega1, Omega2)|:
          I1 d|Omega12|/dt <= -c1 |Omega12| + sqrt(2) u, and I3 dOmega3/dt = -c3 Omega3 + u3 exactly,
          so each grows at most linearly (u / I) and never beyond the rate where the viscous torque
          (8) or (9) balances the largest torque, max(start, u / c).

        Over the box, each rate (a, G / k, u / I, u / c) is taken at its largest among the box's
        corners: each is monotone in Gamma, eps and D separately (u / c1 in eps because Table 1's
        g_xy falls more slowly than eps^2 grows: d ln g_xy / d ln(D/d) > -2 over the table, tested),
        so the corners hold its extremes. A margin of 1 % covers the integrator's error.

        A Kirchhoff-model torus (``TorusParams(model="kirchhoff")``) has no such rate bounds (the
        Munk moment and the circulation couple translation and rotation): its bounds are
        :meth:`_kirchhoff_bounds`' energy bound, the same for both rates, and a box of such tori
        takes the largest over its corners.
        """
        if params is not None and params.model is not Model.PAPER:
            v_k, w_k = self._kirchhoff_bounds(params, t)
            return v_k, w_k, w_k
        if params is None and any(c.model is not Model.PAPER for c in self.corner_params()):
            each = [self.reachable(t, c) for c in self.corner_params()]
            return (max(e[0] for e in each), max(e[1] for e in each), max(e[2] for e in each))
        a, v_stat2, w12_lin, w12_stat, w3_lin, w3_stat = (
            self._terms(params) if params is not None else self._box_terms())
        v0, w0 = V0_BOUND, self.omega0_bound
        m = 1.0 + BOUND_MARGIN
        v = min(v0 + a * t, max(v0, math.sqrt(v_stat2) * m))
        w12 = min(w0 + w12_lin * t, max(w0, w12_stat * m))
        w3 = min(w0 + w3_lin * t, max(w0, w3_stat * m))
        return v, w12, w3

    @property
    def omega0_bound(self) -> float:
        """Largest initial |Omega| the bounds allow (random draws and reset options), rad/s."""
        return math.hypot(self.max_omega, self.max_spin)

    def check_episode_params(self, params: TorusParams) -> None:
        """Raise ValueError if a torus given in ``reset(options=...)`` could leave the observation
        bounds (they were derived for the randomization box)."""
        if params.model is Model.PAPER and self.nominal.model is Model.PAPER:
            mine: tuple[float, ...] = self._terms(params)
            box: tuple[float, ...] = self._box_terms()
        else:  # a Kirchhoff torus on either side: compare the bounds themselves
            t = self.max_episode_time + self.control_dt
            mine, box = self.reachable(t, params), self.reachable(t)
        if not all(m <= b * (1 + 1e-12) for m, b in zip(mine, box, strict=True)):
            raise ValueError(
                "options['params'] must not reach beyond the observation bounds, which were derived "
                "from the randomization box's corners: its acceleration, drag-limited speed and its "
                "torque per moment of inertia and per viscous damping coefficient must not exceed "
                f"theirs; got {params!r}; widen gamma_range / eps_range / D_range to allow it"
            )

    def _terms(self, c: TorusParams) -> tuple[float, float, float, float, float, float]:
        """The rates of a torus that :meth:`reachable` bounds with (each: larger is wider):
        (a m/s^2, (G / k) m^2/s^2 (inf without drag), u12 / I1 rad/s^2, u12 / c1 rad/s,
        u3 / I3 rad/s^2, u3 / c3 rad/s)."""
        G = (abs(c.gamma - 1.0) + abs(c.k_circ)) * c.g
        k = 0.0
        if c.drag:  # the kernel's drag rates DAX, DIP (TorusParams.pack)
            dax = 0.5 * c.rho_f * c.C_ax * c.A_ax / c.m_f
            dip = 0.5 * c.rho_f * c.C_ip * c.A_ip / c.m_f
            k = min(dax, dip) / math.sqrt(2.0)
        u3 = self.torque_bound_for(c) * (1.0 + NOISE_CLIP * self.disturbance)
        u12 = math.sqrt(2.0) * u3
        return (G / (c.gamma + 0.5), G / k if k > 0.0 else math.inf,
                u12 / c.I1, u12 / c.c1, u3 / c.I3, u3 / c.c3)

    def _box_terms(self) -> tuple[float, ...]:
        """:meth:`_terms` at their largest over the randomization box's corners."""
        corners = [self._terms(c) for c in self.corner_params()]
        return tuple(max(c[j] for c in corners) for j in range(len(corners[0])))

    def _kirchhoff_bounds(self, c: TorusParams, t: float) -> tuple[float, float]:
        """(|U| bound m/s, |Omega| bound rad/s) over a time t of a Kirchhoff-model torus c
        (:meth:`reachable`'s bounds are the paper model's). By docs/physics.md §10: its kinetic energy
        E = (U.MU + Omega.J Omega)/2 gains power only from buoyancy and Bryan's force (at most
        W |U|, W = (|gamma - 1| + |k_circ|) m_f g) and from the torque (at most |u| |Omega|): drag
        and damping take energy, the circulation forces do none. With |U| <= sqrt(2E/M_min) and
        |Omega| <= sqrt(2E/J_min), sqrt(E) grows at most at c = (W sqrt(2/M_min) + |u|
        sqrt(2/J_min)) / 2; with ELAPSED memory the growing mass adds at most a factor
        exp((M(t) - M(0)) / (2 M_min(0)))."""
        m1, m3 = c.kirchhoff_masses(0.0)
        n1, n3 = c.kirchhoff_masses(t)
        m_min, m_max = min(m1, m3), max(m1, m3)
        j_min, j_max = min(c.J1, c.J3), max(c.J1, c.J3)
        w_force = (abs(c.gamma - 1.0) + abs(c.k_circ)) * c.m_f * c.g
        u_max = math.sqrt(3.0) * self.torque_bound_for(c) * (1.0 + NOISE_CLIP * self.disturbance)
        s0 = math.sqrt(0.5 * m_max * V0_BOUND**2 + 0.5 * j_max * self.omega0_bound**2)
        rate = 0.5 * (w_force * math.sqrt(2.0 / m_min) + u_max * math.sqrt(2.0 / j_min))
        s = (s0 + rate * t) * math.exp((max(n1, n3) - m_max) / (2.0 * m_min))
        return math.sqrt(2.0 / m_min) * s, math.sqrt(2.0 / j_min) * s


#: Relative margin on the stationary bounds of EnvConfig.reachable, for the integrator's error.
BOUND_MARGIN = 0.01


#: Largest initial speed a reset option may set, m/s (part of the observation bounds).
V0_BOUND = V_SCALE


def _lerp(r: Range, u: float) -> float:
    return r[0] + (r[1] - r[0]) * float(u)
