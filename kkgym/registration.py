"""Registration of kkgym's environment ids with Gymnasium, derived from the tasks
(kkgym.envs.tasks: each declares its id, default keyword arguments and ``max_episode_steps``)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from kkgym.envs.tasks import Task, TaskSpec

ENTRY_POINT = "kkgym.envs.falling_torus:FallingTorusEnv"
VECTOR_ENTRY_POINT = "kkgym.envs.vector:FallingTorusVectorEnv"

#: id -> (default keyword arguments, max_episode_steps), one per registered task.
ENV_IDS: dict[str, tuple[dict[str, Any], int]] = {}


def register_spec(spec: TaskSpec) -> None:
    """Register ``spec``'s env id (idempotent)."""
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


def unregister_spec(spec: TaskSpec) -> None:
    """Remove ``spec``'s env id from Gymnasium's registry and :data:`ENV_IDS`."""
    ENV_IDS.pop(spec.env_id, None)
    gym.registry.pop(spec.env_id, None)


def register_envs() -> None:
    """Register every task's id (idempotent)."""
    for spec in Task:
        register_spec(spec)


register_envs()
