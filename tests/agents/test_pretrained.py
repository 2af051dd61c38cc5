"""The committed policies in kkgym/pretrained: they load, are small, and meet their task's target."""

from __future__ import annotations

import gymnasium as gym
import pytest

pytest.importorskip("stable_baselines3")

import kkgym.pretrained
from kkgym.control import evaluate
from kkgym.control.models import PRETRAINED_DIR, Algo, SB3Controller
from kkgym.envs.tasks import get_task

MANIFEST = kkgym.pretrained.manifest()["policies"] if (PRETRAINED_DIR / "manifest.json").is_file() else []
#: On 30 seeded episodes, with slack below the targets: 95 % landed flat for land-flat, the task's
#: regime in 90 % for the regime tasks (issue #6). Every published regime policy has a bar here.
SMALL_SET_TARGET = {"land_flat": 0.90, "zigzag": 0.80, "helical": 0.80, "chaotic": 0.80}


def test_there_is_a_land_flat_ppo() -> None:
    assert any(p["env_id"] == "FallingTorus-v0" and p["algo"] == "ppo" for p in MANIFEST)


def test_published_regime_policies_record_whether_they_meet_the_target() -> None:
    """The manifest's own figures (200 held-out episodes, recorded by kkgym.training.publish) say whether
    each policy reaches its task's target (issue #6's 90 % for the regime tasks; the verdicts
    of issue #14 are stricter than those the policies were selected with, so some do not), with
    the Lyapunov exponent on the regime tasks; zero torque, run here on the same first 30 seeds,
    reaches the regime in at most 10 %."""
    regime = [p for p in MANIFEST if p["task"] != "land_flat"]
    assert {p["task"] for p in regime} >= {"helical", "zigzag", "chaotic"}
    for p in MANIFEST:
        ev = p["eval"]
        assert ev["episodes"] == 200 and p["target_success"] == get_task(p["task"]).target_success, p["name"]
        assert p["meets_target"] == (ev["success_rate"] >= get_task(p["task"]).target_success), p["name"]
    for p in regime:
        assert p["eval"]["lyapunov_episodes"] == 200, p["name"]
        if p["env_id"] in gym.registry:
            from kkgym.control.heuristics import ZeroTorque

            eps = evaluate.run_episodes(ZeroTorque(), p["env_id"], 30, seed=evaluate.HELD_OUT_SEED)
            assert sum(e.success for e in eps) <= 3, p["name"]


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
    eps = evaluate.run_episodes(ctrl, entry["env_id"], 30, seed=evaluate.HELD_OUT_SEED)
    k = sum(e.success for e in eps)
    # the manifest's figure on 200 episodes is reproduced by the first 30 (a 99 % interval)
    lo, hi = evaluate.wilson_interval(k, len(eps), z=2.576)
    assert lo <= entry["eval"]["success_rate"] <= hi, (entry["name"], k)
    target = SMALL_SET_TARGET.get(entry["task"])
    if target is None:
        pytest.skip(f"no success target for task {entry['task']!r}")
    if entry["meets_target"]:
        assert k / len(eps) >= target, f"{entry['name']}: {k / len(eps):.0%} < {target:.0%}"
    assert kkgym.pretrained.load(entry["env_id"], entry["algo"]).name.startswith(entry["algo"])
