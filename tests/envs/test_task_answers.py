"""A task answers for itself (issue 29): which regime its success asks for (the one its success rule
and its ``regime`` bonus read), its success text, its publish target and hyperparameter entry, and
which task an env id runs (kkgym's ids and a user's own); the three regime tasks are built by one
factory, and their compile-cache fingerprint still changes when their own module does (and all
three when the factory's does)."""

from __future__ import annotations

import dataclasses
import importlib
import json
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import kkgym
from kkgym.envs.tasks import BUILT_IN, EpisodeEnd, Task, TaskSpec, get_task, regime, task_for_env
from kkgym.envs.tasks.registry import ENTRY_POINT
from kkgym.regimes import Regime

ROOT = Path(__file__).resolve().parents[2]
REGIME_TASKS = ("zigzag", "helical", "chaotic")


def _end(regime: Any) -> EpisodeEnd:
    return EpisodeEnd(True, 3.0, 10.0, regime, None)


# ----- what each task declares -------------------------------------------------------------------
@pytest.mark.parametrize("name", BUILT_IN)
def test_each_tasks_regime_is_the_one_its_success_rule_and_bonus_read(name: str) -> None:
    spec = get_task(name)
    if spec.regime is None:  # land-flat: its success is the landing, compiled, not a verdict
        assert spec.compiled_success and not spec.classify
        return
    assert spec.classify and spec.regime in {r.value for r in Regime}
    for r in Regime:
        assert bool(spec.success(_end(r.value))) is (r.value == spec.regime), r
        assert spec.end_reward is not None
        assert bool(spec.end_reward(_end(r.value))["regime"]) is (r.value == spec.regime), r
    verdicts = np.array([r.value for r in Regime])  # the vector env's form, one per row
    np.testing.assert_array_equal(spec.success(_end(verdicts)), verdicts == spec.regime)


def test_the_regime_tasks_ask_for_their_own_regime_and_land_flat_for_none() -> None:
    assert [get_task(n).regime for n in BUILT_IN] == [None, "zigzag", "helical", "chaotic"]
    assert [t.name for t in Task][:len(BUILT_IN)] == list(BUILT_IN)


@pytest.mark.parametrize("name", BUILT_IN)
def test_each_task_has_its_success_text_target_and_hyperparameter_entry(name: str) -> None:
    spec = get_task(name)
    assert spec.success_text and "\n" not in spec.success_text
    if spec.regime:
        assert f"`{spec.regime}`" in spec.success_text
        assert spec.target_success == 0.90
    else:
        assert "5°" in spec.success_text and spec.target_success == 0.95
    assert spec.hyperparams is None and spec.hyperparams_key == spec.env_id
    assert dataclasses.replace(spec, hyperparams="FallingTorusZigzag-v0").hyperparams_key == \
        "FallingTorusZigzag-v0"


def test_the_regime_tasks_differ_only_in_what_the_factory_is_given() -> None:
    specs = [get_task(n) for n in REGIME_TASKS]
    for spec in specs:
        mod = importlib.import_module(f"kkgym.envs.tasks.{spec.name}")
        assert spec is mod.SPEC and spec.start is regime.start and spec.work == mod.N_WORK
        assert min(mod.Work) == regime.VH  # the shared start sets the task's first two columns
        assert [t.name for t in spec.terms] == ["tilt", "effort", "task", "regime"]
        assert dict(spec.defaults) == regime.DEFAULTS and spec.max_episode_steps == regime.MAX_EPISODE_STEPS
    assert [s.terms[3].weight for s in specs] == [10.0, 10.0, 50.0]  # chaotic's bonus is 50
    assert len({s.reward for s in specs}) == 3  # one reward each, over its own dense term
    assert len({s.fingerprint for s in specs}) == 3


@pytest.mark.parametrize(("changes", "message"), [
    ({"success_text": ""}, "success_text must be one line"),
    ({"success_text": "   "}, "success_text must be one line"),
    ({"success_text": "two\nlines"}, "success_text must be one line"),
    ({"success_text": None}, "success_text must be one line"),
    ({"regime": "zigzag"}, "regime 'zigzag' needs classify=True"),
    ({"regime": ""}, "regime must be a regime name or None"),
    ({"target_success": 0.0}, "target_success must be a success rate in \\(0, 1\\]"),
    ({"target_success": 1.5}, "target_success must be a success rate in \\(0, 1\\]"),
    ({"target_success": True}, "target_success must be a success rate"),
    ({"hyperparams": ""}, "hyperparams must be an env id or None"),
])
def test_a_spec_with_a_bad_new_field_is_refused_naming_it(changes: dict[str, Any],
                                                         message: str) -> None:
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(get_task("land_flat"), **changes)


def test_a_spec_without_a_success_text_is_refused_naming_the_argument() -> None:
    land = get_task("land_flat")
    fields = {f.name: getattr(land, f.name) for f in dataclasses.fields(land) if f.init}
    del fields["success_text"]
    with pytest.raises(ValueError, match="'land_flat': success_text must be one line"):
        TaskSpec(**fields)


def test_the_factory_refuses_a_task_without_room_for_the_shared_columns() -> None:
    zig = importlib.import_module("kkgym.envs.tasks.zigzag")
    with pytest.raises(ValueError, match="work must be an integer >= 2"):
        regime.regime_task("zigzag", env_id="X-v0", summary="s", task_doc="d", dense=zig.dense, work=1,
                      heuristics=())


# ----- task_for_env ------------------------------------------------------------------------------
def test_task_for_env_answers_every_registered_id() -> None:
    assert list(kkgym.ENV_IDS)[:len(BUILT_IN)] == [get_task(n).env_id for n in BUILT_IN]
    for env_id, (kwargs, _) in kkgym.ENV_IDS.items():
        spec = task_for_env(env_id)
        assert spec is get_task(kwargs["task"]) and spec.env_id == env_id
        assert gym.spec(env_id).kwargs["task"] == spec.name
    for spec in Task:
        assert task_for_env(spec.env_id) is spec
    # The env's own arguments decide, as they do for the env built from them.
    assert task_for_env("FallingTorus-v0", {"task": "zigzag"}) is Task.ZIGZAG
    assert task_for_env("FallingTorus-v0", {"task": Task.CHAOTIC}) is Task.CHAOTIC
    assert task_for_env("FallingTorusHelical-v0", {"release_height": 2.0}) is Task.HELICAL


@pytest.fixture
def user_ids(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """A user's own ids: two registered here, one by a module that gym.make("module:Id") imports."""
    (tmp_path / "my_torus_ids.py").write_text(
        "import gymnasium as gym\n"
        f"gym.register('MyHelicalTorus-v0', entry_point={ENTRY_POINT!r},\n"
        "             kwargs={'task': 'helical', 'release_height': 4.0})\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    gym.register("MyZigzagTorus-v0", entry_point=ENTRY_POINT,
                 kwargs={"task": "zigzag", "release_height": 5.0}, max_episode_steps=100)
    gym.register("MyPlainTorus-v0", entry_point=ENTRY_POINT)
    yield tmp_path
    for env_id in ("MyZigzagTorus-v0", "MyPlainTorus-v0", "MyHelicalTorus-v0"):
        gym.registry.pop(env_id, None)
    sys.modules.pop("my_torus_ids", None)


def test_task_for_env_answers_a_users_own_ids(user_ids: Path) -> None:
    assert task_for_env("MyZigzagTorus-v0") is Task.ZIGZAG  # by its registration's task
    assert task_for_env("MyZigzagTorus-v0", {"task": "land_flat"}) is Task.LAND_FLAT
    assert task_for_env("MyPlainTorus-v0") is Task.LAND_FLAT  # the env's default task
    assert task_for_env("my_torus_ids:MyHelicalTorus-v0") is Task.HELICAL  # imported by Gymnasium
    assert "MyHelicalTorus-v0" in gym.registry


def test_task_for_env_refuses_an_unknown_id_or_task(user_ids: Path) -> None:
    with pytest.raises(ValueError, match="'NoSuchTorus-v0' is not registered; kkgym registers: "
                                         "FallingTorus-v0"):
        task_for_env("NoSuchTorus-v0")
    gym.register("MyOddTorus-v0", entry_point=ENTRY_POINT, kwargs={"task": "hover"})
    try:
        with pytest.raises(ValueError, match=r"task must be one of 'land_flat', .* got 'hover'"):
            task_for_env("MyOddTorus-v0")
    finally:
        gym.registry.pop("MyOddTorus-v0", None)


# ----- the compile cache's fingerprint after the factory -----------------------------------------
_FINGERPRINTS = ("import json; from kkgym.envs.tasks import Task; "
                 "print(json.dumps({t.name: t.fingerprint for t in Task}))")


def _fingerprints_after(tmp_path: Path, edit: str | None) -> dict[str, str]:
    """The built-in tasks' fingerprints in a fresh process over a copy of kkgym's sources with a
    comment appended to ``edit`` (a file under kkgym/envs/tasks), or unchanged."""
    site = tmp_path / (edit or "unchanged").replace(".", "_")
    shutil.copytree(ROOT / "kkgym", site / "kkgym",
                    ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    if edit is not None:
        with open(site / "kkgym" / "envs" / "tasks" / edit, "a") as fh:
            fh.write("\n# edited\n")
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    env.update(PYTHONPATH=str(site), KKGYM_CACHE_DIR=str(tmp_path / "cache"),
               KKGYM_COMPILE_AHEAD="0", PYTHONDONTWRITEBYTECODE="1")
    p = subprocess.run([sys.executable, "-c", _FINGERPRINTS], env=env, capture_output=True,
                       text=True, timeout=600, cwd=site)
    assert p.returncode == 0, p.stderr[-3000:]
    return dict(json.loads(p.stdout.splitlines()[-1]))


def test_editing_a_regime_module_changes_its_fingerprint_and_the_factory_all_three(
        tmp_path: Path) -> None:
    """The fingerprint keys each task's compiled step in the cache. The regime tasks' reward is
    made in regime.py, so a digest of the reward's module alone would miss an edit of zigzag.py
    (its dense term, which the reward closes over); a digest of the task's own module alone would
    miss an edit of the factory."""
    now = {t.name: t.fingerprint for t in Task if t.name in BUILT_IN}
    assert _fingerprints_after(tmp_path, None) == now  # a copy of the same sources: the same
    zig = _fingerprints_after(tmp_path, "zigzag.py")
    assert zig["zigzag"] != now["zigzag"]
    assert {n: zig[n] for n in ("land_flat", "helical", "chaotic")} == {
        n: now[n] for n in ("land_flat", "helical", "chaotic")}
    fac = _fingerprints_after(tmp_path, "regime.py")
    assert all(fac[n] != now[n] for n in REGIME_TASKS)
    assert fac["land_flat"] == now["land_flat"]
    land = _fingerprints_after(tmp_path, "land_flat.py")
    assert land["land_flat"] != now["land_flat"]
    assert all(land[n] == now[n] for n in REGIME_TASKS)


@pytest.mark.parametrize("name", BUILT_IN)
def test_the_success_text_is_the_task_line_of_the_shipped_model_cards(name: str) -> None:
    """The model cards' task line is the task's success text, word for word (the cards were made
    from a table keyed by task name before), so generating them from the spec changes no card."""
    spec = get_task(name)
    cards = sorted((ROOT / "kkgym" / "pretrained").glob(f"*-{spec.env_id}.md"))
    assert cards
    for card in cards:
        assert f"for **{spec.env_id}**: {spec.success_text}.\n" in card.read_text(), card.name
