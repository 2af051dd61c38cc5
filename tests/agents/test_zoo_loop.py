"""The RL Zoo's own loop on kkgym, through its command-line entry points: ``rl_zoo3.train`` on the
native vector env with the project's hyperparameter file, ``-optimize`` (trials drawn by
kkgym.zoo's PPO sampler, the report written), and training again from a stored trial."""

from __future__ import annotations

import math
import pickle
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

pytest.importorskip("rl_zoo3")
pytest.importorskip("pandas")  # the Zoo's -optimize report (study.trials_dataframe)

import optuna
import pandas as pd

from kkgym import zoo
from kkgym.training.zoo_format import HYPERPARAMS_DIR

ENV_ID = "FallingTorus-v0"
PPO_YAML = HYPERPARAMS_DIR / "ppo.yml"
#: The project's entry for ENV_ID: the Zoo trains it as written, with only the budget overridden.
ENTRY = yaml.safe_load(PPO_YAML.read_text())[ENV_ID]
#: 8 rollouts of 64 envs x 64 steps: each env steps 512 times, two ~240-step episodes.
BUDGET = 8 * ENTRY["n_envs"] * ENTRY["n_steps"]


def zoo_train(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    """``python -m rl_zoo3.train`` on ENV_ID with the project's PPO file and kkgym.zoo imported."""
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", ENV_ID,
           "--gym-packages", "kkgym.zoo", "--conf-file", str(PPO_YAML), "--seed", "0",
           "--num-threads", "1", *args]
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, check=False, timeout=1200)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    return out


def test_zoo_trains_on_the_native_vector_env(tmp_path: Path) -> None:
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    out = zoo_train("-n", str(BUDGET), "-f", "logs", "--eval-freq", str(BUDGET // 2),
                    "--eval-episodes", "2", cwd=tmp_path)
    run = tmp_path / "logs" / "ppo" / f"{ENV_ID}_1"
    assert f"Using {ENTRY['n_envs']} environments" in out.stdout
    # the Zoo kept the project's settings (only -n overrides the budget)
    config = yaml.unsafe_load((run / ENV_ID / "config.yml").read_text())
    assert {k: config[k] for k in ENTRY} == ENTRY
    # the native env, seen from the Zoo's folder: make_vec_env's DummyVecEnv writes one Monitor
    # file per env (0..63.monitor.csv), each of one env's 512 steps; kkgym's VecMonitor writes
    # one file with the episodes of all 64 envs
    monitors = sorted(p.name for p in run.glob("*.monitor.csv"))
    assert monitors == ["0.monitor.csv"]
    episodes = pd.read_csv(run / "0.monitor.csv", skiprows=1)
    steps_per_env = BUDGET // ENTRY["n_envs"]
    assert episodes["l"].sum() > 10 * steps_per_env
    # the Zoo's periodic evaluation ran (on a native env of 1) and kept its best model
    evals = np.load(run / "evaluations.npz")
    assert evals["timesteps"].tolist() == [BUDGET // 2, BUDGET]
    assert evals["results"].shape == (2, 2) and np.isfinite(evals["results"]).all()
    assert (run / "best_model.zip").is_file()

    # the saved model loads, has trained the budget, and acts in the env's action space
    model = PPO.load(run / f"{ENV_ID}.zip", device="cpu")
    assert model.num_timesteps == BUDGET
    env = gym.make(ENV_ID)
    assert model.observation_space == env.observation_space
    assert model.action_space == env.action_space
    venv = VecNormalize.load(str(run / ENV_ID / "vecnormalize.pkl"), make_vec_env(ENV_ID, n_envs=4))
    venv.training = False
    obs = venv.reset()
    for _ in range(20):
        action, _ = model.predict(obs, deterministic=True)
        assert action.shape == (4, *env.action_space.shape) and action.dtype == np.float32
        assert all(env.action_space.contains(a) for a in action)
        obs, _, _, _ = venv.step(action)
    assert np.isfinite(obs).all()
    venv.close()
    env.close()


def test_ppo_sampler_sizes_rollouts_for_the_batch_and_leaves_other_envs_alone() -> None:
    """Over 300 random draws at the project's 64 envs: rollouts of 2^9..2^14 steps, 8..256 steps
    per env, minibatches of 2^7..2^12 no larger than the rollout; the other keys are the Zoo's;
    an id that is not kkgym's gets the Zoo's own draws (its n_steps reach 4096 per env)."""
    from rl_zoo3 import hyperparams_opt

    n_envs = ENTRY["n_envs"]
    assert zoo.ppo_steps_pow_range(n_envs) == (3, 8)
    assert zoo.ppo_steps_pow_range(1) == (9, 14)
    assert zoo.ppo_steps_pow_range(1024) == (3, 4)  # at least 8 steps per env
    with pytest.raises(ValueError, match="n_envs must be at least 1, got 0"):
        zoo.ppo_steps_pow_range(0)

    def draws(env_id: str, sampler: object) -> list[dict]:
        study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
        out = []
        zoo._trial_env.env_id = env_id
        try:
            for _ in range(300):
                trial = study.ask()
                out.append(sampler(trial, 3, n_envs, {}))  # type: ignore[operator]
                study.tell(trial, 0.0)
        finally:
            zoo._trial_env.env_id = None
        return out

    ours = draws(ENV_ID, zoo.sample_ppo_params)
    rollouts = {p["n_steps"] * n_envs for p in ours}
    assert rollouts == {2**k for k in range(9, 15)}
    assert all(p["batch_size"] <= p["n_steps"] * n_envs for p in ours)
    assert {p["batch_size"] for p in ours} == {2**k for k in range(7, 13)}
    theirs = draws(ENV_ID, hyperparams_opt.sample_ppo_params)
    assert set(ours[0]) == set(theirs[0])
    assert {p["n_epochs"] for p in ours} == {p["n_epochs"] for p in theirs}
    # not kkgym's: the Zoo's sampler, whose rollouts per env reach 4096 (x 64 = 262144 steps)
    pendulum = draws("Pendulum-v1", zoo.sample_ppo_params)
    assert max(p["n_steps"] for p in pendulum) == 4096
    assert min(p["batch_size"] for p in pendulum) == 4


@pytest.fixture(scope="module")
def optimized(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """Two TPE trials of 4096 steps each (at least one rollout, up to 16384 steps), stored in a
    journal file so that a later run can train from one."""
    cwd = tmp_path_factory.mktemp("optimize")
    # an absolute journal path: the pickled study in the report reads its trials from it
    out = zoo_train("-optimize", "--n-trials", "2", "--n-jobs", "1", "-n", "4096",
                    "--eval-episodes", "2", "--no-optim-plots", "-f", "logs",
                    "--optimization-log-path", "trials", "--storage", str(cwd / "study.log"),
                    "--study-name", "kkgym", cwd=cwd)
    return cwd, out.stdout


def test_optimize_writes_its_report(optimized: tuple[Path, str]) -> None:
    cwd, stdout = optimized
    reports = sorted((cwd / "logs" / "ppo").glob(f"report_{ENV_ID}_2-trials-4096-tpe-median_*"))
    assert [p.suffix for p in reports] == [".csv", ".pkl"]
    table = pd.read_csv(reports[0])
    assert table["state"].tolist() == ["COMPLETE", "COMPLETE"]
    assert np.isfinite(table["value"]).all()
    # kkgym's sampler drew them: per-env rollouts of 8..256 steps at 64 envs
    assert table["params_n_steps_pow"].between(3, 8).all()
    assert table["params_batch_size_pow"].between(7, 12).all()
    with reports[1].open("rb") as f:
        study = pickle.load(f)
    best = study.best_trial
    assert best.value == table["value"].max()
    assert f"Value:  {best.value}" in stdout
    for key, value in best.params.items():
        assert f"    {key}: {value}\n" in stdout
    # each trial's evaluation (--optimization-log-path) and its model
    for n in (0, 1):
        evals = np.load(cwd / "trials" / f"trial_{n}" / "evaluations.npz")
        assert evals["results"].shape[1] == 2
        assert (cwd / "trials" / f"trial_{n}" / "best_model.zip").is_file()


def test_train_from_a_stored_trial(optimized: tuple[Path, str]) -> None:
    """The Zoo's --trial-id reads a trial back with its own converter (2**n_steps_pow, ...) and
    trains with it; trial 1, as the Zoo ignores --trial-id 0 (it tests ``if self.trial_id``)."""
    from stable_baselines3 import PPO

    cwd, _ = optimized
    study = optuna.load_study(study_name="kkgym", storage=optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(str(cwd / "study.log"))))
    params = study.trials[1].params
    out = zoo_train("-n", "4096", "-f", "from_trial", "--eval-freq", "-1", "--storage",
                    str(cwd / "study.log"), "--study-name", "kkgym", "--trial-id", "1", cwd=cwd)
    assert "Loading from Optuna study..." in out.stdout
    model = PPO.load(cwd / "from_trial" / "ppo" / f"{ENV_ID}_1" / f"{ENV_ID}.zip", device="cpu")
    assert model.n_steps == 2 ** params["n_steps_pow"]
    assert model.n_epochs == params["n_epochs"]
    assert math.isclose(model.gamma, 1 - params["one_minus_gamma"])
    assert model.clip_range(1.0) == params["clip_range"]
