"""The seeded numbers of every env id, single and vector, are those recorded before the envs
redesign (issue 13): observations, rewards, flags and infos, bit for bit (tests/envs/seeded_figures.py
says what is recorded and how; re-record only for a deliberate change of behaviour).

Allowed differences, each checked: info keys whose every recorded value was zero may be gone (a task
no longer reports terms it does not have), ``is_success`` is new, and on regime tasks ``success``
(always False before) is the task's own success (tests/envs/test_success.py checks its meaning).
Regime-task cases whose verdicts the sustained classification (issue 14) changed were re-recorded
after it (tests/envs/seeded_figures.py says how); their ``success`` is compared as recorded.
"""

from __future__ import annotations

import json
from typing import Any

import pytest

import kkgym  # noqa: F401 (registers the ids)
from tests.envs import seeded_figures

RECORDED: dict[str, Any] = json.loads(seeded_figures.DATA.read_text())
NEW_KEYS = {"is_success", "_is_success"}


@pytest.fixture(scope="module")
def cases() -> dict[str, Any]:
    return seeded_figures.cases()


@pytest.mark.parametrize("name", sorted(RECORDED))
def test_seeded_numbers_are_the_recorded_ones(name: str, cases: dict[str, Any]) -> None:
    fn, args = cases[name]
    new = fn(*args)
    old = RECORDED[name]
    assert new["steps"] == old["steps"], name
    for k, (a, b) in enumerate(zip(old["checkpoints"], new["checkpoints"], strict=True)):
        assert a == b, f"{name}: observations/rewards/flags differ by step {(k + 1) * seeded_figures.EVERY}"
    assert new["final"] == old["final"], name
    regime_task = "FallingTorus-v0" not in name
    for key, rec in old["keys"].items():
        base = key.removeprefix("_")
        if key not in new["keys"]:
            # Gone: a term the task does not have, whose values were all zero (its mask with it).
            assert old["keys"][base]["zero"] and base not in new["keys"], (name, key)
            continue
        got = new["keys"][key]
        assert got["steps"] == rec["steps"], (name, key)
        if key == "success" and regime_task and rec["zero"]:
            continue  # recorded before the redesign: the land-flat criterion, never met there
        assert got["digest"] == rec["digest"], (name, key)
    assert set(new["keys"]) - set(old["keys"]) <= NEW_KEYS, name
