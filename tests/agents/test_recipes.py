"""agents/: one recipe per shipped policy, up to date with the manifest, whose commands are ones
`kkgym train` and `kkgym publish` accept and that rebuild the policy the manifest describes."""

from __future__ import annotations

import importlib.util
import subprocess
from pathlib import Path

import pytest

import kkgym.pretrained

ROOT = Path(__file__).resolve().parents[2]
ENTRIES = kkgym.pretrained.manifest()["policies"]


def _recipes_module():
    spec = importlib.util.spec_from_file_location("agent_recipes", ROOT / "scripts" / "agent_recipes.py")
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


recipes = _recipes_module()


def test_the_recipes_are_the_manifests() -> None:
    assert recipes.main(["--check"]) == 0, "run: python scripts/agent_recipes.py"
    assert sorted(p.stem for p in (ROOT / "agents").glob("*.sh")) == sorted(e["name"] for e in ENTRIES)


def test_the_check_fails_on_a_stale_missing_or_extra_recipe(tmp_path: Path) -> None:
    assert recipes.main(["--dir", str(tmp_path)]) == 0
    assert recipes.main(["--check", "--dir", str(tmp_path)]) == 0
    first = tmp_path / f"{ENTRIES[0]['name']}.sh"
    first.write_text(first.read_text().replace("--seed", "--seed 7 --x"))
    assert recipes.main(["--check", "--dir", str(tmp_path)]) == 1
    first.unlink()
    assert recipes.main(["--check", "--dir", str(tmp_path)]) == 1
    recipes.main(["--dir", str(tmp_path)])
    (tmp_path / "ppo-Nothing-v0.sh").write_text("")
    assert recipes.main(["--check", "--dir", str(tmp_path)]) == 1


@pytest.mark.parametrize("entry", ENTRIES, ids=lambda e: e["name"])
def test_each_recipe_rebuilds_its_policy(entry: dict) -> None:
    from kkgym.training import options, publish, sb3_trainer

    path = ROOT / "agents" / f"{entry['name']}.sh"
    assert subprocess.run(["bash", "-n", str(path)], capture_output=True).returncode == 0
    cmds = recipes.commands(path.read_text())
    assert [c[:2] for c in cmds] == [["kkgym", "train"], ["kkgym", "publish"]]
    args, _given = options.parse_args_for(sb3_trainer.Args, sb3_trainer.build_parser(), cmds[0][2:])
    assert (args.algo, args.env, args.seed) == (entry["algo"], entry["env_id"], entry["seed"])
    assert args.run_dir == "$run" and args.env_kwargs == (entry.get("env_kwargs") or {})
    # the run is as long as the recorded one: the recorded total, or the hyperparameter file's
    sel = entry.get("selected") or {}
    total = args.total_timesteps or float(entry["hyperparams"]["n_timesteps"])
    recorded = int(sel.get("run_total_steps") or entry["training_steps"])
    rollout = int(entry["hyperparams"].get("n_steps", 1)) * int(entry["n_envs"])
    assert abs(total - recorded) < rollout, (total, recorded)
    pub = publish.build_parser().parse_args(cmds[1][2:])
    assert pub.run_dir == ["$run"] and pub.best == bool(entry.get("selected"))
    assert str(pub.dest) == "${OUT:-runs/rebuilt}"
