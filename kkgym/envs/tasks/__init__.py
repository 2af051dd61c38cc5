"""The tasks of the falling-torus environments, one module each (see ``docs/tasks.md``).

A task module declares a :class:`~kkgym.envs.tasks.base.TaskSpec` (reward terms and weights,
compiled per-row reward, success rule, episode settings, registration); this package keeps the
registry. :class:`Task` reads it as an enum would: ``Task.LAND_FLAT``, ``Task("zigzag")``, iteration
in registration order. :func:`register_task` adds a task (and registers its env id with Gymnasium).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from kkgym.envs.tasks.base import EpisodeEnd, Motion, TaskSpec, Term

_REGISTRY: dict[str, TaskSpec] = {}


class _Registry(type):
    """The metaclass that makes :class:`Task` an enum of the registered tasks."""

    def __iter__(cls) -> Iterator[TaskSpec]:
        return iter(list(_REGISTRY.values()))

    def __len__(cls) -> int:
        return len(_REGISTRY)

    def __contains__(cls, value: object) -> bool:
        return isinstance(value, TaskSpec) and _REGISTRY.get(value.name) is value

    def __getattr__(cls, name: str) -> TaskSpec:
        spec = _REGISTRY.get(name.lower()) if name.isupper() else None
        if spec is None:
            raise AttributeError(f"Task has no member {name!r}; registered: {sorted(_REGISTRY)}")
        return spec

    def __call__(cls, value: Any) -> TaskSpec:  # type: ignore[override]
        return as_task(value)


class Task(metaclass=_Registry):
    """The registered tasks (each a :class:`TaskSpec`), read as an enum: ``Task.ZIGZAG``,
    ``Task("zigzag")`` (ValueError for an unknown name), ``list(Task)``, ``spec in Task``."""

    LAND_FLAT: TaskSpec
    ZIGZAG: TaskSpec
    HELICAL: TaskSpec
    CHAOTIC: TaskSpec


def as_task(value: TaskSpec | str) -> TaskSpec:
    """The registered task ``value`` is or names (``Task(value)``); ValueError listing the
    registered ones if there is none."""
    if isinstance(value, TaskSpec) and _REGISTRY.get(value.name) is value:
        return value
    spec = _REGISTRY.get(value) if isinstance(value, str) else None
    if spec is None:
        valid = ", ".join(repr(n) for n in _REGISTRY)
        raise ValueError(f"task must be one of {valid}, got {value!r}")
    return spec


def get_task(name: str) -> TaskSpec:
    """The registered task called ``name`` (ValueError listing the registered ones if none)."""
    return as_task(name)


def _add(spec: TaskSpec) -> TaskSpec:
    if not isinstance(spec, TaskSpec):
        raise ValueError(f"a task must be a TaskSpec, got {spec!r}")
    old = _REGISTRY.get(spec.name)
    if old is not None and old is not spec:
        raise ValueError(f"a task named {spec.name!r} is registered already")
    if any(s.env_id == spec.env_id and s is not spec for s in _REGISTRY.values()):
        raise ValueError(f"env id {spec.env_id!r} is registered already")
    _REGISTRY[spec.name] = spec
    return spec


def register_task(spec: TaskSpec) -> TaskSpec:
    """Add a task to the registry and register its env id with Gymnasium; returns ``spec``."""
    _add(spec)
    from kkgym.registration import register_spec

    register_spec(spec)
    return spec


def unregister_task(name: str) -> None:
    """Remove a task added by :func:`register_task` and its env id (for tests of plug-in tasks)."""
    spec = get_task(name)
    if spec in _BUILT_IN:
        raise ValueError(f"task {name!r} is built in and cannot be removed")
    from kkgym.registration import unregister_spec

    unregister_spec(spec)
    del _REGISTRY[name]


from kkgym.envs.tasks import chaotic, helical, land_flat, zigzag  # noqa: E402  (register in order)

_BUILT_IN = tuple(_add(m.SPEC) for m in (land_flat, zigzag, helical, chaotic))

__all__ = ["EpisodeEnd", "Motion", "Task", "TaskSpec", "Term", "as_task", "get_task",
           "register_task", "unregister_task"]
