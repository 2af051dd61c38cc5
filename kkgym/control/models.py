"""Trained stable-baselines3 models as controllers: the algorithms, loading a model and its
VecNormalize observation statistics, and :class:`SB3Controller` (the ``predict`` protocol).

Loading a ``.zip`` model or a ``.pkl`` statistics file unpickles it: load only files from a source
you trust.
"""

from __future__ import annotations

import enum
import json
import pickle
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

PRETRAINED_DIR = Path(__file__).resolve().parents[1] / "pretrained"
VECNORMALIZE_FILE = "vecnormalize.pkl"


class Algo(enum.Enum):
    """The stable-baselines3 algorithms the baselines use."""

    PPO = "ppo"
    SAC = "sac"
    TD3 = "td3"
    A2C = "a2c"

    @property
    def off_policy(self) -> bool:
        """Whether the algorithm learns from a replay buffer (which a checkpoint then carries)."""
        return self in (Algo.SAC, Algo.TD3)

    def sb3_class(self) -> Any:
        """The stable-baselines3 class (imported lazily: SB3 and torch are the ``train`` extra)."""
        try:
            import stable_baselines3 as sb3
        except ImportError as err:  # pragma: no cover - exercised only without the extra
            raise ImportError(
                'training and loading models needs the train extra: pip install "kkgym[train]"'
            ) from err
        return getattr(sb3, self.name)


def parse_algo(value: Algo | str) -> Algo:
    try:
        return Algo(value.lower() if isinstance(value, str) else value)
    except ValueError:
        valid = ", ".join(a.value for a in Algo)
        raise ValueError(f"unknown algorithm {value!r}; valid: {valid}") from None


def vecnormalize_path_for(model_path: str | Path) -> Path | None:
    """VecNormalize statistics that belong to a saved model: ``<stem>.vecnormalize.pkl`` beside it,
    else ``vecnormalize.pkl`` in the same folder, else None."""
    p = Path(model_path)
    stem = p.name[:-4] if p.name.endswith(".zip") else p.name
    for cand in (p.with_name(f"{stem}.vecnormalize.pkl"), p.with_name(VECNORMALIZE_FILE)):
        if cand.is_file():
            return cand
    return None


def load_vecnormalize_stats(path: str | Path) -> Any:
    """The VecNormalize object pickled at ``path`` (its ``venv`` is not restored; use
    :meth:`normalize_obs` only). ValueError naming the file when it is unreadable."""
    p = Path(path)
    try:
        with p.open("rb") as f:
            vn = pickle.load(f)
    except (OSError, EOFError, pickle.UnpicklingError, AttributeError, ValueError,
            ImportError, IndexError, TypeError) as err:
        raise ValueError(f"VecNormalize statistics {p} are missing or corrupt: {err!r}") from None
    if not hasattr(vn, "normalize_obs"):
        raise ValueError(f"{p} does not hold VecNormalize statistics (got {type(vn).__name__})")
    vn.training = False
    vn.norm_reward = False
    return vn


def load_sb3_model(algo: Algo, path: str | Path, **kwargs: Any) -> Any:
    """``Algo.load(path)`` with a ValueError naming the file when it is missing or corrupt."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"model file {p} does not exist")
    if not zipfile.is_zipfile(p):
        raise ValueError(f"model file {p} is corrupt (not a zip archive)")
    try:
        return algo.sb3_class().load(p, device="cpu", **kwargs)
    except (zipfile.BadZipFile, KeyError, ValueError, EOFError, RuntimeError, OSError,
            pickle.UnpicklingError, json.JSONDecodeError) as err:
        raise ValueError(f"model file {p} is corrupt or unreadable: {err!r}") from None


class SB3Controller:
    """A trained SB3 model (plus its VecNormalize observation statistics) as a controller.

    ``predict`` takes raw observations, normalises them as in training, and returns the model's
    actions (deterministic by default) clipped to the action space.
    """

    def __init__(self, model: Any, obs_normalizer: Any = None, name: str = "sb3",
                 torch_threads: int | None = 1) -> None:
        self.model = model
        self.obs_normalizer = obs_normalizer
        self.name = name
        # Re-applied at every call: the native vector env's numba threads reset it (see
        # keep_torch_threads).
        self.torch_threads = torch_threads

    @classmethod
    def load(cls, algo: Algo | str, path: str | Path,
             vecnormalize: str | Path | bool | None = True) -> SB3Controller:
        """Load ``path``; ``vecnormalize``: a stats file, True to look beside the model
        (:func:`vecnormalize_path_for`), or False/None for none."""
        a = parse_algo(algo)
        model = load_sb3_model(a, path)
        vn_path = vecnormalize_path_for(path) if vecnormalize is True else (
            vecnormalize or None)
        norm = load_vecnormalize_stats(vn_path) if vn_path else None
        return cls(model, norm, name=f"{a.value}:{path}")

    def __deepcopy__(self, memo: dict[int, Any]) -> SB3Controller:
        # A copy shares the model and the statistics: predict reads them and changes neither (the
        # statistics are frozen at load), so copies act alike, as the twin runs of
        # kkgym.regimes.lyapunov_exponents need; torch cannot deep-copy a loaded policy anyway.
        return SB3Controller(self.model, self.obs_normalizer, self.name, self.torch_threads)

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[NDArray[np.float32], Any]:
        obs = np.asarray(observation, dtype=np.float32)
        if self.torch_threads is not None:
            import torch

            torch.set_num_threads(self.torch_threads)
        if self.obs_normalizer is not None:
            obs = self.obs_normalizer.normalize_obs(obs).astype(np.float32)
        action, state = self.model.predict(obs, state=state, episode_start=episode_start,
                                           deterministic=deterministic)
        return np.clip(action, -1.0, 1.0).astype(np.float32), state

