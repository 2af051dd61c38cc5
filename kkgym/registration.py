"""Registration of kkgym's environment ids with Gymnasium.

FallingTorus-v0 is the land-flat task. The regime tasks release the torus from 10 m and run 60 s, so
a path shows many oscillations (a fall of the default torus settles near 0.16 m/s; 60 s is about
10 m), with a 20 Hz control step (the regimes' time scales are seconds), a nearly flat and nearly
still release, and no disturbance by default: with no restoring torque in the model, a wake-like
random torque alone makes an uncontrolled torus wander into zigzag-like or helical paths (2 % of the
torque bound did in 11 of 40 seeded 60 s falls, 5 % in 12 of 40, besides tumbling), and the tasks
are about what the agent does. Zero torque then gives vertical or undetermined paths (31 and 9 of 40).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

_REGIME_DEFAULTS: dict[str, Any] = {
    "release_height": 10.0,
    "max_episode_time": 60.0,
    "control_dt": 0.05,
    "substeps": 6,
    "max_tilt_deg": 5.0,
    "max_omega": 0.02,
    "max_spin": 0.1,
    "disturbance": 0.0,
}

#: id -> (default keyword arguments, max_episode_steps).
ENV_IDS: dict[str, tuple[dict[str, Any], int]] = {
    "FallingTorus-v0": ({"task": "land_flat"}, 800),
    "FallingTorusZigzag-v0": ({"task": "zigzag", **_REGIME_DEFAULTS}, 1200),
    "FallingTorusHelical-v0": ({"task": "helical", **_REGIME_DEFAULTS}, 1200),
    "FallingTorusChaotic-v0": ({"task": "chaotic", **_REGIME_DEFAULTS}, 1200),
}


def register_envs() -> None:
    """Register every id in :data:`ENV_IDS` (idempotent)."""
    for env_id, (kwargs, steps) in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="kkgym.envs.falling_torus:FallingTorusEnv",
            vector_entry_point="kkgym.envs.vector:FallingTorusVectorEnv",
            max_episode_steps=steps,
            kwargs=dict(kwargs),
        )
