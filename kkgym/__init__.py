"""kkgym: Gymnasium environments of a rigid torus falling through a fluid.

``import kkgym`` registers the environment ids (see :data:`kkgym.registration.ENV_IDS`).
"""

from kkgym.registration import ENV_IDS, register_envs

__version__ = "0.1.0"

register_envs()

__all__ = ["ENV_IDS", "__version__", "register_envs"]
