"""Defects a new user hit with ``kkgym`` and ``python -m kkgym.control.evaluate`` (issue 29,
item 7), each with the behaviour that replaced it."""

from __future__ import annotations

import collections
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from kkgym import cli
from kkgym.control import evaluate, models

ROOT = Path(__file__).resolve().parents[1]
ENV = "FallingTorus-v0"
SAC_ZIP = models.PRETRAINED_DIR / "sac-FallingTorus-v0.zip"
PPO_ZIP = models.PRETRAINED_DIR / "ppo-FallingTorus-v0.zip"


def _evaluation(out: Path) -> dict:
    return json.loads((out / "evaluation.json").read_text())


# ----- the RL Zoo's layout: statistics in {env_id}/vecnormalize.pkl --------------------------------
@pytest.fixture
def zoo_export(tmp_path: Path) -> Path:
    pytest.importorskip("stable_baselines3")
    from kkgym.zoo import export_pretrained

    export_pretrained(tmp_path / "zoo", env_ids=[ENV])
    return tmp_path / "zoo"


def test_a_zoo_exported_ppo_scores_as_shipped(zoo_export: Path, tmp_path: Path) -> None:
    model = zoo_export / "ppo" / f"{ENV}_1" / f"{ENV}.zip"
    assert models.vecnormalize_path_for(model) == zoo_export / "ppo" / f"{ENV}_1" / ENV / "vecnormalize.pkl"
    out = tmp_path / "ev"
    assert cli.main(["evaluate", ENV, "--policy", f"ppo:{model}", "--episodes", "8",
                     "--out", str(out)]) == 0
    (summary,) = _evaluation(out)["summaries"]
    assert summary["success_rate"] == 1.0  # 5 % without its statistics


def test_a_model_trained_normalised_without_its_statistics_is_an_error(
        zoo_export: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = zoo_export / "ppo" / f"{ENV}_1"
    (run / ENV / "vecnormalize.pkl").unlink()
    assert cli.main(["evaluate", ENV, "--policy", f"ppo:{run / f'{ENV}.zip'}", "--episodes", "2"]) == 2
    err = capsys.readouterr().err
    assert "trained on normalised observations" in err and "config.yml says normalize" in err
    assert str(run / ENV / "vecnormalize.pkl") in err  # where it looked
    # A bare copy of the model, no file beside it: its saved data says so (an on-policy model
    # keeps the unnormalised observations only under a VecNormalize).
    bare = tmp_path / "bare" / "model.zip"
    bare.parent.mkdir()
    shutil.copyfile(PPO_ZIP, bare)
    with pytest.raises(ValueError, match="its saved data holds the unnormalised observations"):
        models.SB3Controller.load("ppo", bare)
    # asked for explicitly, it loads without
    assert models.SB3Controller.load("ppo", bare, vecnormalize=False).obs_normalizer is None
    # a model trained without normalisation loads without statistics, as before
    shutil.copyfile(SAC_ZIP, bare.with_name("sac.zip"))
    assert models.SB3Controller.load("sac", bare.with_name("sac.zip")).obs_normalizer is None
    # the export of a model trained without normalisation: its config.yml says normalize: false
    sac = zoo_export / "sac" / f"{ENV}_1" / f"{ENV}.zip"
    assert models.normalization_record(sac) is None
    assert models.SB3Controller.load("sac", sac).obs_normalizer is None


def test_the_zoos_own_config_and_other_models_of_the_experiment(zoo_export: Path) -> None:
    """rl_zoo3.train writes config.yml as a YAML OrderedDict (a Python tag), and saves
    best_model.zip beside {env_id}.zip: both are read, without running code."""
    import yaml

    run = zoo_export / "ppo" / f"{ENV}_1"
    config = collections.OrderedDict([("n_envs", 64),
                                      ("normalize", "{'norm_obs': True, 'norm_reward': True}")])
    (run / ENV / "config.yml").write_text(yaml.dump(config))
    assert "python/object/apply:collections.OrderedDict" in (run / ENV / "config.yml").read_text()
    assert models.read_zoo_config(run / ENV / "config.yml") == dict(config)
    best = run / "best_model.zip"
    shutil.copyfile(run / f"{ENV}.zip", best)
    assert models.vecnormalize_path_for(best) == run / ENV / "vecnormalize.pkl"
    (run / ENV / "vecnormalize.pkl").unlink()
    assert "config.yml says normalize" in (models.normalization_record(best) or "")
    # any other Python tag is refused, not built
    (run / ENV / "config.yml").write_text("normalize: !!python/object/apply:os.getcwd []\n")
    with pytest.raises(yaml.YAMLError):
        models.read_zoo_config(run / ENV / "config.yml")


# ----- the algorithm of PATH.zip ------------------------------------------------------------------
def test_a_sac_zip_without_algo_is_read_as_sac(tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    assert models.detect_algo(SAC_ZIP) is models.Algo.SAC and models.detect_algo(PPO_ZIP) is models.Algo.PPO
    assert models.detect_algo(models.PRETRAINED_DIR / "td3-FallingTorus-v0.zip") is models.Algo.TD3
    label, ctrl = cli.resolve_policy(str(SAC_ZIP), ENV)
    assert label == "sac:sac-FallingTorus-v0" and type(ctrl.model).__name__ == "SAC"
    out = tmp_path / "ev"
    assert cli.main(["evaluate", ENV, "--policy", str(SAC_ZIP), "--episodes", "2",
                     "--out", str(out)]) == 0
    assert _evaluation(out)["summaries"][0]["controller"] == "sac:sac-FallingTorus-v0"
    # the wrong algorithm, asked for: a ValueError that says what to write, not a TypeError
    for call in (lambda: cli.resolve_policy(str(SAC_ZIP), ENV, algo="ppo"),
                 lambda: evaluate.make_controller(f"ppo:{SAC_ZIP}", ENV)):
        with pytest.raises(ValueError, match=r"holds a SAC model, not PPO: give it as sac:"):
            call()
    notsb3 = tmp_path / "x.zip"
    shutil.make_archive(str(notsb3.with_suffix("")), "zip", tmp_path / "ev")
    with pytest.raises(ValueError, match="cannot tell the algorithm"):
        cli.resolve_policy(str(notsb3), ENV)


# ----- seeds: held-out by default, defaults shown ------------------------------------------------
def test_evaluation_defaults_to_the_held_out_seeds(tmp_path: Path) -> None:
    assert evaluate.HELD_OUT_SEED == 10_000
    assert cli.main(["evaluate", ENV, "--policy", "zero", "--episodes", "2",
                     "--out", str(tmp_path / "a")]) == 0
    ev = _evaluation(tmp_path / "a")
    assert ev["seed"] == 10_000 and [e["seed"] for e in ev["episodes_by_controller"]["zero"]] == [
        10_000, 10_001]
    assert evaluate.main(["--controllers", "zero", "--episodes", "2", "--out", str(tmp_path / "b")]) == 0
    assert _evaluation(tmp_path / "b")["seed"] == 10_000
    assert evaluate.evaluate_controllers(["zero"], ENV, episodes=1).seed == 10_000
    assert cli.main(["evaluate", ENV, "--policy", "zero", "--episodes", "1", "--seed", "3",
                     "--out", str(tmp_path / "c")]) == 0
    assert _evaluation(tmp_path / "c")["seed"] == 3


def test_help_shows_the_defaults(capsys: pytest.CaptureFixture[str]) -> None:
    for argv, main in ((["evaluate", "--help"], cli.main), (["--help"], evaluate.main)):
        with pytest.raises(SystemExit):
            main(argv)
        text = " ".join(capsys.readouterr().out.split())
        assert "(default: 10000)" in text, text
        assert "(default: 100)" in text or "(default 100" in text
    with pytest.raises(SystemExit):
        evaluate.main(["--help"])
    out = capsys.readouterr().out
    assert out.startswith("usage: python -m kkgym.control.evaluate ")
    assert "(default: FallingTorus-v0)" in " ".join(out.split())
    with pytest.raises(SystemExit):
        cli.main(["watch", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: 0)" in text and "(default: 480)" in text and "(default: pretrained)" in text


# ----- kkgym list: each heuristic's tasks -------------------------------------------------------
def test_list_names_each_heuristics_tasks(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["list"]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line.split(None, 1)[1] for line in
            out.split("with the tasks they are for:\n", 1)[1].splitlines() if line.strip()}
    from kkgym.control.heuristics import Heuristic

    assert set(rows) == {h.value for h in Heuristic}
    from kkgym.envs.tasks import Task

    for task in Task:
        for spec in task.heuristics:
            assert task.name in rows[spec.partition(":")[0]]
    assert rows["pd"] == "land_flat" and rows["zigzag_tilt"] == "zigzag"
    assert all(t in rows["zero"] for t in ("land_flat", "zigzag", "helical", "chaotic"))


# ----- a user's own MODULE:ID ---------------------------------------------------------------------
def test_a_users_module_id_is_accepted(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "my_torus_ids.py").write_text(textwrap.dedent("""
        import gymnasium as gym
        if "MyHelical-v0" not in gym.registry:
            gym.register("MyHelical-v0", entry_point="kkgym.envs.falling_torus:FallingTorusEnv",
                         max_episode_steps=40, kwargs={"task": "land_flat", "disturbance": 0.0})
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "ev"
    assert cli.main(["evaluate", "my_torus_ids:MyHelical-v0", "--policy", "zero", "pd",
                     "--episodes", "2", "--out", str(out)]) == 0
    ev = _evaluation(out)
    assert ev["task"] == "my_torus_ids:MyHelical-v0"
    assert all(e["steps"] <= 40 for e in ev["episodes_by_controller"]["zero"])  # its own limit
    assert evaluate.main(["--task", "my_torus_ids:MyHelical-v0", "--controllers", "zero", "--episodes",
                   "1", "--out", str(tmp_path / "ev2")]) == 0
    with pytest.raises(ValueError, match="importing 'no_such_module_xyz'"):
        evaluate.evaluate_controllers(["zero"], "no_such_module_xyz:MyHelical-v0", episodes=1)


# ----- a closed pipe -------------------------------------------------------------------------------
def test_kkgym_list_into_a_closed_pipe_exits_quietly() -> None:
    """``kkgym list | head -1``: the reader goes away while kkgym still writes. The pipe's read end
    is closed before the command starts, so that every write meets the closed pipe whatever the
    timing (a reader that reads one line and then closes races the command's later writes)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r, w = os.pipe()
    os.close(r)
    try:
        p = subprocess.run([sys.executable, "-m", "kkgym", "list"], stdout=w,
                           stderr=subprocess.PIPE, env=env, timeout=300, check=False)
    finally:
        os.close(w)
    err = p.stderr.decode()
    assert p.returncode == cli.EXIT_BROKEN_PIPE == 141, err
    assert "Traceback" not in err and "Broken" not in err and "Exception ignored" not in err, err


def test_kkgym_list_piped_to_head_exits_quietly() -> None:
    if shutil.which("head") is None or shutil.which("bash") is None:
        pytest.skip("needs bash and head")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.run(["bash", "-c", f"{sys.executable} -m kkgym list | head -1"],
                       capture_output=True, text=True, env=env, timeout=300, check=False)
    assert p.stdout == "environment ids:\n" and p.returncode == 0
    assert "Traceback" not in p.stderr and "Broken" not in p.stderr, p.stderr
