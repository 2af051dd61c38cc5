"""Landing: the lowest point z - R sin(theta) - r reaches the bottom z = 0 (PHYSICS.md §2),
located by bisection inside the RK4 step in which the clearance changes sign."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kkgym.physics import closed_form as cf
from kkgym.physics import kernel, reference, simulate
from kkgym.physics.params import TorusParams
from kkgym.physics.state import (
    OMEGA,
    POS,
    QUAT,
    VEL,
    make_state,
    quat_from_tilt,
    rotation_matrix,
    tilt_of,
)

H = 0.005  # s
NO_DRAG = TorusParams(drag=False)


def _drop(params: TorusParams, tilt: float, z0: float, nsub: int = 10_000, h: float = H,
          azimuth: float = 0.3) -> np.ndarray:
    """Release at rest, no rotation; advance with landing on; return the buffer row."""
    b = simulate.make_buffer(params, make_state(quat=quat_from_tilt(tilt, azimuth),
                                                position=(0.0, 0.0, z0)))
    kernel.advance(b, h, nsub, True)
    return b[0]


def test_landing_matches_hand_solution() -> None:
    """Tilt 0.5 rad, no drag, at rest from z0 = 0.3 m: t_c = sqrt(2 (z0 - R sin 0.5 - r) / a)."""
    tilt, z0 = 0.5, 0.3
    row = _drop(NO_DRAG, tilt, z0)
    a = cf.straight_fall_acceleration(NO_DRAG)
    t_c = cf.landing_time_straight(z0, tilt, NO_DRAG)
    assert t_c == pytest.approx(math.sqrt(2 * (z0 - NO_DRAG.R * math.sin(tilt) - NO_DRAG.r) / a),
                                rel=1e-15)
    assert row[kernel.B_STATUS] == kernel.LANDED
    assert abs(row[kernel.B_T] - t_c) <= 1e-9
    y = row[:13]
    p = NO_DRAG.pack()
    assert abs(kernel.clearance(y.copy(), p)) <= 1e-9
    # The state at contact: velocity a t_c straight down, no horizontal motion, same orientation.
    np.testing.assert_allclose(rotation_matrix(y[QUAT]) @ y[VEL], [0.0, 0.0, -a * t_c], atol=1e-9)
    np.testing.assert_allclose(y[POS], [0.0, 0.0, NO_DRAG.R * math.sin(tilt) + NO_DRAG.r],
                               atol=1e-9)
    np.testing.assert_array_equal(y[OMEGA], 0.0)
    np.testing.assert_allclose(y[QUAT], quat_from_tilt(tilt, 0.3), atol=1e-15)


@pytest.mark.parametrize("z0", np.linspace(0.2, 0.2 + 0.011, 12))
def test_contact_is_located_inside_the_substep(z0: float) -> None:
    """Over a range of release heights the contact falls anywhere inside a substep."""
    row = _drop(NO_DRAG, 0.5, z0)
    t_c = cf.landing_time_straight(z0, 0.5, NO_DRAG)
    assert row[kernel.B_STATUS] == kernel.LANDED
    assert abs(row[kernel.B_T] - t_c) <= 1e-9
    assert abs(kernel.clearance(row[:13].copy(), NO_DRAG.pack())) <= 1e-9


def test_contact_fractions_cover_the_substep() -> None:
    fracs = []
    for z0 in np.linspace(0.2, 0.2 + 0.011, 12):
        t = _drop(NO_DRAG, 0.5, z0)[kernel.B_T]
        fracs.append((t / H) % 1.0)
    assert min(fracs) < 0.2 and max(fracs) > 0.8  # really mid-step contacts, at many fractions
    assert len({round(f, 6) for f in fracs}) == len(fracs)


def test_landing_does_not_depend_on_how_substeps_are_grouped() -> None:
    """One call of many substeps = many calls of one substep (the control loop): bitwise."""
    b1 = simulate.make_buffer(NO_DRAG, make_state(quat=quat_from_tilt(0.5), position=(0, 0, 0.3)))
    b2 = b1.copy()
    kernel.advance(b1, H, 10_000, True)
    for _ in range(10_000):
        kernel.advance(b2, H, 1, True)
    assert np.array_equal(b1, b2)
    # Once landed, nothing moves any more.
    frozen = b1.copy()
    kernel.advance(b1, H, 100, True)
    assert np.array_equal(b1, frozen)


def test_without_landing_the_torus_passes_the_bottom() -> None:
    row = _drop(NO_DRAG, 0.5, 0.3, nsub=200, h=H)
    row_off = simulate.make_buffer(NO_DRAG, make_state(quat=quat_from_tilt(0.5, 0.3),
                                                       position=(0.0, 0.0, 0.3)))
    kernel.advance(row_off, H, 200, False)
    assert row[kernel.B_STATUS] == kernel.LANDED and row_off[0, kernel.B_STATUS] == kernel.FLYING
    assert kernel.clearance(row_off[0, :13].copy(), NO_DRAG.pack()) < 0.0


@pytest.mark.parametrize("tilt", [0.0, math.pi], ids=["face_up", "face_down"])
def test_flat_torus_lands_when_z_equals_r(tilt: float) -> None:
    row = _drop(NO_DRAG, tilt, 0.25)
    assert row[kernel.B_STATUS] == kernel.LANDED
    assert abs(row[POS.start + 2] - NO_DRAG.r) <= 1e-9
    assert abs(row[kernel.B_T] - cf.landing_time_straight(0.25, 0.0, NO_DRAG)) <= 1e-9


@pytest.mark.parametrize("tilt", [0.2, 0.5, 1.0, math.pi / 2])
def test_either_face_down_counts(tilt: float) -> None:
    """A tilt of theta and of pi - theta (the other face down) have the same lowest point."""
    up = _drop(NO_DRAG, tilt, 0.3)
    down = _drop(NO_DRAG, math.pi - tilt, 0.3)
    assert tilt_of(down[QUAT]) == pytest.approx(min(tilt, math.pi - tilt), abs=1e-12)
    assert abs(up[kernel.B_T] - down[kernel.B_T]) <= 1e-12
    expect_z = NO_DRAG.R * math.sin(tilt) + NO_DRAG.r
    assert abs(down[POS.start + 2] - expect_z) <= 1e-9


def test_clearance_formula() -> None:
    p = TorusParams()
    for tilt in (0.0, 0.3, 1.2, math.pi / 2, 2.0, math.pi):
        y = make_state(quat=quat_from_tilt(tilt, 1.0, 0.7), position=(5.0, -3.0, 0.4))
        theta = min(tilt, math.pi - tilt)
        assert kernel.clearance(y, p.pack()) == pytest.approx(0.4 - p.R * math.sin(theta) - p.r,
                                                              abs=1e-15)


@pytest.mark.parametrize("h", [0.005, 0.0025])
def test_kernel_and_reference_agree_on_a_tumbling_landing(h: float) -> None:
    """Tumbling under a constant in-plane torque, drag on: contact time within 1e-8 s of DOP853's
    event location (rtol 1e-12); the contact states agree to 1e-7 (absolute, SI units)."""
    params = TorusParams()
    y0 = make_state(velocity=(0.02, -0.01, -0.05), omega=(0.5, 1.0, 3.0),
                    quat=quat_from_tilt(0.4, 0.3), position=(0.0, 0.0, 0.6))
    torque = np.array([1e-5, 0.0, 0.0])
    b = simulate.make_buffer(params, y0, torque=torque)
    kernel.advance(b, h, 100_000, True)
    assert b[0, kernel.B_STATUS] == kernel.LANDED
    tr, yr = reference.solve_reference(params, y0, [0.0, 30.0], torque=torque, land=True)
    assert tr[-1] < 30.0  # the reference did land
    assert abs(b[0, kernel.B_T] - tr[-1]) <= 1e-8
    assert np.max(np.abs(b[0, :13] - yr[-1])) <= 1e-7
    assert tilt_of(b[0, QUAT]) > 0.05  # not a trivial flat landing
