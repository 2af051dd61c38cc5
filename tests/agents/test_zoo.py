"""kkgym.zoo: the shipped policies in the RL Zoo's layout (rl_zoo3.enjoy -f finds them), and the
native vector env as the Zoo's vec_env_cls."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rl_zoo3")
pytest.importorskip("requests")  # rl_zoo3.enjoy imports it (the train extra)

import kkgym.pretrained
from kkgym import zoo


def test_export_layout_and_reexport(tmp_path: Path) -> None:
    runs = zoo.export_pretrained(tmp_path)
    assert len(runs) == len(kkgym.pretrained.list())
    for p in kkgym.pretrained.list():
        run = tmp_path / p.algo / f"{p.env_id}_1"
        assert run in runs
        assert (run / f"{p.env_id}.zip").read_bytes() == p.model.read_bytes()
        assert (run / p.env_id / "config.yml").is_file() and (run / p.env_id / "args.yml").is_file()
        assert (run / p.env_id / "vecnormalize.pkl").is_file() == (p.vecnormalize is not None)
    # a later export replaces its own folders; a folder the Zoo made is left alone
    (tmp_path / "ppo" / "FallingTorusHelical-v0_2").mkdir()
    again = zoo.export_pretrained(tmp_path, env_ids=["FallingTorusHelical-v0"])
    assert again == [tmp_path / "ppo" / "FallingTorusHelical-v0_1"]
    with pytest.raises(ValueError, match="no shipped policy for \\['CartPole-v1'\\]"):
        zoo.export_pretrained(tmp_path, env_ids=["CartPole-v1"])


def test_enjoy_finds_and_runs_an_exported_policy(tmp_path: Path) -> None:
    zoo.export_pretrained(tmp_path, env_ids=["FallingTorus-v0"])
    out = subprocess.run(
        [sys.executable, "-m", "rl_zoo3.enjoy", "--algo", "ppo", "--env", "FallingTorus-v0",
         "--gym-packages", "kkgym", "-f", str(tmp_path), "--no-render", "-n", "300"],
        capture_output=True, text=True, cwd=tmp_path, check=False, timeout=1200)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-3000:]
    assert f"Loading {tmp_path}/ppo/FallingTorus-v0_1/FallingTorus-v0.zip" in out.stdout
    assert "Loading running average" in out.stdout  # the VecNormalize statistics
    assert "Mean reward" in out.stdout


def test_native_vec_env_cls() -> None:
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    from kkgym.sb3 import FallingTorusSB3VecEnv

    # make_vec_env asks for render_mode="rgb_array" by default, as in the Zoo's training
    venv = make_vec_env("FallingTorus-v0", n_envs=8, vec_env_cls=zoo.native_vec_env)
    assert isinstance(venv, VecMonitor) and venv.num_envs == 8
    inner = venv.venv
    while not isinstance(inner, FallingTorusSB3VecEnv):
        inner = inner.venv
    obs = venv.reset()
    assert obs.shape == (8, 13)
    _, reward, done, _ = venv.step(np.zeros((8, 3), dtype=np.float32))
    assert reward.shape == (8,) and not done.any()
    venv.close()
    # on screen (enjoy without --no-render) or a non-kkgym env: the Zoo's DummyVecEnv
    venv = make_vec_env("FallingTorus-v0", n_envs=2, vec_env_cls=zoo.native_vec_env,
                        env_kwargs={"render_mode": "human"})
    assert isinstance(venv, DummyVecEnv)
    venv.close()
    venv = make_vec_env("Pendulum-v1", n_envs=2, vec_env_cls=zoo.native_vec_env)
    assert isinstance(venv, DummyVecEnv)
    venv.close()


#: A fresh process as the Zoo's: torch's thread count set (--num-threads 1), the eval env of 1
#: built (the Zoo's callbacks come first), then the training batch of 64, both stepped (training
#: last); prints the count after the builds and at the end.
THREADS_SCRIPT = textwrap.dedent("""
    import numpy as np, torch
    torch.set_num_threads(1)
    from stable_baselines3.common.env_util import make_vec_env
    from kkgym import zoo
    evaluation = make_vec_env("FallingTorus-v0", n_envs=1, vec_env_cls=zoo.native_vec_env)
    train = make_vec_env("FallingTorus-v0", n_envs=64, vec_env_cls=zoo.native_vec_env)
    after_build = torch.get_num_threads()
    for venv in (evaluation, train):
        venv.reset()
        venv.step(np.zeros((venv.num_envs, 3), np.float32))
    print(after_build, torch.get_num_threads())
""")


def test_native_vec_env_keeps_the_torch_threads_the_zoo_set() -> None:
    """Building the batch of 64 after the eval env (kernels loaded from the cache) starts numba's
    OpenMP threading layer, which resets torch's thread count to the cores' (2 here). Read after
    the build, as native_vec_env did, that count was re-applied after every training step: the
    Zoo ran torch on 2 threads against numba's workers (-optimize trials took 2-9x the CPU)."""
    for _ in range(2):  # the first run may compile; the second loads the cache, as users' runs do
        out = subprocess.run([sys.executable, "-c", THREADS_SCRIPT], capture_output=True,
                             text=True, check=False, timeout=600)
        assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.split()[-2:] == ["1", "1"]


def test_install_sets_the_zoos_default_vec_env_cls() -> None:
    """The Zoo reads ``self.default_vec_env_cls`` (train) and the class attribute (enjoy): both
    are native_vec_env itself, not a method bound to the manager."""
    from rl_zoo3.exp_manager import ExperimentManager

    zoo.install()
    assert ExperimentManager.default_vec_env_cls is zoo.native_vec_env
    manager = ExperimentManager.__new__(ExperimentManager)
    assert manager.default_vec_env_cls is zoo.native_vec_env


def test_install_sets_the_ppo_sampler_and_wraps_the_objective_once() -> None:
    """-optimize looks the sampler up in HYPERPARAMS_SAMPLER; the objective that tells it the id
    is wrapped once however often the module installs itself."""
    from rl_zoo3.exp_manager import ExperimentManager
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_SAMPLER

    zoo.install()
    zoo.install()
    assert HYPERPARAMS_SAMPLER["ppo"] is zoo.sample_ppo_params
    objective = ExperimentManager.objective
    assert objective._kkgym_wrapped  # type: ignore[attr-defined]
    assert not getattr(objective.__wrapped__, "_kkgym_wrapped", False)  # type: ignore[attr-defined]
