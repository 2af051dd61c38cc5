"""Registration of kkgym's environment ids with Gymnasium."""

from __future__ import annotations

import gymnasium as gym

#: id -> (task, max_episode_steps). FallingTorus-v0 is the land-flat task.
ENV_IDS: dict[str, tuple[str, int]] = {
    "FallingTorus-v0": ("land_flat", 800),
}


def register_envs() -> None:
    """Register every id in :data:`ENV_IDS` (idempotent)."""
    for env_id, (task, steps) in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="kkgym.envs.falling_torus:FallingTorusEnv",
            vector_entry_point="kkgym.envs.vector:FallingTorusVectorEnv",
            max_episode_steps=steps,
            kwargs={"task": task},
        )
