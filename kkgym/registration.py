"""Registration of kkgym's environment ids with Gymnasium, derived from the tasks
(kkgym.envs.tasks: each declares its id, default keyword arguments and ``max_episode_steps``;
:mod:`kkgym.envs.tasks.registry` registers each id when its task is registered). This module
re-exports what that registration made."""

from __future__ import annotations

from kkgym.envs.tasks.registry import ENTRY_POINT, ENV_IDS, VECTOR_ENTRY_POINT, register_envs

__all__ = ["ENTRY_POINT", "ENV_IDS", "VECTOR_ENTRY_POINT", "register_envs"]
