"""The weights of a task's reward terms. The terms themselves, their formulas and their default
weights are declared by each task (``kkgym/envs/tasks/<task>.py``, see ``docs/tasks.md``)."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from kkgym.envs.tasks import TaskSpec, as_task


class RewardWeights(Mapping[str, float]):
    """The weight of each of a task's terms (term name -> weight), the task's defaults where not
    given: ``RewardWeights(Task.LAND_FLAT, terminal=20.0)``. Read as a mapping or by attribute
    (``weights.terminal``)."""

    def __init__(self, task: TaskSpec | str, **weights: float) -> None:
        self.task = as_task(task)
        names = [t.name for t in self.task.terms]
        unknown = set(weights) - set(names)
        if unknown:
            raise ValueError(f"task {self.task.name!r} has no term(s) {sorted(unknown)}; "
                             f"its terms: {names}")
        for k, v in weights.items():
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) \
                    or not np.isfinite(v):
                raise ValueError(f"weight {k!r} must be a finite number, got {v!r}")
        self._w = {t.name: float(weights.get(t.name, t.weight)) for t in self.task.terms}

    @classmethod
    def for_task(cls, task: TaskSpec | str) -> RewardWeights:
        """The task's default weights."""
        return cls(task)

    def step_vector(self) -> NDArray[np.float64]:
        """The weights of the per-step terms, in the order the task's compiled reward reads them."""
        return np.array([self._w[t.name] for t in self.task.step_terms])

    def __getitem__(self, name: str) -> float:
        return self._w[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._w)

    def __len__(self) -> int:
        return len(self._w)

    def __getattr__(self, name: str) -> Any:
        w = self.__dict__.get("_w")
        if w is not None and name in w:
            return w[name]
        raise AttributeError(name)

    def __repr__(self) -> str:
        return f"RewardWeights({self.task.name!r}, {self._w})"
