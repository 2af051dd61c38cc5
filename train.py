"""Train a stable-baselines3 agent on a kkgym task, and compare it with the heuristics.

    python train.py                                  # PPO on FallingTorus-v0, ~5 min on 2 cores
    python train.py --algo sac --total-timesteps 200000
    python train.py --resume runs/FallingTorus-v0__ppo__0__20250101-120000

Read top to bottom: the arguments (a dataclass, one docstring per field), atomic files and
checkpoints, the training callback that checkpoints and stops on SIGINT/SIGTERM, then :func:`main`.
Hyperparameters come from RL Baselines3 Zoo-format YAML files (``kkgym/training/hyperparams/{algo}.yml``,
keyed by env id), so ``python -m rl_zoo3.train`` can use the same files.

A run folder ``runs/{env}__{algo}__{seed}__{timestamp}/`` holds ``args.json``, ``status.json``,
``model.zip`` (+ ``vecnormalize.pkl``), ``checkpoints/``, ``monitor/*.monitor.csv``,
``progress.csv``, ``tb/`` (TensorBoard), ``evaluations.npz`` (periodic evaluations) and the final
``evaluation.{md,json,csv}``. Exit status: 0 when done, 130/143 after a clean stop on SIGINT/SIGTERM
(a checkpoint was written: continue with ``--resume``), 2 on a usage or checkpoint error.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import itertools
import json
import math
import os
import pickle
import platform
import signal
import sys
import tempfile
import threading
import time
import zipfile
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, TypeVar, get_type_hints

import numpy as np


# ----- arguments ---------------------------------------------------------------------------------
@dataclass
class Args:
    algo: str = "ppo"
    """the algorithm: ppo, sac, td3 or a2c"""
    env: str = "FallingTorus-v0"
    """the registered environment id (any of kkgym.ENV_IDS)"""
    total_timesteps: int | None = None
    """environment steps to train for (default: n_timesteps of the hyperparameter file)"""
    n_envs: int | None = None
    """parallel environments (default: n_envs of the hyperparameter file)"""
    seed: int = 0
    """seed of python, numpy, torch and the environments"""
    run_dir: str | None = None
    """the run folder (default: RUNS_ROOT/{env}__{algo}__{seed}__{timestamp})"""
    runs_root: str = "runs"
    """where run folders are created"""
    eval_freq: int = 100_000
    """periodic evaluation every this many environment steps (0: none)"""
    eval_episodes: int = 32
    """episodes per periodic evaluation (the same seeds every time)"""
    final_eval_episodes: int = 100
    """episodes of the final evaluation table (0: none)"""
    compare: bool = True
    """put the task's heuristics (zero, random, pd for land-flat) in the final table"""
    checkpoint_freq: int = 200_000
    """checkpoint every this many environment steps (0: only at the end or on a signal)"""
    keep_checkpoints: int = 3
    """how many of the latest checkpoints to keep"""
    save_replay_buffer: bool = True
    """off-policy algorithms: put the replay buffer in checkpoints, so a resumed run keeps it"""
    init_from: str | None = None
    """start a new run from this model.zip's policy weights and observation statistics"""
    resume: str | None = None
    """continue the run in this folder from its latest checkpoint, to the total_timesteps in its args.json"""
    progress_bar: bool = True
    """show a progress bar (tqdm + rich)"""
    tensorboard: bool = True
    """write TensorBoard logs to RUN_DIR/tb"""
    hyperparams: str | None = None
    """zoo-format YAML file of hyperparameters (default: kkgym/training/hyperparams/{algo}.yml)"""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """JSON object of environment arguments, e.g. '{"disturbance": 0.0}' (over the file's env_kwargs)"""
    threads: int = 1
    """torch CPU threads (1 is fastest for small networks on a shared machine)"""
    verbose: int = 0
    """1: print SB3's training statistics"""


_D = TypeVar("_D")

#: Options that may be given together with --resume (the rest come from the run's args.json).
RESUME_OVERRIDES = ("progress_bar", "tensorboard", "threads", "verbose", "resume")


def field_docs(cls: type) -> dict[str, str]:
    """The docstring under each field of a dataclass (the string statement after an annotation)."""
    tree = ast.parse(inspect.getsource(cls))
    body = tree.body[0].body  # type: ignore[attr-defined]
    docs: dict[str, str] = {}
    for prev, node in itertools.pairwise(body):
        if (isinstance(prev, ast.AnnAssign) and isinstance(prev.target, ast.Name)
                and isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)
                and isinstance(node.value.value, str)):
            docs[prev.target.id] = node.value.value.strip()
    return docs


def build_parser() -> argparse.ArgumentParser:
    """An argparse parser generated from :class:`Args` (defaults are None: see :func:`parse_args`)."""
    return build_parser_for(Args, prog="python train.py", description=__doc__.split("\n\n")[0],
                            choices={"algo": ["ppo", "sac", "td3", "a2c"]}, epilog=OTHER_MODES)


#: The other modes of the command (their options: ``python train.py --sweep --help``,
#: ``python train.py --backend rllib --help``).
OTHER_MODES = """other modes:
  --sweep FILE [--num-samples N] [--address ADDR] ...
                        a Ray Tune sweep of train.py runs (kkgym.training.sweep; the scale extra)
  --backend rllib ...   PPO on RLlib instead of stable-baselines3 (kkgym.training.rllib; the scale extra)"""


def build_parser_for(cls: type, prog: str, description: str,
                     choices: dict[str, list[str]] | None = None,
                     epilog: str | None = None) -> argparse.ArgumentParser:
    """An argparse parser with a flag per field of the dataclass ``cls``, its docstring as help:
    bools get ``--x/--no-x``, ``env_kwargs`` takes JSON; every default is None, so that
    :func:`parse_args_for` can tell which were given."""
    parser = argparse.ArgumentParser(
        prog=prog, description=description, epilog=epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    docs = field_docs(cls)
    hints = get_type_hints(cls)
    defaults = cls()
    for f in dataclasses.fields(cls):
        flag = "--" + f.name.replace("_", "-")
        kind = hints[f.name]
        default = getattr(defaults, f.name)
        shown = "" if default is None or default == {} else f" (default: {default!r})"
        kw: dict[str, Any] = {"dest": f.name, "default": None,
                              "help": docs.get(f.name, "") + shown}
        if kind is bool:
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, **kw)
            continue
        if f.name == "env_kwargs":
            kw["type"] = _json_object
            kw["metavar"] = "JSON"
        elif choices and f.name in choices:
            kw["choices"] = choices[f.name]
        elif kind in (int, int | None):
            kw["type"] = int
        else:
            kw["type"] = str
        if f.name == "resume":
            kw["metavar"] = "RUN_DIR"
        elif f.name == "init_from":
            kw["metavar"] = "MODEL_ZIP"
        parser.add_argument(flag, **kw)
    return parser


def _json_object(text: str) -> dict[str, Any]:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as err:
        raise argparse.ArgumentTypeError(f"not valid JSON ({err}): {text!r}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"must be a JSON object, got {text!r}")
    return value


def parse_args(argv: Sequence[str] | None = None) -> tuple[Args, set[str]]:
    """The arguments, and the names of those given explicitly on the command line."""
    return parse_args_for(Args, build_parser(), argv)


def parse_args_for(cls: type[_D], parser: argparse.ArgumentParser,
                   argv: Sequence[str] | None = None) -> tuple[_D, set[str]]:
    """``cls`` from the command line parsed by ``parser`` (from :func:`build_parser_for`), and
    the names of the fields given explicitly."""
    ns = parser.parse_args(argv)
    given = {k for k, v in vars(ns).items() if v is not None}
    return cls(**{k: getattr(ns, k) for k in given}), given


@dataclass
class RunResult:
    """What :func:`main` returns."""

    run_dir: Path
    model_path: Path | None  # RUN_DIR/model.zip; None after an interrupt
    num_timesteps: int  # environment steps trained on
    total_timesteps: int
    wall_time_s: float  # over every session of the run
    interrupted: bool
    checkpoint: Path | None  # the latest checkpoint's JSON
    evaluation: dict[str, Any] | None = None  # evaluation.json's content
    signal: str | None = None  # "SIGINT" or "SIGTERM" when interrupted


class TrainError(ValueError):
    """A usage, run-folder or checkpoint problem, reported without a traceback by the command."""


# ----- atomic files and checkpoints -------------------------------------------------------------
def atomic_write(path: Path, write: Callable[[IO[bytes]], Any]) -> Path:
    """Write ``path`` all or nothing: ``write(f)`` into a temporary file of the same folder, fsync,
    ``os.replace``, then fsync the folder. A crash leaves the old file or the new, never a part."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp makes 0600; give what open() would
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)
    return path


def _read_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _read_umask()


def _fsync_dir(d: Path) -> None:
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def atomic_write_json(path: Path, obj: Any) -> Path:
    data = (json.dumps(obj, indent=2, default=str) + "\n").encode()
    return atomic_write(path, lambda f: f.write(data))


CHECKPOINT_DIR = "checkpoints"
LATEST = "latest.json"


def save_checkpoint(run_dir: Path, model: Any, vecnorm: Any, *, save_replay_buffer: bool,
                    interrupted: bool, wall_time_s: float, keep: int) -> Path:
    """Write a checkpoint: the model, the VecNormalize statistics, the replay buffer (off-policy),
    each atomically, then their JSON (timesteps done, file names) and ``latest.json`` pointing to it.
    The JSON files go last, so a checkpoint they name is always complete."""
    d = run_dir / CHECKPOINT_DIR
    steps = int(model.num_timesteps)
    stem = f"ckpt_{steps:010d}"
    files: dict[str, str | None] = {"model": f"{stem}.zip", "vecnormalize": None,
                                    "replay_buffer": None}
    atomic_write(d / f"{stem}.zip", model.save)
    if vecnorm is not None:
        files["vecnormalize"] = name = f"{stem}.vecnormalize.pkl"
        atomic_write(d / name, lambda f: pickle.dump(vecnorm, f))
    if save_replay_buffer and getattr(model, "replay_buffer", None) is not None:
        files["replay_buffer"] = name = f"{stem}.replay_buffer.pkl"
        atomic_write(d / name, model.save_replay_buffer)
    meta = {"num_timesteps": steps, **files, "interrupted": interrupted,
            "wall_time_s": wall_time_s, "written": time.strftime("%Y-%m-%dT%H:%M:%S")}
    atomic_write_json(d / f"{stem}.json", meta)
    atomic_write_json(d / LATEST, {**meta, "checkpoint": f"{stem}.json"})
    _prune_checkpoints(d, keep)
    return d / f"{stem}.json"


def _prune_checkpoints(d: Path, keep: int) -> None:
    metas = sorted(d.glob("ckpt_*.json"))
    for old in metas[: max(0, len(metas) - max(keep, 1))]:
        for p in d.glob(old.stem + ".*"):
            p.unlink(missing_ok=True)


@dataclass
class Checkpoint:
    """A checkpoint found on disk, its files checked."""

    meta_path: Path
    num_timesteps: int
    model: Path
    vecnormalize: Path | None
    replay_buffer: Path | None
    wall_time_s: float


def find_checkpoint(run_dir: Path) -> Checkpoint:
    """The latest checkpoint of a run (``checkpoints/latest.json``, else the newest ckpt_*.json).
    TrainError naming the file when it is missing or corrupt."""
    d = run_dir / CHECKPOINT_DIR
    latest = d / LATEST
    if latest.is_file():
        meta_path = latest
    else:
        metas = sorted(d.glob("ckpt_*.json"))
        if not metas:
            raise TrainError(f"no checkpoint to resume from: {latest} does not exist")
        meta_path = metas[-1]
    try:
        meta = json.loads(meta_path.read_text())
        steps = int(meta["num_timesteps"])
        model = d / str(meta["model"])
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise TrainError(f"checkpoint metadata {meta_path} is corrupt: {err!r}") from None

    def opt(key: str) -> Path | None:
        return None if meta.get(key) is None else d / str(meta[key])

    ck = Checkpoint(meta_path, steps, model, opt("vecnormalize"), opt("replay_buffer"),
                    float(meta.get("wall_time_s", 0.0)))
    for p in (ck.model, ck.vecnormalize, ck.replay_buffer):
        if p is not None and not p.is_file():
            raise TrainError(f"checkpoint file {p} (named by {meta_path}) does not exist")
    try:  # a truncated or overwritten archive fails here, before anything is built
        with zipfile.ZipFile(ck.model) as z:
            bad = z.testzip()
    except (zipfile.BadZipFile, OSError) as err:
        raise TrainError(f"checkpoint file {ck.model} is corrupt (not a valid zip archive: "
                         f"{err})") from None
    if bad is not None:
        raise TrainError(f"checkpoint file {ck.model} is corrupt (bad CRC in member {bad!r})")
    return ck


# ----- stopping on signals ------------------------------------------------------------------------
class StopFlag:
    """Set by SIGINT/SIGTERM while :meth:`installed`; the training callback polls it."""

    def __init__(self) -> None:
        self.signum: int | None = None

    def __bool__(self) -> bool:
        return self.signum is not None

    def _handler(self, signum: int, frame: Any) -> None:
        if self.signum is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt  # a second Ctrl-C: the user really wants out
        self.signum = signum
        print(f"\nreceived {signal.Signals(signum).name}: stopping after this step and writing a "
              f"checkpoint", file=sys.stderr, flush=True)

    @contextmanager
    def installed(self) -> Iterator[StopFlag]:
        """Install the handlers (main thread only; elsewhere signals keep their meaning)."""
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        old = {s: signal.signal(s, self._handler) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield self
        finally:
            for s, h in old.items():
                signal.signal(s, h)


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


# ----- the run -----------------------------------------------------------------------------------
def _versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    import kkgym

    return {"python": platform.python_version(), "kkgym": kkgym.__version__,
            "gymnasium": gymnasium.__version__, "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__, "numpy": np.__version__}


def _new_run_dir(args: Args) -> Path:
    if args.run_dir:
        d = Path(args.run_dir)
        if (d / "args.json").exists():
            raise TrainError(f"run folder {d} already holds a run (args.json): continue it with "
                             f"--resume {d}, or choose another --run-dir")
        return d
    base = f"{args.env}__{args.algo}__{args.seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    d = Path(args.runs_root) / base
    k = 1
    while d.exists():
        d = Path(args.runs_root) / f"{base}-{k}"
        k += 1
    return d


def _load_resume_args(run_dir: Path, cli: Args, given: set[str]) -> tuple[Args, dict[str, Any]]:
    extra = sorted(given - set(RESUME_OVERRIDES))
    if extra:
        flags = ", ".join("--" + k.replace("_", "-") for k in extra)
        raise TrainError(f"--resume continues the run as recorded in {run_dir / 'args.json'}; "
                         f"do not pass {flags}")
    path = run_dir / "args.json"
    try:
        saved = json.loads(path.read_text())
        fields = {f.name for f in dataclasses.fields(Args)}
        args = Args(**{k: v for k, v in saved["args"].items() if k in fields})
    except FileNotFoundError:
        raise TrainError(f"cannot resume {run_dir}: {path} does not exist") from None
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise TrainError(f"cannot resume {run_dir}: {path} is corrupt: {err!r}") from None
    for k in given & set(RESUME_OVERRIDES):
        setattr(args, k, getattr(cli, k))
    return args, saved


def _status(run_dir: Path, state: str, **kw: Any) -> None:
    atomic_write_json(run_dir / "status.json", {"state": state, "pid": os.getpid(), **kw})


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


#: ``on_event(kind, record)`` of :func:`main`: kind ``"evaluation"`` after each periodic evaluation
#: (record: ``num_timesteps``, ``success_rate`` (None without one), ``mean_reward``,
#: ``wall_time_s``, ``run_dir``) and ``"checkpoint"`` after each checkpoint (``num_timesteps``,
#: ``checkpoint``: its JSON, ``run_dir``). A Ray Tune trial reports through it (kkgym.training.sweep).
EventHook = Callable[[str, dict[str, Any]], None]


def main(argv: Sequence[str] | None = None, *, on_event: EventHook | None = None) -> RunResult:
    """Train (or resume) as the command line says; return where everything went. ``on_event``:
    see :data:`EventHook`."""
    cli, given = parse_args(argv)
    resumed = cli.resume is not None
    if resumed:
        run_dir = Path(str(cli.resume))
        args, saved = _load_resume_args(run_dir, cli, given)
        args.resume = str(run_dir)
        ckpt: Checkpoint | None = find_checkpoint(run_dir)
    else:
        args, saved, ckpt = cli, {}, None

    # Heavy imports here, so that --help and argument errors are instant.
    import torch
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from kkgym.control import env_ids, models
    from kkgym.control.evaluate import TASK_HEURISTICS, evaluate_controllers, make_controller, task_of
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
        run_dir = _new_run_dir(args)
        run_dir.mkdir(parents=True, exist_ok=True)
        args.run_dir = str(run_dir)
        record = {"args": dataclasses.asdict(args), "resolved": {
            "n_envs": n_envs, "total_timesteps": total, "hyperparams_file": str(hp_file),
            "env_kwargs": env_kwargs}, "hyperparams": hp.raw, "versions": _versions(),
            "command": [sys.executable, *sys.argv] if argv is None else ["train.main", *argv]}
        atomic_write_json(run_dir / "args.json", record)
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
        _status(run_dir, "training", num_timesteps=int(model.num_timesteps), total_timesteps=total)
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
        key = (-math.inf if math.isnan(success_rate) else success_rate, mean_reward)
        if best and key <= (-math.inf if best["success_rate"] is None else best["success_rate"],
                            best["mean_reward"]):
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
        _status(run_dir, "interrupted", num_timesteps=int(model.num_timesteps),
                total_timesteps=total, wall_time_s=wall(), checkpoint=str(meta),
                signal=signal.Signals(stop.signum).name if stop.signum else None)
        print(f"stopped at {model.num_timesteps} steps; checkpoint {meta}; continue with "
              f"python train.py --resume {run_dir}", file=sys.stderr, flush=True)
        venv.close()
        return RunResult(run_dir, None, int(model.num_timesteps), total, wall(), True, meta,
                         signal=signal.Signals(stop.signum).name if stop.signum else None)

    meta = checkpoint()
    model_path = atomic_write(run_dir / "model.zip", model.save)
    if vecnorm is not None:
        atomic_write(run_dir / models.VECNORMALIZE_FILE, lambda f: pickle.dump(vecnorm, f))
    train_wall = wall()
    _status(run_dir, "finished", num_timesteps=int(model.num_timesteps), total_timesteps=total,
            wall_time_s=train_wall)
    print(f"trained {model.num_timesteps} steps in {train_wall:.0f} s -> {model_path}", flush=True)

    evaluation = None
    if args.final_eval_episodes > 0:
        if vecnorm is not None:
            vecnorm.training = False
        ctrls: dict[str, Any] = {}
        if args.compare:
            for spec in TASK_HEURISTICS.get(task_of(args.env, env_kwargs), ("zero",)):
                ctrls[spec] = make_controller(spec, args.env, args.seed, env_kwargs)
        ctrls[f"{algo.value} (this run)"] = models.SB3Controller(
            model, vecnorm, algo.value, torch_threads=max(1, args.threads))
        if best and best["num_timesteps"] != int(model.num_timesteps):
            best_ctrl = models.SB3Controller.load(algo.value, run_dir / BEST_MODEL_ZIP)
            best_ctrl.torch_threads = max(1, args.threads)
            ctrls[f"{algo.value} (best, {best['num_timesteps']} steps)"] = best_ctrl
        ev = evaluate_controllers(ctrls, args.env, args.final_eval_episodes, args.seed,
                                  env_kwargs)
        ev.write(run_dir)
        evaluation = ev.to_json()
        evaluation["training"] = {"num_timesteps": int(model.num_timesteps),
                                  "wall_time_s": train_wall}
        atomic_write_json(run_dir / "evaluation.json", evaluation)
        print("\n" + ev.markdown() + "\n", flush=True)
    venv.close()
    return RunResult(run_dir, model_path, int(model.num_timesteps), total, train_wall, False, meta,
                     evaluation)


def cli(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    mode = other_mode(argv)
    if mode == "sweep":
        from kkgym.training.sweep import cli as sweep_cli

        return sweep_cli(argv)
    if mode == "rllib":
        from kkgym.training.rllib import cli as rllib_cli

        return rllib_cli(_without_backend(argv))
    try:
        result = main(_without_backend(argv))
    except TrainError as err:
        print(f"train.py: error: {err}", file=sys.stderr)
        return 2
    if result.interrupted:
        return 130 if result.signal == "SIGINT" else 143
    return 0


def other_mode(argv: Sequence[str]) -> str | None:
    """``"sweep"`` for ``--sweep FILE``, ``"rllib"`` for ``--backend rllib``, None for a training
    run here (``--backend sb3`` or no ``--backend``); exits with a usage error for another."""
    if any(a == "--sweep" or a.startswith("--sweep=") for a in argv):
        return "sweep"
    backend = None
    for i, a in enumerate(argv):
        if a == "--backend" and i + 1 < len(argv):
            backend = argv[i + 1]
        elif a.startswith("--backend="):
            backend = a.split("=", 1)[1]
    if backend in (None, "sb3"):
        return None
    if backend == "rllib":
        return "rllib"
    print(f"train.py: error: --backend must be sb3 or rllib, got {backend!r}", file=sys.stderr)
    raise SystemExit(2)


def _without_backend(argv: Sequence[str]) -> list[str]:
    out, skip = [], False
    for a in argv:
        if skip:
            skip = False
        elif a == "--backend":
            skip = True
        elif not a.startswith("--backend="):
            out.append(a)
    return out


def run_status(run_dir: Path) -> dict[str, Any]:
    """The run's status.json (state, timesteps, ...), or {} when unreadable."""
    try:
        value = json.loads((Path(run_dir) / "status.json").read_text())
    except (OSError, ValueError):
        return {}
    return value if isinstance(value, dict) else {}


if __name__ == "__main__":
    sys.exit(cli())
