"""The run layer every trainer shares: run folders (naming, ``args.json``, ``status.json``), atomic
writes, checkpoints, stopping on SIGINT/SIGTERM, resuming, and the final evaluation table.

A run folder ``RUNS_ROOT/{env}__{algo}__{seed}__{timestamp}/`` holds ``args.json`` (the options,
what they resolved to, the hyperparameters, the versions and the equivalent command),
``status.json`` (``training``, ``interrupted`` or ``finished``, with the steps done) and, at the
end, ``evaluation.{md,json,csv}``: the trained policy beside the task's heuristics on the same
seeded episodes. Every file is written all or nothing (:func:`atomic_write`), so a crash or a
signal leaves the old version or the new one, never a part.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import pickle
import platform
import shutil
import signal
import sys
import tempfile
import threading
import time
import zipfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, TypeVar

_D = TypeVar("_D")

#: ``on_event(kind, record)`` of a trainer's ``run``: kind ``"evaluation"`` after each periodic
#: evaluation (record: ``num_timesteps``, ``success_rate`` (None without one), ``mean_reward``,
#: ``wall_time_s``, ``run_dir``) and ``"checkpoint"`` after each checkpoint (``num_timesteps``,
#: ``checkpoint``: its JSON, ``run_dir``). A Ray Tune trial reports through it (kkgym.training.sweep).
EventHook = Callable[[str, dict[str, Any]], None]


class TrainError(ValueError):
    """A usage, run-folder or checkpoint problem, reported without a traceback by the commands."""


# ----- atomic files ------------------------------------------------------------------------------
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


def atomic_write_text(path: Path, text: str) -> Path:
    data = text.encode()
    return atomic_write(path, lambda f: f.write(data))


def atomic_replace_dir(target: Path, write: Callable[[Path], Any]) -> Path:
    """Write the folder ``target`` all or nothing: ``write(tmp)`` fills a temporary folder beside
    it, which then replaces the old one (kept aside until the new one is in place)."""
    tmp = target.with_name(f".{target.name}.tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    write(tmp)
    old = target.with_name(f".{target.name}.old")
    if target.exists():
        shutil.rmtree(old, ignore_errors=True)
        os.replace(target, old)
    os.replace(tmp, target)
    _fsync_dir(target.parent)
    shutil.rmtree(old, ignore_errors=True)
    return target


# ----- run folders -------------------------------------------------------------------------------
def new_run_dir(run_dir: str | None, runs_root: str, env: str, algo: str, seed: int) -> Path:
    """The folder of a new run: ``run_dir`` if given (TrainError if it holds a run already), else
    ``RUNS_ROOT/{env}__{algo}__{seed}__{timestamp}`` (``-1``, ``-2``, ... if that exists)."""
    if run_dir:
        d = Path(run_dir)
        if (d / "args.json").exists():
            raise TrainError(f"run folder {d} already holds a run (args.json): continue it with "
                             f"--resume {d}, or choose another --run-dir")
        return d
    base = f"{env}__{algo}__{seed}__{time.strftime('%Y%m%d-%H%M%S')}"
    d = Path(runs_root) / base
    k = 1
    while d.exists():
        d = Path(runs_root) / f"{base}-{k}"
        k += 1
    return d


def write_args(run_dir: Path, args: Any, resolved: Mapping[str, Any], hyperparams: Any,
               versions: Mapping[str, str], command: list[str]) -> Path:
    """``args.json``: the options (a dataclass), what they resolved to (defaults from the
    hyperparameter file, ...), the hyperparameters as read, the versions and the command."""
    return atomic_write_json(run_dir / "args.json", {
        "args": dataclasses.asdict(args), "resolved": dict(resolved), "hyperparams": hyperparams,
        "versions": dict(versions), "command": command})


def versions(*packages: str) -> dict[str, str]:
    """Python's version and each package's ``__version__``."""
    import importlib

    out = {"python": platform.python_version()}
    for name in packages:
        out[name] = str(getattr(importlib.import_module(name), "__version__", "?"))
    return out


def write_status(run_dir: Path, state: str, **kw: Any) -> None:
    """``status.json``: the run's state (``training``, ``interrupted``, ``finished``) and ``kw``."""
    atomic_write_json(run_dir / "status.json", {"state": state, "pid": os.getpid(), **kw})


def run_status(run_dir: Path) -> dict[str, Any]:
    """The run's status.json (state, timesteps, ...), or {} when unreadable."""
    try:
        value = json.loads((Path(run_dir) / "status.json").read_text())
    except (OSError, ValueError):
        return {}
    return value if isinstance(value, dict) else {}


def load_resume_args(cls: type[_D], run_dir: Path, cli: Any, given: set[str]
                     ) -> tuple[_D, dict[str, Any]]:
    """The options of the run in ``run_dir`` (its args.json) with those of ``cli`` that may change
    on resuming (``cls.RESUME_OVERRIDES``), and the whole args.json. TrainError when other options
    were given (the run continues as recorded), or when args.json is missing or corrupt."""
    allowed = getattr(cls, "RESUME_OVERRIDES", ("resume",))
    extra = sorted(given - set(allowed))
    if extra:
        flags = ", ".join("--" + k.replace("_", "-") for k in extra)
        raise TrainError(f"--resume continues the run as recorded in {run_dir / 'args.json'}; "
                         f"do not pass {flags}")
    path = run_dir / "args.json"
    try:
        saved = json.loads(path.read_text())
        fields = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        args = cls(**{k: v for k, v in saved["args"].items() if k in fields})
    except FileNotFoundError:
        raise TrainError(f"cannot resume {run_dir}: {path} does not exist") from None
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise TrainError(f"cannot resume {run_dir}: {path} is corrupt: {err!r}") from None
    for k in given & set(allowed):
        setattr(args, k, getattr(cli, k))
    return args, saved


# ----- checkpoints (stable-baselines3) -----------------------------------------------------------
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
    """Set by SIGINT/SIGTERM while :meth:`installed`; the training loop polls it."""

    def __init__(self) -> None:
        self.signum: int | None = None

    def __bool__(self) -> bool:
        return self.signum is not None

    @property
    def name(self) -> str | None:
        """``"SIGINT"`` or ``"SIGTERM"`` once set."""
        return signal.Signals(self.signum).name if self.signum else None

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


def exit_status(interrupted: bool, signal_name: str | None) -> int:
    """A trainer command's exit status: 0 when done, 130 after SIGINT, 143 after SIGTERM."""
    if not interrupted:
        return 0
    return 143 if signal_name == "SIGTERM" else 130


def run_command(args_cls: type, parser: Any, run: Callable[..., Any],
                argv: Sequence[str] | None, prog: str, missing_extra: str = "") -> int:
    """A trainer's command line: ``argv`` (default ``sys.argv[1:]``) parsed by ``parser`` into
    ``args_cls`` (:func:`kkgym.training.options.parse_args_for`), then ``run(args, given=...,
    command=...)`` with the command line recorded as given. Returns :func:`exit_status` of the
    result, or 2 with the message on a :class:`TrainError` or a missing package (``missing_extra``
    is appended to that message: which extra installs it)."""
    from kkgym.training import options

    from_sys = argv is None
    words = list(sys.argv[1:] if argv is None else argv)
    args: Any
    args, given = options.parse_args_for(args_cls, parser, words)
    command = [sys.executable, *sys.argv] if from_sys else [*prog.split(), *words]
    try:
        result = run(args, given=given, command=command)
    except TrainError as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2
    except ImportError as err:
        print(f"{prog}: error: {err}{missing_extra}", file=sys.stderr)
        return 2
    return exit_status(result.interrupted, result.signal)


# ----- evaluations -------------------------------------------------------------------------------
def eval_key(success_rate: float | None, mean_reward: float) -> tuple[float, float]:
    """The order of periodic evaluations (which model is a run's best): success rate (none or
    NaN below any), then mean reward."""
    sr = -math.inf if success_rate is None or math.isnan(success_rate) else float(success_rate)
    return (sr, float(mean_reward))


def final_evaluation(run_dir: Path, env: str, env_kwargs: Mapping[str, Any], episodes: int,
                     policies: Mapping[str, Any], *, compare: bool,
                     training: Mapping[str, Any]) -> dict[str, Any]:
    """The final table: the task's heuristics (with ``compare``) and the trained ``policies``
    (label -> controller) on the same ``episodes`` held-out episodes (reset seeds
    :data:`kkgym.control.evaluate.HELD_OUT_SEED`..., which no training uses), written as
    ``evaluation.{md,json,csv}`` with ``training`` (steps, wall time, ...) in the JSON, and
    printed; returns evaluation.json's content."""
    from kkgym.control.evaluate import (
        HELD_OUT_SEED,
        evaluate_controllers,
        heuristics_for,
        make_controller,
    )

    seed = HELD_OUT_SEED

    ctrls: dict[str, Any] = {}
    if compare:
        for spec in heuristics_for(env, env_kwargs):
            ctrls[spec] = make_controller(spec, env, seed, env_kwargs)
    ctrls.update(policies)
    ev = evaluate_controllers(ctrls, env, episodes, seed, env_kwargs)
    ev.write(run_dir)
    evaluation = ev.to_json()
    evaluation["training"] = dict(training)
    atomic_write_json(run_dir / "evaluation.json", evaluation)
    print("\n" + ev.markdown() + "\n", flush=True)
    return evaluation
