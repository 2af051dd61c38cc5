"""Fuzzing what an agent passes at run time (hypothesis): reset options and actions.

Valid reset options take effect and the episode runs inside the observation space; invalid ones
raise ValueError naming the option. Any finite action array, of any real dtype, equals its clipping
to [-1, 1]; NaN and inf raise ValueError and change nothing; a wrong shape raises ValueError.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from kkgym.envs import FallingTorusEnv, FallingTorusVectorEnv
from kkgym.envs.engine import RESET_OPTIONS
from kkgym.physics import TorusParams

#: Shared hypothesis settings: no deadline (shared slow cores), no example database on disk.
FUZZ = settings(deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
RANDOMIZED = {"gamma_range": (1.1, 1.4), "eps_range": (0.1, 0.3), "D_range": (0.03, 0.08)}
MAX_OMEGA, MAX_SPIN, RELEASE = 0.5, 3.0, 1.0
OMEGA_BOUND = math.hypot(MAX_OMEGA, MAX_SPIN)
V_BOUND = 0.25
#: Largest R + r in the randomization box (D = 0.08, eps = 0.3): any height above it is valid.
LOWEST = 0.04 * 1.3


def make_env(**kw: Any) -> FallingTorusEnv:
    return FallingTorusEnv(max_omega=MAX_OMEGA, max_spin=MAX_SPIN, release_height=RELEASE,
                           **RANDOMIZED, **kw)


def vec3_within(bound: float) -> st.SearchStrategy[Any]:
    """A 3-vector of norm <= bound, as a tuple, list or array."""
    direction = st.tuples(*[st.floats(-1.0, 1.0)] * 3).filter(lambda v: math.hypot(*v) > 0.0)
    return st.tuples(direction, st.floats(0.0, 1.0), st.sampled_from([tuple, list, np.array])).map(
        lambda t: t[2]([bound * (1 - 1e-9) * t[1] * x / math.hypot(*t[0]) for x in t[0]])
    )


@st.composite
def torus_in_box(draw: st.DrawFn) -> TorusParams:
    g = draw(st.floats(*RANDOMIZED["gamma_range"]))
    e = draw(st.floats(*RANDOMIZED["eps_range"]))
    D = draw(st.floats(*RANDOMIZED["D_range"]))
    return TorusParams(gamma=g, D=D, d=e * D)


FINITE = st.floats(allow_nan=False, allow_infinity=False)
VALID_OPTIONS = st.fixed_dictionaries({}, optional={
    "tilt_deg": st.one_of(st.floats(0.0, 90.0), st.integers(0, 90),
                          st.sampled_from([np.float32(45.0), -0.0])),
    "azimuth_deg": FINITE,
    "spin_angle_deg": FINITE,
    "omega": vec3_within(OMEGA_BOUND),
    "velocity": vec3_within(V_BOUND),
    "height": st.floats(LOWEST * 1.0001, RELEASE),
    "params": torus_in_box(),
})


@settings(FUZZ, max_examples=500)
@given(options=VALID_OPTIONS, seed=st.integers(0, 2**31))
def test_valid_reset_options_take_effect_and_the_episode_stays_in_bounds(
    options: dict[str, Any], seed: int
) -> None:
    env = make_env()
    obs, info = env.reset(seed=seed, options=options)
    space = env.observation_space
    assert space.contains(obs)
    state = env.state
    if "tilt_deg" in options:
        assert math.isclose(info["tilt_deg"], float(options["tilt_deg"]), abs_tol=1e-6)
    if "height" in options:
        assert info["height"] == options["height"]
    if "omega" in options:
        assert np.array_equal(state[3:6], np.asarray(options["omega"], dtype=np.float64))
    if "velocity" in options:
        assert np.array_equal(state[0:3], np.asarray(options["velocity"], dtype=np.float64))
    if "params" in options:
        assert env.torus == options["params"]
    rng = np.random.default_rng(seed)
    for _ in range(20):
        obs, r, term, trunc, _ = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
        assert space.contains(obs) and math.isfinite(r)
        if term or trunc:
            break


NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])
NOT_A_NUMBER = st.sampled_from(["5", None, True, [5.0], np.array(5.0), {"x": 5}, 5 + 0j])


def bad_vec3(bound: float) -> st.SearchStrategy[Any]:
    too_long = st.tuples(*[st.floats(-1e6, 1e6)] * 3).filter(
        lambda v: math.hypot(*v) > bound * (1 + 1e-9))
    return st.one_of(
        too_long,
        st.lists(st.floats(-0.1, 0.1), min_size=0, max_size=6).filter(lambda v: len(v) != 3),
        st.tuples(NON_FINITE, st.just(0.0), st.just(0.0)).flatmap(st.permutations),
        st.sampled_from(["abc", None, 1.0, ((0.0, 0.0, 0.0),), {"a": 1}, [[0.0], [0.0], [0.0]]]),
    )


INVALID_OPTIONS: dict[str, st.SearchStrategy[Any]] = {
    "tilt_deg": st.one_of(st.floats(-1e9, -1e-9), st.floats(90.0 + 1e-9, 1e9), NON_FINITE, NOT_A_NUMBER),
    "azimuth_deg": st.one_of(NON_FINITE, NOT_A_NUMBER),
    "spin_angle_deg": st.one_of(NON_FINITE, NOT_A_NUMBER),
    "omega": bad_vec3(OMEGA_BOUND),
    "velocity": bad_vec3(V_BOUND),
    # 0 < height <= r (7.5 mm, see below) with a flat torus puts its lowest point below the bottom.
    "height": st.one_of(st.floats(-1e9, 0.0), st.floats(RELEASE * (1 + 1e-9), 1e9),
                        st.floats(1e-9, 0.0075), NON_FINITE, NOT_A_NUMBER),
    "params": st.one_of(
        st.sampled_from(["default", None, 1, {"D": 0.05}]),
        # Tori that would widen the observation bounds: faster (gamma, k_circ, g), lighter (D).
        st.sampled_from([TorusParams(gamma=2.0), TorusParams(gamma=0.5), TorusParams(D=0.01, d=0.002),
                         TorusParams(k_circ=0.5), TorusParams(g=20.0)])),
}


@settings(FUZZ, max_examples=600)
@given(data=st.data(), name=st.sampled_from(sorted(INVALID_OPTIONS)))
def test_invalid_reset_option_raises_value_error_naming_it(data: st.DataObject, name: str) -> None:
    bad = data.draw(INVALID_OPTIONS[name], label=name)
    options = {name: bad}
    if name == "height":
        options["tilt_deg"] = 0.0
        options["params"] = TorusParams(gamma=1.2, D=0.05, d=0.015)  # r = 7.5 mm
    env = make_env()
    with pytest.raises(ValueError, match=name):
        env.reset(seed=0, options=options)


@settings(FUZZ, max_examples=100)
@given(key=st.one_of(st.text(max_size=15), st.integers(), st.none()).filter(
    lambda k: k not in RESET_OPTIONS))
def test_unknown_reset_option_raises_value_error_naming_it(key: Any) -> None:
    with pytest.raises(ValueError, match="unknown reset option") as err:
        make_env().reset(options={key: 1.0})
    assert repr(key) in str(err.value)


def test_a_rejected_reset_leaves_the_running_episode_untouched() -> None:
    """BUG (kkgym/envs/engine.py, Engine.reset_row): the clearance check ("the torus must start above
    the bottom") runs after the new state and packed params are written into the buffer. The
    ValueError is raised, but the env keeps stepping (no reset is required) from the rejected state:
    here a torus 4 mm above the bottom with another torus's parameters in the buffer while
    env.torus still reports the old one; the next step "lands" at once. Expected: a rejected reset
    changes nothing (check the clearance before writing, or restore the row), or else step() raises
    until a reset succeeds."""
    env = make_env(disturbance=0.0)
    env.reset(seed=0)
    for _ in range(10):
        env.step(np.zeros(3, dtype=np.float32))
    before = env._engine.buf.copy()
    torus = env.torus
    with pytest.raises(ValueError, match="above the bottom"):
        env.reset(options={"height": 0.004, "tilt_deg": 0.0, "params": TorusParams(gamma=1.25)})
    assert env.torus == torus
    if not np.array_equal(env._engine.buf, before):
        # The other acceptable fix: the half-reset env refuses to step until reset() succeeds.
        with pytest.raises(RuntimeError, match="reset"):
            env.step(np.zeros(3, dtype=np.float32))


# ----- actions --------------------------------------------------------------------------------
REAL_DTYPES = [np.float16, np.float32, np.float64, np.longdouble, np.int8, np.int16, np.int32,
               np.int64, np.uint8, np.uint64, np.bool_]


@st.composite
def finite_actions(draw: st.DrawFn, shape: tuple[int, ...]) -> Any:
    """Any finite real array of that shape (huge, tiny, subnormal, -0.0 included), sometimes as a
    list or a non-contiguous view."""
    dtype = np.dtype(draw(st.sampled_from(REAL_DTYPES)))
    if dtype.kind == "f":
        elements = hnp.from_dtype(dtype, allow_nan=False, allow_infinity=False, allow_subnormal=True)
        special = st.sampled_from([0.0, -0.0, 1.0, -1.0, 5e-324 if dtype.itemsize >= 8 else 0.0])
        a = draw(hnp.arrays(dtype, shape, elements=st.one_of(elements, special)))
    else:
        a = draw(hnp.arrays(dtype, shape))
    form = draw(st.sampled_from(["array", "list", "strided"]))
    if form == "list":
        return a.tolist()
    if form == "strided":
        wide = np.repeat(a, 2, axis=-1)
        return wide[..., ::2]
    return a


def _clipped(a: Any) -> np.ndarray:
    return np.clip(np.asarray(a, dtype=np.float64), -1.0, 1.0).astype(np.float32)


def _same(x: tuple, y: tuple) -> bool:
    return bool(np.array_equal(x[0], y[0]) and x[1:4] == y[1:4] and x[4] == y[4])


@settings(FUZZ, max_examples=600)
@given(actions=st.lists(finite_actions((3,)), min_size=1, max_size=4), seed=st.integers(0, 2**31))
def test_any_finite_action_equals_its_clipping(actions: list[Any], seed: int) -> None:
    env, twin = FallingTorusEnv(), FallingTorusEnv()
    env.reset(seed=seed)
    twin.reset(seed=seed)
    for a in actions:
        x = env.step(a)
        y = twin.step(_clipped(a))
        assert _same(x, y)
        if x[2] or x[3]:
            break


NON_FINITE_ACTIONS = st.tuples(
    st.sampled_from([np.float16, np.float32, np.float64]), st.integers(0, 2),
    st.sampled_from([np.nan, np.inf, -np.inf]), st.floats(-2.0, 2.0),
).map(lambda t: _with_bad(*t))


def _with_bad(dtype: Any, i: int, bad: float, fill: float) -> np.ndarray:
    a = np.full(3, fill, dtype=dtype)
    a[i] = bad
    return a


@settings(FUZZ, max_examples=150)
@given(bad=NON_FINITE_ACTIONS)
def test_non_finite_action_raises_value_error_and_changes_nothing(bad: np.ndarray) -> None:
    env, twin = FallingTorusEnv(), FallingTorusEnv()
    env.reset(seed=1)
    twin.reset(seed=1)
    with pytest.raises(ValueError, match="finite"):
        env.step(bad)
    a = np.full(3, 0.5, dtype=np.float32)
    assert _same(env.step(a), twin.step(a))


WRONG_SHAPES = hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4).filter(
    lambda s: s != (3,))


@settings(FUZZ, max_examples=150)
@given(shape=WRONG_SHAPES, dtype=st.sampled_from([np.float32, np.float64, np.int64]))
def test_wrong_action_shape_raises_value_error(shape: tuple[int, ...], dtype: Any) -> None:
    env = FallingTorusEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(shape, dtype=dtype))


@pytest.mark.parametrize("bad", ["abc", None, object(), [0.1, "x", 0.2]])
def test_non_numeric_action_raises_value_error(bad: Any) -> None:
    env = FallingTorusEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(bad)


N = 3


@settings(FUZZ, max_examples=300)
@given(actions=st.lists(finite_actions((N, 3)), min_size=1, max_size=3), seed=st.integers(0, 2**31))
def test_vector_env_any_finite_actions_equal_their_clipping(actions: list[Any], seed: int) -> None:
    env, twin = FallingTorusVectorEnv(num_envs=N), FallingTorusVectorEnv(num_envs=N)
    env.reset(seed=seed)
    twin.reset(seed=seed)
    for a in actions:
        x = env.step(a)
        y = twin.step(_clipped(a))
        for u, v in zip(x[:4], y[:4], strict=True):
            assert np.array_equal(u, v)


@settings(FUZZ, max_examples=150)
@given(bad=st.one_of(
    hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4).filter(lambda s: s != (N, 3))
    .map(np.zeros),
    st.tuples(st.integers(0, N - 1), st.integers(0, 2), st.sampled_from([np.nan, np.inf, -np.inf]))
    .map(lambda t: _with_bad_row(*t)),
))
def test_vector_env_rejects_wrong_shapes_and_non_finite_actions_changing_nothing(
    bad: np.ndarray
) -> None:
    env, twin = FallingTorusVectorEnv(num_envs=N), FallingTorusVectorEnv(num_envs=N)
    env.reset(seed=2)
    twin.reset(seed=2)
    with pytest.raises(ValueError, match=r"shape|finite"):
        env.step(bad)
    a = np.full((N, 3), -0.5, dtype=np.float32)
    for u, v in zip(env.step(a)[:4], twin.step(a)[:4], strict=True):
        assert np.array_equal(u, v)


def _with_bad_row(i: int, j: int, bad: float) -> np.ndarray:
    a = np.zeros((N, 3), dtype=np.float32)
    a[i, j] = bad
    return a
