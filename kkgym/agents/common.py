"""What training and evaluation share: algorithms, environments by id, hyperparameter files, and
trained SB3 models wrapped as controllers.

Everything here is generic over the registered kkgym ids (``kkgym.ENV_IDS``): an id whose
registration uses kkgym's vector entry point runs on the native vector env; anything else falls back
to Gymnasium's / SB3's generic vectorisation.
"""

from __future__ import annotations

import ast
import enum
import json
import pickle
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

import kkgym

NATIVE_VECTOR_ENTRY = "kkgym.envs.vector:FallingTorusVectorEnv"
HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"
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


# ----- environments by id ------------------------------------------------------------------------
def check_env_id(env_id: str) -> gym.envs.registration.EnvSpec:
    """The registration of ``env_id``, or a ValueError listing the kkgym ids."""
    try:
        return gym.spec(env_id)
    except gym.error.Error:
        raise ValueError(
            f"environment id {env_id!r} is not registered; kkgym registers: "
            f"{', '.join(sorted(kkgym.ENV_IDS))}"
        ) from None


def env_construction(env_id: str, env_kwargs: Mapping[str, Any] | None = None) -> tuple[
    dict[str, Any], int | None, bool
]:
    """(keyword arguments, max_episode_steps, native) for building ``env_id``'s environments:
    the registration's kwargs updated by ``env_kwargs``, and whether the native vector env serves it.
    """
    spec = check_env_id(env_id)
    kwargs = dict(spec.kwargs or {})
    kwargs.update(env_kwargs or {})
    native = spec.vector_entry_point == NATIVE_VECTOR_ENTRY
    return kwargs, spec.max_episode_steps, native


def make_sb3_env(env_id: str, n_envs: int, seed: int | None = None,
                 env_kwargs: Mapping[str, Any] | None = None) -> Any:
    """An SB3 VecEnv of ``n_envs`` copies of ``env_id`` (the native one when the id allows), seeded
    so that env i's first episode uses ``seed + i``."""
    kwargs, steps, native = env_construction(env_id, env_kwargs)
    venv: Any
    if native:
        from kkgym.sb3 import FallingTorusSB3VecEnv

        venv = FallingTorusSB3VecEnv(num_envs=n_envs, max_episode_steps=steps, **kwargs)
    else:
        from stable_baselines3.common.env_util import make_vec_env

        venv = make_vec_env(env_id, n_envs=n_envs, env_kwargs=kwargs)
    if seed is not None:
        venv.seed(seed)
    return venv


def make_gym_vector_env(env_id: str, n_envs: int,
                        env_kwargs: Mapping[str, Any] | None = None) -> gym.vector.VectorEnv:
    """A Gymnasium vector env of ``env_id`` (NEXT_STEP autoreset), native when the id allows."""
    kwargs, steps, native = env_construction(env_id, env_kwargs)
    if native:
        from kkgym.envs.vector import FallingTorusVectorEnv

        return FallingTorusVectorEnv(num_envs=n_envs, max_episode_steps=steps, **kwargs)
    return gym.make_vec(env_id, num_envs=n_envs, vectorization_mode="sync",
                        **(dict(env_kwargs or {})))


def keep_torch_threads(venv: Any, threads: int = 1) -> Any:
    """Wrap an SB3 VecEnv so that torch's CPU thread count is re-applied after every step.

    The native vector env steps batches of >= 64 rows with numba's OpenMP threading layer, which
    shares libgomp with torch and resets its thread count: torch's next ops then run 2 threads
    against numba's spinning workers and get ~15x slower (measured: tanh on (1024, 64) 0.3 -> 5 ms).
    """
    import torch
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class TorchThreads(VecEnvWrapper):
        def reset(self) -> Any:
            obs = self.venv.reset()
            torch.set_num_threads(threads)
            return obs

        def step_wait(self) -> Any:
            out = self.venv.step_wait()
            torch.set_num_threads(threads)
            return out

    return TorchThreads(venv)


# ----- hyperparameter files (RL Baselines3 Zoo format) ------------------------------------------
#: Keys of a zoo hyperparameter entry that are not constructor arguments of the algorithm.
ZOO_META_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "normalize_kwargs",
                 "noise_type", "noise_std", "env_kwargs")
#: Zoo keys this project's train.py does not implement (zoo itself does): rejected, not ignored.
ZOO_UNSUPPORTED = ("env_wrapper", "frame_stack", "callback", "vec_env_wrapper", "n_eval_envs")


@dataclass
class Hyperparams:
    """One entry of a zoo-format hyperparameter file, parsed.

    ``algo_kwargs`` are passed to the algorithm's constructor (schedules and ``policy_kwargs``
    already turned into objects); ``raw`` is the entry as written, for ``args.json``.
    """

    n_envs: int
    n_timesteps: int
    policy: str
    normalize: dict[str, Any] | None
    algo_kwargs: dict[str, Any]
    action_noise: tuple[str, float] | None = None
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    raw: dict[str, Any] = field(default_factory=dict)


def _linear_schedule(initial: float) -> Any:
    def schedule(progress_remaining: float) -> float:
        return progress_remaining * initial

    return schedule


def _eval_policy_kwargs(text: str) -> dict[str, Any]:
    """zoo writes ``policy_kwargs`` as Python source (``"dict(net_arch=[64, 64])"``); evaluate it
    with only ``dict`` and ``torch.nn`` in scope."""
    import torch.nn as nn

    try:
        value = eval(compile(ast.parse(text, mode="eval"), "<policy_kwargs>", "eval"),
                     {"__builtins__": {}, "dict": dict, "nn": nn, "True": True, "False": False})
    except Exception as err:
        raise ValueError(f"policy_kwargs {text!r} is not a valid expression: {err}") from None
    if not isinstance(value, dict):
        raise ValueError(f"policy_kwargs must evaluate to a dict, got {value!r}")
    return value


def parse_hyperparams(entry: Mapping[str, Any], algo: Algo, source: str = "<hyperparams>"
                      ) -> Hyperparams:
    """Turn a zoo hyperparameter entry into :class:`Hyperparams` (ValueError on what zoo would
    reject or this project does not implement)."""
    raw = dict(entry)
    bad = sorted(set(raw) & set(ZOO_UNSUPPORTED))
    if bad:
        raise ValueError(f"{source}: hyperparameter key(s) {bad} are zoo features train.py does "
                         f"not implement")
    d = dict(raw)
    try:
        n_envs = int(d.pop("n_envs", 1))
        n_timesteps = int(float(d.pop("n_timesteps")))
    except KeyError:
        raise ValueError(f"{source}: missing n_timesteps") from None
    policy = str(d.pop("policy", "MlpPolicy"))
    norm: Any = d.pop("normalize", False)
    if isinstance(norm, str):
        try:
            norm = ast.literal_eval(norm)
        except (ValueError, SyntaxError):
            raise ValueError(f"{source}: normalize {norm!r} is not a bool or a dict literal") from None
    if isinstance(norm, dict):
        normalize: dict[str, Any] | None = dict(norm)
    elif norm:
        normalize = {}
    else:
        normalize = None
    if normalize is not None:
        normalize.update(d.pop("normalize_kwargs", {}) or {})
    env_kwargs = d.pop("env_kwargs", None) or {}
    if isinstance(env_kwargs, str):
        env_kwargs = ast.literal_eval(env_kwargs)
    if not isinstance(env_kwargs, dict):
        raise ValueError(f"{source}: env_kwargs must be a mapping, got {env_kwargs!r}")
    noise_type = d.pop("noise_type", None)
    noise_std = d.pop("noise_std", None)
    kwargs: dict[str, Any] = {}
    for key, value in d.items():
        if isinstance(value, str) and value.startswith("lin_"):
            kwargs[key] = _linear_schedule(float(value[4:]))
        elif key == "policy_kwargs" and isinstance(value, str):
            kwargs[key] = _eval_policy_kwargs(value)
        elif key == "train_freq" and isinstance(value, list):
            kwargs[key] = tuple(value)
        else:
            kwargs[key] = value
    noise = None if noise_type is None else (str(noise_type), float(noise_std or 0.1))
    if noise is not None and noise[0] not in ("normal", "ornstein-uhlenbeck"):
        raise ValueError(f"{source}: noise_type must be 'normal' or 'ornstein-uhlenbeck', "
                         f"got {noise_type!r}")
    return Hyperparams(n_envs=n_envs, n_timesteps=n_timesteps, policy=policy, normalize=normalize,
                       algo_kwargs=kwargs, action_noise=noise, env_kwargs=dict(env_kwargs),
                       raw=raw)


def make_action_noise(spec: tuple[str, float], n_actions: int = 3) -> Any:
    """The zoo's (``noise_type``, ``noise_std``) as an SB3 action-noise object."""
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

    kind, std = spec
    mean, sigma = np.zeros(n_actions), std * np.ones(n_actions)
    if kind == "normal":
        return NormalActionNoise(mean, sigma)
    if kind == "ornstein-uhlenbeck":
        return OrnsteinUhlenbeckActionNoise(mean, sigma)
    raise ValueError(f"noise_type must be 'normal' or 'ornstein-uhlenbeck', got {kind!r}")


def read_yaml(p: Path, what: str) -> Any:
    """The contents of the YAML file ``p``; ValueError naming it (as ``what``, e.g. "sweep file")
    when it cannot be read or is not valid YAML."""
    import yaml

    try:
        return yaml.safe_load(p.read_text())
    except OSError as err:
        raise ValueError(f"cannot read {what} {p}: {err}") from None
    except yaml.YAMLError as err:
        raise ValueError(f"{what} {p} is not valid YAML: {err}") from None


def load_hyperparams(path: str | Path, env_id: str, algo: Algo) -> Hyperparams:
    """The entry for ``env_id`` in a zoo-format YAML file."""
    p = Path(path)
    data = read_yaml(p, "hyperparameter file")
    if not isinstance(data, dict) or env_id not in data:
        keys = sorted(data) if isinstance(data, dict) else []
        raise ValueError(f"hyperparameter file {p} has no entry for {env_id!r} (entries: {keys})")
    return parse_hyperparams(data[env_id], algo, source=f"{p}[{env_id}]")


def default_hyperparams_file(algo: Algo) -> Path:
    return HYPERPARAMS_DIR / f"{algo.value}.yml"


# ----- trained models as controllers -------------------------------------------------------------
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


def read_json(path: str | Path, what: str) -> Any:
    """JSON from ``path``, or a ValueError naming the file."""
    p = Path(path)
    try:
        return json.loads(p.read_text())
    except FileNotFoundError:
        raise ValueError(f"{what} {p} does not exist") from None
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{what} {p} is corrupt or unreadable: {err}") from None
