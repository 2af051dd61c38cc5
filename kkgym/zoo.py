"""RL Baselines3 Zoo (rl_zoo3) support: train on kkgym's native vector env, and the shipped policies
in the Zoo's folder layout.

**Training on the native vector env.** The Zoo builds every training and evaluation env with SB3's
``make_vec_env(make_env, n_envs, vec_env_cls=...)``, and takes the class from
``ExperimentManager.default_vec_env_cls`` when it is set (its ``--vec-env`` offers only ``dummy``
and ``subproc``). Importing this module sets it to :func:`native_vec_env`, so

    HP=$(python -c "from kkgym.training import zoo_format; print(zoo_format.HYPERPARAMS_DIR)")
    python -m rl_zoo3.train --algo ppo --env FallingTorus-v0 --gym-packages kkgym.zoo \\
        --conf-file "$HP/ppo.yml"

steps all ``n_envs`` envs in one compiled call (``kkgym.sb3.FallingTorusSB3VecEnv``) instead of
``n_envs`` separate Python envs in a ``DummyVecEnv``. :func:`native_vec_env` makes one env with the
Zoo's factory to learn the id and arguments, and falls back to the Zoo's ``DummyVecEnv`` for
anything the native env does not reproduce: an env that is not kkgym's, one that renders on screen
(``enjoy`` without ``--no-render``; ``rgb_array`` is SB3's ``make_vec_env`` default, so it does not
count), or one the Zoo wrapped (``env_wrapper``). ``rl_zoo3.record_video`` builds its own
``DummyVecEnv`` and is unaffected. With plain
``--gym-packages kkgym`` the Zoo uses its ``DummyVecEnv`` as usual.

**Hyperparameter search (``-optimize``).** The Zoo's PPO sampler draws ``n_steps`` per env (32 to
4096) and minibatches (4 to 1024) as for one env: with the project's 64 envs one rollout may be
262 144 steps in 65 536 minibatches per epoch (up to 20 epochs), and PPO finishes a rollout
whatever ``-n`` says. For an id the native vector env serves, :func:`sample_ppo_params` draws
instead rollouts of 2^9 to 2^14 steps over all envs (8 to 256 per env at 64 envs) and minibatches
of 2^7 to 2^12 (the whole rollout when larger), and everything else as the Zoo does (same names
and ranges, so the Zoo's ``--trial-id`` converter reads the trials back); other ids keep the
Zoo's sampler.

**The shipped policies for ``enjoy``.** :func:`export_pretrained` writes each policy of
:mod:`kkgym.pretrained` as ``{folder}/{algo}/{env_id}_{n}/{env_id}.zip`` with
``{env_id}/config.yml``, ``{env_id}/args.yml`` and ``{env_id}/vecnormalize.pkl``, where
``rl_zoo3.enjoy -f {folder}`` looks (``kkgym zoo-export FOLDER`` on the command line).

Needs the ``train`` extra (``pip install "kkgym[train]"``).
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import shutil
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym

import kkgym  # noqa: F401  (registers the ids for the Zoo's gym.spec)

#: A file in each exported experiment folder, so that a later export may replace it (and nothing
#: else: a folder the Zoo or the user made is never overwritten).
EXPORT_MARK = "kkgym-pretrained.json"
#: Wrappers gym.make and make_vec_env add that the native vector env does itself (PatchedTimeLimit:
#: rl_zoo3.gym_patches replaces gymnasium's TimeLimit by it, truncating alike).
_PLAIN_WRAPPERS = ("Monitor", "TimeLimit", "PatchedTimeLimit", "OrderEnforcing", "PassiveEnvChecker")


def native_vec_env(env_fns: Sequence[Callable[[], gym.Env]], **vec_env_kwargs: Any) -> Any:
    """A ``vec_env_cls`` for SB3's ``make_vec_env``: kkgym's native vector env of
    ``len(env_fns)`` envs with the arguments of the env the factories make (monitored like
    ``make_vec_env``'s Monitor would, into the same file), else SB3's ``DummyVecEnv(env_fns)``."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    from kkgym.control.env_ids import NATIVE_VECTOR_ENTRY, keep_torch_threads
    from kkgym.sb3 import FallingTorusSB3VecEnv

    probe = env_fns[0]()
    try:
        spec = probe.unwrapped.spec
        chain, e = [], probe
        while isinstance(e, gym.Wrapper):
            chain.append(type(e).__name__)
            e = e.env
        native = (spec is not None and spec.vector_entry_point == NATIVE_VECTOR_ENTRY
                  # rgb_array is make_vec_env's default, asked for by nobody: only "human"
                  # (enjoy without --no-render) shows frames the native env does not draw
                  and getattr(probe.unwrapped, "render_mode", None) in (None, "rgb_array")
                  and all(name in _PLAIN_WRAPPERS for name in chain) and not vec_env_kwargs)
        filename: str | None = None
        keywords: tuple[str, ...] = ()
        if native and isinstance(probe, Monitor):
            keywords = tuple(probe.info_keywords)
            if probe.results_writer is not None:
                filename = probe.results_writer.file_handler.name
    finally:
        probe.close()
    if not native:
        return DummyVecEnv(list(env_fns), **vec_env_kwargs)
    assert spec is not None
    kwargs = {k: v for k, v in (spec.kwargs or {}).items() if k != "render_mode"}
    import torch

    # numba's threading layer resets torch's thread count after a batch call, building the env
    # included (see keep_torch_threads): keep the count the Zoo set (--num-threads), or torch's
    # default, read before the env exists. Read after, it was numba's (the cores'), which this
    # env's wrapper, and every later env's (the next -optimize trial), then re-applied.
    threads = torch.get_num_threads()
    venv = FallingTorusSB3VecEnv(num_envs=len(env_fns), max_episode_steps=spec.max_episode_steps,
                                 **kwargs)
    torch.set_num_threads(threads)
    return VecMonitor(keep_torch_threads(venv, threads), filename=filename, info_keywords=keywords)


#: Rollout sizes (n_steps x n_envs) and minibatch sizes :func:`sample_ppo_params` draws, as powers of 2.
PPO_ROLLOUT_POW = (9, 14)
PPO_BATCH_POW = (7, 12)
#: The fewest steps per env in a rollout (GAE needs a few).
PPO_MIN_STEPS_POW = 3
#: The env id of the trial the current thread runs (set around the Zoo's objective, which
#: optuna runs in one thread per job).
_trial_env = threading.local()


def is_native(env_id: str | None) -> bool:
    """Whether kkgym's native vector env serves ``env_id`` (its registration's vector entry point)."""
    from kkgym.control.env_ids import NATIVE_VECTOR_ENTRY

    if env_id is None or env_id not in gym.registry:
        return False
    return gym.spec(env_id).vector_entry_point == NATIVE_VECTOR_ENTRY


def ppo_steps_pow_range(n_envs: int) -> tuple[int, int]:
    """The range of ``n_steps_pow`` (steps per env, a power of 2) that makes rollouts of
    2^PPO_ROLLOUT_POW steps over ``n_envs`` envs, and at least 2^PPO_MIN_STEPS_POW per env."""
    if n_envs < 1:
        raise ValueError(f"n_envs must be at least 1, got {n_envs}")
    envs_pow = math.floor(math.log2(n_envs))
    lo = max(PPO_MIN_STEPS_POW, PPO_ROLLOUT_POW[0] - envs_pow)
    return lo, max(lo, PPO_ROLLOUT_POW[1] - envs_pow)


def sample_ppo_params(trial: Any, n_actions: int, n_envs: int, additional_args: dict[str, Any]
                      ) -> dict[str, Any]:
    """The Zoo's PPO sampler (``rl_zoo3.hyperparams_opt.sample_ppo_params``), with rollout and
    minibatch sizes for a batch of ``n_envs`` envs when the trial's id is kkgym's (see the module
    docstring); any other id gets the Zoo's own."""
    from rl_zoo3 import hyperparams_opt

    if not is_native(getattr(_trial_env, "env_id", None)):
        return hyperparams_opt.sample_ppo_params(trial, n_actions, n_envs, additional_args)
    steps_lo, steps_hi = ppo_steps_pow_range(n_envs)
    batch_size_pow = trial.suggest_int("batch_size_pow", *PPO_BATCH_POW)
    n_steps_pow = trial.suggest_int("n_steps_pow", steps_lo, steps_hi)
    # the rest exactly as the Zoo's sampler (names, ranges, choices)
    one_minus_gamma = trial.suggest_float("one_minus_gamma", 0.0001, 0.03, log=True)
    one_minus_gae_lambda = trial.suggest_float("one_minus_gae_lambda", 0.0001, 0.1, log=True)
    learning_rate = trial.suggest_float("learning_rate", 1e-5, 0.002, log=True)
    ent_coef = trial.suggest_float("ent_coef", 0.00000001, 0.1, log=True)
    clip_range = trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3, 0.4])
    n_epochs = trial.suggest_categorical("n_epochs", [1, 5, 10, 20])
    max_grad_norm = trial.suggest_float("max_grad_norm", 0.3, 2)
    net_arch = trial.suggest_categorical("net_arch", ["tiny", "small", "medium"])
    activation_fn = trial.suggest_categorical("activation_fn", ["tanh", "relu"])
    params = hyperparams_opt.convert_onpolicy_params({
        "n_steps_pow": n_steps_pow, "batch_size_pow": batch_size_pow,
        "one_minus_gamma": one_minus_gamma, "one_minus_gae_lambda": one_minus_gae_lambda,
        "learning_rate": learning_rate, "ent_coef": ent_coef, "clip_range": clip_range,
        "n_epochs": n_epochs, "max_grad_norm": max_grad_norm, "net_arch": net_arch,
        "activation_fn": activation_fn,
    })
    # a minibatch larger than the rollout is the whole rollout (what SB3 does, with a warning)
    params["batch_size"] = min(params["batch_size"], params["n_steps"] * n_envs)
    trial.set_user_attr("gamma", 1 - one_minus_gamma)
    trial.set_user_attr("n_steps", params["n_steps"])
    trial.set_user_attr("batch_size", params["batch_size"])
    return params


def install() -> None:
    """Make the Zoo's ExperimentManager build vector envs with :func:`native_vec_env`, and draw
    PPO trials of kkgym ids with :func:`sample_ppo_params`."""
    from rl_zoo3.exp_manager import ExperimentManager
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_SAMPLER

    # staticmethod: the Zoo reads it as self.default_vec_env_cls, which would bind a plain function
    ExperimentManager.default_vec_env_cls = staticmethod(native_vec_env)  # type: ignore[assignment]
    # the Zoo looks its sampler up in this dict (by algo) inside ExperimentManager.objective,
    # which passes no env id: the objective records it for the thread it runs in
    HYPERPARAMS_SAMPLER["ppo"] = sample_ppo_params
    zoo_objective = ExperimentManager.objective
    if getattr(zoo_objective, "_kkgym_wrapped", False):
        return

    @functools.wraps(zoo_objective)
    def objective(self: Any, trial: Any) -> float:
        _trial_env.env_id = self.env_name.gym_id
        try:
            return zoo_objective(self, trial)
        finally:
            _trial_env.env_id = None

    objective._kkgym_wrapped = True  # type: ignore[attr-defined]
    ExperimentManager.objective = objective  # type: ignore[method-assign]


def _next_run_dir(algo_dir: Path, env_id: str) -> Path:
    """The experiment folder to export into: a previous export's, else the next free id."""
    ids = []
    for d in algo_dir.glob(f"{env_id}_*"):
        tail = d.name[len(env_id) + 1:]
        if d.is_dir() and tail.isdigit():
            if (d / EXPORT_MARK).is_file():
                return d
            ids.append(int(tail))
    return algo_dir / f"{env_id}_{max(ids, default=0) + 1}"


def export_pretrained(folder: str | Path, env_ids: Sequence[str] | None = None) -> list[Path]:
    """Write the shipped policies (of ``env_ids``, default all) in the Zoo's layout under
    ``folder``; returns the experiment folders. A previous export is replaced; other experiment
    folders are left alone (the export takes the next free id)."""
    import yaml

    import kkgym.pretrained

    root = Path(folder)
    out = []
    policies = kkgym.pretrained.list()
    unknown = sorted(set(env_ids or ()) - {p.env_id for p in policies})
    if unknown:
        raise ValueError(f"no shipped policy for {unknown}; shipped: "
                         f"{sorted({p.env_id for p in policies})}")
    for p in policies:
        if env_ids and p.env_id not in env_ids:
            continue
        run = _next_run_dir(root / p.algo, p.env_id)
        stats = run / p.env_id
        stats.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(p.model, run / f"{p.env_id}.zip")
        hyper = dict(p.entry.get("hyperparams") or {})
        if p.vecnormalize is not None:
            shutil.copyfile(p.vecnormalize, stats / "vecnormalize.pkl")
        else:
            hyper["normalize"] = False
            (stats / "vecnormalize.pkl").unlink(missing_ok=True)
        (stats / "config.yml").write_text(yaml.safe_dump(hyper, sort_keys=True))
        env_kwargs = p.entry.get("env_kwargs") or None
        (stats / "args.yml").write_text(yaml.safe_dump(
            {"algo": p.algo, "env": p.env_id, "env_kwargs": env_kwargs,
             "seed": p.entry.get("seed"), "gym_packages": ["kkgym"]}, sort_keys=True))
        (run / EXPORT_MARK).write_text(json.dumps(
            {"exported_from": "kkgym.pretrained", "name": p.name,
             "training_steps": p.training_steps}, indent=2) + "\n")
        out.append(run)
    return out


# Importing this module (--gym-packages kkgym.zoo) switches the Zoo to the native env; without
# rl_zoo3 installed, export_pretrained still works.
with contextlib.suppress(ImportError):
    install()
