"""RL Baselines3 Zoo (rl_zoo3) support: train on kkgym's native vector env, and the shipped policies
in the Zoo's folder layout.

**Training on the native vector env.** The Zoo builds every training and evaluation env with SB3's
``make_vec_env(make_env, n_envs, vec_env_cls=...)``, and takes the class from
``ExperimentManager.default_vec_env_cls`` when it is set (its ``--vec-env`` offers only ``dummy``
and ``subproc``). Importing this module sets it to :func:`native_vec_env`, so

    python -m rl_zoo3.train --algo ppo --env FallingTorus-v0 --gym-packages kkgym.zoo \\
        --conf-file kkgym/agents/hyperparams/ppo.yml

steps all ``n_envs`` envs in one compiled call (``kkgym.sb3.FallingTorusSB3VecEnv``) instead of
``n_envs`` separate Python envs in a ``DummyVecEnv``. :func:`native_vec_env` makes one env with the
Zoo's factory to learn the id and arguments, and falls back to the Zoo's ``DummyVecEnv`` for
anything the native env does not reproduce: an env that is not kkgym's, one that renders on screen
(``enjoy`` without ``--no-render``; ``rgb_array`` is SB3's ``make_vec_env`` default, so it does not
count), or one the Zoo wrapped (``env_wrapper``). ``rl_zoo3.record_video`` builds its own
``DummyVecEnv`` and is unaffected. With plain
``--gym-packages kkgym`` the Zoo uses its ``DummyVecEnv`` as usual.

**The shipped policies for ``enjoy``.** :func:`export_pretrained` writes each policy of
:mod:`kkgym.pretrained` as ``{folder}/{algo}/{env_id}_{n}/{env_id}.zip`` with
``{env_id}/config.yml``, ``{env_id}/args.yml`` and ``{env_id}/vecnormalize.pkl``, where
``rl_zoo3.enjoy -f {folder}`` looks (``kkgym zoo-export FOLDER`` on the command line).

Needs the ``train`` extra (``pip install "kkgym[train]"``).
"""

from __future__ import annotations

import contextlib
import json
import shutil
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

    from kkgym.agents.common import NATIVE_VECTOR_ENTRY, keep_torch_threads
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
    venv = FallingTorusSB3VecEnv(num_envs=len(env_fns), max_episode_steps=spec.max_episode_steps,
                                 **kwargs)
    import torch

    # numba's threading layer resets torch's thread count after a batch step (see
    # keep_torch_threads): keep the count the Zoo set (--num-threads), or torch's default.
    return VecMonitor(keep_torch_threads(venv, torch.get_num_threads()), filename=filename,
                      info_keywords=keywords)


def install() -> None:
    """Make the Zoo's ExperimentManager build vector envs with :func:`native_vec_env`."""
    from rl_zoo3.exp_manager import ExperimentManager

    # staticmethod: the Zoo reads it as self.default_vec_env_cls, which would bind a plain function
    ExperimentManager.default_vec_env_cls = staticmethod(native_vec_env)  # type: ignore[assignment]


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
