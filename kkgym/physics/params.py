"""Physical parameters of the torus and the fluid (PHYSICS.md §1, §2, §5).

Everything is SI. :class:`TorusParams` is frozen and validated on construction; derived quantities are
properties, so a params object can never disagree with itself.  :meth:`TorusParams.pack` flattens it
into the float64 vector that the compiled kernel reads (indices in :class:`P`).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kkgym.physics.table import GXY_RANGE, g_xy, snap_to_range

#: Damping condition of (8): 6 ln(8/eps) - 13 > 0  <=>  eps < 8 exp(-13/6).
EPS_MAX_T3 = 8.0 * math.exp(-13.0 / 6.0)


class InertiaModel(enum.Enum):
    """Which moments of inertia to use (PHYSICS.md §3.1)."""

    #: Homogeneous solid torus: I3 = (m/4)(D^2 + 3d^2/4). Default.
    SOLID_TORUS = "solid_torus"
    #: The paper's printed I3 = (m/4)(D^2/2 + 3d^2/4); only to reproduce the paper's own numbers.
    PAPER = "paper"


class TorqueModel(enum.Enum):
    """Which viscous torque law to use (PHYSICS.md §3.2, §3.3)."""

    #: Eq. (8) for T3 and eq. (9) with Table 1 for T1,2, as printed. Default.
    PAPER = "paper"
    #: Leading-order slender-body theory: T3 = -4 pi^2 mu R^3 / (L-2), T1,2 = -4 pi^2 mu R^3 / (L-3/2).
    SLENDER_BODY = "slender_body"


class Model(enum.Enum):
    """Which equations of motion (docs/physics.md §2 and §10)."""

    #: The paper's eq. (1)-(2): isotropic added mass 1/2 m_f, no torque from translation. Default.
    PAPER = "paper"
    #: Kirchhoff's equations with the torus's anisotropic added mass (Munk moment), incidence-
    #: dependent drag, quasi-steady circulation and rotational damping (docs/physics.md §10).
    KIRCHHOFF = "kirchhoff"


class AddedMassModel(enum.Enum):
    """Which added-mass tensor the Kirchhoff model uses (kkgym.physics.added_mass)."""

    #: The exact potential flow around the torus, tabulated against d/D. Default.
    POTENTIAL = "potential"
    #: Slender-body strip theory: a33 = m_f, a11 = m_f / 2, A11 = m_f R^2 / 2.
    STRIP = "strip"


class CirculationModel(enum.Enum):
    """How the Kirchhoff model's quasi-steady circulation (lift) is closed (docs/physics.md §10.2):
    Andersen, Pesavento & Wang's plate terms, applied to the torus in one of two ways."""

    #: Blade-element (strip) integration of the plate terms over the tube, whose section is a
    #: circle of chord d: lift from incidence on the planform with the section average 1/2, lift from
    #: rocking with chord d. Default: the round tube binds little circulation.
    RING = "ring"
    #: The torus as a thin perforated disk: the plate terms on its planform, chord D + d (an upper
    #: bound of its circulation; the closure under which the disk-like regimes appear).
    DISK = "disk"
    #: No circulation forces.
    OFF = "off"


class MemoryMode(enum.Enum):
    """How the memory time tau of the Basset-like term B_U delta is chosen (PHYSICS.md §2)."""

    #: tau fixed (default: the gravitational time t_g).
    FIXED = "fixed"
    #: tau = elapsed time since release, so delta grows like sqrt(t).
    ELAPSED = "elapsed"


class P(enum.IntEnum):
    """Indices of the packed parameter vector read by the kernel (see :meth:`TorusParams.pack`)."""

    GAMMA = 0  # density ratio, -
    G = 1  # gravity, m/s^2
    I1 = 2  # kg m^2
    I3 = 3  # kg m^2
    C1 = 4  # N m s, T1,2 = -C1 * Omega_1,2
    C3 = 5  # N m s, T3 = -C3 * Omega_3
    BU = 6  # B_U, -
    DELTA_COEF = 7  # sqrt(nu / (pi D^2)), 1/sqrt(s): delta = DELTA_COEF * sqrt(tau)
    TAU = 8  # memory time, s; < 0 means "elapsed time"
    K_CIRC = 9  # Bryan force coefficient, -
    DRAG_AX = 10  # 0.5 rho_f C_ax A_ax / m_f, 1/m
    DRAG_IP = 11  # 0.5 rho_f C_ip A_ip / m_f, 1/m
    R = 12  # centre-line radius D/2, m
    r = 13  # tube radius d/2, m
    INV_M_FIXED = 14  # 1 / (gamma + 1/2 + B_U delta) for FIXED memory (unused when ELAPSED), -
    INV_I1 = 15  # 1 / I1, 1/(kg m^2)
    INV_I3 = 16  # 1 / I3, 1/(kg m^2)
    # The Kirchhoff model's (docs/physics.md §10); zero for the paper's model, whose kernel reads
    # only the 17 above.
    MODEL = 17  # 0 = PAPER, 1 = KIRCHHOFF
    K1 = 18  # in-plane added mass a11 / m_f, -
    K3 = 19  # axial added mass a33 / m_f, -
    INV_MU1 = 20  # 1 / (gamma + K1 + B_U delta), FIXED memory, -
    INV_MU3 = 21  # 1 / (gamma + K3 + B_U delta), FIXED memory, -
    MUNK = 22  # a33 - a11, kg: the Munk moment is -U x (M_a U)
    DJ = 23  # J1 - J3, kg m^2 (J = body inertia + added inertia)
    INV_J1 = 24  # 1 / (I1 + A11), 1/(kg m^2)
    INV_J3 = 25  # 1 / I3 (A33 = 0), 1/(kg m^2)
    LIFT_T = 26  # 0.5 rho_f C_T lift_area / m_f, 1/m: circulation from incidence
    LIFT_R = 27  # 0.5 rho_f C_R lift_chord A_ax / m_f, -: circulation from rocking
    ROT_U = 28  # pi rho_f C_rot d R^3, kg: rocking damping by the fall speed, N m s per m/s
    ROT_W = 29  # (4/3) rho_f C_rot d R^4, kg m^2: quadratic rocking damping, N m s^2
    STOKES_AX = 30  # 8 pi^2 mu R / (L m_f), 1/s: slender-body Stokes drag along the axis
    STOKES_IP = 31  # 6 pi^2 mu R / (L m_f), 1/s: slender-body Stokes drag in the plane


#: Entries the paper model's kernel reads (P.GAMMA .. P.INV_I3).
N_PAPER_PARAMS = 17
N_PARAMS = len(P)

#: Reference values of the Kirchhoff model's quasi-steady coefficients (docs/physics.md §10).
#: Andersen, Pesavento & Wang (J. Fluid Mech. 541, 65-90, 2005): translational and rotational
#: circulation of a falling plate, C_T = 1.2 and C_R = pi.
APW_C_T = 1.2
APW_C_R = math.pi


def _check_positive_finite(name: str, value: float) -> None:
    if not isinstance(value, (int, float, np.floating, np.integer)) or isinstance(value, bool):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} must be finite and > 0, got {value!r}; valid range (0, inf)")


def _check_nonneg_finite(name: str, value: float) -> None:
    if not isinstance(value, (int, float, np.floating, np.integer)) or isinstance(value, bool):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    if not math.isfinite(value) or value < 0.0:
        raise ValueError(f"{name} must be finite and >= 0, got {value!r}; valid range [0, inf)")


def _coerce_enum(name: str, value: Any, enum_type: type[enum.Enum]) -> enum.Enum:
    if isinstance(value, enum_type):
        return value
    try:
        return enum_type(value)
    except ValueError:
        valid = ", ".join(repr(m.value) for m in enum_type)
        raise ValueError(f"{name} must be one of {valid}, got {value!r}") from None


@dataclass(frozen=True)
class TorusParams:
    """A rigid torus in a quiescent fluid. All fields SI; defaults are PHYSICS.md §5's torus.

    Attributes:
        D: centre-line ("mean") diameter, m.
        d: tube (cross-section) diameter, m.
        gamma: density ratio rho_b / rho_f, -. Any value > 0 except 1 (neutrally buoyant).
        rho_f: fluid density, kg/m^3.
        nu: kinematic viscosity, m^2/s.
        g: gravitational acceleration, m/s^2.
        B_U: coefficient of the boundary-layer term B_U delta in (1), -.
        memory: FIXED memory time tau, or ELAPSED (tau = time since release).
        tau: memory time, s; ``None`` means the gravitational time t_g. Ignored when memory is ELAPSED.
        k_circ: Bryan circulation force F_circ = k_circ m_f g e3 (body axis 3), -.
        drag: quadratic form drag per body axis on (kkgym extension, not in the paper).
        C_ax: drag coefficient for motion along the symmetry axis, -.
        C_ip: drag coefficient for edge-on (in-plane) motion, -.
        inertia: SOLID_TORUS (true I3) or PAPER (the printed I3).
        torque_model: PAPER ((8), (9) with Table 1) or SLENDER_BODY.
        model: PAPER (the paper's equations, default) or KIRCHHOFF (docs/physics.md §10). The
            fields below apply to KIRCHHOFF only.
        added_mass: POTENTIAL (exact potential flow, default) or STRIP (strip theory).
        circulation: closure of the quasi-steady circulation (lift): RING (default), DISK or OFF.
        C_T: translational circulation coefficient (lift from incidence), -.
        C_R: rotational circulation coefficient (lift from rocking), -.
        C_rot: cross-flow drag coefficient of the tube in the rocking damping (strip theory), -;
            applied when ``drag`` is on.
    """

    D: float = 0.05
    d: float = 0.01
    gamma: float = 1.2
    rho_f: float = 1000.0
    nu: float = 1e-6
    g: float = 9.81
    B_U: float = 18.0
    memory: MemoryMode = MemoryMode.FIXED
    tau: float | None = None
    k_circ: float = 0.0
    drag: bool = True
    C_ax: float = 1.2
    C_ip: float = 1.0
    inertia: InertiaModel = InertiaModel.SOLID_TORUS
    torque_model: TorqueModel = TorqueModel.PAPER
    model: Model = Model.PAPER
    added_mass: AddedMassModel = AddedMassModel.POTENTIAL
    circulation: CirculationModel = CirculationModel.RING
    C_T: float = APW_C_T
    C_R: float = APW_C_R
    C_rot: float = 1.2

    def __post_init__(self) -> None:
        for name in ("D", "d", "gamma", "rho_f", "nu", "g"):
            _check_positive_finite(name, getattr(self, name))
        for name in ("B_U", "C_ax", "C_ip", "C_T", "C_R", "C_rot"):
            _check_nonneg_finite(name, getattr(self, name))
        if (
            isinstance(self.k_circ, (bool, np.bool_))
            or not isinstance(self.k_circ, (int, float, np.floating, np.integer))
            or not math.isfinite(self.k_circ)
        ):
            raise ValueError(f"k_circ must be a finite real number, got {self.k_circ!r}")
        if not isinstance(self.drag, (bool, np.bool_)):
            raise ValueError(f"drag must be True or False, got {self.drag!r}")
        object.__setattr__(self, "circulation",
                           _coerce_enum("circulation", self.circulation, CirculationModel))
        object.__setattr__(self, "model", _coerce_enum("model", self.model, Model))
        object.__setattr__(self, "added_mass",
                           _coerce_enum("added_mass", self.added_mass, AddedMassModel))
        object.__setattr__(self, "memory", _coerce_enum("memory", self.memory, MemoryMode))
        object.__setattr__(self, "inertia", _coerce_enum("inertia", self.inertia, InertiaModel))
        object.__setattr__(
            self, "torque_model", _coerce_enum("torque_model", self.torque_model, TorqueModel)
        )
        if self.tau is not None:
            _check_positive_finite("tau", self.tau)
        if self.gamma == 1.0:
            raise ValueError(
                "gamma must differ from 1 (a neutrally buoyant torus does not fall), got 1.0; "
                "valid range (0, 1) or (1, inf)"
            )
        eps = self.d / self.D
        if not eps < EPS_MAX_T3:
            raise ValueError(
                f"d/D must be < 8 exp(-13/6) = {EPS_MAX_T3:.4f} for the spin torque (8) to damp, "
                f"got d/D = {eps!r} (D={self.D!r}, d={self.d!r})"
            )
        if self.torque_model is TorqueModel.PAPER:
            x = snap_to_range(self.D / self.d - 1.0)
            lo, hi = GXY_RANGE
            if not lo <= x <= hi:
                raise ValueError(
                    f"D/d - 1 must lie in Table 1's range [{lo}, {hi}] for torque_model='paper', "
                    f"got D/d - 1 = {x!r} (D={self.D!r}, d={self.d!r})"
                )
        # Extreme but individually valid inputs can still under- or overflow what the model needs
        # (a 1e-100 m torus has zero mass in float64): refuse them here, not as a ZeroDivisionError.
        derived = {"m_f": self.m_f, "I1": self.I1, "I3": self.I3, "c1": self.c1, "c3": self.c3,
                   "t_g": self.t_g}
        if self.model is Model.KIRCHHOFF:
            derived["J1"] = self.J1
        for key, val in derived.items():
            if not (math.isfinite(val) and val > 0.0):
                raise ValueError(
                    f"D={self.D!r}, d={self.d!r}, gamma={self.gamma!r}, rho_f={self.rho_f!r}, "
                    f"nu={self.nu!r}, g={self.g!r} give {key} = {val!r}, outside float64's range "
                    "for this model; choose a torus and fluid of physical size"
                )

    # ----- geometry ---------------------------------------------------------------------------
    @property
    def eps(self) -> float:
        """Slenderness d/D, -."""
        return self.d / self.D

    @property
    def R(self) -> float:
        """Centre-line radius D/2, m."""
        return self.D / 2.0

    @property
    def r(self) -> float:
        """Tube radius d/2, m."""
        return self.d / 2.0

    @property
    def L(self) -> float:
        """ln(8/eps), -."""
        return math.log(8.0 / self.eps)

    @property
    def volume(self) -> float:
        """V = pi^2 D d^2 / 4, m^3."""
        return math.pi**2 * self.D * self.d**2 / 4.0

    @property
    def m_f(self) -> float:
        """Displaced fluid mass, kg."""
        return self.rho_f * self.volume

    @property
    def m(self) -> float:
        """Body mass gamma m_f, kg."""
        return self.gamma * self.m_f

    @property
    def mu(self) -> float:
        """Dynamic viscosity rho_f nu, Pa s."""
        return self.rho_f * self.nu

    # ----- inertia (PHYSICS.md §2, §3.1) --------------------------------------------------------
    @property
    def I1(self) -> float:
        """Moment of inertia about a diameter, (m/4)(D^2/2 + 5d^2/8), kg m^2."""
        return self.m / 4.0 * (self.D**2 / 2.0 + 5.0 * self.d**2 / 8.0)

    @property
    def I3(self) -> float:
        """Moment of inertia about the symmetry axis, kg m^2.

        SOLID_TORUS: (m/4)(D^2 + 3d^2/4); PAPER: the printed (m/4)(D^2/2 + 3d^2/4).
        """
        if self.inertia is InertiaModel.PAPER:
            return self.m / 4.0 * (self.D**2 / 2.0 + 3.0 * self.d**2 / 4.0)
        return self.m / 4.0 * (self.D**2 + 3.0 * self.d**2 / 4.0)

    # ----- viscous torques ----------------------------------------------------------------------
    @property
    def g_xy(self) -> float:
        """Goren & O'Neill's torque coefficient of Table 1 at D/d - 1 (PCHIP in log), -."""
        return g_xy(self.D / self.d - 1.0)

    @property
    def c1(self) -> float:
        """T1,2 = -c1 Omega_1,2, N m s. PAPER: eq. (9) as printed, g_xy 8 pi mu D^3."""
        if self.torque_model is TorqueModel.SLENDER_BODY:
            return 4.0 * math.pi**2 * self.mu * self.R**3 / (self.L - 1.5)
        return self.g_xy * 8.0 * math.pi * self.mu * self.D**3

    @property
    def c3(self) -> float:
        """T3 = -c3 Omega_3, N m s. PAPER: eq. (8), 4 pi^2 mu d^2 D (6L - 13) / (4 (L - 2))."""
        L = self.L
        if self.torque_model is TorqueModel.SLENDER_BODY:
            return 4.0 * math.pi**2 * self.mu * self.R**3 / (L - 2.0)
        return 4.0 * math.pi**2 * self.mu * self.d**2 * self.D * (6.0 * L - 13.0) / (4.0 * (L - 2.0))

    @property
    def omega1(self) -> float:
        """Damping rate c1 / I1 of Omega_1,2, 1/s."""
        return self.c1 / self.I1

    @property
    def omega3(self) -> float:
        """Damping rate c3 / I3 of Omega_3, eq. (13), 1/s."""
        return self.c3 / self.I3

    @property
    def kappa(self) -> float:
        """(I1 - I3) / I1, the precession factor of PHYSICS.md §4.2, -."""
        return (self.I1 - self.I3) / self.I1

    # ----- translation (eq. (1)) ----------------------------------------------------------------
    @property
    def t_g(self) -> float:
        """Gravitational time sqrt(D / (|gamma - 1| g)), s."""
        return math.sqrt(self.D / (abs(self.gamma - 1.0) * self.g))

    @property
    def tau_eff(self) -> float:
        """The fixed memory time in use, s (t_g unless tau is given). Meaningless when ELAPSED."""
        return self.t_g if self.tau is None else float(self.tau)

    def delta_at(self, t: float) -> float:
        """Dimensionless Stokes layer delta = sqrt(nu tau / (pi D^2)) at time t since release, -."""
        tau = t if self.memory is MemoryMode.ELAPSED else self.tau_eff
        return math.sqrt(self.nu * max(tau, 0.0) / (math.pi * self.D**2))

    @property
    def delta(self) -> float:
        """delta for the FIXED memory time, -."""
        return self.delta_at(self.tau_eff)

    @property
    def added_mass_factor(self) -> float:
        """gamma + 1/2 + B_U delta, the factor of dU/dt in (1) (FIXED memory), -."""
        return self.gamma + 0.5 + self.B_U * self.delta

    @property
    def A(self) -> float:
        """A = gamma / (gamma + 1/2 + B_U delta) of (1), -."""
        return self.gamma / self.added_mass_factor

    @property
    def initial_acceleration(self) -> float:
        """|f| at rest with no extra force: |gamma - 1| g / (gamma + 1/2 + B_U delta), m/s^2."""
        return abs(self.gamma - 1.0) * self.g / self.added_mass_factor

    @property
    def Ga(self) -> float:
        """Galileo number sqrt(g D^3 |1 - gamma|) / nu, -."""
        return math.sqrt(self.g * self.D**3 * abs(1.0 - self.gamma)) / self.nu

    @property
    def T_g(self) -> float:
        """Torque scale m_f |gamma - 1| g D, N m."""
        return self.m_f * abs(self.gamma - 1.0) * self.g * self.D

    @property
    def A_ax(self) -> float:
        """Projected area seen along the axis, pi D d, m^2."""
        return math.pi * self.D * self.d

    @property
    def A_ip(self) -> float:
        """Projected area seen edge-on, D d + pi d^2 / 4, m^2."""
        return self.D * self.d + math.pi * self.d**2 / 4.0

    @property
    def terminal_speed_axial(self) -> float:
        """Speed of a flat (axis vertical) fall where drag balances (gamma-1) m_f g, m/s (inf if no drag)."""
        if not self.drag or self.C_ax == 0.0:
            return math.inf
        return math.sqrt(
            2.0 * abs(self.gamma - 1.0) * self.m_f * self.g / (self.rho_f * self.C_ax * self.A_ax)
        )

    # ----- the Kirchhoff model (docs/physics.md §10) ------------------------------------------------
    @property
    def added_mass_coefficients(self) -> tuple[float, float, float]:
        """(k3, k1, j1) = (a33/m_f, a11/m_f, A11/(m_f R^2)) of the ``added_mass`` option, -."""
        from kkgym.physics.added_mass import STRIP_THEORY, potential_coefficients

        if self.added_mass is AddedMassModel.STRIP:
            return STRIP_THEORY
        return potential_coefficients(self.eps)

    @property
    def a33(self) -> float:
        """Added mass for translation along the symmetry axis (broadside), kg."""
        return self.added_mass_coefficients[0] * self.m_f

    @property
    def a11(self) -> float:
        """Added mass for translation in the torus's plane (edgewise), kg."""
        return self.added_mass_coefficients[1] * self.m_f

    @property
    def A11(self) -> float:
        """Added moment of inertia about a diameter (rocking), kg m^2 (about the axis: 0)."""
        return self.added_mass_coefficients[2] * self.m_f * self.R**2

    @property
    def J1(self) -> float:
        """Rocking inertia of body and fluid, I1 + A11, kg m^2."""
        return self.I1 + self.A11

    @property
    def J3(self) -> float:
        """Spin inertia I3: spinning about its axis a body of revolution moves no ideal fluid, kg m^2."""
        return self.I3

    def kirchhoff_masses(self, t: float = 0.0) -> tuple[float, float]:
        """(M1, M3): the translational mass matrix diag(M1, M1, M3) = m + M_a + B_U delta m_f of the
        Kirchhoff model at time t since release (the memory term, isotropic), kg."""
        b = self.B_U * self.delta_at(t) * self.m_f
        return self.m + self.a11 + b, self.m + self.a33 + b

    def munk_frequency(self, speed: float) -> float:
        """Small-angle frequency of the ideal Kirchhoff rocking about a broadside translation at
        ``speed`` m/s (no gravity, no dissipation), rad/s: omega^2 = P^2 (1/M1 - 1/M3) / J1 with
        P = M3 speed (docs/physics.md §10.3); at release for ELAPSED memory."""
        m1, m3 = self.kirchhoff_masses()
        p = m3 * speed
        return math.sqrt(p * p * (1.0 / m1 - 1.0 / m3) / self.J1)

    @property
    def stokes_drag(self) -> tuple[float, float]:
        """Viscous (Stokes) resistance of a slender ring to translation along its axis and in its
        plane, N s/m, to leading order in 1/L (resistive-force theory: normal and tangential
        coefficients 4 pi mu / L and 2 pi mu / L per length, the method of Johnson & Wu 1979):
        8 pi^2 mu R / L and 6 pi^2 mu R / L. The Kirchhoff model adds them to the quadratic drag, so
        that the drag tends to Stokes's at low Reynolds numbers."""
        c = math.pi**2 * self.mu * self.R / self.L
        return 8.0 * c, 6.0 * c

    @property
    def lift_area(self) -> float:
        """Area on which the lift from incidence acts, m^2: the planform A_ax (DISK), half of it
        (RING: the blade-element average over the tube at broadside incidence), 0 (OFF)."""
        if self.circulation is CirculationModel.DISK:
            return self.A_ax
        if self.circulation is CirculationModel.RING:
            return 0.5 * self.A_ax
        return 0.0

    @property
    def lift_chord(self) -> float:
        """Chord of the lift from rocking, m (the force is 1/2 rho_f C_R chord A_ax Omega x U):
        D + d (DISK), d/2 (RING: the blade-element integral 1/2 rho_f C_R pi R d^2 of sections of
        chord d), 0 (OFF)."""
        if self.circulation is CirculationModel.DISK:
            return self.D_outer
        if self.circulation is CirculationModel.RING:
            return 0.5 * self.d
        return 0.0

    @property
    def D_outer(self) -> float:
        """Outer diameter D + d, m."""
        return self.D + self.d

    @property
    def I_star(self) -> float:
        """Dimensionless moment of inertia I1 / (rho_f (D + d)^5), as Field et al.'s I* of a disk
        (I / (rho_f diameter^5)) with the outer diameter, -."""
        return self.I1 / (self.rho_f * self.D_outer**5)

    # ----- kernel interface ---------------------------------------------------------------------
    def pack(self) -> NDArray[np.float64]:
        """The float64 vector of length ``N_PARAMS`` that the kernel reads (indices :class:`P`)."""
        p = np.zeros(N_PARAMS, dtype=np.float64)
        p[P.GAMMA] = self.gamma
        p[P.G] = self.g
        p[P.I1] = self.I1
        p[P.I3] = self.I3
        p[P.C1] = self.c1
        p[P.C3] = self.c3
        p[P.BU] = self.B_U
        p[P.DELTA_COEF] = math.sqrt(self.nu / (math.pi * self.D**2))
        p[P.TAU] = -1.0 if self.memory is MemoryMode.ELAPSED else self.tau_eff
        p[P.K_CIRC] = self.k_circ
        if self.drag:
            p[P.DRAG_AX] = 0.5 * self.rho_f * self.C_ax * self.A_ax / self.m_f
            p[P.DRAG_IP] = 0.5 * self.rho_f * self.C_ip * self.A_ip / self.m_f
        p[P.R] = self.R
        p[P.r] = self.r
        p[P.INV_M_FIXED] = 1.0 / self.added_mass_factor
        p[P.INV_I1] = 1.0 / self.I1
        p[P.INV_I3] = 1.0 / self.I3
        if self.model is Model.KIRCHHOFF:
            k3, k1, _ = self.added_mass_coefficients
            b = self.B_U * self.delta
            p[P.MODEL] = 1.0
            p[P.K1] = k1
            p[P.K3] = k3
            p[P.INV_MU1] = 1.0 / (self.gamma + k1 + b)
            p[P.INV_MU3] = 1.0 / (self.gamma + k3 + b)
            p[P.MUNK] = self.a33 - self.a11
            p[P.DJ] = self.J1 - self.J3
            p[P.INV_J1] = 1.0 / self.J1
            p[P.INV_J3] = 1.0 / self.J3
            p[P.LIFT_T] = 0.5 * self.rho_f * self.C_T * self.lift_area / self.m_f
            p[P.LIFT_R] = 0.5 * self.rho_f * self.C_R * self.lift_chord * self.A_ax / self.m_f
            if self.drag:
                p[P.ROT_U] = math.pi * self.rho_f * self.C_rot * self.d * self.R**3
                p[P.ROT_W] = 4.0 / 3.0 * self.rho_f * self.C_rot * self.d * self.R**4
                p[P.STOKES_AX] = self.stokes_drag[0] / self.m_f
                p[P.STOKES_IP] = self.stokes_drag[1] / self.m_f
        return p

    def replace(self, **changes: Any) -> TorusParams:
        """A copy with some fields changed (validated again)."""
        names = {f.name for f in fields(self)}
        for key in changes:
            if key not in names:
                raise ValueError(f"unknown TorusParams field {key!r}; valid fields: {sorted(names)}")
        return replace(self, **changes)

    def summary(self) -> dict[str, float]:
        """Derived quantities by name (SI), for docs and logs."""
        return {
            "eps": self.eps,
            "L": self.L,
            "V": self.volume,
            "m_f": self.m_f,
            "m": self.m,
            "I1": self.I1,
            "I3": self.I3,
            "g_xy": self.g_xy if self.torque_model is TorqueModel.PAPER else float("nan"),
            "c1": self.c1,
            "c3": self.c3,
            "c1/I1": self.omega1,
            "c3/I3": self.omega3,
            "t_g": self.t_g,
            "delta": self.delta,
            "B_U*delta": self.B_U * self.delta,
            "A": self.A,
            "initial_acceleration": self.initial_acceleration,
            "Ga": self.Ga,
            "T_g": self.T_g,
            "terminal_speed_axial": self.terminal_speed_axial,
        }


#: Named presets. "default" is PHYSICS.md §5's torus; the "vetchanin_*" ones (named by outer
#: diameter D + d) are the solid
#: polyurethane tori of Vetchanin & Gladkov (2018): rho_b = 1100 kg/m^3 in water, d = 3 cm; the
#: "kirchhoff*" ones are on the Kirchhoff model.
PRESETS: dict[str, TorusParams] = {
    "default": TorusParams(),
    "vetchanin_10cm": TorusParams(D=0.07, d=0.03, gamma=1.1),
    "vetchanin_12cm": TorusParams(D=0.09, d=0.03, gamma=1.1),
    "vetchanin_15cm": TorusParams(D=0.12, d=0.03, gamma=1.1),
    "paper": TorusParams(drag=False, inertia=InertiaModel.PAPER),
    # The Kirchhoff model (docs/physics.md §10): the default torus, which falls steadily broadside;
    # and three of the regime map's cells (§10.6) under the DISK closure, D = 5 cm, d = 1 cm, at
    # Ga = 1e5 (nu from Ga = sqrt(g D^3 (gamma - 1)) / nu), whose uncontrolled falls spiral
    # (a zigzag from a release in a plane of symmetry), tumble, and tumble chaotically.
    "kirchhoff": TorusParams(model=Model.KIRCHHOFF),
    "kirchhoff_spiral": TorusParams(gamma=4.0, nu=math.sqrt(9.81 * 0.05**3 * 3.0) / 1e5,
                                    model=Model.KIRCHHOFF, circulation=CirculationModel.DISK),
    "kirchhoff_tumbling": TorusParams(gamma=7.0, nu=math.sqrt(9.81 * 0.05**3 * 6.0) / 1e5,
                                      model=Model.KIRCHHOFF, circulation=CirculationModel.DISK),
    "kirchhoff_chaotic": TorusParams(gamma=13.0, nu=math.sqrt(9.81 * 0.05**3 * 12.0) / 1e5,
                                     model=Model.KIRCHHOFF, circulation=CirculationModel.DISK),
}


def preset(name: str) -> TorusParams:
    """The preset of that name (see :data:`PRESETS`)."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {name!r}") from None
