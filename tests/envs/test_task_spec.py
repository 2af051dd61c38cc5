"""A TaskSpec refuses what the envs could not run, with an error that names the task and the field,
and knows which form its success rule takes (compiled, evaluated in the step; or Python)."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest

from kkgym.envs.tasks import EpisodeEnd, Term, get_task


def _land_flat(**changes: Any) -> Any:
    return dataclasses.replace(get_task("land_flat"), **changes)


@pytest.mark.parametrize(("changes", "message"), [
    ({"name": "Land flat"}, "task name must be a lower-case identifier, got 'Land flat'"),
    ({"terms": (Term("a", 1.0, ""), Term("a", 2.0, ""))}, "term names must be unique"),
    ({"terms": (Term("a", 1.0, "", at_end=True),)}, "must have at least one per-step term"),
    ({"terms": (Term("a", 1.0, ""), Term("b", 1.0, "", at_end=True))},
     "has end-of-episode terms but no end_reward"),
    ({"work": -1}, "work must be an integer >= 0, got -1"),
    ({"work": True}, "work must be an integer >= 0, got True"),
    ({"max_episode_steps": 0}, "max_episode_steps must be an integer >= 1, got 0"),
    ({"reward": lambda *a: None}, "reward must be a numba-compiled function"),
    ({"success": 5.0}, "success must be a compiled function success\\(i, m, b, cfg, work\\) or a "
                       "Python function of the EpisodeEnd, got 5.0"),
])
def test_a_spec_the_envs_cannot_run_is_refused_naming_the_field(changes: dict[str, Any],
                                                                 message: str) -> None:
    with pytest.raises(ValueError, match=message):
        _land_flat(**changes)


def test_the_success_rule_is_compiled_on_land_flat_and_python_on_the_regime_tasks() -> None:
    assert get_task("land_flat").compiled_success  # evaluated in the step
    for name in ("zigzag", "helical", "chaotic"):  # they read the classifier's verdict
        spec = get_task(name)
        assert not spec.compiled_success
        end = EpisodeEnd(True, 3.0, 10.0, name, None)
        assert spec.success(end) and not spec.success(end._replace(regime="undetermined"))



def test_a_python_success_rule_is_accepted() -> None:
    spec = _land_flat(success=lambda end: end.landed)
    assert not spec.compiled_success and spec.success(EpisodeEnd(True, 0.0, 1.0, "", None))
