"""Gymnasium environments of the falling torus (the layer on top of :mod:`kkgym.physics`)."""

from kkgym.envs.config import EnvConfig
from kkgym.envs.falling_torus import FallingTorusEnv
from kkgym.envs.rewards import RewardWeights
from kkgym.envs.tasks import Task
from kkgym.envs.vector import FallingTorusVectorEnv

__all__ = ["EnvConfig", "FallingTorusEnv", "FallingTorusVectorEnv", "RewardWeights", "Task"]
