"""FallingTorus-v0 (and every registered id): API conformance, determinism, episodes, rendering."""

from __future__ import annotations

import math
import pickle
import warnings

import cloudpickle
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import kkgym
from kkgym.envs import FallingTorusEnv
from kkgym.physics import TorusParams

RANDOMIZED = dict(gamma_range=(1.1, 1.4), eps_range=(0.1, 0.3), D_range=(0.03, 0.08), obs_noise=0.01)


def _run(env: gym.Env, actions: np.ndarray, seed: int) -> list[tuple]:
    out = []
    obs, _ = env.reset(seed=seed)
    out.append((obs.copy(),))
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs.copy(), r, term, trunc, info["tilt_deg"]))
        if term or trunc:
            break
    return out


@pytest.mark.parametrize("env_id", sorted(kkgym.ENV_IDS))
@pytest.mark.parametrize("kwargs", [{}, RANDOMIZED], ids=["default", "randomized"])
def test_gymnasium_and_sb3_env_checkers_pass_without_warnings(env_id: str, kwargs: dict) -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id, **kwargs)
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(gym.make(env_id, **kwargs).unwrapped, warn=True)


def test_make_with_module_prefix_and_kwargs_pass_through() -> None:
    env = gym.make("kkgym:FallingTorus-v0", release_height=0.5, max_tilt_deg=10.0)
    assert env.unwrapped.config.release_height == 0.5
    assert env.unwrapped.config.max_tilt_deg == 10.0
    assert env.spec is not None and env.spec.max_episode_steps == 800
    _obs, info = env.reset(seed=0)
    assert info["tilt_deg"] <= 10.0
    assert info["height"] == 0.5


def test_same_seed_same_episode_bit_for_bit_and_other_seed_differs() -> None:
    acts = np.random.default_rng(3).uniform(-1, 1, (400, 3)).astype(np.float32)
    a = _run(gym.make("FallingTorus-v0"), acts, seed=11)
    b = _run(gym.make("FallingTorus-v0"), acts, seed=11)
    c = _run(gym.make("FallingTorus-v0"), acts, seed=12)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        for u, v in zip(x, y, strict=True):
            assert np.array_equal(u, v)
    assert not np.array_equal(a[0][0], c[0][0])


def test_reset_without_seed_continues_the_stream() -> None:
    env = gym.make("FallingTorus-v0")
    o1, _ = env.reset(seed=5)
    o2, _ = env.reset()
    env2 = gym.make("FallingTorus-v0")
    p1, _ = env2.reset(seed=5)
    p2, _ = env2.reset()
    assert np.array_equal(o1, p1) and np.array_equal(o2, p2) and not np.array_equal(o1, o2)


def test_out_of_range_actions_are_clipped() -> None:
    acts_big = np.full((50, 3), 7.0, dtype=np.float32)
    acts_one = np.ones((50, 3), dtype=np.float32)
    a = _run(gym.make("FallingTorus-v0"), acts_big, seed=2)
    b = _run(gym.make("FallingTorus-v0"), acts_one, seed=2)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x[0], y[0])
    env = gym.make("FallingTorus-v0")
    env.reset(seed=2)
    obs_huge = env.step(np.array([1e300, -1e300, 0.0]))[0]  # float64 beyond float32: still clipped
    env.reset(seed=2)
    obs_unit = env.step(np.array([1.0, -1.0, 0.0], dtype=np.float32))[0]
    assert np.array_equal(obs_huge, obs_unit)


@pytest.mark.parametrize("bad", [[np.nan, 0, 0], [0, np.inf, 0], [0, 0, -np.inf]])
def test_non_finite_actions_raise_value_error_and_change_nothing(bad: list) -> None:
    env = gym.make("FallingTorus-v0")
    env.reset(seed=0)
    before = env.unwrapped.state
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array(bad, dtype=np.float32))
    assert np.array_equal(env.unwrapped.state, before)


def test_wrong_action_shape_raises_value_error() -> None:
    env = gym.make("FallingTorus-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(2, dtype=np.float32))


def _fall(env: gym.Env, seed: int = 0, options: dict | None = None, action=None):
    obs, info = env.reset(seed=seed, options=options)
    a = np.zeros(3, dtype=np.float32) if action is None else action
    n = 0
    while True:
        obs, r, term, trunc, info = env.step(a)
        n += 1
        assert np.all(np.isfinite(obs)) and math.isfinite(r)
        assert env.observation_space.contains(obs)
        if term or trunc:
            return obs, r, term, trunc, info, n


def test_landing_terminates_with_end_of_episode_info() -> None:
    env = gym.make("FallingTorus-v0")
    _obs, _r, term, trunc, info, _n = _fall(env, seed=4)
    assert term and not trunc
    for key in ("success", "tilt_at_landing_deg", "landing_speed", "fall_time", "landed"):
        assert key in info
    assert abs(info["clearance"]) < 1e-9  # contact located inside the substep
    assert 0.0 < info["fall_time"] < 20.0
    assert info["fall_time"] == pytest.approx(info["time"])
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(3, dtype=np.float32))


def test_flat_non_spinning_release_lands_flat_under_zero_torque() -> None:
    env = gym.make("FallingTorus-v0", disturbance=0.0)
    *_, info, _ = _fall(env, options={"tilt_deg": 0.0, "omega": (0.0, 0.0, 0.0)})
    assert info["success"] and info["tilt_at_landing_deg"] < 1e-6
    # Falls at about the flat terminal speed after 1 m (PHYSICS.md §5: ~0.16 m/s).
    assert info["landing_speed"] == pytest.approx(env.unwrapped.torus.terminal_speed_axial, rel=0.02)


def test_sixty_degree_release_does_not_land_flat_under_zero_torque() -> None:
    env = gym.make("FallingTorus-v0", disturbance=0.0)
    *_, info, _ = _fall(env, options={"tilt_deg": 60.0, "omega": (0.0, 0.0, 0.0)})
    assert not info["success"]
    assert info["tilt_at_landing_deg"] == pytest.approx(60.0, abs=1e-6)  # no torque: tilt is kept


def test_reset_options_set_the_initial_state() -> None:
    env = gym.make("FallingTorus-v0")
    obs, info = env.reset(seed=1, options={"tilt_deg": 30.0, "azimuth_deg": 45.0,
                                           "omega": (0.1, -0.2, 2.0), "height": 0.7,
                                           "velocity": (0.0, 0.0, -0.05)})
    s = env.unwrapped.state
    assert info["tilt_deg"] == pytest.approx(30.0)
    assert np.allclose(s[3:6], (0.1, -0.2, 2.0)) and s[12] == 0.7 and s[2] == -0.05
    assert np.allclose(obs[3:6] * 5.0, (0.1, -0.2, 2.0), atol=1e-6)
    assert abs(obs[8]) == pytest.approx(math.cos(math.radians(30.0)), abs=1e-6)
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"tilt": 3})
    with pytest.raises(ValueError, match="tilt_deg"):
        env.reset(options={"tilt_deg": 120.0})
    with pytest.raises(ValueError, match="above the bottom"):
        env.reset(options={"height": 0.001})
    # Options beyond what the observation bounds were derived for are refused, not silently allowed.
    with pytest.raises(ValueError, match="omega"):
        env.reset(options={"omega": (0.0, 0.0, 100.0)})
    with pytest.raises(ValueError, match="velocity"):
        env.reset(options={"velocity": (0.0, 0.0, -3.0)})
    with pytest.raises(ValueError, match="height"):
        env.reset(options={"height": 5.0})
    with pytest.raises(ValueError, match="params"):
        env.reset(options={"params": TorusParams(D=0.01, d=0.002)})


def test_numerical_failure_truncates_with_flag_and_no_nan() -> None:
    # 1e9 rad/s would need ~1e7 RK4 steps per substep: the kernel refuses and flags it.
    env = gym.make("FallingTorus-v0", max_spin=1e9)
    env.reset(seed=0, options={"omega": (0.0, 0.0, 1e9)})
    obs, r, term, trunc, info = env.step(np.zeros(3, dtype=np.float32))
    assert trunc and not term and info["numerical_error"]
    assert np.all(np.isfinite(obs)) and math.isfinite(r)


def test_rising_torus_is_truncated_at_the_time_limit() -> None:
    env = gym.make("FallingTorus-v0", params=TorusParams(gamma=0.8), max_episode_time=2.0)
    *_, term, trunc, info, n = _fall(env, options={"tilt_deg": 0.0})
    assert trunc and not term and not info["success"] and not info["landed"]
    assert n == 80


def test_registered_time_limit_truncates() -> None:
    env = gym.make("FallingTorus-v0", params=TorusParams(gamma=0.8), max_episode_steps=30)
    *_, _term, trunc, _info, n = _fall(env)
    assert trunc and n == 30


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"control_dt": 0.0}, "control_dt"),
        ({"control_dt": float("nan")}, "control_dt"),
        ({"substeps": 0}, "substeps"),
        ({"substeps": 2.5}, "substeps"),
        ({"release_height": 0.01}, "release_height"),
        ({"max_tilt_deg": 91.0}, "max_tilt_deg"),
        ({"max_omega": -1.0}, "max_omega"),
        ({"max_spin": float("inf")}, "max_spin"),
        ({"max_torque": -1e-3}, "max_torque"),
        ({"disturbance": -0.1}, "disturbance"),
        ({"disturbance_tau": 0.0}, "disturbance_tau"),
        ({"obs_noise": -1.0}, "obs_noise"),
        ({"gamma_range": (0.9, 1.1)}, "gamma_range"),
        ({"gamma_range": (1.4, 1.1)}, "gamma_range"),
        ({"eps_range": (0.1, 0.95)}, "eps_range|d/D"),
        ({"D_range": (-0.01, 0.1)}, "D_range"),
        ({"D_range": (0.05, 3.0)}, "release_height"),
        ({"task": "hover"}, "task"),
        ({"params": "no-such-preset"}, "preset"),
        ({"render_mode": "ascii"}, "render_mode"),
        ({"success_tilt_deg": 0.0}, "success_tilt_deg"),
    ],
)
def test_invalid_arguments_raise_value_error_naming_them(kwargs: dict, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        gym.make("FallingTorus-v0", **kwargs)


def test_unknown_keyword_is_a_type_error() -> None:
    with pytest.raises(TypeError):
        FallingTorusEnv(relase_height=1.0)  # type: ignore[call-arg]


def test_observations_stay_inside_the_declared_bounds_under_random_actions() -> None:
    env = gym.make("FallingTorus-v0", **RANDOMIZED, max_tilt_deg=90.0, max_spin=10.0)
    rng = np.random.default_rng(0)
    for ep in range(5):
        obs, _ = env.reset(seed=ep)
        assert env.observation_space.contains(obs)
        done = False
        while not done:
            obs, _r, term, trunc, _ = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
            assert env.observation_space.contains(obs)
            done = term or trunc


def test_domain_randomization_resamples_the_torus_at_each_reset() -> None:
    env = gym.make("FallingTorus-v0", **RANDOMIZED)
    tori = []
    for s in range(5):
        env.reset(seed=s)
        tori.append(env.unwrapped.torus)
    assert len({(t.gamma, t.D, t.d) for t in tori}) == 5
    for t in tori:
        assert 1.1 <= t.gamma <= 1.4 and 0.03 <= t.D <= 0.08 and 0.1 <= t.eps <= 0.3 + 1e-12


def test_disturbance_zero_makes_zero_torque_falls_deterministic_in_the_seed_only_by_the_start() -> None:
    # With the disturbance off, two episodes from the same initial state are identical whatever
    # the seed: the seed only enters through the initial draw and the noise.
    opts = {"tilt_deg": 20.0, "azimuth_deg": 0.0, "spin_angle_deg": 0.0, "omega": (0.2, 0.0, 1.0)}
    a = _fall(gym.make("FallingTorus-v0", disturbance=0.0), seed=1, options=opts)
    b = _fall(gym.make("FallingTorus-v0", disturbance=0.0), seed=2, options=opts)
    assert np.array_equal(a[0], b[0]) and a[-1] == b[-1]
    c = _fall(gym.make("FallingTorus-v0"), seed=1, options=opts)
    d = _fall(gym.make("FallingTorus-v0"), seed=2, options=opts)
    assert not np.array_equal(c[0], d[0])


def test_rgb_array_frames_have_a_fixed_shape_and_follow_the_orientation() -> None:
    env = gym.make("FallingTorus-v0", render_mode="rgb_array")
    env.reset(seed=0, options={"tilt_deg": 0.0})
    f0 = env.render()
    env.reset(seed=0, options={"tilt_deg": 80.0})
    f1 = env.render()
    assert f0.dtype == np.uint8 and f0.ndim == 3 and f0.shape[2] == 3 and f0.shape == f1.shape
    assert not np.array_equal(f0, f1)
    assert env.metadata["render_fps"] == pytest.approx(1.0 / env.unwrapped.config.control_dt)
    env.close()


def test_record_video_wrapper_writes_a_file(tmp_path) -> None:
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(gym.make("FallingTorus-v0", render_mode="rgb_array", release_height=0.1),
                      str(tmp_path), episode_trigger=lambda k: True, disable_logger=True)
    _fall(env)
    env.close()
    assert list(tmp_path.glob("*.mp4"))


@pytest.mark.parametrize("dumps,loads", [(pickle.dumps, pickle.loads),
                                         (cloudpickle.dumps, cloudpickle.loads)])
def test_pickle_round_trip_steps_identically(dumps, loads) -> None:
    env = gym.make("FallingTorus-v0")
    env.reset(seed=9)
    for _ in range(10):
        env.step(np.full(3, 0.3, dtype=np.float32))
    clone = loads(dumps(env))
    acts = np.random.default_rng(1).uniform(-1, 1, (30, 3)).astype(np.float32)
    for a in acts:
        x = env.step(a)
        y = clone.step(a)
        assert np.array_equal(x[0], y[0]) and x[1:4] == y[1:4]


def test_sb3_ppo_trains_a_couple_of_thousand_steps() -> None:
    from stable_baselines3 import PPO

    env = gym.make("FallingTorus-v0")
    model = PPO("MlpPolicy", env, n_steps=512, batch_size=128, n_epochs=1, seed=0, device="cpu",
                policy_kwargs={"net_arch": [16, 16]})
    model.learn(2048)
    assert model.num_timesteps >= 2048
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert env.action_space.contains(action)


@pytest.mark.parametrize("bad", [np.array(["0.1", "0.2", "0.3"]), np.array([1j, 0, 0]),
                                 np.array([object(), 0, 0], dtype=object)])
def test_non_real_actions_are_rejected(bad: np.ndarray) -> None:
    env = gym.make("FallingTorus-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="real numeric"):
        env.step(bad)


def test_options_must_be_a_mapping() -> None:
    env = gym.make("FallingTorus-v0")
    with pytest.raises(ValueError, match="options must be a mapping"):
        env.reset(options="ab")  # type: ignore[arg-type]


def test_refused_reset_leaves_the_running_episode_untouched() -> None:
    env = gym.make("FallingTorus-v0")
    env.reset(seed=0)
    env.step(np.zeros(3, dtype=np.float32))
    before = env.unwrapped.state
    with pytest.raises(ValueError, match="above the bottom"):
        env.reset(options={"height": 0.004, "tilt_deg": 0.0})
    assert np.array_equal(env.unwrapped.state, before)


def test_torque_bound_scales_with_each_randomized_torus_unless_fixed() -> None:
    env = gym.make("FallingTorus-v0", D_range=(0.03, 0.08))
    for seed in range(3):
        env.reset(seed=seed)
        e = env.unwrapped
        assert e._engine.cfg[0, 0] == pytest.approx(0.01 * e.torus.T_g)
    fixed = gym.make("FallingTorus-v0", D_range=(0.03, 0.08), max_torque=2e-5)
    fixed.reset(seed=0)
    assert fixed.unwrapped._engine.cfg[0, 0] == 2e-5
