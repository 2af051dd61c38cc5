"""docs/tasks.md is honest: its example task module, run as it stands on the page, registers an
env id that steps single and vector, with the reward, infos and success its definitions say."""

from __future__ import annotations

import dataclasses
import importlib.util
import re
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import kkgym
from kkgym.envs import FallingTorusVectorEnv, RewardWeights, Task
from kkgym.envs.tasks import unregister_task

DOC = Path(__file__).resolve().parents[2] / "docs" / "tasks.md"
ID = "FallingTorusSteady-v0"


def _blocks() -> list[str]:
    return re.findall(r"```python[^\n]*\n(.*?)```", DOC.read_text(), flags=re.S)


@pytest.fixture(scope="module")
def steady(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """The page's task module, written to a file and imported (it registers the task)."""
    module = next(b for b in _blocks() if "register_task(" in b)
    path = tmp_path_factory.mktemp("tasks") / "steady_task.py"
    path.write_text(module)
    spec = importlib.util.spec_from_file_location("steady_task", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["steady_task"] = mod
    spec.loader.exec_module(mod)
    yield mod
    unregister_task("steady")
    del sys.modules["steady_task"]
    assert ID not in gym.registry and ID not in kkgym.ENV_IDS


def test_the_task_is_registered_everywhere_it_is_derived(steady: Any) -> None:
    task = Task("steady")
    assert task is Task.STEADY and task in list(Task)
    assert gym.spec(ID).kwargs == {"task": "steady", "release_height": 0.5}
    assert gym.spec(ID).max_episode_steps == 800 and ID in kkgym.ENV_IDS
    assert dict(RewardWeights.for_task("steady")) == {"wobble": 1.0, "effort": 0.05, "quick": 5.0}
    from kkgym.control.evaluate import heuristics_for  # the task's own, asked of the task

    assert heuristics_for(ID) == (task.heuristics or ("zero",))
    assert kkgym.envs.tasks.register_task(task) is task  # the same spec again: nothing to do
    with pytest.raises(ValueError, match="named 'steady' is registered already"):
        kkgym.envs.tasks.register_task(dataclasses.replace(task, env_id="FallingTorusOther-v0"))
    with pytest.raises(ValueError, match="env id 'FallingTorus-v0' is registered already"):
        kkgym.envs.tasks.register_task(dataclasses.replace(task, name="other", env_id="FallingTorus-v0"))


def test_single_env_reward_and_infos_follow_the_definitions(steady: Any) -> None:
    env = gym.make(ID)
    dt = env.unwrapped.dt
    rng = np.random.default_rng(0)
    for episode in range(3):
        _, info = env.reset(seed=episode)
        assert info["reward_wobble"] == 0.0 and info["reward_quick"] == 0.0
        prev = env.unwrapped.state[3:5].copy()
        while True:
            a = rng.uniform(-1.0, 1.0, 3).astype(np.float32)
            _, r, term, trunc, info = env.step(a)
            omega = env.unwrapped.state[3:5]
            assert info["reward_wobble"] == pytest.approx(-np.sum((omega - prev) ** 2) * dt,
                                                          rel=1e-12, abs=1e-300)
            assert info["reward_effort"] == pytest.approx(-0.05 * np.sum(a.astype(float) ** 2) * dt)
            total = info["reward_wobble"] + info["reward_effort"] + info["reward_quick"]
            assert r == pytest.approx(total, rel=1e-12, abs=1e-15)
            prev = omega.copy()
            if term or trunc:
                break
        assert term  # released from 0.5 m, the torus lands within the step limit
        quick = info["time"] <= 6.0
        assert info["reward_quick"] == (5.0 if quick else 0.0)
        flat = info["tilt_at_landing_deg"] <= 30.0
        assert info["success"] is bool(flat) and info["is_success"] is bool(flat)
        assert "regime" not in info  # the task does not classify


def test_vector_env_equals_single_envs_and_reports_success(steady: Any) -> None:
    n = 4
    venv = gym.make_vec(ID, num_envs=n)
    assert isinstance(venv.unwrapped, FallingTorusVectorEnv)
    singles = [gym.make(ID) for _ in range(n)]
    obs, _ = venv.reset(seed=10)
    for i, e in enumerate(singles):
        so, _ = e.reset(seed=10 + i)
        assert np.array_equal(so, obs[i])
    rng = np.random.default_rng(1)
    done = [False] * n
    ends = 0
    for _ in range(300):
        a = rng.uniform(-1.0, 1.0, (n, 3)).astype(np.float32)
        o, r, te, tr, infos = venv.step(a)
        for i, e in enumerate(singles):
            if done[i]:  # NEXT_STEP: the vector env starts the row's next episode now
                so, _ = e.reset()
                done[i] = False
                assert np.array_equal(so, o[i]) and r[i] == 0.0
                continue
            so, sr, ste, strn, sinfo = e.step(a[i])
            assert np.array_equal(so, o[i]) and sr == r[i] and (ste, strn) == (te[i], tr[i])
            assert sinfo["reward_wobble"] == infos["reward_wobble"][i]
            done[i] = ste or strn
            if done[i]:
                ends += 1
                assert infos["_is_success"][i] and infos["is_success"][i] == sinfo["is_success"]
                assert infos["reward_quick"][i] == sinfo["reward_quick"]
    assert ends >= n
