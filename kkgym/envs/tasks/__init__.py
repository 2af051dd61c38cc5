"""The tasks of the falling-torus environments, one module each (see ``docs/tasks.md``).

A task module declares a :class:`~kkgym.envs.tasks.base.TaskSpec` (reward terms and weights,
compiled per-row reward, success rule and its text, episode settings, registration, and what
training and evaluation need of it); :mod:`kkgym.envs.tasks.registry` keeps the registry:
:class:`Task` reads it as an enum would (``Task.LAND_FLAT``, ``Task("zigzag")``, iteration in
registration order), :func:`register_task` adds a task (and registers its env id with Gymnasium),
:func:`task_for_env` tells which task an env id runs. The regime tasks (zigzag, helical, chaotic)
are built by one factory, :func:`kkgym.envs.tasks.regime.regime_task`.

A built-in task is its module in this package plus its name in :data:`BUILT_IN`.
"""

from __future__ import annotations

from importlib import import_module

from kkgym.envs.tasks.base import EpisodeEnd, Motion, TaskSpec, Term
from kkgym.envs.tasks.registry import (
    Task,
    as_task,
    get_task,
    register_built_in,
    register_task,
    task_for_env,
    unregister_task,
)

#: The built-in tasks, in registration order: the modules of this package that declare them (each
#: its ``SPEC``). Adding a built-in task is its module and its name here.
BUILT_IN = ("land_flat", "zigzag", "helical", "chaotic")

register_built_in(tuple(import_module(f"{__name__}.{name}").SPEC for name in BUILT_IN))

__all__ = ["BUILT_IN", "EpisodeEnd", "Motion", "Task", "TaskSpec", "Term", "as_task", "get_task",
           "register_task", "task_for_env", "unregister_task"]
