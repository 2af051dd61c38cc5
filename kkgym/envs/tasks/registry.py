"""The registry of tasks, and their env ids' registration with Gymnasium.

:class:`Task` reads the registry as an enum would: ``Task.LAND_FLAT``, ``Task("zigzag")``,
iteration in registration order. :func:`register_task` adds a task and registers its env id
(:data:`ENV_IDS`); :func:`task_for_env` answers which task an env id runs, for kkgym's ids and for
a user's own. The built-in tasks are registered by :mod:`kkgym.envs.tasks` (its ``BUILT_IN`` line).
This module depends on :mod:`kkgym.envs.tasks.base` and Gymnasium only; :mod:`kkgym.registration`
re-exports what it registers.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from importlib import import_module
from typing import Any

import gymnasium as gym

from kkgym.envs.tasks.base import REGISTERED, TaskSpec

#: The task an env runs when neither its arguments nor its registration name one.
DEFAULT_TASK = "land_flat"

ENTRY_POINT = "kkgym.envs.falling_torus:FallingTorusEnv"
VECTOR_ENTRY_POINT = "kkgym.envs.vector:FallingTorusVectorEnv"

#: id -> (default keyword arguments, max_episode_steps), one per registered task.
ENV_IDS: dict[str, tuple[dict[str, Any], int]] = {}

_REGISTRY = REGISTERED
_BUILT_IN: list[TaskSpec] = []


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


def task_for_env(env_id: str, env_kwargs: Mapping[str, Any] | None = None) -> TaskSpec:
    """The task ``env_id``'s environments run (with ``env_kwargs`` over its registration's).

    That is the ``task`` of ``env_kwargs`` if it has one; else the registered task whose id
    ``env_id`` is; else the ``task`` keyword argument of ``env_id``'s Gymnasium registration (a
    user's own id, ``module:Id`` ones included, which Gymnasium imports); else the env's default
    task (land_flat, as ``FallingTorusEnv()`` runs). ValueError for an id Gymnasium does not know,
    or a task that is not registered; ImportError for a ``module:`` that cannot be imported."""
    task = (env_kwargs or {}).get("task")
    if task is None:
        module, _, name = env_id.rpartition(":")
        if module:  # as gym.make("module:Id") does: the module registers the id
            import_module(module)
        for spec in _REGISTRY.values():
            if spec.env_id == name:
                return spec
        try:
            registered = gym.spec(name)
        except gym.error.Error:
            raise ValueError(f"environment id {env_id!r} is not registered; kkgym registers: "
                             f"{', '.join(sorted(ENV_IDS))}") from None
        task = (registered.kwargs or {}).get("task")
        if task is None:
            task = DEFAULT_TASK
    return as_task(task)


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


def _register_id(spec: TaskSpec) -> None:
    """Register ``spec``'s env id with Gymnasium (idempotent)."""
    ENV_IDS[spec.env_id] = ({"task": spec.name, **spec.defaults}, spec.max_episode_steps)
    if spec.env_id in gym.registry:
        return
    gym.register(
        id=spec.env_id,
        entry_point=ENTRY_POINT,
        vector_entry_point=VECTOR_ENTRY_POINT,
        max_episode_steps=spec.max_episode_steps,
        kwargs=dict(ENV_IDS[spec.env_id][0]),
    )


def register_task(spec: TaskSpec) -> TaskSpec:
    """Add a task to the registry and register its env id with Gymnasium; returns ``spec``."""
    _add(spec)
    _register_id(spec)
    return spec


def register_built_in(specs: tuple[TaskSpec, ...]) -> None:
    """Register the built-in tasks (:func:`register_task`, and :func:`unregister_task` refuses
    them); called once by :mod:`kkgym.envs.tasks`."""
    for spec in specs:
        register_task(spec)
        if spec not in _BUILT_IN:
            _BUILT_IN.append(spec)


def unregister_task(name: str) -> None:
    """Remove a task added by :func:`register_task` and its env id (for tests of plug-in tasks)."""
    spec = get_task(name)
    if spec in _BUILT_IN:
        raise ValueError(f"task {name!r} is built in and cannot be removed")
    ENV_IDS.pop(spec.env_id, None)
    gym.registry.pop(spec.env_id, None)
    del _REGISTRY[name]


def register_envs() -> None:
    """Register every task's env id with Gymnasium again (idempotent)."""
    for spec in Task:
        _register_id(spec)
