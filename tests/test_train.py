"""``kkgym train`` / train.py (kkgym.training.sb3_trainer on kkgym.training.runs): tiny runs of
every algorithm, checkpoints, --resume, errors, SIGINT, and the options as a dataclass."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from kkgym.control import models
from kkgym.training import options, runs, sb3_trainer, zoo_format

ROOT = Path(__file__).resolve().parents[1]

pytest.importorskip("stable_baselines3")

ENV = "FallingTorus-v0"
#: Tiny networks and budgets: every run here is a few hundred steps.
TINY = {
    "ppo": {"n_envs": 4, "n_timesteps": 256, "policy": "MlpPolicy", "n_steps": 16,
            "batch_size": 32, "n_epochs": 1, "normalize": "{'norm_obs': True, 'norm_reward': True}",
            "policy_kwargs": "dict(net_arch=[8])"},
    "a2c": {"n_envs": 4, "n_timesteps": 256, "policy": "MlpPolicy", "n_steps": 8,
            "normalize": True, "policy_kwargs": "dict(net_arch=[8])"},
    "sac": {"n_envs": 2, "n_timesteps": 256, "policy": "MlpPolicy", "learning_starts": 32,
            "batch_size": 16, "buffer_size": 1000, "policy_kwargs": "dict(net_arch=[8])"},
    "td3": {"n_envs": 2, "n_timesteps": 256, "policy": "MlpPolicy", "learning_starts": 32,
            "batch_size": 16, "buffer_size": 1000, "noise_type": "normal", "noise_std": 0.1,
            "policy_kwargs": "dict(net_arch=[8])"},
}
QUICK = ["--no-progress-bar", "--final-eval-episodes", "2", "--no-compare", "--eval-freq", "0"]


def _hp(tmp_path: Path, algo: str, **over: object) -> Path:
    import yaml

    p = tmp_path / f"{algo}.yml"
    p.write_text(yaml.safe_dump({ENV: {**TINY[algo], **over}}))
    return p


def _run(tmp_path: Path, algo: str, name: str, *extra: str, **hp: object) -> sb3_trainer.RunResult:
    return sb3_trainer.main(["--algo", algo, "--hyperparams", str(_hp(tmp_path, algo, **hp)),
                       "--run-dir", str(tmp_path / name), *QUICK, *extra])


@pytest.mark.parametrize("algo", ["ppo", "a2c", "sac", "td3"])
def test_tiny_run_writes_a_loadable_model(tmp_path: Path, algo: str) -> None:
    extra = ["--eval-freq", "128", "--eval-episodes", "2"] if algo == "ppo" else ["--no-tensorboard"]
    r = _run(tmp_path, algo, "run", "--checkpoint-freq", "128", *extra)
    assert not r.interrupted and r.num_timesteps >= 256 and r.total_timesteps == 256
    d = r.run_dir
    for f in ("args.json", "status.json", "model.zip", "evaluation.json", "evaluation.md",
              "checkpoints/latest.json"):
        assert (d / f).is_file(), f
    assert list((d / "monitor").glob("*.monitor.csv"))
    assert (d / "vecnormalize.pkl").is_file() == (algo in ("ppo", "a2c"))
    assert (d / "tb").is_dir() == (algo == "ppo")
    if algo == "ppo":
        assert list((d / "evaluations").glob("*/evaluations.npz"))
    model = models.Algo(algo).sb3_class().load(d / "model.zip", device="cpu")
    assert model.num_timesteps == r.num_timesteps
    ck = runs.find_checkpoint(d)
    assert ck.num_timesteps == r.num_timesteps
    assert (ck.replay_buffer is not None) == (algo in ("sac", "td3"))
    args = json.loads((d / "args.json").read_text())
    assert args["resolved"]["total_timesteps"] == 256 and args["args"]["algo"] == algo
    ev = json.loads((d / "evaluation.json").read_text())
    assert ev["summaries"][0]["episodes"] == 2
    # on held-out episodes: reset seeds 10000..., which no training run uses (its resets start at
    # its seed, its periodic evaluations at 1 000 000), whatever the run's own seed
    assert ev["seed"] == 10_000 and all(s["seed"] == 10_000 for s in ev["summaries"])
    # the controller of the final table reloads from the run folder, with its statistics
    ctrl = models.SB3Controller.load(algo, d / "model.zip")
    assert (ctrl.obs_normalizer is not None) == (algo in ("ppo", "a2c"))


def _drop_latest_checkpoint(run_dir: Path) -> None:
    """Leave only the first checkpoint, as if the run had died after writing it."""
    ck = run_dir / "checkpoints"
    metas = sorted(ck.glob("ckpt_*.json"))
    assert len(metas) >= 2
    for m in metas[1:]:
        for p in ck.glob(m.stem + ".*"):
            p.unlink()
    (ck / "latest.json").unlink()


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_resume_continues_to_the_same_total(tmp_path: Path, algo: str) -> None:
    r = _run(tmp_path, algo, "run", "--checkpoint-freq", "128", "--no-tensorboard")
    _drop_latest_checkpoint(r.run_dir)
    first = runs.find_checkpoint(r.run_dir)
    assert 0 < first.num_timesteps < 256
    r2 = sb3_trainer.main(["--resume", str(r.run_dir), "--no-progress-bar"])
    assert not r2.interrupted and r2.total_timesteps == 256
    assert r2.num_timesteps == r.num_timesteps  # the same schedule of rollouts as uninterrupted
    assert len(list((r.run_dir / "monitor").glob("*.monitor.csv"))) == 2
    if algo == "sac":  # the replay buffer came back: it holds every step, not only the new ones
        import pickle

        buf = pickle.loads(runs.find_checkpoint(r.run_dir).replay_buffer.read_bytes())
        assert buf.size() * buf.n_envs == 256


def test_resume_refuses_changed_arguments(tmp_path: Path) -> None:
    r = _run(tmp_path, "ppo", "run", "--no-tensorboard")
    with pytest.raises(runs.TrainError, match="--total-timesteps"):
        sb3_trainer.main(["--resume", str(r.run_dir), "--total-timesteps", "999"])
    with pytest.raises(runs.TrainError, match="already holds a run"):
        _run(tmp_path, "ppo", "run")


def test_corrupt_or_missing_checkpoint_is_a_clear_error(tmp_path: Path) -> None:
    r = _run(tmp_path, "ppo", "run", "--no-tensorboard")
    ck = runs.find_checkpoint(r.run_dir)
    ck.model.write_bytes(b"PK\x03\x04 this is not a zip archive")
    with pytest.raises(ValueError, match=re.escape(ck.model.name)) as err:
        sb3_trainer.main(["--resume", str(r.run_dir), "--no-progress-bar"])
    assert "corrupt" in str(err.value)
    ck.model.unlink()
    with pytest.raises(ValueError, match="does not exist"):
        sb3_trainer.main(["--resume", str(r.run_dir)])
    latest = r.run_dir / "checkpoints" / "latest.json"
    latest.write_text("{not json")
    with pytest.raises(ValueError, match=r"latest\.json"):
        sb3_trainer.main(["--resume", str(r.run_dir)])
    # the command reports it without a traceback
    assert sb3_trainer.cli(["--resume", str(r.run_dir)]) == 2
    with pytest.raises(ValueError, match="does not exist"):
        sb3_trainer.main(["--resume", str(tmp_path / "nowhere")])


def test_atomic_write_leaves_old_file_on_failure(tmp_path: Path) -> None:
    p = tmp_path / "f.bin"
    runs.atomic_write(p, lambda f: f.write(b"old"))

    def boom(f: object) -> None:
        f.write(b"partial")  # type: ignore[attr-defined]
        raise RuntimeError("disk on fire")

    with pytest.raises(RuntimeError):
        runs.atomic_write(p, boom)
    assert p.read_bytes() == b"old"
    assert [x.name for x in tmp_path.iterdir()] == ["f.bin"]  # no temporary file left behind


def test_every_argument_is_documented() -> None:
    docs = options.field_docs(sb3_trainer.Args)
    import dataclasses

    assert {f.name for f in dataclasses.fields(sb3_trainer.Args)} == set(docs)
    args, given = sb3_trainer.parse_args(["--algo", "sac", "--env-kwargs", '{"disturbance": 0}'])
    assert args.algo == "sac" and args.env_kwargs == {"disturbance": 0} and given == {
        "algo", "env_kwargs"}
    assert sb3_trainer.parse_args([])[0] == sb3_trainer.Args()


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3", "a2c"])
def test_shipped_hyperparameter_files_parse(algo: str) -> None:
    a = models.Algo(algo)
    hp = zoo_format.load_hyperparams(zoo_format.default_hyperparams_file(a), ENV, a)
    assert hp.n_envs >= 1 and hp.n_timesteps > 0 and hp.policy == "MlpPolicy"
    assert isinstance(hp.raw.get("policy_kwargs"), str)  # as zoo writes it


def test_sigint_writes_a_checkpoint_that_resumes(tmp_path: Path) -> None:
    """SIGINT to ``python train.py`` mid-training: a clean stop (exit 130) with a checkpoint,
    which --resume then carries to the recorded total."""
    hp = _hp(tmp_path, "ppo", n_envs=8, n_steps=32, n_timesteps=30_000)
    run_dir = tmp_path / "run"
    cmd = [sys.executable, str(ROOT / "train.py"), "--hyperparams", str(hp), "--run-dir",
           str(run_dir), "--checkpoint-freq", "512", "--no-tensorboard", *QUICK]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 120
        latest = run_dir / "checkpoints" / "latest.json"
        while not latest.exists():  # training has started and written its first checkpoint
            assert proc.poll() is None, proc.communicate()[0]
            assert time.monotonic() < deadline, "training did not start in 120 s"
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, out
    assert "Traceback" not in out
    status = json.loads((run_dir / "status.json").read_text())
    assert status["state"] == "interrupted" and status["signal"] == "SIGINT"
    meta = json.loads(latest.read_text())
    assert meta["interrupted"] and 0 < meta["num_timesteps"] < 30_000
    assert meta["num_timesteps"] % (8 * 32) == 0  # the partial rollout in flight is not counted
    assert not (run_dir / "model.zip").exists()
    r = sb3_trainer.main(["--resume", str(run_dir), "--no-progress-bar"])
    assert not r.interrupted and r.num_timesteps >= 30_000 and r.total_timesteps == 30_000
    assert (run_dir / "model.zip").is_file()


def test_init_from_starts_from_the_given_policy(tmp_path: Path) -> None:
    """--init-from copies the policy weights and the observation statistics; with a zero learning
    rate the new run's policy stays that of the source."""
    import torch

    src = _run(tmp_path, "ppo", "src", "--no-tensorboard")
    r = _run(tmp_path, "ppo", "dst", "--no-tensorboard", "--init-from", str(src.run_dir / "model.zip"),
             learning_rate=0.0)
    a = models.Algo("ppo").sb3_class().load(src.run_dir / "model.zip", device="cpu")
    b = models.Algo("ppo").sb3_class().load(r.run_dir / "model.zip", device="cpu")
    sa, sb = a.policy.state_dict(), b.policy.state_dict()
    assert sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)
    assert json.loads((r.run_dir / "args.json").read_text())["args"]["init_from"].endswith(
        "model.zip")
    with pytest.raises(runs.TrainError, match="init-from"):
        _run(tmp_path, "ppo", "bad", "--no-tensorboard", "--init-from", str(tmp_path / "none.zip"))


def test_best_model_is_kept_by_success_rate_with_its_statistics(tmp_path: Path) -> None:
    """With periodic evaluations, the run folder keeps the model of the best one (success rate,
    then mean reward) and the VecNormalize statistics of that moment; kkgym.training.publish --best
    publishes it, recording the selection."""
    from kkgym.training import publish

    r = _run(tmp_path, "ppo", "run", "--no-tensorboard", "--eval-freq", "64", "--eval-episodes", "2")
    d = r.run_dir
    best = sb3_trainer.read_best(d)
    assert best is not None
    assert (d / best["model"]).is_file() and (d / best["vecnormalize"]).is_file()
    import numpy as np

    ev = np.load(next((d / "evaluations").glob("*/evaluations.npz")))
    keys = [(float(s.mean()), float(m.mean()))
            for s, m in zip(ev["successes"], ev["results"], strict=True)]
    k = max(range(len(keys)), key=lambda j: (keys[j], -j))  # the first of the best
    assert best["num_timesteps"] == int(ev["timesteps"][k])
    assert (best["success_rate"], best["mean_reward"]) == pytest.approx(keys[k])
    m = models.Algo("ppo").sb3_class().load(d / best["model"], device="cpu")
    assert m.num_timesteps == best["num_timesteps"]
    ctrl = models.SB3Controller.load("ppo", d / best["model"])
    assert ctrl.obs_normalizer is not None
    entry = publish.publish(d, episodes=2, seed=0, dest=tmp_path / "pub", best=True)
    assert entry["training_steps"] == best["num_timesteps"]
    assert entry["selected"]["eval_success_rate"] == best["success_rate"]
    assert entry["selected"]["run_total_steps"] == r.num_timesteps
    assert "init_from" not in entry


def test_run_takes_the_options_as_a_dataclass(tmp_path: Path) -> None:
    """``run(Args(...))`` is the run, without a command line (how a sweep's trial calls it); its
    args.json records the equivalent ``kkgym train`` command, which parses back to the same
    options."""
    args = sb3_trainer.Args(hyperparams=str(_hp(tmp_path, "ppo")), run_dir=str(tmp_path / "run"),
                            progress_bar=False, final_eval_episodes=2, compare=False, eval_freq=0,
                            tensorboard=False, env_kwargs={"disturbance": 0.0})
    r = sb3_trainer.run(args)
    assert not r.interrupted and (r.run_dir / "model.zip").is_file()
    record = json.loads((r.run_dir / "args.json").read_text())
    assert record["command"][:2] == ["kkgym", "train"]
    again, given = sb3_trainer.parse_args(record["command"][2:])
    assert again == args and given == options.given_fields(args)
    assert record["args"]["run_dir"] == args.run_dir and record["args"]["env_kwargs"] == {"disturbance": 0.0}
    with pytest.raises(runs.TrainError, match="--seed"):  # a resume takes no other option
        sb3_trainer.run(sb3_trainer.Args(resume=str(r.run_dir), seed=3))


def test_options_from_a_mapping_are_checked() -> None:
    a = options.from_mapping(sb3_trainer.Args, {"total_timesteps": 3e5, "compare": False,
                                                "env_kwargs": {"disturbance": 0}})
    assert a.total_timesteps == 300_000 and type(a.total_timesteps) is int and not a.compare
    for bad, needle in (({"total_timesteps": 1.5}, "integer"), ({"compare": "no"}, "true or false"),
                        ({"colour": 1}, "unknown option")):
        with pytest.raises(ValueError, match=needle):
            options.from_mapping(sb3_trainer.Args, bad, "sweep.yml: train")


def test_train_py_and_kkgym_train_are_one_command(tmp_path: Path) -> None:
    """train.py is a thin entry point of ``kkgym train``: the same options (the help differs only
    by the program's name) and the same usage errors (exit 2)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}

    def run(*cmd: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, *cmd], cwd=tmp_path, env=env, capture_output=True,
                              text=True, check=False, timeout=120)

    for extra in ([], ["--backend", "rllib"]):
        a = run(str(ROOT / "train.py"), *extra, "--help")
        b = run("-m", "kkgym", "train", *extra, "--help")
        assert a.returncode == b.returncode == 0, a.stderr + b.stderr
        norm = [re.sub(r"\s+", " ", t.replace(p, "PROG")) for t, p in
                ((a.stdout, "train.py"), (b.stdout, "kkgym train"))]
        assert norm[0] == norm[1]
        assert "--hyperparams" in a.stdout and "--resume" in a.stdout
    assert "--num-env-runners" in a.stdout  # the RLlib trainer's own options
    for bad in (["--backend", "jax"], ["--algo", "dqn"], ["--total-timesteps", "x"]):
        a, b = run(str(ROOT / "train.py"), *bad), run("-m", "kkgym", "train", *bad)
        assert a.returncode == b.returncode == 2, (bad, a.stderr, b.stderr)
    a = run(str(ROOT / "train.py"), "--resume", str(tmp_path / "nowhere"))
    assert a.returncode == 2 and a.stderr.startswith("train.py: error:") and "Traceback" not in a.stderr


def test_a_users_own_id_trains_with_its_tasks_entry(tmp_path: Path) -> None:
    """A hyperparameter file keyed by env id serves a user's own id of a built-in task through the
    task's answer (TaskSpec.hyperparams_key), and an id of no task in the file is still refused."""
    import gymnasium as gym

    from kkgym.control.models import Algo
    from kkgym.training.zoo_format import HYPERPARAMS_DIR, entry_key, load_hyperparams

    gym.register("MyZigzag-v0", entry_point="kkgym.envs.falling_torus:FallingTorusEnv",
                 kwargs={"task": "zigzag", "release_height": 5.0}, max_episode_steps=600)
    try:
        data = {"FallingTorusZigzag-v0": {"n_timesteps": 1000}, "FallingTorus-v0": {}}
        assert entry_key(data, "MyZigzag-v0") == "FallingTorusZigzag-v0"
        assert entry_key(data, "FallingTorus-v0") == "FallingTorus-v0"
        assert entry_key({"FallingTorus-v0": {}}, "MyZigzag-v0") is None
        hp = load_hyperparams(HYPERPARAMS_DIR / "ppo.yml", "MyZigzag-v0", Algo.PPO)
        own = load_hyperparams(HYPERPARAMS_DIR / "ppo.yml", "FallingTorusZigzag-v0", Algo.PPO)
        assert hp.raw == own.raw
        (tmp_path / "h.yml").write_text("FallingTorus-v0:\n  n_timesteps: 10\n")
        with pytest.raises(ValueError, match="no entry for 'MyZigzag-v0'"):
            load_hyperparams(tmp_path / "h.yml", "MyZigzag-v0", Algo.PPO)
    finally:
        gym.registry.pop("MyZigzag-v0", None)
