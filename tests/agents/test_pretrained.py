"""The committed policies in agents/pretrained: they load, are small, and meet their task's target."""

from __future__ import annotations

import sys
from pathlib import Path

import gymnasium as gym
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the repo root: agents/ is not installed

pytest.importorskip("stable_baselines3")

from agents import evaluate as E
from agents.common import PRETRAINED_DIR, Algo, SB3Controller

MANIFEST = E.load_manifest()["policies"] if (PRETRAINED_DIR / "manifest.json").is_file() else []
#: On 30 seeded episodes, with slack below the 95 % target of the land-flat task. The regime tasks
#: have no target of their own; the helical bar guards the 100 % the published policy measured.
SMALL_SET_TARGET = {"land_flat": 0.90, "helical": 0.80}


def test_there_is_a_land_flat_ppo() -> None:
    assert any(p["env_id"] == "FallingTorus-v0" and p["algo"] == "ppo" for p in MANIFEST)


@pytest.mark.parametrize("entry", MANIFEST, ids=lambda p: p["name"])
def test_pretrained_policy_meets_its_target(entry: dict) -> None:
    if entry["env_id"] not in gym.registry:
        pytest.skip(f"{entry['env_id']} is not registered in this kkgym")
    model_path = PRETRAINED_DIR / entry["model"]
    assert model_path.stat().st_size < 1_000_000
    for key in ("env_id", "algo", "training_steps", "wall_time_s", "seed", "eval"):
        assert key in entry
    model = Algo(entry["algo"]).sb3_class().load(model_path, device="cpu")  # plain SB3 load works
    assert model.num_timesteps == entry["training_steps"]
    ctrl = SB3Controller.load(entry["algo"], model_path)
    assert (ctrl.obs_normalizer is not None) == (entry.get("vecnormalize") is not None)
    eps = E.run_episodes(ctrl, entry["env_id"], 30, seed=E.README_SEED)
    rate = sum(e.success for e in eps) / len(eps)
    target = SMALL_SET_TARGET.get(entry["task"])
    if target is None:
        pytest.skip(f"no success target for task {entry['task']!r}")
    assert rate >= target, f"{entry['name']}: {rate:.0%} < {target:.0%}"
    assert E.load_pretrained(entry["env_id"], entry["algo"]).name.startswith(entry["algo"])
