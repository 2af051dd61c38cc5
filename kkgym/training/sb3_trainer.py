"""Train a stable-baselines3 agent on a kkgym task, and compare it with the heuristics.

``kkgym train`` (and the checkout's ``python train.py``, the same command):

    kkgym train                                      # PPO on FallingTorus-v0, ~5 min on 2 cores
    kkgym train --algo sac --total-timesteps 200000
    kkgym train --resume runs/FallingTorus-v0__ppo__0__20250101-120000
    kkgym train --backend rllib --env FallingTorus-v0   # PPO on RLlib (kkgym.training.rllib)

From Python, :func:`run` takes the options as a dataclass (``run(Args(algo="sac", seed=3))``);
:func:`main` parses a command line into :class:`Args` first. Hyperparameters come from RL
Baselines3 Zoo-format YAML files (the package's ``kkgym/training/hyperparams/{algo}.yml``, keyed by
env id), so ``python -m rl_zoo3.train`` can use the same files. The run folder, its files,
checkpoints, resuming and the final table are :mod:`kkgym.training.runs`'s, which the RLlib trainer
shares.

A run folder ``runs/{env}__{algo}__{seed}__{timestamp}/`` holds ``args.json``, ``status.json``,
``model.zip`` (+ ``vecnormalize.pkl``), ``checkpoints/``, ``monitor/*.monitor.csv``,
``progress.csv``, ``tb/`` (TensorBoard), ``evaluations.npz`` (periodic evaluations), the best of
them as ``best_model.zip`` and the final ``evaluation.{md,json,csv}``. Exit status: 0 when done,
130/143 after a clean stop on SIGINT/SIGTERM (a checkpoint was written: continue with
``--resume``), 2 on a usage or checkpoint error.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import pickle
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from kkgym.training import options, runs
from kkgym.training.options import RunOptions
from kkgym.training.runs import (
    Checkpoint,
    EventHook,
    StopFlag,
    TrainError,
    atomic_write,
    atomic_write_json,
    find_checkpoint,
    save_checkpoint,
)

ALGOS = ["ppo", "sac", "td3", "a2c"]
#: ``--backend``: stable-baselines3 (this module) or RLlib (:mod:`kkgym.training.rllib`).
BACKENDS = ["sb3", "rllib"]
#: Packages whose versions args.json records.
VERSIONED = ("kkgym", "gymnasium", "stable_baselines3", "torch", "numpy")


# ----- options -----------------------------------------------------------------------------------
@dataclass
class Args(RunOptions):
    """stable-baselines3 options"""

    algo: str = "ppo"
    """the algorithm: ppo, sac, td3 or a2c"""
    n_envs: int | None = None
    """parallel environments (default: n_envs of the hyperparameter file)"""
    keep_checkpoints: int = 3
    """how many of the latest checkpoints to keep"""
    save_replay_buffer: bool = True
    """off-policy algorithms: put the replay buffer in checkpoints, so a resumed run keeps it"""
    init_from: str | None = None
    """start a new run from this model.zip's policy weights and observation statistics"""
    progress_bar: bool = True
    """show a progress bar (tqdm + rich)"""
    tensorboard: bool = True
    """write TensorBoard logs to RUN_DIR/tb"""
    verbose: int = 0
    """1: print SB3's training statistics"""

    RESUME_OVERRIDES: ClassVar[tuple[str, ...]] = ("progress_bar", "tensorboard", "threads",
                                                   "verbose", "resume")


#: The other modes of the command.
OTHER_MODES = """other modes:
  --backend rllib ...   PPO on RLlib instead of stable-baselines3 (kkgym.training.rllib; the scale
                        extra; its options: --backend rllib --help)
  kkgym sweep FILE|NAME ...
                        a Ray Tune sweep of these runs (kkgym.training.sweep; the scale extra;
                        --sweep FILE here does the same)"""


def build_parser(prog: str = "kkgym train") -> argparse.ArgumentParser:
    """An argparse parser generated from :class:`Args` (defaults are None: see :func:`parse_args`),
    with ``--backend`` (sb3 here; rllib is :mod:`kkgym.training.rllib`'s parser)."""
    from kkgym.training.zoo_format import HYPERPARAMS_DIR

    parser = options.build_parser_for(
        Args, prog=prog, description=__doc__.split("\n\n")[0], choices={"algo": ALGOS},
        epilog=OTHER_MODES, helps={"hyperparams": f"zoo-format YAML file of hyperparameters "
                                                  f"(default: {HYPERPARAMS_DIR}/{{algo}}.yml)"})
    parser.add_argument("--backend", choices=BACKENDS, default="sb3",
                        help="the library that trains: stable-baselines3 (these options) or RLlib "
                             "(default: sb3)")
    return parser


def parse_args(argv: Sequence[str] | None = None) -> tuple[Args, set[str]]:
    """The arguments, and the names of those given explicitly on the command line."""
    return options.parse_args_for(Args, build_parser(), argv)


@dataclass
class RunResult:
    """What :func:`run` returns."""

    run_dir: Path
    model_path: Path | None  # RUN_DIR/model.zip; None after an interrupt
    num_timesteps: int  # environment steps trained on
    total_timesteps: int
    wall_time_s: float  # over every session of the run
    interrupted: bool
    checkpoint: Path | None  # the latest checkpoint's JSON
    evaluation: dict[str, Any] | None = None  # evaluation.json's content
    signal: str | None = None  # "SIGINT" or "SIGTERM" when interrupted



# ----- callbacks ---------------------------------------------------------------------------------
def _make_control_callback(stop: StopFlag, run_dir: Path, on_checkpoint: Callable[[], Any],
                           checkpoint_freq: int, on_start: Callable[[], None]) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class TrainingControl(BaseCallback):
        """Checkpoints at rollout boundaries (the weights have just been updated with every step
        counted), and stops training when the stop flag is set."""

        def _on_training_start(self) -> None:
            self.boundary = self.last_checkpoint = self.model.num_timesteps
            on_start()

        def _on_rollout_start(self) -> None:
            self.boundary = self.model.num_timesteps
            if checkpoint_freq > 0 and self.boundary - self.last_checkpoint >= checkpoint_freq:
                on_checkpoint()
                self.last_checkpoint = self.boundary

        def _on_step(self) -> bool:
            return not stop

    return TrainingControl()


def _make_eval_callback(eval_env: Any, log_dir: Path, eval_freq_calls: int, episodes: int,
                        seed: int, on_eval: Callable[[float, float], None] | None = None) -> Any:
    from stable_baselines3.common.callbacks import EvalCallback

    class SeededEvalCallback(EvalCallback):
        """EvalCallback on the same episodes every time (the eval env is reseeded before each);
        after each evaluation, ``on_eval(success_rate, mean_reward)`` (success rate NaN when the
        env reports no ``is_success``)."""

        def _on_step(self) -> bool:
            evaluating = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
            if evaluating:
                self.eval_env.seed(seed)
            go_on = super()._on_step()
            if evaluating and on_eval is not None:
                buf = self._is_success_buffer
                on_eval(float(np.mean(buf)) if buf else math.nan, float(self.last_mean_reward))
            return go_on

    return SeededEvalCallback(eval_env, n_eval_episodes=episodes, eval_freq=eval_freq_calls,
                              log_path=str(log_dir), best_model_save_path=None,
                              deterministic=True, verbose=1)


#: The periodic evaluations' best model (by success rate, then mean reward) in a run folder, with
#: its VecNormalize statistics (the name SB3Controller.load looks for beside it) and a record.
BEST_MODEL_ZIP = "best_model.zip"
BEST_MODEL_VECNORM = "best_model.vecnormalize.pkl"
BEST_MODEL_JSON = "best_model.json"


def read_best(run_dir: Path) -> dict[str, Any] | None:
    """The record of the run's best model (steps, wall time, success rate, mean reward), or None."""
    path = Path(run_dir) / BEST_MODEL_JSON
    if not path.is_file():
        return None
    try:
        return dict(json.loads(path.read_text()))
    except (OSError, ValueError, TypeError) as err:
        raise TrainError(f"{path} is corrupt: {err!r}") from None


def _init_from(model: Any, vecnorm: Any, path: Path, algo: Any) -> None:
    """Copy the policy weights of the model at ``path`` into ``model``, and the observation
    statistics of the VecNormalize file beside it (``<stem>.vecnormalize.pkl`` or
    ``vecnormalize.pkl``) into ``vecnorm``. The reward statistics are not copied: the source may
    have been trained on another task, whose returns have another scale."""
    from kkgym.control import models

    if not path.is_file():
        raise TrainError(f"--init-from: no such model file {path}")
    try:
        src = models.load_sb3_model(algo, path)
        model.policy.load_state_dict(src.policy.state_dict())
    except Exception as err:
        raise TrainError(f"--init-from: cannot load {path} into this model: {err!r}") from None
    if vecnorm is None:
        return
    import pickle

    for stats in (path.with_name(path.stem + ".vecnormalize.pkl"), path.with_name("vecnormalize.pkl")):
        if stats.is_file():
            with stats.open("rb") as fh:
                vecnorm.obs_rms = pickle.load(fh).obs_rms
            return
    raise TrainError(f"--init-from: no VecNormalize statistics beside {path}")



# ----- the run -----------------------------------------------------------------------------------
def run(args: Args, *, on_event: EventHook | None = None, given: set[str] | None = None,
        command: list[str] | None = None) -> RunResult:
    """Train (or, with ``args.resume``, resume) as ``args`` say; return where everything went.

    ``on_event``: see :data:`kkgym.training.runs.EventHook`. ``given``: the options the caller
    set (default: those that differ from :class:`Args`'s defaults), which with ``resume`` may be
    only ``Args.RESUME_OVERRIDES``. ``command``: recorded in args.json (default: the equivalent
    ``kkgym train`` command line)."""
    args = dataclasses.replace(args)  # the caller's stays as it was
    if given is None:
        given = options.given_fields(args)
    if command is None:
        command = ["kkgym", "train", *options.to_argv(args)]
    resumed = args.resume is not None
    if resumed:
        run_dir = Path(str(args.resume))
        args, saved = runs.load_resume_args(Args, run_dir, args, given)
        args.resume = str(run_dir)
        ckpt: Checkpoint | None = find_checkpoint(run_dir)
    else:
        saved, ckpt = {}, None

    # Heavy imports here, so that --help and argument errors are instant.
    import torch
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from kkgym.control import env_ids, models
    from kkgym.training import zoo_format

    try:
        algo = models.parse_algo(args.algo)
        env_ids.check_env_id(args.env)
        hp_file = Path(args.hyperparams) if args.hyperparams else zoo_format.default_hyperparams_file(
            algo)
        if resumed:  # the hyperparameters recorded at the start, whatever the file says now
            hp = zoo_format.parse_hyperparams(saved["hyperparams"], algo, f"{run_dir}/args.json")
        else:
            hp = zoo_format.load_hyperparams(hp_file, args.env, algo)
    except (ValueError, KeyError) as err:
        raise TrainError(str(err)) from None
    n_envs = int(args.n_envs or hp.n_envs)
    total = int(args.total_timesteps if args.total_timesteps is not None else hp.n_timesteps)
    if n_envs < 1 or total < 1:
        raise TrainError(f"n_envs and total_timesteps must be >= 1, got {n_envs} and {total}")
    env_kwargs = {**hp.env_kwargs, **args.env_kwargs}

    torch.set_num_threads(max(1, args.threads))
    if not resumed:
        run_dir = runs.new_run_dir(args.run_dir, args.runs_root, args.env, args.algo, args.seed)
        run_dir.mkdir(parents=True, exist_ok=True)
        args.run_dir = str(run_dir)
        runs.write_args(run_dir, args, {
            "n_envs": n_envs, "total_timesteps": total, "hyperparams_file": str(hp_file),
            "env_kwargs": env_kwargs}, hp.raw, runs.versions(*VERSIONED), command)
    else:
        total = int(saved["resolved"]["total_timesteps"])
        n_envs = int(saved["resolved"]["n_envs"])
        env_kwargs = dict(saved["resolved"]["env_kwargs"])

    start_steps = ckpt.num_timesteps if ckpt else 0
    prior_wall = ckpt.wall_time_s if ckpt else 0.0
    # Seeds everywhere; a resumed session gets fresh but reproducible episodes.
    seed = args.seed + start_steps
    set_random_seed(seed)
    venv = env_ids.keep_torch_threads(env_ids.make_sb3_env(args.env, n_envs, seed, env_kwargs),
                                     max(1, args.threads))
    venv = VecMonitor(venv, str(run_dir / "monitor" / f"train_{start_steps:010d}.monitor.csv"),
                      info_keywords=("is_success",))
    vecnorm = None
    if ckpt is not None and ckpt.vecnormalize is not None:
        try:
            vecnorm = VecNormalize.load(str(ckpt.vecnormalize), venv)
        except Exception as err:
            raise TrainError(f"checkpoint file {ckpt.vecnormalize} is corrupt: {err!r}") from None
        vecnorm.training = True
    elif hp.normalize is not None:
        kw = dict(hp.normalize)
        if "gamma" in hp.algo_kwargs:
            kw.setdefault("gamma", hp.algo_kwargs["gamma"])  # as zoo does
        vecnorm = VecNormalize(venv, **kw)
    train_env = vecnorm if vecnorm is not None else venv

    tb = str(run_dir / "tb") if args.tensorboard else None
    if ckpt is None:
        kwargs = dict(hp.algo_kwargs)
        if hp.action_noise is not None:
            kwargs["action_noise"] = zoo_format.make_action_noise(hp.action_noise)
        model = algo.sb3_class()(hp.policy, train_env, seed=seed, device="cpu", verbose=args.verbose,
                                 tensorboard_log=tb, **kwargs)
        if args.init_from:
            _init_from(model, vecnorm, Path(args.init_from), algo)
    else:
        try:
            model = models.load_sb3_model(algo, ckpt.model, env=train_env, seed=seed,
                                          tensorboard_log=tb, verbose=args.verbose)
        except ValueError as err:
            raise TrainError(str(err)) from None
        model.set_random_seed(seed)
        if ckpt.replay_buffer is not None:
            try:
                model.load_replay_buffer(str(ckpt.replay_buffer))
            except Exception as err:
                raise TrainError(f"checkpoint file {ckpt.replay_buffer} is corrupt: {err!r}") \
                    from None
    from stable_baselines3.common.logger import Logger, make_output_format

    # One CSV (and TensorBoard folder) per session, so a resumed run keeps the earlier ones.
    session = f"{start_steps:010d}"
    formats = [make_output_format("csv", str(run_dir), log_suffix=f"_{session}")]
    if tb:
        formats.append(make_output_format("tensorboard", str(Path(tb) / f"{algo.value}_{session}")))
    if args.verbose:
        formats.append(make_output_format("stdout", str(run_dir)))
    model.set_logger(Logger(str(run_dir), formats))

    stop = StopFlag()
    t0 = time.time()  # wall time counts from the model's construction; imports are not included

    def wall() -> float:
        return prior_wall + time.time() - t0

    def checkpoint(interrupted: bool = False) -> Path:
        meta = save_checkpoint(run_dir, model, vecnorm, interrupted=interrupted,
                               save_replay_buffer=args.save_replay_buffer and algo.off_policy,
                               wall_time_s=wall(), keep=args.keep_checkpoints)
        if on_event is not None:
            on_event("checkpoint", {"num_timesteps": int(model.num_timesteps),
                                    "checkpoint": str(meta), "run_dir": str(run_dir)})
        return meta

    def started() -> None:
        runs.write_status(run_dir, "training", num_timesteps=int(model.num_timesteps),
                          total_timesteps=total)
        print(f"training {algo.value} on {args.env}: {run_dir} "
              f"(steps {model.num_timesteps} -> {total}, {n_envs} envs)", flush=True)

    # The best model of the periodic evaluations, by success rate (the task's own criterion: the
    # classifier's verdict on a regime task), then mean reward; kept with its VecNormalize
    # statistics, so that a policy found on the way is not lost to later drift.
    best_json = run_dir / BEST_MODEL_JSON
    best: dict[str, Any] = read_best(run_dir) or {}

    def on_eval(success_rate: float, mean_reward: float) -> None:
        keep_best(success_rate, mean_reward)
        if on_event is not None:
            on_event("evaluation", {
                "num_timesteps": int(model.num_timesteps), "wall_time_s": wall(),
                "success_rate": None if math.isnan(success_rate) else success_rate,
                "mean_reward": mean_reward, "run_dir": str(run_dir)})

    def keep_best(success_rate: float, mean_reward: float) -> None:
        if best and runs.eval_key(success_rate, mean_reward) <= runs.eval_key(
                best["success_rate"], best["mean_reward"]):
            return
        atomic_write(run_dir / BEST_MODEL_ZIP, model.save)
        if vecnorm is not None:
            atomic_write(run_dir / BEST_MODEL_VECNORM, lambda f: pickle.dump(vecnorm, f))
        best.clear()
        best.update(num_timesteps=int(model.num_timesteps), wall_time_s=wall(),
                    success_rate=None if math.isnan(success_rate) else success_rate,
                    mean_reward=mean_reward, model=BEST_MODEL_ZIP,
                    vecnormalize=BEST_MODEL_VECNORM if vecnorm is not None else None)
        atomic_write_json(best_json, best)

    control = _make_control_callback(stop, run_dir, checkpoint, args.checkpoint_freq, started)
    callbacks = [control]
    eval_env: Any = None
    if args.eval_freq > 0 and args.eval_episodes > 0:
        eval_env = VecMonitor(env_ids.keep_torch_threads(env_ids.make_sb3_env(
            args.env, min(args.eval_episodes, 16), None, env_kwargs), max(1, args.threads)))
        if vecnorm is not None:
            eval_env = VecNormalize(eval_env, training=False, norm_reward=False,
                                    **{k: v for k, v in (hp.normalize or {}).items()
                                       if k in ("norm_obs", "clip_obs", "epsilon")})
        callbacks.append(_make_eval_callback(
            eval_env, run_dir / "evaluations" / session, max(args.eval_freq // n_envs, 1),
            args.eval_episodes, args.seed + 1_000_000, on_eval))

    remaining = total - int(model.num_timesteps)
    with stop.installed():
        if remaining > 0:
            model.learn(total_timesteps=remaining, callback=callbacks,
                        reset_num_timesteps=ckpt is None, progress_bar=args.progress_bar,
                        tb_log_name=algo.value)
    if eval_env is not None:
        eval_env.close()

    if stop:
        if not algo.off_policy:
            # The partial rollout in flight was discarded without a gradient step: do not count it.
            model.num_timesteps = int(control.boundary)
        meta = checkpoint(interrupted=True)
        runs.write_status(run_dir, "interrupted", num_timesteps=int(model.num_timesteps),
                          total_timesteps=total, wall_time_s=wall(), checkpoint=str(meta),
                          signal=stop.name)
        print(f"stopped at {model.num_timesteps} steps; checkpoint {meta}; continue with "
              f"kkgym train --resume {run_dir}", file=sys.stderr, flush=True)
        venv.close()
        return RunResult(run_dir, None, int(model.num_timesteps), total, wall(), True, meta,
                         signal=stop.name)

    meta = checkpoint()
    model_path = atomic_write(run_dir / "model.zip", model.save)
    if vecnorm is not None:
        atomic_write(run_dir / models.VECNORMALIZE_FILE, lambda f: pickle.dump(vecnorm, f))
    train_wall = wall()
    runs.write_status(run_dir, "finished", num_timesteps=int(model.num_timesteps),
                      total_timesteps=total, wall_time_s=train_wall)
    print(f"trained {model.num_timesteps} steps in {train_wall:.0f} s -> {model_path}", flush=True)

    evaluation = None
    if args.final_eval_episodes > 0:
        if vecnorm is not None:
            vecnorm.training = False
        ctrls: dict[str, Any] = {}
        ctrls[f"{algo.value} (this run)"] = models.SB3Controller(
            model, vecnorm, algo.value, torch_threads=max(1, args.threads))
        if best and best["num_timesteps"] != int(model.num_timesteps):
            best_ctrl = models.SB3Controller.load(algo.value, run_dir / BEST_MODEL_ZIP)
            best_ctrl.torch_threads = max(1, args.threads)
            ctrls[f"{algo.value} (best, {best['num_timesteps']} steps)"] = best_ctrl
        evaluation = runs.final_evaluation(
            run_dir, args.env, env_kwargs, args.final_eval_episodes, ctrls,
            compare=args.compare, training={"num_timesteps": int(model.num_timesteps),
                                            "wall_time_s": train_wall})
    venv.close()
    return RunResult(run_dir, model_path, int(model.num_timesteps), total, train_wall, False, meta,
                     evaluation)




def main(argv: Sequence[str] | None = None, *, on_event: EventHook | None = None) -> RunResult:
    """Train (or resume) as the command line ``argv`` says (default: ``sys.argv[1:]``): :func:`run`
    of the parsed :class:`Args`."""
    args, given = parse_args(argv)
    command = [sys.executable, *sys.argv] if argv is None else ["kkgym", "train", *argv]
    return run(args, on_event=on_event, given=given, command=command)


# ----- the command -------------------------------------------------------------------------------


def cli(argv: Sequence[str] | None = None, prog: str = "kkgym train") -> int:
    """A stable-baselines3 run from a command line (``--backend sb3`` may be given; the other modes
    are :func:`kkgym.training.command.train`'s). Returns the exit status: 0, 130/143 after
    SIGINT/SIGTERM, 2 on a usage or checkpoint error."""
    return runs.run_command(Args, build_parser(prog), run, argv, prog,
                            ' (training needs the train extra: pip install "kkgym[train]")')
