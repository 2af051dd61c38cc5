"""FallingTorusVectorEnv and the SB3 adapter: the same numbers as single envs, Gymnasium semantics."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import kkgym
from kkgym.envs import FallingTorusVectorEnv


def _singles(n: int, seed: int, **kw) -> list[gym.Env]:
    envs = [gym.make("FallingTorus-v0", **kw) for _ in range(n)]
    for i, e in enumerate(envs):
        e.reset(seed=seed + i)
    return envs


@pytest.mark.parametrize("n", [1, 5])
def test_rows_equal_single_envs_seeded_seed_plus_i_across_autoresets(n: int) -> None:
    kw = dict(release_height=0.3, max_episode_steps=60)  # short episodes: many autoresets
    venv = gym.make_vec("FallingTorus-v0", num_envs=n, **kw)
    obs, _ = venv.reset(seed=100)
    singles = _singles(n, 100, **kw)
    first = [gym.make("FallingTorus-v0", **kw).reset(seed=100 + i)[0] for i in range(n)]
    assert all(np.array_equal(obs[i], first[i]) for i in range(n))
    done = [False] * n
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(400):
        a = rng.uniform(-1.2, 1.2, (n, 3)).astype(np.float32)
        o, r, te, tr, info = venv.step(a)
        for i, e in enumerate(singles):
            if done[i]:  # NEXT_STEP: the vector env resets this row now
                so, sinfo = e.reset()
                sr, ste, strn = 0.0, False, False
                done[i] = False
            else:
                so, sr, ste, strn, sinfo = e.step(a[i])
                done[i] = ste or strn
                ends += done[i]
            assert np.array_equal(so, o[i]) and sr == r[i] and ste == te[i] and strn == tr[i]
            # The per-step infos too, the reset step's included (they describe the new episode).
            for key in ("tilt_deg", "height", "clearance", "time", "reward_tilt", "reward_terminal"):
                assert info[key][i] == sinfo[key], (key, info[key][i], sinfo[key])
    assert ends >= n  # the comparison crossed episode boundaries


def test_make_vec_declares_spaces_and_autoreset_mode() -> None:
    venv = gym.make_vec("FallingTorus-v0", num_envs=3)
    assert isinstance(venv.unwrapped, FallingTorusVectorEnv)
    assert venv.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert venv.observation_space.shape == (3, 13) and venv.action_space.shape == (3, 3)
    assert venv.single_observation_space == gym.make("FallingTorus-v0").observation_space
    obs, info = venv.reset(seed=0)
    assert venv.observation_space.contains(obs)
    assert info["tilt_deg"].shape == (3,) and info["_tilt_deg"].all()


def test_same_step_autoreset_returns_reset_obs_and_final_obs() -> None:
    kw = dict(release_height=0.2, disturbance=0.0)
    venv = FallingTorusVectorEnv(num_envs=2, autoreset_mode="SameStep", **kw)
    assert venv.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    venv.reset(seed=7)
    single = gym.make("FallingTorus-v0", **kw)
    so, _ = single.reset(seed=7)
    a = np.zeros((2, 3), dtype=np.float32)
    while True:
        o, _r, te, _tr, info = venv.step(a)
        so, _sr, ste, strn, sinfo = single.step(a[0])
        if ste or strn:
            break
        assert np.array_equal(o[0], so)
    assert te[0] and info["_final_obs"][0]
    assert np.array_equal(info["final_obs"][0], so)
    assert info["success"][0] == sinfo["success"]
    assert info["tilt_at_landing_deg"][0] == pytest.approx(sinfo["tilt_at_landing_deg"])
    reset_obs, _ = single.reset()
    assert np.array_equal(o[0], reset_obs)


def test_vector_env_truncates_at_max_episode_steps_and_rejects_bad_actions() -> None:
    venv = gym.make_vec("FallingTorus-v0", num_envs=2, max_episode_steps=5,
                        params=kkgym.physics.TorusParams(gamma=0.9))
    venv.reset(seed=0)
    for _k in range(5):
        _, _, te, tr, _ = venv.step(np.zeros((2, 3), dtype=np.float32))
    assert tr.all() and not te.any()
    with pytest.raises(ValueError, match="finite"):
        venv.step(np.full((2, 3), np.nan, dtype=np.float32))
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((3, 3), dtype=np.float32))


def test_reset_mask_resets_only_the_chosen_rows() -> None:
    venv = FallingTorusVectorEnv(num_envs=3)
    venv.reset(seed=1)
    venv.step(np.ones((3, 3), dtype=np.float32))
    before = venv.states
    _obs, _ = venv.reset(options={"reset_mask": np.array([False, True, False])})
    after = venv.states
    assert np.array_equal(before[0], after[0]) and np.array_equal(before[2], after[2])
    assert not np.array_equal(before[1], after[1])


@pytest.mark.parametrize("parallel", [True, None], ids=["threads", "auto"])
def test_parallel_path_gives_the_same_numbers_as_the_serial_one(parallel: bool | None) -> None:
    # Batches stepped with both threads (or switching between the paths, as the automatic choice
    # does while it probes them) must give every row the numbers of a small serial batch.
    big = FallingTorusVectorEnv(num_envs=70, release_height=0.3, parallel=parallel)
    small = FallingTorusVectorEnv(num_envs=2, release_height=0.3, parallel=False)
    big.reset(seed=0)
    small.reset(seed=[68, 69])
    rng = np.random.default_rng(5)
    for _ in range(100):
        a = rng.uniform(-1, 1, (70, 3)).astype(np.float32)
        ob, rb, *_ = big.step(a)
        os_, rs, *_ = small.step(a[68:])
        assert np.array_equal(ob[68:], os_) and np.array_equal(rb[68:], rs)


def test_sb3_adapter_trains_ppo_without_dummyvecenv() -> None:
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from kkgym.sb3 import FallingTorusSB3VecEnv

    venv = VecMonitor(FallingTorusSB3VecEnv(num_envs=4, release_height=0.3))
    model = PPO("MlpPolicy", venv, n_steps=128, batch_size=128, n_epochs=1, seed=0, device="cpu",
                policy_kwargs={"net_arch": [16, 16]})
    model.learn(1024)
    assert model.num_timesteps >= 1024
    assert len(model.ep_info_buffer) > 0  # episodes ended and were counted
    assert len(model.ep_success_buffer) > 0  # is_success reached SB3


def test_sb3_adapter_auto_resets_with_terminal_observation_and_seeds() -> None:
    from kkgym.sb3 import FallingTorusSB3VecEnv

    def run(seed: int) -> list[np.ndarray]:
        v = FallingTorusSB3VecEnv(num_envs=2, release_height=0.2)
        v.seed(seed)
        out = [v.reset()]
        for _ in range(120):
            v.step_async(np.zeros((2, 3), dtype=np.float32))
            obs, _rew, dones, infos = v.step_wait()
            out.append(obs)
            for i in np.flatnonzero(dones):
                assert "terminal_observation" in infos[i] and "TimeLimit.truncated" in infos[i]
                assert "is_success" in infos[i]
        return out

    a, b = run(3), run(3)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def test_automatic_parallel_choice_probes_both_paths_and_keeps_the_faster() -> None:
    from kkgym.envs.engine import _AutoParallel

    auto = _AutoParallel(1024)
    if not auto.enabled:
        pytest.skip("numba has one thread here")

    def drive(steps: int, t_threads: float, t_serial: float) -> tuple[list[bool], list[int]]:
        """Steps as the engine takes them (timing only the probe steps); returns the paths used
        and the steps at which a re-timing began."""
        used, starts = [], []
        for _ in range(steps):
            timed_before = auto.probing
            mode = auto.choose()
            if auto.probing:
                if not timed_before:
                    starts.append(auto.count)
                auto.record(mode, t_threads if mode else t_serial)
            used.append(mode)
        return used, starts

    used, _ = drive(2 * auto.PROBE, 1e-3, 4e-3)  # threads 4 times faster
    assert used.count(True) == auto.PROBE and used.count(False) == auto.PROBE
    used, starts = drive(auto.FIRST_REPROBE - 2 * auto.PROBE - 1, 1e-3, 4e-3)
    assert all(used) and starts == []
    # The load changes: threads now slow. From the next re-timing (step 64) on, the serial path.
    used, starts = drive(100, 8e-3, 4e-3)
    assert starts == [auto.FIRST_REPROBE]
    assert not any(used[2 * auto.PROBE:])
    # Re-timed at 64, 256 and 1024 steps, then every REPROBE steps.
    _, starts = drive(3 * auto.REPROBE, 8e-3, 4e-3)
    assert starts[:2] == [256, 1024] and np.all(np.diff(starts[1:]) == auto.REPROBE)
    assert not _AutoParallel(8).enabled  # small batches are stepped serially


def test_sb3_adapter_is_success_is_the_regime_on_regime_tasks() -> None:
    """On a regime task SB3's is_success is info["regime"] == the task's regime (not the land-flat
    success, always False there); a zero-torque fall makes neither regime, so it is False."""
    pytest.importorskip("stable_baselines3")
    from kkgym.sb3 import FallingTorusSB3VecEnv

    for task in ("zigzag", "helical"):
        v = FallingTorusSB3VecEnv(num_envs=2, max_episode_steps=240, task=task, release_height=3.0,
                                  max_episode_time=12.0, control_dt=0.05, disturbance=0.0)
        v.seed(0)
        v.reset()
        seen = []
        for _ in range(240):
            v.step_async(np.zeros((2, 3), dtype=np.float32))
            _, _, dones, infos = v.step_wait()
            for i in np.flatnonzero(dones):
                assert infos[i]["regime"] != ""
                assert infos[i]["is_success"] is (infos[i]["regime"] == task)
                seen.append(infos[i]["regime"])
            if len(seen) >= 2:
                break
        assert len(seen) >= 2
        assert all(r != task for r in seen)  # zero torque makes neither regime


def test_an_autoreset_row_gets_the_nominal_torus_back_after_an_episode_on_a_given_one() -> None:
    # reset(options={"params": ...}) puts a torus of the caller's into every row; the autoresets
    # start episodes without options, on the nominal torus (the engine skips writing it only
    # while no row holds another).
    import dataclasses

    venv = FallingTorusVectorEnv(num_envs=2)
    nominal = venv.config.nominal
    custom = dataclasses.replace(nominal)
    assert custom is not nominal and custom == nominal
    venv.reset(seed=3, options={"params": custom})
    engine = venv._engine
    assert all(p is custom for p in engine.params)
    ended = None
    for _ in range(5000):
        *_, term, trunc, _ = venv.step(np.zeros((2, 3), dtype=np.float32))
        if ended is not None:
            break  # the step after an end restarts the row (NEXT_STEP)
        if (term | trunc).any():
            ended = term | trunc
    assert ended is not None, "no episode ended in 5000 steps"
    for i in range(2):
        assert engine.params[i] is (nominal if ended[i] else custom)


def test_restarts_are_drawn_compiled_only_while_every_restarted_rows_generator_is_pcg64() -> None:
    # The compiled step reads a PCG64 state by address; a row with another BitGenerator is drawn
    # in Python. The engine counts the rows without an address when generators change, and the
    # check must follow a change either way.
    venv = FallingTorusVectorEnv(num_envs=2)
    venv.reset(seed=0)
    e = venv._engine
    e.starts.rows[:2] = [0, 1]
    gens = list(venv._gens)
    assert e._compiled_draws(2, gens)
    gens[1] = np.random.Generator(np.random.MT19937(1))
    assert not e._compiled_draws(2, gens)
    assert e._compiled_draws(1, gens)  # row 0 alone: still PCG64
    gens[1] = np.random.default_rng(1)
    assert e._compiled_draws(2, gens)
