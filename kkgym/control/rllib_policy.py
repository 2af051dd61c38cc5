"""A policy trained with RLlib (:mod:`kkgym.training.rllib`) as a controller: its RLModule and
observation filter behind the project's ``predict()`` protocol, so the evaluation tables it beside
every other controller. Needs the ``scale`` extra (Ray). A checkpoint is pickled data: load only
checkpoints from a source you trust.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

#: The run folder's subfolder holding the latest algorithm checkpoint.
CHECKPOINT = "checkpoint"


class RLlibController:
    """An RLlib PPO policy (its RLModule and observation filter) with the ``predict`` protocol.

    ``predict`` takes raw observations (13,) or (N, 13), applies the MeanStdFilter statistics
    saved with the checkpoint (not updated), and returns the module's action distribution's mode
    (``deterministic=True``) or a sample, clipped to [-1, 1].
    """

    def __init__(self, module: Any, obs_filter: Any = None, name: str = "rllib") -> None:
        self.module = module
        self.obs_filter = obs_filter
        self.name = name
        self.dist_cls = module.get_inference_action_dist_cls()

    @classmethod
    def load(cls, path: str | Path) -> RLlibController:
        """From an algorithm checkpoint folder, or a run folder (its ``checkpoint/``)."""
        from ray.rllib.core import (
            COMPONENT_ENV_RUNNER,
            COMPONENT_ENV_TO_MODULE_CONNECTOR,
            COMPONENT_LEARNER,
            COMPONENT_LEARNER_GROUP,
            COMPONENT_RL_MODULE,
            DEFAULT_MODULE_ID,
        )
        from ray.rllib.core.rl_module.rl_module import RLModule

        p = Path(path)
        if (p / CHECKPOINT).is_dir() and not (p / COMPONENT_LEARNER_GROUP).is_dir():
            p = p / CHECKPOINT
        module_dir = p / COMPONENT_LEARNER_GROUP / COMPONENT_LEARNER / COMPONENT_RL_MODULE / \
            DEFAULT_MODULE_ID
        if not module_dir.is_dir():
            raise ValueError(f"{path} is not an RLlib algorithm checkpoint nor a run folder with "
                             f"one ({module_dir} does not exist)")
        try:
            module = RLModule.from_checkpoint(module_dir)
        except Exception as err:
            raise ValueError(f"cannot load the RLModule in {module_dir}: {err!r}") from None
        if hasattr(module, "eval"):  # a torch module: inference mode (no dropout, no norm updates)
            module.eval()
        obs_filter = _load_obs_filter(p / COMPONENT_ENV_RUNNER / COMPONENT_ENV_TO_MODULE_CONNECTOR)
        return cls(module, obs_filter, name=f"rllib:{path}")

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[NDArray[np.float32], Any]:
        import torch

        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        if self.obs_filter is not None:
            batch = self.obs_filter(batch, update=False).astype(np.float32)
        with torch.no_grad():
            out = self.module.forward_inference({"obs": torch.from_numpy(batch)})
            dist = self.dist_cls.from_logits(out["action_dist_inputs"])
            if deterministic:
                dist = dist.to_deterministic()
            action = dist.sample().numpy()
        action = np.clip(action, -1.0, 1.0).astype(np.float32)
        return (action[0] if single else action), state


def _load_obs_filter(connector_dir: Path) -> Any:
    """RLlib's numpy MeanStdFilter (applied with ``update=False``) holding the statistics of the
    MeanStdFilter connector in a checkpoint's env-to-module pipeline; None when it has none."""
    import tree
    from ray.rllib.connectors.connector_pipeline_v2 import ConnectorPipelineV2
    from ray.rllib.connectors.env_to_module import MeanStdFilter
    from ray.rllib.utils.filter import MeanStdFilter as NumpyMeanStdFilter
    from ray.rllib.utils.filter import RunningStat

    if not connector_dir.is_dir():
        return None
    pipeline = ConnectorPipelineV2.from_checkpoint(str(connector_dir))
    for connector in pipeline.connectors:
        if not isinstance(connector, MeanStdFilter):
            continue
        for agent_state in connector.get_state().values():  # one agent: None
            filt = NumpyMeanStdFilter(agent_state["shape"], demean=agent_state["de_mean_to_zero"],
                                      destd=agent_state["de_std_to_one"],
                                      clip=agent_state["clip_by_value"])
            filt.running_stats = tree.unflatten_as(
                filt.shape, [RunningStat.from_state(s) for s in agent_state["running_stats"]])
            return filt
    return None
