"""Fuzzing the environments' arguments (EnvConfig fields, hypothesis): valid combinations construct
the single and the vector env and step them with finite observations inside the declared space;
invalid values raise ValueError whose message starts with the argument's name."""

from __future__ import annotations

import math
import re
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import kkgym
from kkgym.envs import EnvConfig, FallingTorusEnv, FallingTorusVectorEnv, Task

#: Shared hypothesis settings: no deadline (shared slow cores), no example database on disk.
FUZZ = settings(deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
#: Default torus: R + r = 0.03 m, the lowest valid release height.
LOWEST = 0.03


def log_uniform(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(math.log(lo), math.log(hi)).map(lambda x: min(max(math.exp(x), lo), hi))


def or_extremes(base: st.SearchStrategy[Any], *values: Any) -> st.SearchStrategy[Any]:
    return st.one_of(st.sampled_from(values), base)


def sorted_pair(s: st.SearchStrategy[float]) -> st.SearchStrategy[tuple[float, float]]:
    return st.tuples(s, s).map(lambda p: (min(p), max(p)))


@st.composite
def env_kwargs(draw: st.DrawFn) -> dict[str, Any]:
    """Valid keyword arguments of the env (all EnvConfig fields but params and render_mode)."""
    kw: dict[str, Any] = {}
    D_range = draw(st.one_of(st.none(), sorted_pair(log_uniform(0.005, 0.3))))
    eps_range = draw(st.one_of(st.none(), sorted_pair(log_uniform(1 / 101, 1 / 2.01))))
    eps_hi = 0.2 if eps_range is None else eps_range[1]
    D_hi = 0.05 if D_range is None else D_range[1]
    lowest = D_hi * (1 + eps_hi) / 2
    if D_range is None:  # the nominal torus is checked too (see the eps_range test below)
        lowest = max(lowest, LOWEST)
    kw["release_height"] = draw(or_extremes(log_uniform(lowest * 1.001, 20.0), lowest * 1.001, 1.0))
    kw["D_range"] = D_range
    kw["eps_range"] = eps_range
    kw["gamma_range"] = draw(st.one_of(
        st.none(), sorted_pair(log_uniform(1.001, 10.0)), sorted_pair(log_uniform(0.01, 0.999)),
        st.sampled_from([(1.001, 1.001), (0.999, 0.999), (1e-3, 0.5), (2.0, 1e3)])))
    kw["task"] = draw(st.sampled_from([*Task, *(t.value for t in Task)]))
    kw["control_dt"] = draw(or_extremes(log_uniform(1e-3, 0.2), 1e-3, 0.025, 0.2))
    kw["substeps"] = draw(st.one_of(st.integers(1, 12), st.just(np.int64(3))))
    kw["max_tilt_deg"] = draw(or_extremes(st.floats(0.0, 90.0), 0.0, 90.0))
    kw["max_omega"] = draw(or_extremes(st.floats(0.0, 5.0), 0.0))
    kw["max_spin"] = draw(or_extremes(st.floats(0.0, 50.0), 0.0))
    kw["max_torque"] = draw(st.one_of(st.none(), st.just(0.0), log_uniform(1e-8, 1e-3)))
    kw["torque_fraction"] = draw(or_extremes(st.floats(0.0, 1.0), 0.0, 0.01, 1.0))
    kw["disturbance"] = draw(or_extremes(st.floats(0.0, 2.0), 0.0))
    kw["disturbance_tau"] = draw(or_extremes(log_uniform(1e-3, 10.0), 1e-3))
    kw["obs_noise"] = draw(or_extremes(st.floats(0.0, 1.0), 0.0))
    kw["max_episode_time"] = draw(or_extremes(log_uniform(0.01, 30.0), 0.01, 20.0))
    kw["success_tilt_deg"] = draw(or_extremes(st.floats(0.01, 90.0), 90.0, 5.0))
    return kw


def _check_step(space: gym.spaces.Box, obs: np.ndarray, reward: Any) -> None:
    assert space.contains(obs), (obs, space.high)
    assert np.all(np.isfinite(reward))


@settings(FUZZ, max_examples=500)
@given(kw=env_kwargs(), render=st.sampled_from([None, "rgb_array"]), seed=st.integers(0, 2**31))
def test_valid_arguments_construct_and_step_single_and_vector_envs(
    kw: dict[str, Any], render: str | None, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    env = gym.make("FallingTorus-v0", render_mode=render, **kw)
    space = env.observation_space
    assert np.all(np.isfinite(space.high))
    obs, _ = env.reset(seed=seed)
    assert space.contains(obs)
    cfg = env.unwrapped.config
    for _ in range(150):
        obs, r, term, trunc, info = env.step(rng.uniform(-1.5, 1.5, 3))
        _check_step(space, obs, r)
        if term or trunc:
            # Ended by the env itself (contact, its time limit, a numerical error) rather than by
            # gym.make's TimeLimit at 800 steps: then the end-of-episode keys are there.
            by_env = term or "numerical_error" in info or info["time"] >= cfg.max_episode_time - 1e-9
            assert by_env or env.unwrapped._engine.steps[0] == 800
            if by_env:
                assert isinstance(info["success"], bool)
                if cfg.task is not Task.LAND_FLAT:
                    assert isinstance(info["regime"], str)
            obs, _ = env.reset()
            assert space.contains(obs)

    venv = gym.make_vec("FallingTorus-v0", num_envs=3, **kw)
    vspace = venv.single_observation_space
    assert np.array_equal(vspace.high, space.high)
    obs, _ = venv.reset(seed=seed)
    for _ in range(40):
        obs, r, term, trunc, _ = venv.step(rng.uniform(-1.5, 1.5, (3, 3)))
        for o in obs:
            _check_step(vspace, o, r)


def test_human_render_mode_constructs() -> None:
    assert FallingTorusEnv(render_mode="human").render_mode == "human"


# ----- invalid values -------------------------------------------------------------------------
NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf, np.float32(np.nan)])
NEGATIVE = log_uniform(1e-300, 1e300).map(lambda x: -x)
NOT_A_NUMBER = st.sampled_from(["1.0", None, [1.0], (1.0,), 1 + 0j, np.array(1.0), True, False])
NOT_A_NUMBER_OR_NONE = NOT_A_NUMBER.filter(lambda v: v is not None)
BAD_PAIR = st.sampled_from([1.2, "ab", (1.1,), (1.1, 1.2, 1.3), [None, 1.2], (1.2, math.nan),
                            (math.inf, 1.2), (True, 1.2), (1.1, "1.2")])

INVALID: dict[str, st.SearchStrategy[Any]] = {
    "control_dt": st.one_of(st.just(0.0), NEGATIVE, NON_FINITE, NOT_A_NUMBER),
    "substeps": st.one_of(st.integers(-10**6, 0), st.integers(10_001, 10**9),
                          st.sampled_from([2.5, 3.0, np.float64(3.0), True, "3", None, math.nan])),
    "release_height": st.one_of(st.floats(-1e3, LOWEST), NON_FINITE, NOT_A_NUMBER),
    "max_tilt_deg": st.one_of(st.floats(-1e6, -1e-9), st.floats(90.0 + 1e-9, 1e6), NON_FINITE,
                              NOT_A_NUMBER),
    "max_omega": st.one_of(NEGATIVE, NON_FINITE, NOT_A_NUMBER),
    "max_spin": st.one_of(NEGATIVE, NON_FINITE, NOT_A_NUMBER),
    "max_torque": st.one_of(NEGATIVE, NON_FINITE, NOT_A_NUMBER_OR_NONE),
    "torque_fraction": st.one_of(NEGATIVE, NON_FINITE, NOT_A_NUMBER),
    "disturbance": st.one_of(NEGATIVE, NON_FINITE, NOT_A_NUMBER),
    "disturbance_tau": st.one_of(st.just(0.0), NEGATIVE, NON_FINITE, NOT_A_NUMBER),
    "obs_noise": st.one_of(NEGATIVE, NON_FINITE, NOT_A_NUMBER),
    "max_episode_time": st.one_of(st.just(0.0), NEGATIVE, NON_FINITE, NOT_A_NUMBER),
    "success_tilt_deg": st.one_of(st.floats(-1e6, 0.0), st.floats(90.0 + 1e-9, 1e6), NON_FINITE,
                                  NOT_A_NUMBER),
    "gamma_range": st.one_of(
        BAD_PAIR,
        st.tuples(log_uniform(1e-3, 1.0), log_uniform(1.0, 1e3)),  # contains 1
        sorted_pair(log_uniform(1.01, 10.0)).map(lambda p: (p[1] + 0.1, p[0])),  # reversed
        st.sampled_from([(1e-4, 0.5), (1.1, 1e4), (0.0, 0.5)])),  # outside [1e-3, 1e3]
    "eps_range": st.one_of(
        BAD_PAIR, st.sampled_from([(-0.1, 0.2), (0.1, 1.5), (0.3, 0.1)])),
    "D_range": st.one_of(
        BAD_PAIR, st.sampled_from([(-0.01, 0.05), (0.05, 2e3), (0.08, 0.03)])),
    "task": st.one_of(st.text(max_size=10).filter(lambda s: s not in {t.value for t in Task}),
                      st.sampled_from([None, 0, 1.0, ["land_flat"]])),
    "render_mode": st.one_of(st.text(max_size=10).filter(lambda s: s not in {"rgb_array", "human"}),
                             st.sampled_from([0, ["human"], True])),
    "params": st.sampled_from([1, None, 0.05, {"D": 0.05}, ["default"]]),
}


@settings(FUZZ, max_examples=300)
@given(data=st.data(), name=st.sampled_from(sorted(INVALID)))
def test_invalid_argument_raises_value_error_naming_it(data: st.DataObject, name: str) -> None:
    bad = data.draw(INVALID[name], label=name)
    with pytest.raises(ValueError, match=rf"^{re.escape(name)}\b") as err:
        EnvConfig(**{name: bad})
    # The env and the vector env give the same error; gym.make too, except for a render_mode that
    # is not a string, on which gymnasium's own make() fails first (AttributeError in its check).
    with pytest.raises(ValueError, match=re.escape(str(err.value))):
        FallingTorusEnv(**{name: bad})
    if name != "render_mode":
        with pytest.raises(ValueError, match=re.escape(str(err.value))):
            gym.make("FallingTorus-v0", **{name: bad})
    # The vector env has its own render_mode check (it never renders).
    vmatch = "^render_mode" if name == "render_mode" else re.escape(str(err.value))
    with pytest.raises(ValueError, match=vmatch):
        FallingTorusVectorEnv(num_envs=2, **{name: bad})


def test_unknown_preset_name_raises_naming_the_preset() -> None:
    with pytest.raises(ValueError, match=r"^preset must be one of"):
        EnvConfig(params="no-such-torus")


def test_release_height_below_a_randomized_torus_is_rejected_naming_release_height() -> None:
    with pytest.raises(ValueError, match=r"^release_height must be > R \+ r"):
        EnvConfig(D_range=(0.05, 3.0))


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"eps_range": (0.005, 0.2)}, "eps_range"),  # D/d - 1 = 199, beyond Table 1
        ({"D_range": (0.0, 0.05)}, "D_range"),  # D = 0
    ],
)
def test_randomization_range_reaching_an_invalid_torus_names_the_range(
    kwargs: dict[str, Any], name: str
) -> None:
    """BUG (kkgym/envs/config.py, EnvConfig.corner_params): the message is "the randomization
    ranges reach an invalid torus (gamma=1.2, eps=0.0, D=0.05): d must be ..." -- it names the
    corner's values but not the argument (eps_range / D_range) the user has to change."""
    with pytest.raises(ValueError, match=name):
        EnvConfig(**kwargs)


def test_release_height_is_checked_against_the_randomized_tori_not_the_replaced_nominal_one() -> None:
    """BUG (kkgym/envs/config.py, EnvConfig.__post_init__, `lowest = p.R + p.r if self.D_range is
    None else 0.0`): with eps_range set, the nominal torus (eps = 0.2, R + r = 0.030 m) is never
    released, yet it still sets the lowest release height. Every torus of eps_range=(0.1, 0.1) has
    R + r = 0.0275 m, so release_height=0.029 is valid, but it raises "release_height must be > R + r
    = 0.030000000000000002 m". D_range skips that nominal check already; eps_range should too."""
    cfg = EnvConfig(eps_range=(0.1, 0.1), release_height=0.029)
    assert all(c.R + c.r < 0.029 for c in cfg.corner_params())


def test_every_registered_id_accepts_the_fuzzed_argument_set() -> None:
    for env_id in kkgym.ENV_IDS:
        env = gym.make(env_id, control_dt=0.05, substeps=2, obs_noise=0.1,
                       gamma_range=(1.1, 1.3), eps_range=(0.1, 0.3), D_range=(0.03, 0.08))
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs)
