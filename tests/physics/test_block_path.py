"""The vectorised block path of the kernel gives every row bit for bit what the scalar path
(``advance_row`` alone) gives it: typical states, states that need subdivision or more than the
block's BLOCK_K steps, states that touch the bottom, non-finite states, rows not FLYING, partial
blocks, both memory modes, drag on and off, and the parallel variant."""

from __future__ import annotations

import numpy as np
import pytest

from kkgym.physics import kernel, simulate
from kkgym.physics.kernel import blocks, dispatch
from kkgym.physics.params import MemoryMode, TorusParams
from kkgym.physics.state import N_STATE, make_state, quat_from_tilt

PARAMS = {
    "default": TorusParams(),
    "no_drag": TorusParams(drag=False),
    "elapsed_memory": TorusParams(memory=MemoryMode.ELAPSED),
    "bryan": TorusParams(D=0.07, d=0.03, gamma=1.1, k_circ=0.02),
}


def mixed_batch(params: TorusParams, n: int, seed: int) -> np.ndarray:
    """n rows of every kind: ordinary falls, fast spins (subdivided, some past BLOCK_K), rows about
    to land, rows that start in contact range, a NaN row, a LANDED and a NUMERICAL_ERROR row."""
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        kind = i % 7
        spin = {0: 1.0, 1: 3.0, 2: 15.0, 3: 60.0, 4: 400.0}.get(kind, 2.0)
        height = 0.031 + 0.01 * rng.random() if kind == 5 else 0.5 + rng.random()
        rows.append(make_state(
            velocity=rng.normal(0.0, 0.1, 3) + np.array([0.0, 0.0, -0.15]),
            omega=rng.normal(0.0, spin, 3),
            quat=quat_from_tilt(rng.uniform(0.0, 1.5), rng.uniform(0.0, 6.3), rng.uniform(0.0, 6.3)),
            position=(rng.normal(), rng.normal(), height)))
    b = simulate.make_buffer(params, np.array(rows))
    b[:, kernel.B_U:kernel.B_U + 3] = rng.normal(0.0, 1e-5, (n, 3))
    b[:, kernel.B_T] = rng.uniform(0.0, 3.0, n)
    if n > 10:
        b[3, 0] = np.nan
        b[6, kernel.B_STATUS] = kernel.LANDED
        b[9, kernel.B_STATUS] = kernel.NUMERICAL_ERROR
    return b


@pytest.mark.parametrize("name", sorted(PARAMS))
@pytest.mark.parametrize("n", [1, 3, 4, 8, 13, 64, 203])
@pytest.mark.parametrize("land", [True, False])
def test_block_path_equals_scalar_path_bitwise(name: str, n: int, land: bool) -> None:
    b = mixed_batch(PARAMS[name], n, seed=n)
    ref = b.copy()
    fast = b.copy()
    par = b.copy()
    for _ in range(5):  # several calls, so rows land, fall back and come back onto the path
        kernel.advance_scalar(ref, 1.0 / 120, 3, land)
        kernel.advance(fast, 1.0 / 120, 3, land)
        kernel.advance_parallel(par, 1.0 / 120, 3, land)
    np.testing.assert_array_equal(fast, ref)
    np.testing.assert_array_equal(par, ref)


def test_the_mixed_batch_exercises_every_outcome() -> None:
    """The equality above means something only if the batch lands rows, errors rows and keeps rows
    on the block path; check the outcomes, and that ordinary lanes never leave the block path."""
    b = mixed_batch(PARAMS["default"], 203, seed=1)
    kernel.advance_scalar(b, 1.0 / 120, 30, True)
    status = b[:, kernel.B_STATUS]
    assert (status == kernel.LANDED).sum() >= 5
    assert (status == kernel.NUMERICAL_ERROR).sum() >= 2
    assert (status == kernel.FLYING).sum() >= 100


def test_ordinary_lanes_stay_on_the_block_path() -> None:
    """Eight ordinary falling rows (k = 1 or 2 per substep) finish every substep on the block path
    (the workspace records the substep at which a lane left it: nsub means never)."""
    b = mixed_batch(PARAMS["default"], 8, seed=3)
    rng = np.random.default_rng(3)
    b[:, 3:6] = rng.normal(0.0, 1.0, (8, 3))  # ordinary spins
    b[:, 12] = 1.0  # high above the bottom
    b[:, 0] = 0.0
    ref = b.copy()
    ws = np.zeros(blocks._WROWS * kernel.LANES)
    rows = np.arange(8, dtype=np.int64)
    dispatch._advance_block(b, rows, 0, 8, 1.0 / 120, 6, True, ws)
    fail = ws[blocks._WFAIL * kernel.LANES:(blocks._WFAIL + 1) * kernel.LANES]
    assert np.all(fail == 6)
    k = ws[blocks._WK * kernel.LANES:(blocks._WK + 1) * kernel.LANES]
    assert k.max() >= 1
    kernel.advance_scalar(ref, 1.0 / 120, 6, True)
    np.testing.assert_array_equal(b, ref)


def test_a_lane_that_leaves_the_block_path_is_finished_on_the_scalar_path() -> None:
    """A row spun up past BLOCK_K steps per substep by a large torque partway through the call."""
    p = TorusParams()
    y = make_state(velocity=(0.0, 0.0, -0.1), omega=(0.0, 0.0, 20.0),
                   quat=quat_from_tilt(0.3, 0.0), position=(0.0, 0.0, 1.0))
    b = simulate.make_buffer(p, np.tile(y, (8, 1)))
    b[0, kernel.B_U + 2] = 4.6e-3  # spins row 0 up by ~480 rad/s^2: 4 rad/s per substep
    ref = b.copy()
    ws = np.zeros(blocks._WROWS * kernel.LANES)
    dispatch._advance_block(b, np.arange(8, dtype=np.int64), 0, 8, 1.0 / 120, 8, True, ws)
    fail = ws[blocks._WFAIL * kernel.LANES:(blocks._WFAIL + 1) * kernel.LANES]
    assert 0 < fail[0] < 8  # row 0 left the path after at least one substep
    assert np.all(fail[1:] == 8)
    kernel.advance_scalar(ref, 1.0 / 120, 8, True)
    np.testing.assert_array_equal(b, ref)
    assert np.all(np.isfinite(b[:, :N_STATE]))


def test_lanes_in_contact_range_stay_on_the_block_path_until_they_touch() -> None:
    """Below R + r above the bottom contact is possible; a lane stays on the block path there while
    its clearance is positive, and leaves it at the substep where a step ends touching (the scalar
    path then locates the contact). Numbers as the scalar path's."""
    p = TorusParams()
    rows = []
    for i in range(8):
        z = p.r + (0.003 if i == 0 else 0.5 * p.R)  # all below R + r; row 0 lands within 8 substeps
        rows.append(make_state(velocity=(0.0, 0.0, -0.12), omega=(0.2, -0.1, 0.5),
                               quat=quat_from_tilt(0.02, 0.0), position=(0.0, 0.0, z)))
    b = simulate.make_buffer(p, np.array(rows))
    assert np.all(b[:, 12] < p.R + p.r)
    ref = b.copy()
    ws = np.zeros(blocks._WROWS * kernel.LANES)
    dispatch._advance_block(b, np.arange(8, dtype=np.int64), 0, 8, 1.0 / 120, 8, True, ws)
    fail = ws[blocks._WFAIL * kernel.LANES:(blocks._WFAIL + 1) * kernel.LANES]
    assert 0 < fail[0] < 8 and b[0, kernel.B_STATUS] == kernel.LANDED
    assert np.all(fail[1:] == 8) and np.all(b[1:, kernel.B_STATUS] == kernel.FLYING)
    kernel.advance_scalar(ref, 1.0 / 120, 8, True)
    np.testing.assert_array_equal(b, ref)


@pytest.mark.parametrize("blocks", [0, 1, 3, 128])
def test_new_workspace_rows_start_on_cache_lines(blocks: int) -> None:
    """Every block's scratch starts on a cache line, zeroed, of the kernel's size, whatever
    address NumPy gives the allocation (several allocations, so several offsets)."""
    for _ in range(8):
        ws = kernel.new_workspace(blocks)
        assert ws.shape == (blocks, kernel.WORKSPACE) and ws.dtype == np.float64
        assert ws.flags.c_contiguous and not ws.any()
        assert all(ws[c].ctypes.data % kernel.CACHE_LINE == 0 for c in range(blocks))


@pytest.mark.parametrize("blocks", [-1, 2.0, "3", None])
def test_new_workspace_refuses_a_bad_count(blocks: object) -> None:
    with pytest.raises(ValueError, match=r"blocks must be an integer >= 0, got"):
        kernel.new_workspace(blocks)  # type: ignore[arg-type]
