"""Sweeps on Ray Tune and PPO on RLlib (the scale extra), on one local Ray of 2 CPUs.

The Ray tests share one local Ray (``ray.init(num_cpus=2)``, a 150 MiB object store), started by a
module fixture and shut down after the module, also when a test fails; they run in one file so
that pytest-xdist's ``--dist loadfile`` never starts two clusters at once. Budgets are tiny:
networks of 8 units, a few hundred steps.
"""

from __future__ import annotations

import json
import math
import os
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

ray = pytest.importorskip("ray", reason="needs the scale extra")
pytest.importorskip("ray.tune")
pytest.importorskip("optuna")
pytest.importorskip("stable_baselines3")

from kkgym.control import models  # noqa: E402
from kkgym.training import (  # noqa: E402
    cluster,
    command,
    rllib,
    runs,
    sb3_trainer,
    sweep,
    zoo_format,
)
from kkgym.training.cluster import cluster_address, ray_session  # noqa: E402

# One local Ray at a time: under `pytest -n 2 --dist loadfile` (make test) the file runs in one
# worker; the group keeps it so under --dist loadgroup too.
pytestmark = pytest.mark.xdist_group("ray")

ENV = "FallingTorus-v0"
TINY_PPO = {"n_envs": 4, "n_timesteps": 1024, "policy": "MlpPolicy", "n_steps": 16,
            "batch_size": 32, "n_epochs": 1, "learning_rate": 1e-3,
            "normalize": "{'norm_obs': True, 'norm_reward': True}",
            "policy_kwargs": "dict(net_arch=[8], log_std_init=-1.0)"}


def _sweep_file(tmp_path: Path, **over: Any) -> Path:
    import yaml

    hp = tmp_path / "tiny_ppo.yml"
    hp.write_text(yaml.safe_dump({ENV: TINY_PPO}))
    spec = {"env": ENV, "algo": "ppo", "hyperparams": str(hp),
            "train": {"total_timesteps": 1024, "eval_freq": 256, "eval_episodes": 2,
                      "final_eval_episodes": 4, "checkpoint_freq": 256},
            "metric": "success_rate", "mode": "max", "num_samples": 2,
            "search": {"learning_rate": {"loguniform": [1e-4, 1e-2]},
                       "policy_kwargs.log_std_init": {"uniform": [-2.0, 0.0]}},
            # grace = budget: no trial is stopped before the end (early stopping has its own test)
            "scheduler": {"type": "asha", "grace_period": 1024}, **over}
    p = tmp_path / "sweep.yml"
    p.write_text(yaml.safe_dump(spec))
    return p


# ----- without a cluster ------------------------------------------------------------------------------
def test_sweep_file_errors_name_the_key(tmp_path: Path) -> None:
    good = sweep.load_sweep(_sweep_file(tmp_path))
    assert good.num_samples == 2 and good.search_alg == "optuna" and not good.is_seed_sweep
    cases = {
        "metric": ("return", "metric"), "num_samples": (0, "num_samples"),
        "scheduler": ({"type": "hyperband"}, "scheduler.type"), "seeds": (1, "seeds"),
        "search": ({"learning_rate": {"loguniform": [0.0, 1.0]}}, "loguniform"),
        "colour": ("red", "unknown key"),
    }
    for key, (value, needle) in cases.items():
        with pytest.raises(ValueError, match=needle):
            sweep.load_sweep(_sweep_file(tmp_path, **{key: value}))
    with pytest.raises(ValueError, match="seed sweep"):
        sweep.load_sweep(_sweep_file(tmp_path, seeds=3))  # seeds with a search space
    with pytest.raises(ValueError, match="grid"):
        sweep.load_sweep(_sweep_file(tmp_path, search={"gamma": {"grid": [0.9, 0.99]}}))
    with pytest.raises(ValueError, match="train: unknown"):
        sweep.load_sweep(_sweep_file(tmp_path, train={"algo": "sac"}))


def test_policy_kwargs_keywords_are_set_and_others_kept_as_written() -> None:
    text = "dict(net_arch=[64, 64], activation_fn=nn.ReLU, log_std_init=-1.0)"
    out = sweep.set_policy_kwargs(text, {"log_std_init": np.float64(-0.25), "ortho_init": False})
    value = zoo_format.parse_policy_kwargs(out)
    import torch.nn as nn

    assert value == {"net_arch": [64, 64], "activation_fn": nn.ReLU, "log_std_init": -0.25,
                     "ortho_init": False}
    entry = sweep.apply_params({"policy_kwargs": text, "n_epochs": 5},
                           {"n_epochs": np.int64(7), "policy_kwargs.log_std_init": -2.0})
    assert entry["n_epochs"] == 7 and type(entry["n_epochs"]) is int
    assert "log_std_init=-2.0" in entry["policy_kwargs"]
    with pytest.raises(ValueError, match="dict"):
        sweep.set_policy_kwargs("{'net_arch': [8]}", {"log_std_init": 0.0})


def test_seed_statistics_is_the_student_t_interval() -> None:
    s = sweep.seed_statistics([0.9, 1.0, 0.8, 0.95])
    # by hand: mean 0.9125, sd 0.08539, t(0.975, 3) = 3.18245
    assert s["n"] == 4 and math.isclose(s["mean"], 0.9125)
    assert math.isclose(s["std"], 0.0853913, rel_tol=1e-5)
    half = 3.182446305 * 0.0853913 / 2.0
    assert np.allclose(s["ci95"], [0.9125 - half, 0.9125 + half], rtol=1e-5)
    assert sweep.seed_statistics([1.0])["n"] == 1 and math.isnan(sweep.seed_statistics([1.0])["std"])


def test_the_train_command_dispatches_the_other_modes(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        command.train(["--backend", "jax"])
    assert exc.value.code == 2
    assert command.train(["--sweep", "/nonexistent/sweep.yml"]) == 2  # an error, not a traceback
    assert "no sweep file" in capsys.readouterr().err
    # --backend rllib (either spelling) is the RLlib trainer's command line, its errors its own
    for argv in (["--backend", "rllib"], ["--backend=rllib"]):
        assert command.train([*argv, "--env", "NoSuchEnv-v0", "--run-dir", str(tmp_path)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("kkgym train --backend rllib: error:") and "NoSuchEnv-v0" in err


def test_shipped_sweeps_are_found_by_name_and_check_without_ray(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """``kkgym sweep NAME`` finds a shipped file, whose ``hyperparams: ../hyperparams/ppo.yml``
    resolves against the file's folder from any working folder; --check starts no Ray."""
    monkeypatch.chdir(tmp_path)
    assert set(sweep.shipped_sweeps()) >= {"ppo-land-flat", "ppo-land-flat-seeds"}
    for name in sweep.shipped_sweeps():
        spec = sweep.load_sweep(name)
        assert spec.hyperparams.resolve() == (zoo_format.HYPERPARAMS_DIR / "ppo.yml").resolve()
        assert sweep.cli([name, "--check"]) == 0
        out = capsys.readouterr().out
        assert out.startswith(f"sweep {name} (") and "ppo on FallingTorus-v0" in out
    assert not ray.is_initialized()
    assert sweep.cli(["--seeds", "3", "ppo-land-flat", "--check"]) == 0  # a seed sweep of that file
    assert "3 seeds (0..2)" in capsys.readouterr().out
    assert sweep.cli(["no-such-sweep", "--check"]) == 2
    assert "ppo-land-flat" in capsys.readouterr().err  # names what ships


def test_a_grace_period_beyond_the_budget_is_a_clear_error_before_ray(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 29, defect 3: ASHA's grace period above the trials' budget ended in Ray's
    ``AssertionError: grace_period must be <= max_t!`` after Ray had started."""
    sweep_file = _sweep_file(tmp_path, scheduler={"type": "asha", "grace_period": 100_000})
    with pytest.raises(ValueError, match=r"grace_period = 100000 .* budget of 1024 steps"):
        sweep.load_sweep(sweep_file)
    # the command line's budget counts too: the shipped file's 100k grace, 50k steps
    assert sweep.cli(["ppo-land-flat", "--total-timesteps", "50000", "--check"]) == 2
    err = capsys.readouterr().err
    assert "grace_period = 100000" in err and "50000" in err
    assert not ray.is_initialized()
    with pytest.raises(ValueError, match="reduction_factor"):
        sweep.load_sweep(_sweep_file(tmp_path, scheduler={"type": "asha", "reduction_factor": 1}))
    sweep.load_sweep(_sweep_file(tmp_path, scheduler={"type": "asha", "grace_period": 1024}))  # = budget
    with pytest.raises(ValueError, match="train: total_timesteps must be an integer"):
        sweep.load_sweep(_sweep_file(tmp_path, train={"total_timesteps": 1000.5}))


def test_a_trial_calls_the_run_with_a_dataclass(tmp_path: Path) -> None:
    """A trial's options are an Args built from the sweep file (no command line in between)."""
    spec = sweep.load_sweep(_sweep_file(tmp_path, train={
        "total_timesteps": 3e3, "eval_freq": 256, "env_kwargs": {"disturbance": 0.0}}))
    args = sweep.trial_args({"seed": np.int64(4)}, {"train": spec.train, "algo": spec.algo,
                                                "env": spec.env, "seed": spec.seed},
                        tmp_path / "run", tmp_path / "hp.yml")
    assert isinstance(args, sb3_trainer.Args)
    assert (args.total_timesteps, args.seed, args.eval_freq) == (3000, 4, 256)
    assert type(args.total_timesteps) is int and type(args.seed) is int
    assert args.env_kwargs == {"disturbance": 0.0} and args.hyperparams == str(tmp_path / "hp.yml")
    assert not (args.compare or args.progress_bar or args.tensorboard)


def test_cluster_address_and_local_sizes(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("RAY_ADDRESS", "10.0.0.1:6379")
    assert cluster_address(None) == "10.0.0.1:6379"
    assert cluster_address("local") is None and cluster_address("auto") == "auto"
    with pytest.raises(ValueError, match="num_cpus"), ray_session("10.0.0.1:6379", num_cpus=2):
        pass
    with pytest.raises(ValueError, match="object_store_mb"), ray_session("local", object_store_mb=10):
        pass


def test_each_env_runner_gets_its_own_seeds_on_the_native_vector_env() -> None:
    from ray.rllib.env.env_context import EnvContext

    from kkgym.envs.vector import FallingTorusVectorEnv

    make = rllib.VectorEnvCreator(ENV)
    envs = [make(EnvContext({"num_envs": 4}, worker_index=w)) for w in (1, 2)]
    assert all(isinstance(e.unwrapped, FallingTorusVectorEnv) for e in envs)
    assert not envs[0].unwrapped.parallel  # one CPU per runner: the serial step
    # RLlib resets runner w with seed + w; its rows must start from seed + w * n + i
    obs = [e.reset(seed=100 + w)[0] for w, e in zip((1, 2), envs, strict=True)]
    ref = FallingTorusVectorEnv(num_envs=8, max_episode_steps=800)
    want = ref.reset(seed=104)[0]  # rows of seeds 104..111 = runner 1 (104..107), runner 2
    assert np.array_equal(np.concatenate(obs), want)
    single = make(EnvContext({}, worker_index=1))
    assert single.spec is not None and single.spec.id == ENV
    for e in (*envs, single, ref):
        e.close()


# ----- on a local Ray of 2 CPUs ----------------------------------------------------------------
@pytest.fixture(scope="module")
def local_ray() -> Iterator[None]:
    os.environ.setdefault("RAY_DEDUP_LOGS", "0")
    ray.init(num_cpus=2, object_store_memory=150 * 1024 * 1024, include_dashboard=False,
             log_to_driver=False)
    try:
        yield
    finally:
        ray.shutdown()


def _run(tmp_path: Path, sweep_file: Path, *extra: str, **kw: Any) -> sweep.SweepResult:
    return sweep.run_sweep([str(sweep_file), "--storage-path", str(tmp_path / "sweeps"), "--name",
                            "s", *extra], **kw)


SHIPPED_PROBE = """
import sys
from pathlib import Path

import ray

from kkgym.training.cluster import ray_session


@ray.remote(num_cpus=1)
def where():
    import kkgym
    from kkgym.training import sweep, zoo_format

    pkg = Path(kkgym.__file__).parent
    return (kkgym.__file__, sweep.shipped_sweeps(), (zoo_format.HYPERPARAMS_DIR / "ppo.yml").is_file(),
            len([*pkg.rglob("*.nbi"), *pkg.rglob("*.nbc")]))


with ray_session(sys.argv[1]):  # joining a cluster: the package goes with the job
    print(repr(ray.get(where.remote(), timeout=300)))
"""


def test_a_job_on_a_cluster_imports_the_drivers_package(tmp_path: Path, local_ray: None) -> None:
    """Joining a cluster (an address), the driver's kkgym package goes to the job as a py_module
    (:func:`kkgym.training.cluster.runtime_env`): a worker imports that copy, with its
    hyperparameter and sweep files and without compile caches, so nodes need no checkout."""
    import ast
    import subprocess
    import sys

    address = ray.get_runtime_context().gcs_address
    env = {**os.environ, "PYTHONPATH": str(cluster.PACKAGE_DIR.parent)}
    out = subprocess.run([sys.executable, "-c", SHIPPED_PROBE, address], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=600, check=False)
    assert out.returncode == 0, out.stderr[-3000:]
    file, sweeps, hp, caches = ast.literal_eval(out.stdout.strip().splitlines()[-1])
    assert not Path(file).resolve().is_relative_to(cluster.PACKAGE_DIR.parent), file
    assert "py_modules" in file
    assert "ppo-land-flat" in sweeps and hp and caches == 0


def test_two_trial_sweep_writes_a_yaml_train_reads_back(tmp_path: Path, local_ray: None) -> None:
    result = _run(tmp_path, _sweep_file(tmp_path))
    assert result.summary["trials"] == 2 and result.summary["finished"] == 2
    assert result.summary["errored"] == 0
    assert result.best_yaml == tmp_path / "sweeps" / "s" / "best.yml"
    # the trials reported each periodic evaluation to Tune (the scheduler's input), then the end
    for t in result.trials:
        progress = (Path(t["path"]) / "progress.csv").read_text().splitlines()
        assert len(progress) - 1 >= 4, progress  # evaluations at 256, 512, 768, 1024 + final
        assert t["num_timesteps"] == 1024 and t["final"]
    # the best trial's values, in a file that train.py and the zoo's parser read
    best = result.best
    assert best is not None
    hp = zoo_format.load_hyperparams(result.best_yaml, ENV, models.Algo.PPO)
    assert hp.raw["learning_rate"] == pytest.approx(best["params"]["learning_rate"])
    assert hp.n_timesteps == 1024 and hp.algo_kwargs["policy_kwargs"]["net_arch"] == [8]
    assert hp.algo_kwargs["policy_kwargs"]["log_std_init"] == pytest.approx(
        best["params"]["policy_kwargs.log_std_init"])
    ranked = sorted(result.trials, key=lambda t: -t["success_rate"])
    assert best["success_rate"] == ranked[0]["success_rate"]
    r = sb3_trainer.main(["--hyperparams", str(result.best_yaml), "--run-dir",
                          str(tmp_path / "again"), "--total-timesteps", "64", "--no-progress-bar",
                          "--no-tensorboard", "--eval-freq", "0", "--final-eval-episodes", "0"])
    assert not r.interrupted and r.num_timesteps >= 64
    # the final report brought the whole run folder back as a Tune checkpoint
    ckpts = sorted(Path(best["path"]).glob("checkpoint_*"))
    assert ckpts and (ckpts[-1] / "model.zip").is_file()
    assert (ckpts[-1] / "evaluation.json").is_file()
    assert "| trial |" in (tmp_path / "sweeps" / "s" / "summary.md").read_text()
    # the trials' runs were called as functions: their args.json record the equivalent command
    trial_args = json.loads((ckpts[-1] / "args.json").read_text())
    assert trial_args["command"][:2] == ["kkgym", "train"] and "--no-compare" in trial_args["command"]
    with pytest.raises(runs.TrainError, match="exists"):
        _run(tmp_path, _sweep_file(tmp_path))


class _InterruptOnce:
    """A Tune callback that sends the driver SIGINT (Ctrl-C) once, when Tune has registered the
    first trial checkpoint made before the trial's end (``on_trial_save`` comes after the
    checkpoint is in the experiment state; ``on_trial_result`` comes before it is saved). A marker
    file survives the callback's pickling."""

    def __new__(cls, marker: Path) -> Any:
        from ray import tune

        class Interrupt(tune.Callback):
            def on_trial_save(self, iteration: int, trials: list, trial: Any, **info: Any) -> None:
                if marker.exists() or trial.last_result.get("final") or trial.checkpoint is None:
                    return
                marker.write_text(trial.trial_id)
                os.kill(os.getpid(), signal.SIGINT)

        return Interrupt()


def test_an_interrupted_sweep_resumes_from_the_trials_checkpoints(tmp_path: Path,
                                                                  local_ray: None) -> None:
    sweep_file = _sweep_file(tmp_path)  # 1024 steps, a checkpoint every 256
    marker = tmp_path / "interrupted"
    first = _run(tmp_path, sweep_file, callbacks=[_InterruptOnce(marker)])
    assert marker.exists(), "no checkpointed result arrived"
    assert first.summary["finished"] < 2  # the Ctrl-C stopped the sweep before its end
    second = _run(tmp_path, sweep_file, "--resume")
    assert second.summary["trials"] == 2 and second.summary["finished"] == 2
    # the interrupted trial continued its train.py run (a second monitor session, started at a
    # checkpoint's step) instead of starting again
    trial = next(t for t in second.trials if t["trial_id"] == marker.read_text())
    last = sorted(Path(trial["path"]).glob("checkpoint_*"))[-1]
    sessions = sorted((last / "monitor").glob("train_*.monitor.csv"))
    assert len(sessions) >= 2, sessions
    starts = [int(p.name.split("_")[1].split(".")[0]) for p in sessions]
    assert starts[0] == 0 and 0 < starts[-1] < 1024
    assert json.loads((last / "status.json").read_text())["state"] == "finished"


def test_seed_sweep_reports_every_seed_and_an_interval(tmp_path: Path, local_ray: None) -> None:
    sweep_file = _sweep_file(tmp_path, search={}, seeds=2,
                        train={"total_timesteps": 256, "eval_freq": 128, "eval_episodes": 2,
                               "final_eval_episodes": 8})
    result = _run(tmp_path, sweep_file)
    assert sorted(t["seed"] for t in result.trials) == [0, 1]
    stats = result.summary["seeds"]
    assert stats["n"] == 2 and set(stats["per_seed"]) == {"0", "1"}
    vals = list(stats["per_seed"].values())
    assert stats["mean"] == pytest.approx(np.mean(vals))
    assert stats["ci95"][0] <= stats["mean"] <= stats["ci95"][1]
    assert "Student t" in (tmp_path / "sweeps" / "s" / "summary.md").read_text()


def test_rllib_ppo_with_two_env_runners_trains_and_evaluates(tmp_path: Path,
                                                             local_ray: None) -> None:
    import yaml

    from kkgym.control.evaluate import evaluate_controllers

    hp = tmp_path / "rllib.yml"
    hp.write_text(yaml.safe_dump({ENV: {
        "n_timesteps": 512, "normalize_obs": True,
        "env_runners": {"num_env_runners": 2, "num_envs_per_env_runner": 4,
                        "rollout_fragment_length": "auto"},
        "training": {"train_batch_size_per_learner": 256, "minibatch_size": 128, "num_epochs": 1,
                     "lr": 1e-3, "use_kl_loss": False},
        "model": {"fcnet_hiddens": [8], "vf_share_layers": False, "free_log_std": True}}}))
    res = rllib.main(["--hyperparams", str(hp), "--run-dir", str(tmp_path / "run"),
                  "--eval-freq", "256", "--eval-episodes", "2", "--final-eval-episodes", "2",
                  "--no-compare", "--verbose", "0"])
    assert not res.interrupted and res.num_timesteps >= 512 and res.iterations >= 2
    args = json.loads((res.run_dir / "args.json").read_text())
    assert args["resolved"]["num_env_runners"] == 2
    rows = (res.run_dir / "progress.csv").read_text().splitlines()
    assert len(rows) == res.iterations + 1
    evals = json.loads((res.run_dir / "evaluations.json").read_text())
    assert [e["num_timesteps"] for e in evals] == sorted(e["num_timesteps"] for e in evals)
    assert (res.run_dir / rllib.BEST_CHECKPOINT).is_dir()
    assert res.evaluation is not None
    assert res.evaluation["summaries"][-1]["controller"] == "rllib ppo (this run)"
    # the policy answers predict() on one observation and on a batch, within the action bounds
    ctrl = rllib.RLlibController.load(res.run_dir)
    assert ctrl.obs_filter is not None
    obs = np.random.default_rng(0).normal(size=(5, 13)).astype(np.float32)
    a, state = ctrl.predict(obs)
    assert a.shape == (5, 3) and a.dtype == np.float32 and state is None
    assert np.all(np.abs(a) <= 1.0)
    # one observation is a batch of one (float32 matmuls of a batch of 5 and of 1 differ in the last bit)
    np.testing.assert_allclose(ctrl.predict(obs[0])[0], a[0], rtol=0, atol=1e-6)
    # ... so kkgym.control.evaluate tables it by spec, beside a heuristic
    ev = evaluate_controllers(["pd", f"rllib:{res.run_dir}"], ENV, episodes=2, seed=3)
    assert [s.controller for s in ev.summaries] == ["pd", f"rllib:{res.run_dir.name}"]
    with pytest.raises(ValueError, match="not an RLlib algorithm checkpoint"):
        rllib.RLlibController.load(tmp_path)
