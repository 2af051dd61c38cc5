"""The RK4 kernel as an integrator: unit quaternion, agreement with an adaptive reference, batch
semantics (row independence, serial = parallel, bitwise), status handling and step subdivision."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from kkgym.physics import closed_form as cf
from kkgym.physics import kernel, reference, simulate
from kkgym.physics.params import InertiaModel, MemoryMode, TorqueModel, TorusParams
from kkgym.physics.state import N_STATE, OMEGA, POS, QUAT, VEL, make_state, quat_from_tilt

H = 0.005  # s

TUMBLING = make_state(velocity=(0.02, -0.01, -0.05), omega=(0.5, 1.0, 3.0),
                      quat=quat_from_tilt(0.4, 0.3), position=(0.0, 0.0, 100.0))
TORQUE = np.array([1e-5, 0.0, 0.0])  # N m about body axis 1: ~0.8 % of T_g, 2 rad/s^2


def test_quaternion_stays_unit_over_1e5_substeps() -> None:
    params = TorusParams()
    b = simulate.make_buffer(params, TUMBLING.copy() + np.r_[np.zeros(12), 1e7], torque=TORQUE)
    worst = 0.0
    tilts = []
    for _ in range(100):
        kernel.advance(b, H, 1000, False)
        assert b[0, kernel.B_STATUS] == kernel.FLYING
        worst = max(worst, abs(float(np.linalg.norm(b[0, QUAT])) - 1.0))
        tilts.append(float(b[0, QUAT][1] ** 2 + b[0, QUAT][2] ** 2))
    assert b[0, kernel.B_T] == pytest.approx(500.0, rel=1e-12)
    assert worst <= 1e-12
    assert max(tilts) - min(tilts) > 0.1  # it does tumble


def _state_errors(ys: np.ndarray, yr: np.ndarray) -> dict[str, float]:
    """Max error per group, each relative to that group's magnitude over the run: |U|, |Omega|, q
    (absolute: it is a unit quaternion), and the displacement from the start."""
    e = np.abs(ys - yr)
    return {
        "U": float(e[:, VEL].max() / np.abs(yr[:, VEL]).max()),
        "Omega": float(e[:, OMEGA].max() / np.abs(yr[:, OMEGA]).max()),
        "q": float(e[:, QUAT].max()),
        "x": float(e[:, POS].max() / np.abs(yr[:, POS] - yr[0, POS]).max()),
    }


@pytest.mark.parametrize("params", [
    TorusParams(),
    TorusParams(D=0.07, d=0.03, gamma=1.1, k_circ=0.02),
    TorusParams(torque_model=TorqueModel.SLENDER_BODY, D=0.1, d=0.005),
    TorusParams(inertia=InertiaModel.PAPER, gamma=0.8),
], ids=["default", "vetchanin_bryan", "slender_body", "paper_rising"])
def test_rk4_matches_dop853_reference(params: TorusParams) -> None:
    """Controlled (constant in-plane torque), tumbling, drag on, 8 s: every group <= 1e-6."""
    ts, ys, status = simulate.record(params, TUMBLING, 8.0, H, 20, torque=lambda t, y: TORQUE,
                                     land=False)
    assert status == kernel.FLYING
    _, yr = reference.solve_reference(params, TUMBLING, ts, torque=TORQUE)
    errors = _state_errors(ys, yr)
    assert max(errors.values()) <= 1e-6, errors


def test_rk4_matches_dop853_with_elapsed_memory() -> None:
    """MemoryMode.ELAPSED: delta ~ sqrt(t) has an infinite derivative at release, so the first
    substep is only ~order 1.5 accurate (the error is made there and then carried): 5e-6 at
    h = 5 ms, and the error ratio for halving h is 2^1.5, not 16."""
    params = TorusParams(memory=MemoryMode.ELAPSED)
    errs = []
    for h in (0.005, 0.0025):
        ts, ys, _ = simulate.record(params, TUMBLING, 8.0, h, round(0.1 / h),
                                    torque=lambda t, y: TORQUE, land=False)
        _, yr = reference.solve_reference(params, TUMBLING, ts, torque=TORQUE)
        errs.append(max(_state_errors(ys, yr).values()))
    assert errs[0] <= 5e-6
    assert 1.2 <= np.log2(errs[0] / errs[1]) <= 1.8


def _random_batch(n: int, seed: int = 1) -> tuple[np.ndarray, list[TorusParams]]:
    rng = np.random.default_rng(seed)
    geoms: list[dict[str, Any]] = [
        {}, {"D": 0.07, "d": 0.03, "gamma": 1.1}, {"D": 0.1, "d": 0.005}, {"gamma": 0.8}]
    params = [TorusParams(**geoms[i % 4], drag=bool(i % 3), k_circ=0.01 * i,
                          memory=MemoryMode.ELAPSED if i % 2 else MemoryMode.FIXED)
              for i in range(n)]
    states = np.stack([
        make_state(velocity=rng.normal(0, 0.1, 3), omega=rng.normal(0, 3, 3),
                   quat=rng.normal(size=4), position=(0.0, 0.0, 50.0)) for _ in range(n)])
    return states, params


def test_batch_rows_equal_single_rows_bitwise() -> None:
    states, params = _random_batch(8)
    torques = np.random.default_rng(2).normal(0, 1e-5, (8, 3))
    batch = simulate.make_buffer(params, states, torque=torques)
    kernel.advance(batch, H, 200, False)
    for i in range(8):
        single = simulate.make_buffer(params[i], states[i], torque=torques[i])
        kernel.advance(single, H, 200, False)
        assert np.array_equal(batch[i], single[0]), i
    assert len({row.tobytes() for row in batch[:, :N_STATE]}) == 8


def test_parallel_equals_serial_bitwise() -> None:
    states, params = _random_batch(64, seed=3)
    b1 = simulate.make_buffer([params[i % 8] for i in range(64)], states)
    b1[:, kernel.B_U:kernel.B_U + 3] = np.random.default_rng(4).normal(0, 1e-5, (64, 3))
    b2 = b1.copy()
    kernel.advance(b1, H, 300, True)
    kernel.advance_parallel(b2, H, 300, True)
    assert np.array_equal(b1, b2)
    assert np.any(b1[:, kernel.B_STATUS] == kernel.FLYING)


@pytest.mark.parametrize("fn", [kernel.advance, kernel.advance_parallel], ids=["serial", "parallel"])
def test_rows_not_flying_are_left_untouched(fn) -> None:  # type: ignore[no-untyped-def]
    states, params = _random_batch(6, seed=5)
    b = simulate.make_buffer(params, states)
    b[1, kernel.B_STATUS] = kernel.LANDED
    b[4, kernel.B_STATUS] = kernel.NUMERICAL_ERROR
    before = b.copy()
    fn(b, H, 50, True)
    for i in (1, 4):
        assert np.array_equal(b[i], before[i])
    for i in (0, 2, 3, 5):
        assert b[i, kernel.B_T] == pytest.approx(50 * H)
        assert not np.array_equal(b[i, :N_STATE], before[i, :N_STATE])


def test_nan_state_on_entry_gives_numerical_error() -> None:
    """A NaN state cannot be stepped: NUMERICAL_ERROR, the row (and its time) unchanged."""
    params = TorusParams()
    b = simulate.make_buffer(params, [TUMBLING, TUMBLING])
    b[0, OMEGA.start + 1] = np.nan
    before = b.copy()
    kernel.advance(b, H, 10, False)
    assert b[0, kernel.B_STATUS] == kernel.NUMERICAL_ERROR
    assert b[0, kernel.B_T] == before[0, kernel.B_T]
    assert np.array_equal(b[0, :N_STATE], before[0, :N_STATE], equal_nan=True)
    assert b[1, kernel.B_STATUS] == kernel.FLYING  # the neighbour is unaffected
    frozen = b[0].copy()
    kernel.advance(b, H, 10, False)  # and stays frozen
    assert np.array_equal(b[0], frozen, equal_nan=True)


def test_state_turning_non_finite_keeps_the_last_finite_state() -> None:
    """A torque that overflows float64 in the first step: NUMERICAL_ERROR, and the row keeps its
    finite state and time from before the call."""
    params = TorusParams()
    b = simulate.make_buffer(params, TUMBLING, torque=(1e300, 0.0, 0.0))
    before = b.copy()
    kernel.advance(b, H, 10, False)
    assert b[0, kernel.B_STATUS] == kernel.NUMERICAL_ERROR
    assert np.all(np.isfinite(b[0]))
    assert np.array_equal(b[0, :N_STATE], before[0, :N_STATE])
    assert b[0, kernel.B_T] == 0.0


def test_runaway_spin_ends_in_numerical_error_with_a_finite_state() -> None:
    """1 N m on a 5e-6 kg m^2 torus spins it up at 2e5 rad/s^2: within a second the subdivision
    limit is reached. The row stops with NUMERICAL_ERROR, and what it holds is finite."""
    params = TorusParams()
    b = simulate.make_buffer(params, TUMBLING, torque=(0.0, 0.0, 1.0))
    kernel.advance(b, H, 400, False)  # 2 s
    assert b[0, kernel.B_STATUS] == kernel.NUMERICAL_ERROR
    assert np.all(np.isfinite(b[0]))
    assert b[0, kernel.B_T] < 2.0


def test_very_fast_spin_is_subdivided_and_matches_closed_form() -> None:
    """2000 rad/s at h = 5 ms is h |Omega| (1 + |kappa|) = 19.6 rad per substep; the kernel cuts
    each substep into 79 RK4 steps (STEP_ANGLE = 0.25). Error of Omega relative to max |Omega|
    over 1 s; the transverse part alone, relative to |Omega_12(0)|, drifts in phase by ~2.5e-3 per
    second (RK4's theta^5/120 per step), so 1e-6 is not met for Omega_12 on its own scale."""
    params = TorusParams(drag=False)
    w0 = (0.5, 0.2, 2000.0)
    y0 = make_state(omega=w0, position=(0.0, 0.0, 1e7))
    ts, ys, status = simulate.record(params, y0, 1.0, H, 10, land=False)
    assert status == kernel.FLYING
    exact = cf.omega(ts, w0, params.I1, params.I3, params.c1, params.c3)
    err = np.max(np.abs(ys[:, OMEGA] - exact)) / np.max(np.linalg.norm(exact, axis=1))
    assert err <= 1e-6
    assert np.max(np.abs(ys[:, 3:5] - exact[:, :2])) / np.hypot(*w0[:2]) <= 5e-3
    # Without subdivision RK4 would be unstable here (|amplification| > 1 for h*rate > 2.8).
    assert np.max(np.abs(ys[:, 3:5])) <= np.hypot(*w0[:2]) * (1 + 1e-9)


@pytest.mark.parametrize("spin", [1e9, -1e9, np.inf])
def test_absurd_spin_gives_numerical_error_not_nan(spin: float) -> None:
    params = TorusParams()
    b = simulate.make_buffer(params, TUMBLING)
    b[0, OMEGA.start + 2] = spin
    before = b.copy()
    kernel.advance(b, H, 5, False)
    assert b[0, kernel.B_STATUS] == kernel.NUMERICAL_ERROR
    assert not np.any(np.isnan(b[0]))
    assert np.array_equal(b[0], np.where(np.arange(b.shape[1]) == kernel.B_STATUS, b[0], before[0]))


def test_fast_advance_equals_advance_bitwise() -> None:
    fast = kernel.fast_advance()
    states, params = _random_batch(4, seed=7)
    b1 = simulate.make_buffer(params, states)
    b2 = b1.copy()
    kernel.advance(b1, H, 10, True)
    fast(b2, H, 10, True)
    assert np.array_equal(b1, b2)


def test_rhs_py_matches_rhs() -> None:
    params = TorusParams()
    p = params.pack()
    out = np.empty(N_STATE)
    kernel.rhs(0.3, TUMBLING, p, TORQUE, out)
    assert np.array_equal(out, kernel.rhs_py(0.3, TUMBLING, p, TORQUE))
    # dq/dt = q (x) (0, Omega) / 2 is tangent to the unit sphere.
    assert abs(float(out[QUAT] @ TUMBLING[QUAT])) <= 1e-15
