"""kkgym.training.publish refuses to replace a shipped policy without --force, after showing the shipped
and the new evaluation side by side (issue 16: a publish silently replaced the shipped land-flat
policy, 100 % -> 84.5 %)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

import kkgym.pretrained as pretrained
from kkgym.training import publish

EPISODES = 4


def _run_dir(tmp_path: Path, source: str = "sac-FallingTorus-v0", name: str = "newrun") -> Path:
    """A finished run folder as train.py leaves it, whose final model is a shipped archive."""
    entry = pretrained.find(*reversed(source.split("-", 1))).entry
    d = tmp_path / name
    d.mkdir()
    shutil.copy(pretrained.FOLDER / entry["model"], d / "model.zip")
    if entry["vecnormalize"]:
        shutil.copy(pretrained.FOLDER / entry["vecnormalize"], d / "vecnormalize.pkl")
    (d / "args.json").write_text(json.dumps({
        "args": {"algo": entry["algo"], "env": entry["env_id"], "seed": 7},
        "resolved": {"n_envs": entry["n_envs"], "env_kwargs": {}},
        "hyperparams": entry["hyperparams"], "versions": entry["versions"]}))
    (d / "status.json").write_text(json.dumps(
        {"state": "finished", "num_timesteps": entry["training_steps"], "wall_time_s": 1.0}))
    return d


@pytest.fixture
def shipped(tmp_path: Path) -> Path:
    """A copy of the shipped folder to publish into."""
    dest = tmp_path / "pretrained"
    shutil.copytree(pretrained.FOLDER, dest, ignore=shutil.ignore_patterns("*.py", "__pycache__"))
    return dest


def test_replacing_a_shipped_policy_is_refused_and_changes_nothing(
        tmp_path: Path, shipped: Path, capsys: pytest.CaptureFixture[str]) -> None:
    before = {p.name: p.read_bytes() for p in shipped.iterdir()}
    d = _run_dir(tmp_path)
    assert publish.main([str(d), "--episodes", str(EPISODES), "--dest", str(shipped)]) == 2
    err = capsys.readouterr().err
    assert "--force" in err and "not replaced" in err
    # both evaluations, side by side: the manifest's (200 episodes) and the candidate's
    old = json.loads((shipped / "manifest.json").read_text())
    old_sac = next(p for p in old["policies"] if p["name"] == "sac-FallingTorus-v0")
    assert "| | shipped | candidate |" in err
    assert f"| episodes, first seed | 200, 10000 | {EPISODES}, 10000 |" in err
    assert f"`{old_sac['run']}`" in err and "`newrun`" in err
    assert {p.name: p.read_bytes() for p in shipped.iterdir()} == before


def test_force_replaces_it_and_regenerates_its_card(tmp_path: Path, shipped: Path) -> None:
    d = _run_dir(tmp_path)
    entry = publish.publish(d, episodes=EPISODES, dest=shipped, force=True)
    assert entry["run"] == "newrun" and entry["eval"]["episodes"] == EPISODES
    m = json.loads((shipped / "manifest.json").read_text())
    names = [p["name"] for p in m["policies"]]
    assert names.count("sac-FallingTorus-v0") == 1 and len(names) == len(pretrained.list())
    assert pretrained.write_cards(shipped, check=True) == []
    assert "`newrun`" in (shipped / "sac-FallingTorus-v0.md").read_text()


def test_a_new_name_publishes_without_force(tmp_path: Path) -> None:
    dest = tmp_path / "empty"
    d = _run_dir(tmp_path, "ppo-FallingTorus-v0")
    entry = publish.publish(d, episodes=EPISODES, dest=dest)
    assert (dest / "ppo-FallingTorus-v0.zip").is_file()
    assert (dest / "ppo-FallingTorus-v0.vecnormalize.pkl").is_file()
    assert entry["vecnormalize"] == "ppo-FallingTorus-v0.vecnormalize.pkl"
    assert entry["eval"]["success_rate"] == 1.0  # the shipped land-flat PPO, on 4 held-out seeds
    assert (dest / "ppo-FallingTorus-v0.md").is_file()


def test_the_default_folder_is_the_packages_only_when_writable(tmp_path: Path) -> None:
    """``kkgym publish`` without --out writes the package's own folder (a checkout's, or a
    writable installed package's); a read-only one asks for --out instead of failing midway."""
    import os

    assert publish.default_out(tmp_path) == tmp_path
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        if os.access(ro, os.W_OK):
            pytest.skip("running as a user who may write a read-only folder (root)")
        with pytest.raises(ValueError, match="--out DIR"):
            publish.default_out(ro)
    finally:
        ro.chmod(0o755)
