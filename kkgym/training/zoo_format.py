"""Hyperparameter files in the RL Baselines3 Zoo's format (``kkgym/training/hyperparams/*.yml``,
keyed by env id): reading, checking, and turning an entry into an algorithm's arguments, so that
``python -m rl_zoo3.train`` and ``kkgym train`` read the same files.
"""

from __future__ import annotations

import ast
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from kkgym._files import read_yaml
from kkgym.control.models import Algo

HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"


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


#: The torch.nn classes ``policy_kwargs`` may name (``activation_fn=nn.Tanh``): the element-wise
#: activations. Anything else after ``nn.`` is refused, so that the text cannot reach a class's
#: attributes or a module with side effects.
POLICY_ACTIVATIONS = ("CELU", "ELU", "GELU", "Hardshrink", "Hardsigmoid", "Hardswish", "Hardtanh",
                      "LeakyReLU", "LogSigmoid", "Mish", "PReLU", "RReLU", "ReLU", "ReLU6", "SELU",
                      "SiLU", "Sigmoid", "Softplus", "Softshrink", "Softsign", "Tanh", "Tanhshrink")
POLICY_KWARGS_FORMS = ("dict(key=value, ...) with keyword arguments, {...} / [...] / (...) literals, "
                       "numbers, strings, True, False, None, and nn.NAME for a torch.nn activation ("
                       + ", ".join(POLICY_ACTIVATIONS) + ")")


def parse_policy_kwargs(text: str) -> dict[str, Any]:
    """The zoo writes ``policy_kwargs`` as Python source (``"dict(net_arch=[64, 64])"``); read it
    without running it: the syntax tree is walked and only the forms of
    :data:`POLICY_KWARGS_FORMS` are turned into values (no other call, name, attribute, subscript,
    comprehension or lambda). ValueError naming ``policy_kwargs``, the offending text and the
    accepted forms otherwise."""

    def refuse(why: str) -> ValueError:
        return ValueError(f"policy_kwargs {text!r}: {why}; accepted: {POLICY_KWARGS_FORMS}")

    def value(node: ast.expr) -> Any:
        if isinstance(node, ast.Constant) and (
                node.value is None or isinstance(node.value, (bool, int, float, str))):
            return node.value
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = value(node.operand)
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                return -v if isinstance(node.op, ast.USub) else v
        elif isinstance(node, ast.List):
            return [value(e) for e in node.elts]
        elif isinstance(node, ast.Tuple):
            return tuple(value(e) for e in node.elts)
        elif isinstance(node, ast.Dict):
            out = {}
            for k, v in zip(node.keys, node.values, strict=True):
                if k is None:
                    raise refuse("'**' in a dict literal is not accepted")
                key = value(k)
                if not isinstance(key, (str, int, float, bool, type(None))):
                    raise refuse(f"{ast.unparse(k)!r} cannot be a dict key")
                out[key] = value(v)
            return out
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "dict":
            if node.args or any(k.arg is None for k in node.keywords):
                raise refuse(f"{ast.unparse(node)!r}: dict() takes keyword arguments only")
            return {k.arg: value(k.value) for k in node.keywords}
        elif (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
              and node.value.id == "nn"):
            return activation(node.attr, node)
        raise refuse(f"{ast.unparse(node)!r} is not an accepted form")

    def activation(name: str, node: ast.expr) -> Any:
        if name not in POLICY_ACTIVATIONS:
            raise refuse(f"{ast.unparse(node)!r} is not an accepted torch.nn activation")
        import torch.nn as nn

        cls = getattr(nn, name, None)
        if not (isinstance(cls, type) and issubclass(cls, nn.Module)):
            raise refuse(f"{ast.unparse(node)!r} is not a torch.nn module in this torch")
        return cls

    try:
        tree = ast.parse(text, mode="eval")
    except SyntaxError as err:
        raise refuse(f"not a valid expression ({err.msg})") from None
    out = value(tree.body)
    if not isinstance(out, dict):
        raise refuse(f"must be a dict, got {out!r}")
    return out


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
            kwargs[key] = parse_policy_kwargs(value)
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


def entry_key(data: Any, env_id: str) -> str | None:
    """The key of ``env_id``'s entry in a hyperparameter file's mapping ``data``: the id itself,
    else its task's (:attr:`TaskSpec.hyperparams_key`, so a user's own id of a built-in task trains
    with that task's entry); None when the file has neither."""
    if not isinstance(data, dict):
        return None
    if env_id in data:
        return env_id
    from kkgym.envs.tasks import task_for_env

    try:
        key = task_for_env(env_id).hyperparams_key
    except ValueError:
        return None
    return key if key in data else None


def load_hyperparams(path: str | Path, env_id: str, algo: Algo) -> Hyperparams:
    """The entry for ``env_id`` in a zoo-format YAML file (:func:`entry_key`)."""
    p = Path(path)
    data = read_yaml(p, "hyperparameter file")
    key = entry_key(data, env_id)
    if key is None:
        keys = sorted(data) if isinstance(data, dict) else []
        raise ValueError(f"hyperparameter file {p} has no entry for {env_id!r} (entries: {keys})")
    return parse_hyperparams(data[key], algo, source=f"{p}[{key}]")


def default_hyperparams_file(algo: Algo) -> Path:
    return HYPERPARAMS_DIR / f"{algo.value}.yml"

