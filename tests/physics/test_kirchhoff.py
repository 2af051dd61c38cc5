"""The Kirchhoff model (docs/physics.md §10): Kirchhoff's integrals, the step order, the Munk moment
against its closed-form pendulum, the quasi-steady forces' structure, the batch paths, landing, and
the vetchanin tori landing flat."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from kkgym.physics import closed_form as cf
from kkgym.physics import kernel, reference, simulate
from kkgym.physics.params import CirculationModel, Model, P, TorusParams, preset
from kkgym.physics.state import (
    N_STATE,
    make_state,
    quat_from_axis_angle,
    quat_from_tilt,
    rotation_matrix,
    tilt_of,
)

Array = NDArray[np.float64]

KIRCHHOFF = TorusParams(model="kirchhoff")
#: The ideal model: no memory term, drag or circulation (viscosity and gravity are zeroed in the
#: packed vector by :func:`ideal_packed`, since TorusParams needs nu > 0 and g > 0).
IDEAL = TorusParams(model="kirchhoff", B_U=0.0, drag=False, circulation="off")

STATES = [
    make_state(velocity=(0.1, -0.05, 0.12), omega=(1.0, -0.5, 3.0),
               quat=quat_from_tilt(0.7, 0.3, 0.2), position=(0.1, 0.2, 0.3)),
    make_state(velocity=(0.25, 0.0, 0.05), omega=(0.0, 0.4, 0.0), quat=quat_from_tilt(1.0)),
    make_state(velocity=(-0.02, 0.2, -0.15), omega=(-2.0, 1.5, -6.0),
               quat=quat_from_tilt(0.2, 2.0, 1.0), position=(-1.0, 0.5, 2.0)),
]


def ideal_packed(params: TorusParams = IDEAL, gravity: bool = False) -> Array:
    p = params.pack()
    p[P.C1] = 0.0
    p[P.C3] = 0.0
    if not gravity:
        p[P.G] = 0.0
    return p


def run(packed: Array, y0: Array, h: float, duration: float) -> Array:
    b = simulate.make_buffer(IDEAL, y0)
    b[0, kernel.B_P:] = packed
    kernel.advance(b, h, round(duration / h), False)
    assert b[0, kernel.B_STATUS] == kernel.FLYING
    return b[0, :N_STATE].copy()


def rel(a: Array | float, b: Array | float) -> float:
    return float(np.linalg.norm(np.subtract(a, b)) / np.linalg.norm(b))


def angular_impulse_scale(params: TorusParams, y: Array) -> float:
    """|R L| + |X x R P|: the size of the two parts of the world angular impulse (the second grows
    as the torus moves away from the origin), the scale its error is measured against."""
    m1, m3 = params.kirchhoff_masses()
    R = rotation_matrix(y[6:10])
    lb = np.array([params.J1, params.J1, params.J3]) * y[3:6]
    pw = R @ (np.array([m1, m1, m3]) * y[0:3])
    return float(np.linalg.norm(R @ lb) + np.linalg.norm(np.cross(y[10:13], pw)))


# ----- Kirchhoff's integrals -------------------------------------------------------------------------


@pytest.mark.parametrize("k", range(len(STATES)))
def test_integrals_conserved_without_gravity(k: int) -> None:
    """Energy, world impulse and world angular impulse: <= 1e-10 relative over 100 s at h = 0.25 ms
    (the angular impulse relative to :func:`angular_impulse_scale`)."""
    y0 = STATES[k]
    y1 = run(ideal_packed(), y0, 2.5e-4, 100.0)
    e0, p0, l0 = cf.kirchhoff_integrals(IDEAL, y0, g=0.0)
    e1, p1, l1 = cf.kirchhoff_integrals(IDEAL, y1, g=0.0)
    assert abs(e1 - e0) / e0 <= 1e-10
    assert rel(p1, p0) <= 1e-10
    assert float(np.linalg.norm(l1 - l0)) <= 1e-10 * angular_impulse_scale(IDEAL, y1)
    # The motion is not trivial: the body turned and its velocity changed direction in its frame.
    assert np.linalg.norm(y1[0:3] / np.linalg.norm(y1[0:3]) - y0[0:3] / np.linalg.norm(y0[0:3])) > 0.05


def test_energy_and_horizontal_impulse_conserved_with_gravity() -> None:
    """With gravity and buoyancy: kinetic + (m - m_f) g z and the horizontal impulse (3 s: without
    drag the torus keeps accelerating, and its rocking with it)."""
    y0 = STATES[0]
    pk = ideal_packed(gravity=True)
    y1 = run(pk, y0, 1e-4, 3.0)
    e0, p0, _ = cf.kirchhoff_integrals(IDEAL, y0)
    e1, p1, _ = cf.kirchhoff_integrals(IDEAL, y1)
    assert abs(e1 - e0) / abs(e0) <= 1e-10
    assert rel(p1[:2], p0[:2]) <= 1e-10
    assert abs(p1[2] - p0[2]) > 0.01 * abs(p0[2])  # gravity changes the vertical impulse


def test_step_order_four_on_the_ideal_model() -> None:
    y0 = STATES[0]
    pk = ideal_packed()
    fine = run(pk, y0, 1e-4, 4.0)
    errs = [float(np.abs(run(pk, y0, h, 4.0) - fine).max()) for h in (4e-3, 2e-3, 1e-3)]
    orders = [math.log2(errs[i] / errs[i + 1]) for i in range(2)]
    assert all(3.7 <= o <= 4.3 for o in orders), (errs, orders)


def test_step_order_four_on_the_full_model_against_dop853() -> None:
    """Gravity, drag, circulation (DISK, the strongest) and viscous torques on; the quadratic
    rocking damping off (its |Omega| is not smooth where Omega_ip passes through 0)."""
    p = TorusParams(model="kirchhoff", circulation="disk", C_rot=0.0, gamma=2.0)
    y0 = make_state(velocity=(0.05, 0.02, -0.2), omega=(0.3, -0.2, 1.0),
                    quat=quat_from_tilt(0.4, 0.5), position=(0.0, 0.0, 100.0))
    t_end = 2.0
    _, yr = reference.solve_reference(p, y0, np.array([0.0, t_end]), rtol=1e-13, atol=1e-15)
    errs = []
    # Steps at which the rate bound never subdivides (at 2 ms and more it does, and the error
    # stops depending on h).
    for h in (1e-3, 5e-4, 2.5e-4):
        y, _, st = simulate.integrate(p, y0, t_end, h)
        assert st == kernel.FLYING
        errs.append(float(np.abs(y - yr[-1]).max()))
    orders = [math.log2(errs[i] / errs[i + 1]) for i in range(2)]
    assert all(3.7 <= o <= 4.3 for o in orders), (errs, orders)


# ----- the Munk moment -------------------------------------------------------------------------------


def _rocking(theta0: float, speed: float, duration: float, h: float) -> tuple[Array, Array, float]:
    """Ideal torus translating with impulse P along world x, its axis at theta0 from P (rotated
    about world y), at rest: times, the signed angle between e3 and P, and |P|."""
    m1, m3 = IDEAL.kirchhoff_masses()
    q = quat_from_axis_angle((0.0, 1.0, 0.0), 0.5 * math.pi - theta0)  # e3 at theta0 from +x
    R = rotation_matrix(q)
    impulse = m3 * speed
    pb = R.T @ np.array([impulse, 0.0, 0.0])  # body-frame impulse
    y0 = make_state(velocity=pb / np.array([m1, m1, m3]), quat=q)
    b = simulate.make_buffer(IDEAL, y0)
    b[0, kernel.B_P:] = ideal_packed()
    ts, th = [0.0], [theta0]
    n = round(duration / (10 * h))
    for _ in range(n):
        kernel.advance(b, h, 10, False)
        e3 = rotation_matrix(b[0, 6:10])[:, 2]
        ts.append(float(b[0, kernel.B_T]))
        th.append(math.atan2(e3[2], e3[0]))
    return np.array(ts), np.array(th), impulse


def _zero_crossings(t: Array, x: Array) -> Array:
    s = np.flatnonzero(np.sign(x[1:]) != np.sign(x[:-1]))
    return t[s] - x[s] * (t[s + 1] - t[s]) / (x[s + 1] - x[s])


@pytest.mark.parametrize("theta0_deg", [2.0, 30.0, 70.0])
def test_munk_rocking_period_matches_the_pendulum(theta0_deg: float) -> None:
    """The signed angle theta between e3 and P oscillates about broadside (theta = 0) with the
    exact pendulum period 4 K(sin^2 theta0) / omega0 (small-angle: 2 pi / omega0)."""
    theta0 = math.radians(theta0_deg)
    speed = 0.2
    m1, m3 = IDEAL.kirchhoff_masses()
    w0 = math.sqrt((m3 * speed) ** 2 * (1.0 / m1 - 1.0 / m3) / IDEAL.J1)
    period = cf.munk_pendulum_period(IDEAL, m3 * speed, theta0)
    if theta0_deg == 2.0:
        assert period == pytest.approx(2.0 * math.pi / w0, rel=1e-3)
        assert w0 == pytest.approx(IDEAL.munk_frequency(speed), rel=1e-14)
    ts, th, _ = _rocking(theta0, speed, 3.2 * period, 2e-4)
    zc = _zero_crossings(ts, th)
    assert len(zc) >= 6
    # Zero crossings of theta are half a period apart, the first a quarter period after release.
    assert zc[0] == pytest.approx(period / 4.0, rel=1e-7)
    assert np.diff(zc) == pytest.approx(np.full(len(zc) - 1, period / 2.0), rel=1e-7)
    assert np.abs(th).max() == pytest.approx(theta0, rel=1e-6)  # amplitude kept (ideal flow)


def test_munk_moment_turns_an_edgewise_torus_broadside() -> None:
    """Released edgewise (theta0 = 89 deg), the torus turns toward broadside at once (theta falls,
    the sign), and reaches it after a quarter of the pendulum period (the magnitude)."""
    theta0 = math.radians(89.0)
    period = cf.munk_pendulum_period(IDEAL, IDEAL.kirchhoff_masses()[1] * 0.2, theta0)
    ts, th, _ = _rocking(theta0, 0.2, 0.3 * period, 2e-4)
    assert np.all(np.diff(th) < 0.0)  # monotonically toward broadside
    zc = _zero_crossings(ts, th)
    assert zc[0] == pytest.approx(period / 4.0, rel=1e-7)


def test_munk_moment_pointwise() -> None:
    """dOmega2/dt = (a33 - a11) u1 u3 / J1 for U = (u1, 0, u3), Omega = 0, no gravity: the Munk
    moment -U x (M_a U) (positive: it turns the torus broadside); the paper model has none."""
    u1, u3 = 0.3, 0.1
    y = make_state(velocity=(u1, 0.0, u3))
    out = kernel.rhs_py(0.0, y, ideal_packed(), np.zeros(3))
    assert out[4] == pytest.approx((IDEAL.a33 - IDEAL.a11) * u1 * u3 / IDEAL.J1, rel=1e-14)
    assert out[4] > 0.0 and out[3] == 0.0 and out[5] == 0.0
    paper = TorusParams(drag=False).pack()
    paper[P.G] = 0.0
    assert kernel.rhs_py(0.0, y, paper, np.zeros(3))[3:6] == pytest.approx(np.zeros(3), abs=0.0)


# ----- the quasi-steady forces -----------------------------------------------------------------------


@pytest.mark.parametrize("circulation", list(CirculationModel))
def test_power_balance(circulation: CirculationModel) -> None:
    """Without gravity, dE/dt from the right-hand side equals the drag's and the damping torques'
    power: the Kirchhoff coupling terms exchange energy, the circulation forces do no work."""
    p = TorusParams(model="kirchhoff", circulation=circulation, C_rot=1.5)
    pk = p.pack()
    pk[P.G] = 0.0
    rng = np.random.default_rng(4)
    m1, m3 = p.kirchhoff_masses()
    M = np.array([m1, m1, m3])
    J = np.array([p.J1, p.J1, p.J3])
    for _ in range(20):
        y = make_state(velocity=rng.normal(0, 0.2, 3), omega=rng.normal(0, 2.0, 3),
                       quat=quat_from_tilt(rng.uniform(0, 1.5), rng.uniform(0, 6)))
        d = kernel.rhs_py(0.0, y, pk, np.zeros(3))
        U, W = y[0:3], y[3:6]
        dE = float(U @ (M * d[0:3]) + W @ (J * d[3:6]))
        s2 = U[0] ** 2 + U[1] ** 2
        V = math.sqrt(s2 + U[2] ** 2)
        drag_power = -p.m_f * ((pk[P.DRAG_AX] * U[2] ** 2 + pk[P.DRAG_IP] * s2) * V
                               + pk[P.STOKES_AX] * U[2] ** 2 + pk[P.STOKES_IP] * s2)
        wip = math.hypot(W[0], W[1])
        damp = p.c1 + pk[P.ROT_U] * abs(U[2]) + pk[P.ROT_W] * wip
        torque_power = -damp * wip**2 - p.c3 * W[2] ** 2
        assert dE == pytest.approx(drag_power + torque_power, rel=1e-12, abs=1e-18)
        assert dE <= 0.0


def test_circulation_closures_and_switches() -> None:
    base = dict(model="kirchhoff")
    ring = TorusParams(**base).pack()
    disk = TorusParams(**base, circulation="disk").pack()
    off = TorusParams(**base, circulation="off").pack()
    p = TorusParams(**base)
    # RING: half the planform for incidence, chord d/2 for rocking (1/2 rho C_R pi R d^2).
    assert ring[P.LIFT_T] == pytest.approx(0.5 * disk[P.LIFT_T], rel=1e-15)
    assert ring[P.LIFT_R] * p.m_f == pytest.approx(
        0.5 * p.rho_f * p.C_R * math.pi * p.R * p.d**2, rel=1e-14)
    assert disk[P.LIFT_R] * p.m_f == pytest.approx(
        0.5 * p.rho_f * p.C_R * (p.D + p.d) * p.A_ax, rel=1e-14)
    assert off[P.LIFT_T] == 0.0 and off[P.LIFT_R] == 0.0
    nodrag = TorusParams(**base, drag=False).pack()
    assert nodrag[P.DRAG_AX] == nodrag[P.DRAG_IP] == nodrag[P.ROT_U] == nodrag[P.ROT_W] == 0.0
    assert nodrag[P.STOKES_AX] == nodrag[P.STOKES_IP] == 0.0
    # Slender-body Stokes drag: 8 pi^2 mu R / L along the axis, 6 pi^2 mu R / L in the plane.
    assert ring[P.STOKES_AX] * p.m_f == pytest.approx(8 * math.pi**2 * p.mu * p.R / p.L, rel=1e-14)
    assert ring[P.STOKES_IP] * p.m_f == pytest.approx(6 * math.pi**2 * p.mu * p.R / p.L, rel=1e-14)
    # Strip theory of the rocking damping: pi rho C d R^3 (fall speed) and 4/3 rho C d R^4.
    assert ring[P.ROT_U] == pytest.approx(math.pi * p.rho_f * 1.2 * p.d * p.R**3, rel=1e-15)
    assert ring[P.ROT_W] == pytest.approx(4.0 / 3.0 * p.rho_f * 1.2 * p.d * p.R**4, rel=1e-15)


def test_broadside_terminal_speed() -> None:
    """Falling broadside the incidence-dependent drag is the paper model's axial drag, plus the
    Stokes drag: the terminal speed solves the quadratic, and is the paper model's within 0.5 %
    (PHYSICS.md §2); no lateral drift."""
    y0 = make_state(position=(0.0, 0.0, 1e4))
    y, _, _ = simulate.integrate(KIRCHHOFF, y0, 20.0, 0.025 / 3)
    v = cf.kirchhoff_terminal_speed(KIRCHHOFF)
    assert -y[2] == pytest.approx(v, rel=1e-6)
    assert v == pytest.approx(cf.flat_terminal_speed(KIRCHHOFF), rel=5e-3)
    assert v < cf.flat_terminal_speed(KIRCHHOFF)
    assert abs(y[10]) + abs(y[11]) == 0.0
    # At a thousand times the viscosity the Stokes drag dominates and the speed is its own.
    sticky = TorusParams(model="kirchhoff", nu=1e-3)
    ys, _, _ = simulate.integrate(sticky, y0, 20.0, 0.025 / 3)
    assert -ys[2] == pytest.approx(cf.kirchhoff_terminal_speed(sticky), rel=1e-6)


def test_paper_packing_is_unchanged_and_kirchhoff_slots_zero() -> None:
    paper = TorusParams().pack()
    assert np.all(paper[P.MODEL:] == 0.0)
    k = KIRCHHOFF.pack()
    assert np.array_equal(k[:P.MODEL], paper[:P.MODEL])
    assert k[P.MODEL] == 1.0


# ----- batch paths, landing, reference -------------------------------------------------------------


def test_mixed_batch_rows_equal_each_row_alone() -> None:
    """Paper and Kirchhoff rows in one batch (blocks of eight): each row bit for bit as alone, and
    the threaded step the same."""
    params = [TorusParams(model="kirchhoff" if k % 3 else "paper", circulation="disk",
                          gamma=1.2 + 0.3 * k) for k in range(13)]
    rng = np.random.default_rng(1)
    y0 = np.array([make_state(velocity=rng.normal(0, 0.05, 3), omega=rng.normal(0, 1.0, 3),
                              quat=quat_from_tilt(rng.uniform(0, 1.2), rng.uniform(0, 6)),
                              position=(0.0, 0.0, 0.2 if k == 4 else 5.0)) for k in range(13)])
    torque = rng.normal(0, 1e-5, (13, 3))
    b = simulate.make_buffer(params, y0, torque=torque)
    bp = b.copy()
    for _ in range(40):
        kernel.advance(b, 0.025 / 3, 3, True)
        kernel.advance_parallel(bp, 0.025 / 3, 3, True)
    assert np.array_equal(b, bp)
    for k in range(13):
        bk = simulate.make_buffer(params[k], y0[k], torque=torque[k])
        for _ in range(40):
            kernel.advance(bk, 0.025 / 3, 3, True)
        assert np.array_equal(bk[0], b[k]), k
    assert (b[:, kernel.B_STATUS] == kernel.LANDED).any()


def test_kirchhoff_contact_matches_dop853_event() -> None:
    p = TorusParams(model="kirchhoff", circulation="disk")
    y0 = make_state(velocity=(0.05, 0.0, -0.1), omega=(0.2, 0.5, 1.0),
                    quat=quat_from_tilt(0.6, 0.4), position=(0.0, 0.0, 0.4))
    b = simulate.make_buffer(p, y0)
    for _ in range(4000):
        kernel.advance(b, 0.001, 5, True)
        if b[0, kernel.B_STATUS] != kernel.FLYING:
            break
    assert b[0, kernel.B_STATUS] == kernel.LANDED
    tr, yr = reference.solve_reference(p, y0, np.linspace(0.0, 10.0, 11), land=True,
                                       rtol=1e-12, atol=1e-14)
    assert b[0, kernel.B_T] == pytest.approx(tr[-1], abs=5e-8)  # measured 1.5e-8 s at h = 1 ms
    assert np.abs(b[0, :N_STATE] - yr[-1]).max() <= 5e-7  # measured 1.0e-7
    assert abs(kernel.clearance(b[0, :N_STATE].copy(), p.pack())) <= 1e-12


def test_rk4_matches_dop853_on_a_tumbling_controlled_fall() -> None:
    """Every term on, 6 s of tumbling at h = 1 ms: U and Omega within 1e-5 of their largest size, q
    within 1e-5. (Not 1e-6 as the paper model's: when the torus tumbles, v3 and Omega_ip pass
    through 0, where the rocking damping's |v3| and |Omega_ip| have kinks and RK4 loses order.)"""
    p = TorusParams(model="kirchhoff", circulation="disk", gamma=10.0)
    y0 = make_state(omega=(1.0, 0.5, 2.0), quat=quat_from_tilt(0.5), position=(0.0, 0.0, 1e3))
    torque = np.array([1e-5, 0.0, 0.0])
    ts, ys, _ = simulate.record(p, y0, 6.0, 1e-3, 50, torque=lambda t, y: torque, land=False)
    _, yr = reference.solve_reference(p, y0, ts, torque=torque)
    flips = np.sum(np.diff(np.sign(rotation_matrix(ys[:, 6:10])[:, 2, 2])) != 0)
    assert flips >= 2  # it does tumble
    for sl in (slice(0, 3), slice(3, 6)):
        assert np.abs(ys[:, sl] - yr[:, sl]).max() <= 1e-5 * np.abs(yr[:, sl]).max()
    assert np.abs(ys[:, 6:10] - yr[:, 6:10]).max() <= 1e-5


# ----- the behaviour the model was built for -------------------------------------------------------


def _releases(n: int, seed: int) -> Array:
    """Releases as the land-flat env draws them: tilt U[0, 60 deg], azimuth and spin angle uniform,
    |Omega_12| <= 0.5 rad/s, Omega_3 in [-3, 3] rad/s, at rest, 1 m above the bottom."""
    rng = np.random.default_rng(seed)
    ys = []
    for _ in range(n):
        u = rng.random(6)
        r, ph = 0.5 * math.sqrt(u[3]), 2.0 * math.pi * u[4]
        ys.append(make_state(omega=(r * math.cos(ph), r * math.sin(ph), 3.0 * (2.0 * u[5] - 1.0)),
                             quat=quat_from_tilt(math.radians(60.0) * u[0], 2 * math.pi * u[1],
                                                 2 * math.pi * u[2]), position=(0.0, 0.0, 1.0)))
    return np.array(ys)


def landing_tilts(params: TorusParams, y0: Array) -> Array:
    b = simulate.make_buffer(params, y0)
    for _ in range(4000):
        kernel.advance(b, 0.025 / 3, 3, True)
        if not (b[:, kernel.B_STATUS] == kernel.FLYING).any():
            break
    assert np.all(b[:, kernel.B_STATUS] == kernel.LANDED)
    return np.degrees(np.asarray(tilt_of(b[:, 6:10])))


@pytest.mark.parametrize("name", ["vetchanin_10cm", "vetchanin_12cm", "vetchanin_15cm"])
def test_vetchanin_tori_mostly_land_flat(name: str) -> None:
    """Uncontrolled releases at random tilt: on the Kirchhoff model most land within 5 deg of flat
    (measured 93-94 % of 200, docs/physics.md §10.5); on the paper's model, whose tilt never
    changes on its own, few do."""
    y0 = _releases(60, seed=11)
    kirchhoff = landing_tilts(preset(name).replace(model="kirchhoff"), y0)
    paper = landing_tilts(preset(name), y0)
    assert np.mean(kirchhoff <= 5.0) >= 0.8
    assert np.mean(paper <= 5.0) <= 0.2


def test_disk_closure_destabilises_the_broadside_fall() -> None:
    """The light default torus: the RING closure returns to a broadside fall, the DISK closure
    (a thin perforated disk's circulation) flutters about it with a finite amplitude."""
    y0 = make_state(omega=(0.02, 0.0, 0.0), quat=quat_from_tilt(0.3), position=(0.0, 0.0, 1e4))
    late = {}
    for closure in ("ring", "disk"):
        p = TorusParams(model="kirchhoff", circulation=closure)
        _, ys, _ = simulate.record(p, y0, 60.0, 0.025 / 3, 12, land=False)
        late[closure] = float(np.degrees(np.asarray(tilt_of(ys[-300:, 6:10]))).max())
    assert late["ring"] <= 0.5
    assert late["disk"] >= 10.0


def test_model_field_validation() -> None:
    with pytest.raises(ValueError, match="model must be one of"):
        TorusParams(model="newton")
    with pytest.raises(ValueError, match="circulation must be one of"):
        TorusParams(circulation=True)
    with pytest.raises(ValueError, match="added_mass must be one of"):
        TorusParams(added_mass="exact")
    for name in ("C_T", "C_R", "C_rot"):
        with pytest.raises(ValueError, match=name):
            TorusParams(**{name: -1.0})
    assert TorusParams(model="kirchhoff").model is Model.KIRCHHOFF
