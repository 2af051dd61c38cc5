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


def _stem(p: Path) -> str:
    return p.name[:-4] if p.name.endswith(".zip") else p.name


def _zoo_stats_folder(model_path: Path) -> Path | None:
    """The RL Zoo's folder of a model's statistics and config: ``{env_id}/`` beside
    ``{env_id}.zip`` (rl_zoo3.train and ``kkgym zoo-export`` write that layout), else, for another
    model of the experiment (``best_model.zip``, ``rl_model_*_steps.zip``), the experiment's one
    subfolder holding a ``config.yml``."""
    named = model_path.parent / _stem(model_path)
    if (named / "config.yml").is_file() or (named / VECNORMALIZE_FILE).is_file():
        return named
    found = [c.parent for c in model_path.parent.glob("*/config.yml")]
    return found[0] if len(found) == 1 else None


def vecnormalize_candidates(model_path: str | Path) -> list[Path]:
    """Where :func:`vecnormalize_path_for` looks, in order: ``<stem>.vecnormalize.pkl`` beside the
    model, ``vecnormalize.pkl`` beside it (train.py's run folders), and the RL Zoo's
    ``{env_id}/vecnormalize.pkl`` (:func:`_zoo_stats_folder`)."""
    p = Path(model_path)
    out = [p.with_name(f"{_stem(p)}.vecnormalize.pkl"), p.with_name(VECNORMALIZE_FILE)]
    zoo = _zoo_stats_folder(p)
    out.append((zoo if zoo is not None else p.parent / _stem(p)) / VECNORMALIZE_FILE)
    return out


def vecnormalize_path_for(model_path: str | Path) -> Path | None:
    """VecNormalize statistics that belong to a saved model: the first of
    :func:`vecnormalize_candidates` that exists, else None."""
    return next((c for c in vecnormalize_candidates(model_path) if c.is_file()), None)


def read_zoo_config(path: Path) -> Any:
    """An RL Zoo ``config.yml``, read by yaml's SafeLoader plus the one Python tag rl_zoo3 writes
    there (``!!python/object/apply:collections.OrderedDict``, read as a dict of its pairs): no
    code runs, no other object is built."""
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    def ordered(loader: Any, node: Any) -> dict[Any, Any]:
        args = loader.construct_sequence(node, deep=True)
        return dict(args[0]) if args else {}

    Loader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", ordered)
    return yaml.load(path.read_text(), Loader=Loader)  # a SafeLoader: builds no Python objects


def _normalizes_obs(value: Any) -> bool:
    """Whether a zoo ``normalize`` value (bool, dict, or its Python-literal string) normalises
    observations (VecNormalize's ``norm_obs`` defaults to True)."""
    if isinstance(value, str):
        import ast

        try:
            value = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            return value.strip().lower() not in ("", "false", "0", "none")
    if isinstance(value, dict):
        return bool(value.get("norm_obs", True))
    return bool(value)


def normalization_record(model_path: str | Path, model: Any = None) -> str | None:
    """Why the model at ``model_path`` is known to expect normalised observations, or None when
    nothing says so: the RL Zoo's ``config.yml`` of the experiment (``normalize``), train.py's
    ``args.json`` of the run folder (its hyperparameters' ``normalize``), or the loaded on-policy
    ``model`` itself (SB3 keeps ``_last_original_obs`` only when a VecNormalize wrapped the
    training env; off-policy algorithms keep it always, so their models say nothing)."""
    import json

    p = Path(model_path)
    zoo = _zoo_stats_folder(p)
    if zoo is not None and (zoo / "config.yml").is_file():
        try:
            config = read_zoo_config(zoo / "config.yml")
        except Exception:  # an unreadable config says nothing
            config = None
        if isinstance(config, dict) and _normalizes_obs(config.get("normalize", False)):
            return f"{zoo / 'config.yml'} says normalize: {config['normalize']!r}"
    for folder in (p.parent, p.parent.parent):
        args = folder / "args.json"
        if args.is_file():
            try:
                hyper = json.loads(args.read_text()).get("hyperparams") or {}
            except (OSError, ValueError, AttributeError):
                hyper = {}
            if isinstance(hyper, dict) and _normalizes_obs(hyper.get("normalize", False)):
                return f"{args} says normalize: {hyper['normalize']!r}"
            break
    algo = type(model).__name__.lower() if model is not None else None
    if algo in (Algo.PPO.value, Algo.A2C.value) and getattr(model, "_last_original_obs", None) \
            is not None:
        return "its saved data holds the unnormalised observations SB3 keeps under a VecNormalize"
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


def detect_algo(path: str | Path) -> Algo | None:
    """The algorithm of a saved SB3 model, from its archive's ``data`` JSON without unpickling
    anything: the policy class's module (``stable_baselines3.sac.policies`` for SAC, TD3 alike;
    PPO and A2C share ``common.policies``, and PPO alone saves ``clip_range``). None when the file
    does not say (not an SB3 archive, or a policy of another package)."""
    try:
        with zipfile.ZipFile(path) as z:
            data = json.loads(z.read("data"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None
    policy = data.get("policy_class") if isinstance(data, dict) else None
    module = policy.get("__module__", "") if isinstance(policy, dict) else ""
    for a in (Algo.SAC, Algo.TD3):
        if module.startswith(f"stable_baselines3.{a.value}."):
            return a
    if module.startswith("stable_baselines3.common."):
        return Algo.PPO if "clip_range" in data else Algo.A2C
    return None


def load_sb3_model(algo: Algo, path: str | Path, **kwargs: Any) -> Any:
    """``Algo.load(path)`` with a ValueError naming the file when it is missing or corrupt, or holds
    another algorithm's model (saying which, as ``ALGO:PATH``)."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"model file {p} does not exist")
    if not zipfile.is_zipfile(p):
        raise ValueError(f"model file {p} is corrupt (not a zip archive)")
    found = detect_algo(p)
    if found is not None and found is not algo:
        raise ValueError(f"model file {p} holds a {found.name} model, not {algo.name}: give it as "
                         f"{found.value}:{p} (or --algo {found.value})")
    try:
        return algo.sb3_class().load(p, device="cpu", **kwargs)
    except (zipfile.BadZipFile, KeyError, ValueError, EOFError, RuntimeError, OSError,
            pickle.UnpicklingError, json.JSONDecodeError) as err:
        raise ValueError(f"model file {p} is corrupt or unreadable: {err!r}") from None
    except TypeError as err:  # another algorithm's model that the archive did not name
        raise ValueError(f"model file {p} is not a {algo.name} model ({err}); give its algorithm "
                         f"as ALGO:{p}, ALGO one of {', '.join(x.value for x in Algo)}") from None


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
    def load(cls, algo: Algo | str | None, path: str | Path,
             vecnormalize: str | Path | bool | None = True) -> SB3Controller:
        """Load ``path`` (``algo`` None: the one its archive names, :func:`detect_algo`);
        ``vecnormalize``: a stats file, True to look for the model's (:func:`vecnormalize_path_for`),
        or False/None for none. With True, a model known to have been trained on normalised
        observations (:func:`normalization_record`) whose statistics are not found is a
        ValueError: without them it acts on observations of another scale, and fails quietly."""
        if algo is None:
            found = detect_algo(path)
            if found is None:
                raise ValueError(f"cannot tell the algorithm of {path} from the file: give it as "
                                 f"ALGO:{path}, ALGO one of {', '.join(x.value for x in Algo)}")
            algo = found
        a = parse_algo(algo)
        model = load_sb3_model(a, path)
        vn_path = vecnormalize_path_for(path) if vecnormalize is True else (
            vecnormalize or None)
        if vecnormalize is True and vn_path is None:
            why = normalization_record(path, model)
            if why is not None:
                looked = ", ".join(str(c) for c in vecnormalize_candidates(path))
                raise ValueError(
                    f"model {path} was trained on normalised observations ({why}), but its "
                    f"VecNormalize statistics are not where they belong (looked for {looked}); "
                    f"without them it would act on observations of another scale")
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

