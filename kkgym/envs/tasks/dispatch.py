"""How compiled code reaches a task's compiled functions.

A :class:`~kkgym.envs.tasks.base.TaskSpec` passed to a compiled function is typed as a
:class:`TaskType` keyed by the task's name and fingerprint, so numba compiles (and caches) one
specialization of the step per task, with the task's ``reward``, ``start`` and compiled
``success`` inlined through :func:`task_reward`, :func:`task_start` and :func:`task_success`: a
process compiles only the tasks it runs, and a task edited or added later gets its own compiled
step. These are numba's extension API (``typeof_impl``, ``overload``); the value passed carries no
data.
"""

from __future__ import annotations

from typing import Any

from numba import types
from numba.extending import overload

from kkgym._jit import register_marker
from kkgym.envs.tasks.base import TaskSpec


class TaskType(types.Type):
    """The numba type of a task: one per (name, fingerprint)."""

    def __init__(self, task_name: str, fingerprint: str) -> None:
        self.task_name = task_name
        self.fingerprint = fingerprint
        super().__init__(name=f"Task({task_name}@{fingerprint})")


register_marker(TaskSpec, TaskType, lambda val: TaskType(val.name, val.fingerprint))


def _spec(typ: TaskType) -> TaskSpec:
    from kkgym.envs.tasks import get_task

    spec = get_task(typ.task_name)
    if spec.fingerprint != typ.fingerprint:
        raise TypeError(f"task {typ.task_name!r} changed since this code was typed")
    return spec


def task_reward(task: TaskSpec, i: int, m: Any, b: Any, cfg: Any, w: Any, work: Any,
                terms: Any) -> None:
    """The task's compiled ``reward`` (compiled code only).

    Args:
        task: the task (a TaskSpec, typed as its TaskType).
        i, m, b, cfg, w, work, terms: the reward's (kkgym.envs.tasks.base.TaskSpec).
    """
    raise NotImplementedError("task_reward is called from compiled code only")


def task_start(task: TaskSpec, i: int, m: Any, b: Any, cfg: Any, work: Any) -> None:
    """The task's compiled ``start``, if it has one (compiled code only).

    Args:
        task: the task (a TaskSpec, typed as its TaskType).
        i, m, b, cfg, work: the start's (kkgym.envs.tasks.base.TaskSpec).
    """
    raise NotImplementedError("task_start is called from compiled code only")


def task_success(task: TaskSpec, i: int, m: Any, b: Any, cfg: Any, work: Any) -> bool:
    """The task's success rule after row i's step, if the rule is compiled; False for a Python
    rule, which the env evaluates itself (compiled code only).

    Args:
        task: the task (a TaskSpec, typed as its TaskType).
        i, m, b, cfg, work: the success rule's (kkgym.envs.tasks.base.TaskSpec).
    """
    raise NotImplementedError("task_success is called from compiled code only")


@overload(task_reward, inline="always")
def _task_reward(task: Any, i: Any, m: Any, b: Any, cfg: Any, w: Any, work: Any,
                 terms: Any) -> Any:
    """The implementation of :func:`task_reward` for these argument types (numba types; the same
    arguments): a call of the task's reward."""
    if not isinstance(task, TaskType):
        return None
    fn = _spec(task).reward

    def impl(task: Any, i: Any, m: Any, b: Any, cfg: Any, w: Any, work: Any, terms: Any) -> None:
        fn(i, m, b, cfg, w, work, terms)

    return impl


@overload(task_start, inline="always")
def _task_start(task: Any, i: Any, m: Any, b: Any, cfg: Any, work: Any) -> Any:
    """The implementation of :func:`task_start` for these argument types (numba types; the same
    arguments): a call of the task's start, or nothing."""
    if not isinstance(task, TaskType):
        return None
    fn = _spec(task).start
    if fn is None:
        def nothing(task: Any, i: Any, m: Any, b: Any, cfg: Any, work: Any) -> None:
            pass

        return nothing

    def impl(task: Any, i: Any, m: Any, b: Any, cfg: Any, work: Any) -> None:
        fn(i, m, b, cfg, work)

    return impl


@overload(task_success, inline="always")
def _task_success(task: Any, i: Any, m: Any, b: Any, cfg: Any, work: Any) -> Any:
    """The implementation of :func:`task_success` for these argument types (numba types; the same
    arguments): a call of the task's compiled success rule, or False."""
    if not isinstance(task, TaskType):
        return None
    spec = _spec(task)
    if not spec.compiled_success:
        def never(task: Any, i: Any, m: Any, b: Any, cfg: Any, work: Any) -> bool:
            return False

        return never
    fn = spec.success

    def impl(task: Any, i: Any, m: Any, b: Any, cfg: Any, work: Any) -> bool:
        return bool(fn(i, m, b, cfg, work))

    return impl
