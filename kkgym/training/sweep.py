"""Sweeps of training runs on Ray Tune: hyperparameter searches (Optuna, early stopping) and seed
sweeps.

    kkgym sweep ppo-land-flat --num-samples 16        # a shipped sweep file, by name; a local Ray
    kkgym sweep my-sweep.yml --address auto           # a sweep file of yours, on a cluster
    kkgym sweep ppo-land-flat --resume                # after a stop
    kkgym sweep ppo-land-flat --check                 # read and check the file; start nothing
    kkgym train --hyperparams runs/sweeps/ppo-land-flat/best.yml            # train the winner
    kkgym sweep ppo-land-flat-seeds --hyperparams runs/sweeps/ppo-land-flat/best.yml  # 5 seeds

(``python train.py --sweep FILE`` is the checkout's spelling of ``kkgym sweep FILE``.) Every trial
is one run of :func:`kkgym.training.sb3_trainer.run` inside a Ray worker, called with the trial's
options as a dataclass and its hyperparameters written as a zoo-format file; the run's periodic
evaluations are reported to Tune (``tune.report``) as they happen, so the scheduler (ASHA by
default) stops poor trials early, and Optuna (Tune's ``OptunaSearch``) proposes the next ones from
the results so far. Each report carries the trial's latest checkpoint as a Tune checkpoint, which
is how an interrupted sweep resumes (``--resume``: finished trials stay finished, interrupted ones
continue their run from its checkpoint) and how a trial's files come back from another node; the
last report of a finished trial carries the whole run folder (``model.zip``, ``evaluation.json``,
...). At the end, the best trial's hyperparameters are written as an RL-Zoo-format YAML
(``best.yml``) that ``kkgym train --hyperparams`` and ``python -m rl_zoo3.train --conf-file`` read.

A sweep file (YAML; the package's ``kkgym/training/sweeps/*.yml`` are examples, named by their
stem)::

    env: FallingTorus-v0
    algo: ppo
    hyperparams: ../hyperparams/ppo.yml       # the entry the trials start from (default per algo);
                                              # relative: to the working folder, else to this file
    train: {total_timesteps: 300000, eval_freq: 50000, eval_episodes: 32}   # kkgym train options
    metric: success_rate                      # or mean_reward; of the periodic evaluations
    mode: max
    num_samples: 16
    search:                                   # zoo keys; policy_kwargs.KEY for one keyword of it
      learning_rate: {loguniform: [1.0e-4, 3.0e-3]}
      n_epochs: {randint: [3, 11]}            # 3..10
      batch_size: {choice: [512, 1024, 2048]}
      policy_kwargs.log_std_init: {uniform: [-2.0, 0.0]}
    scheduler: {type: asha, grace_period: 100000, reduction_factor: 3}   # grace <= the budget
    # or, instead of search and scheduler, a seed sweep:  seeds: 5

The sweep folder ``STORAGE/NAME`` (default ``runs/sweeps/<file stem>``) holds Tune's experiment
state, one folder per trial (``result.json``, ``progress.csv``, checkpoints), ``best.yml`` and
``summary.{md,json}`` (every trial's result; for a seed sweep, the mean over seeds with its
Student-t 95 % interval).
"""

from __future__ import annotations

import argparse
import ast
import copy
import json
import math
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from kkgym import _files
from kkgym.control import env_ids, models
from kkgym.training import options, runs, sb3_trainer, zoo_format
from kkgym.training.cluster import ray_session
from kkgym.training.runs import TrainError

#: The example sweep files shipped with the package (``kkgym sweep NAME`` runs ``NAME.yml``).
SWEEPS_DIR = Path(__file__).resolve().parent / "sweeps"

#: Distributions of a search space entry: name -> number of arguments (None: a list of values).
DISTRIBUTIONS: dict[str, int | None] = {
    "uniform": 2, "loguniform": 2, "quniform": 3, "qloguniform": 3, "randint": 2, "qrandint": 3,
    "choice": None, "grid": None,
}
SCHEDULERS = ("asha", "median", "none")
SEARCHERS = ("optuna", "random")
METRICS = ("success_rate", "mean_reward")
#: Keys of a sweep file.
SWEEP_KEYS = ("env", "algo", "hyperparams", "train", "metric", "mode", "num_samples", "search",
              "scheduler", "search_alg", "seeds", "seed", "cpus_per_trial", "max_concurrent")
#: ``kkgym train`` options a sweep file's ``train`` section may set (the rest are the sweep's own).
TRAIN_KEYS = ("total_timesteps", "n_envs", "eval_freq", "eval_episodes", "final_eval_episodes",
              "checkpoint_freq", "env_kwargs", "threads", "save_replay_buffer")
BEST_YAML = "best.yml"
SUMMARY = "summary"
RUN_FOLDER_PREFIX = "train-"


# ----- sweep files ---------------------------------------------------------------------------------
@dataclass
class SweepSpec:
    """A sweep file, checked. ``base`` is the zoo entry the trials start from."""

    env: str
    algo: str
    hyperparams: Path
    base: dict[str, Any]
    train: dict[str, Any]
    metric: str = "success_rate"
    mode: str = "max"
    num_samples: int = 16
    search: dict[str, Any] = field(default_factory=dict)
    scheduler: dict[str, Any] = field(default_factory=lambda: {"type": "asha"})
    search_alg: str = "optuna"
    seeds: int | None = None
    seed: int = 0
    cpus_per_trial: float = 1.0
    max_concurrent: int | None = None
    source: str = "<sweep>"

    @property
    def is_seed_sweep(self) -> bool:
        return self.seeds is not None


def _err(source: str, key: str, value: Any, valid: str) -> ValueError:
    return ValueError(f"{source}: {key} = {value!r} is not valid; {valid}")


def shipped_sweeps() -> list[str]:
    """The names of the example sweep files shipped with the package."""
    return sorted(p.stem for p in SWEEPS_DIR.glob("*.yml"))


def sweep_file(name: str | Path) -> Path:
    """The sweep file ``name`` names: a file, else a shipped sweep file by its stem
    (``ppo-land-flat``); ValueError listing the shipped ones otherwise."""
    p = Path(name)
    if p.is_file():
        return p
    shipped = SWEEPS_DIR / (p.name if p.suffix == ".yml" else f"{p.name}.yml")
    if p.parent == Path(".") and shipped.is_file():
        return shipped
    raise ValueError(f"no sweep file {str(name)!r}: not a file, nor a shipped sweep "
                     f"({', '.join(shipped_sweeps())})")


def load_sweep(path: str | Path, overrides: Mapping[str, Any] | None = None,
               train: Mapping[str, Any] | None = None) -> SweepSpec:
    """Read and check a sweep file (a path, or a shipped one's name); ``overrides`` (the command
    line's) replace its keys, ``train`` its ``train`` section's. A ``seeds`` override makes it a
    seed sweep: the file's search space and scheduler are dropped."""
    p = sweep_file(path)
    data = _files.read_yaml(p, "sweep file")
    if not isinstance(data, dict):
        raise ValueError(f"sweep file {p} must be a mapping of keys, got {type(data).__name__}")
    over = {k: v for k, v in (overrides or {}).items() if v is not None}
    if over.get("seeds") is not None:
        data = {k: v for k, v in data.items() if k not in ("search", "scheduler", "search_alg")}
    data = {**data, **over}
    if train:
        data["train"] = {**dict(data.get("train") or {}),
                         **{k: v for k, v in train.items() if v is not None}}
    return parse_sweep(data, str(p), base_dir=p.resolve().parent)


def parse_sweep(data: Mapping[str, Any], source: str = "<sweep>",
                base_dir: Path | None = None) -> SweepSpec:
    """:class:`SweepSpec` from a sweep file's mapping (ValueError naming the key on bad input)."""
    bad = sorted(set(data) - set(SWEEP_KEYS))
    if bad:
        raise ValueError(f"{source}: unknown key(s) {bad}; valid: {', '.join(SWEEP_KEYS)}")
    env = str(data.get("env", "FallingTorus-v0"))
    env_ids.check_env_id(env)
    algo = models.parse_algo(str(data.get("algo", "ppo")))
    hp_path = data.get("hyperparams")
    if hp_path is None:
        hp_file = zoo_format.default_hyperparams_file(algo)
    else:
        hp_file = Path(str(hp_path))
        if not hp_file.is_absolute():  # relative to the working folder, else to the sweep file
            hp_file = hp_file.resolve() if hp_file.exists() or base_dir is None else (
                base_dir / hp_file)
    import yaml

    try:
        entries = yaml.safe_load(hp_file.read_text())
    except OSError as err:
        raise ValueError(f"{source}: cannot read hyperparams {hp_file}: {err}") from None
    key = zoo_format.entry_key(entries, env)
    if key is None:
        raise ValueError(f"{source}: hyperparameter file {hp_file} has no entry for {env!r}")
    base = dict(entries[key])
    zoo_format.parse_hyperparams(base, algo, f"{hp_file}[{env}]")  # fail here, not in every trial

    train = dict(data.get("train") or {})
    bad = sorted(set(train) - set(TRAIN_KEYS))
    if bad:
        raise ValueError(f"{source}: train: unknown or not sweepable option(s) {bad}; valid: "
                         f"{', '.join(TRAIN_KEYS)}")
    for key in ("total_timesteps", "n_envs", "eval_freq", "eval_episodes"):
        if key in train and (not isinstance(train[key], (int, float)) or train[key] < 1):
            raise _err(source, f"train.{key}", train[key], "an integer >= 1")
    train = _trial_options(train, f"{source}: train")
    metric = str(data.get("metric", "success_rate"))
    if metric not in METRICS:
        raise _err(source, "metric", metric, f"one of {', '.join(METRICS)}")
    mode = str(data.get("mode", "max"))
    if mode not in ("max", "min"):
        raise _err(source, "mode", mode, "max or min")
    num_samples = data.get("num_samples", 16)
    if isinstance(num_samples, bool) or not isinstance(num_samples, int) or num_samples < 1:
        raise _err(source, "num_samples", num_samples, "an integer >= 1")
    seeds = data.get("seeds")
    search = dict(data.get("search") or {})
    if seeds is not None:
        if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 2:
            raise _err(source, "seeds", seeds, "an integer >= 2 (the number of seeds)")
        if search:
            raise ValueError(f"{source}: a seed sweep (seeds: {seeds}) has no search space; "
                             f"remove search, or seeds")
    for key, dist in search.items():
        _check_dist(source, key, dist)
        if key.startswith("policy_kwargs."):
            if not isinstance(base.get("policy_kwargs", "dict()"), str):
                raise ValueError(f"{source}: search.{key} needs policy_kwargs to be a string")
        elif key in zoo_format.ZOO_UNSUPPORTED or key in ("policy", "env_kwargs"):
            raise _err(source, f"search.{key}", dist, "that key cannot be swept")
    sched = data.get("scheduler", {"type": "asha"})
    sched = {"type": sched} if isinstance(sched, str) else dict(sched or {"type": "none"})
    if sched.get("type", "asha") not in SCHEDULERS:
        raise _err(source, "scheduler.type", sched.get("type"), f"one of {', '.join(SCHEDULERS)}")
    if seeds is None:
        _check_scheduler(source, sched, train, base)
    search_alg = str(data.get("search_alg", "optuna"))
    if search_alg not in SEARCHERS:
        raise _err(source, "search_alg", search_alg, f"one of {', '.join(SEARCHERS)}")
    if search_alg == "optuna" and any("grid" in d for d in search.values()):
        raise ValueError(f"{source}: Optuna cannot sample grid entries; use choice, or "
                         f"search_alg: random")
    cpus = data.get("cpus_per_trial", 1.0)
    if isinstance(cpus, bool) or not isinstance(cpus, (int, float)) or cpus <= 0:
        raise _err(source, "cpus_per_trial", cpus, "a number > 0")
    maxc = data.get("max_concurrent")
    if maxc is not None and (isinstance(maxc, bool) or not isinstance(maxc, int) or maxc < 1):
        raise _err(source, "max_concurrent", maxc, "an integer >= 1")
    return SweepSpec(env=env, algo=algo.value, hyperparams=hp_file, base=base, train=train,
                     metric=metric, mode=mode, num_samples=int(num_samples), search=search,
                     scheduler=sched, search_alg=search_alg, seeds=seeds,
                     seed=int(data.get("seed", 0)), cpus_per_trial=float(cpus),
                     max_concurrent=maxc, source=source)


def _trial_options(train: Mapping[str, Any], source: str) -> dict[str, Any]:
    """The ``train`` section with each option of the type ``kkgym train`` takes (``3e5`` steps is
    300000); ValueError naming the option otherwise."""
    checked = options.from_mapping(sb3_trainer.Args, train, source)
    return {k: getattr(checked, k) for k in train}


def budget_of(train: Mapping[str, Any], base: Mapping[str, Any]) -> int:
    """A trial's environment steps: ``train.total_timesteps``, else the entry's n_timesteps."""
    if "total_timesteps" in train:
        return int(train["total_timesteps"])
    return int(float(base["n_timesteps"]))


def _check_scheduler(source: str, sched: Mapping[str, Any], train: Mapping[str, Any],
                     base: Mapping[str, Any]) -> None:
    """ASHA's settings against the budget, before Ray starts (Ray would end in an
    ``AssertionError: grace_period must be <= max_t!`` once the trials are set up)."""
    if sched.get("type", "asha") != "asha":
        return
    budget = budget_of(train, base)
    eval_freq = int(train.get("eval_freq", sb3_trainer.Args.eval_freq))
    grace = sched.get("grace_period", min(2 * eval_freq, budget))
    if isinstance(grace, bool) or not isinstance(grace, (int, float)) or grace < 1:
        raise _err(source, "scheduler.grace_period", grace, "a number of steps >= 1")
    if grace > budget:
        raise ValueError(
            f"{source}: scheduler.grace_period = {int(grace)} is more than the trials' budget of "
            f"{budget} steps (train.total_timesteps, or the hyperparameters' n_timesteps): ASHA "
            f"could judge no trial; give a grace_period <= {budget}, or a larger budget")
    factor = sched.get("reduction_factor", 3)
    if isinstance(factor, bool) or not isinstance(factor, (int, float)) or factor <= 1:
        raise _err(source, "scheduler.reduction_factor", factor, "a number > 1")


def _check_dist(source: str, key: str, dist: Any) -> None:
    if not isinstance(dist, dict) or len(dist) != 1:
        raise _err(source, f"search.{key}", dist,
                   f"a mapping of one distribution to its arguments ({', '.join(DISTRIBUTIONS)})")
    (name, args), = dist.items()
    if name not in DISTRIBUTIONS:
        raise _err(source, f"search.{key}", dist, f"the distribution must be one of "
                                                   f"{', '.join(DISTRIBUTIONS)}")
    n = DISTRIBUTIONS[name]
    if not isinstance(args, list) or (n is not None and len(args) != n) or not args:
        want = f"{n} numbers" if n is not None else "a non-empty list of values"
        raise _err(source, f"search.{key}.{name}", args, f"give {want}")
    if n is not None:
        if not all(isinstance(a, (int, float)) and not isinstance(a, bool) for a in args):
            raise _err(source, f"search.{key}.{name}", args, "the arguments must be numbers")
        if args[0] >= args[1]:
            raise _err(source, f"search.{key}.{name}", args, "the lower bound must be below the "
                                                              "upper")
        if "log" in name and args[0] <= 0:
            raise _err(source, f"search.{key}.{name}", args, "a log scale needs bounds > 0")


def tune_space(search: Mapping[str, Any]) -> dict[str, Any]:
    """The search space as Tune's sampling domains (``tune.loguniform(...)`` and so on)."""
    from ray import tune

    out: dict[str, Any] = {}
    for key, dist in search.items():
        (name, args), = dist.items()
        if name == "choice":
            out[key] = tune.choice(list(args))
        elif name == "grid":
            out[key] = tune.grid_search(list(args))
        else:
            out[key] = getattr(tune, name)(*args)
    return out


def apply_params(base: Mapping[str, Any], params: Mapping[str, Any]) -> dict[str, Any]:
    """The zoo entry ``base`` with the trial's ``params``: plain keys replace the entry's,
    ``policy_kwargs.KEY`` sets one keyword of the ``policy_kwargs`` string (``dict(...)``)."""
    entry = copy.deepcopy(dict(base))
    kw = {k.split(".", 1)[1]: v for k, v in params.items() if k.startswith("policy_kwargs.")}
    for key, value in params.items():
        if not key.startswith("policy_kwargs."):
            entry[key] = _plain(value)
    if kw:
        entry["policy_kwargs"] = set_policy_kwargs(str(entry.get("policy_kwargs", "dict()")), kw)
    return entry


def _plain(value: Any) -> Any:
    """numpy scalars as Python numbers (for YAML and JSON)."""
    item = getattr(value, "item", None)
    return item() if callable(item) else value


def set_policy_kwargs(text: str, values: Mapping[str, Any]) -> str:
    """``dict(net_arch=[64, 64], log_std_init=-1.0)`` with keywords set from ``values``; keywords
    not named keep their source text (``activation_fn=nn.ReLU`` stays as written)."""
    try:
        call = ast.parse(text, mode="eval").body
    except SyntaxError as err:
        raise ValueError(f"policy_kwargs {text!r} is not a valid expression: {err}") from None
    if not (isinstance(call, ast.Call) and isinstance(call.func, ast.Name)
            and call.func.id == "dict" and not call.args):
        raise ValueError(f"policy_kwargs {text!r} must be dict(key=value, ...) to sweep a keyword")
    keywords = {k.arg: k for k in call.keywords if k.arg}
    for key, value in values.items():
        node = ast.parse(repr(_plain(value)), mode="eval").body
        if key in keywords:
            keywords[key].value = node
        else:
            call.keywords.append(ast.keyword(arg=key, value=node))
    return ast.unparse(call)


def write_best_yaml(path: Path, env: str, entry: Mapping[str, Any], header: str) -> Path:
    """``{env: entry}`` as zoo-format YAML, with ``header`` as a comment above it."""
    import yaml

    body = yaml.safe_dump({env: {k: _plain(v) for k, v in entry.items()}}, sort_keys=False)
    text = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines()) + body
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


# ----- the trial -------------------------------------------------------------------------------------
#: Files of a run folder that a Tune checkpoint carries (with the latest checkpoint's).
_RUN_FILES = ("args.json", "status.json", "model.zip", models.VECNORMALIZE_FILE, "evaluation.json",
              "evaluation.md", "evaluation.csv", "evaluation_episodes.csv", "best_model.zip",
              "best_model.vecnormalize.pkl", "best_model.json")
_RUN_DIRS = ("evaluations", "monitor")


def snapshot_run(run_dir: Path, dest: Path) -> Path:
    """Copy what resuming and reading a run needs into ``dest``: args.json, the latest
    checkpoint (its files and ``latest.json``), the best model, evaluations, monitor and progress
    files, and the final model and tables once written. Not TensorBoard, nor older checkpoints."""
    dest.mkdir(parents=True, exist_ok=True)
    for name in _RUN_FILES:
        if (run_dir / name).is_file():
            shutil.copy2(run_dir / name, dest / name)
    for p in run_dir.glob("progress_*.csv"):
        shutil.copy2(p, dest / p.name)
    for name in _RUN_DIRS:
        if (run_dir / name).is_dir():
            shutil.copytree(run_dir / name, dest / name, dirs_exist_ok=True)
    ck_dir = run_dir / runs.CHECKPOINT_DIR
    if (ck_dir / runs.LATEST).is_file():
        ck = runs.find_checkpoint(run_dir)
        out = dest / runs.CHECKPOINT_DIR
        out.mkdir(exist_ok=True)
        for src in (ck.model, ck.vecnormalize, ck.replay_buffer, ck.meta_path,
                    ck_dir / runs.LATEST):
            if src is not None and src.is_file():
                shutil.copy2(src, out / src.name)
        stem = ck.model.name[: -len(".zip")]
        if (ck_dir / f"{stem}.json").is_file():
            shutil.copy2(ck_dir / f"{stem}.json", out / f"{stem}.json")
    return dest


class TrialReporter:
    """The run's ``on_event`` inside a Tune trial: each periodic evaluation becomes a
    ``tune.report`` (the scheduler's input), carrying the newest run checkpoint written since
    the last report as a Tune checkpoint."""

    def __init__(self, run_dir: Path) -> None:
        self.run_dir = run_dir
        self.new_checkpoint = False
        self.best: tuple[float, float] | None = None
        self.last: dict[str, Any] = {}

    def __call__(self, kind: str, record: dict[str, Any]) -> None:
        if kind == "checkpoint":
            self.new_checkpoint = True
        elif kind == "evaluation":
            self.report(record, final=False)

    def metrics(self, record: Mapping[str, Any], final: bool) -> dict[str, Any]:
        sr = record.get("success_rate")
        key = (-math.inf if sr is None else float(sr), float(record["mean_reward"]))
        if self.best is None or key > self.best:
            self.best = key
        out = {"num_timesteps": int(record["num_timesteps"]),
               "success_rate": math.nan if sr is None else float(sr),
               "mean_reward": float(record["mean_reward"]),
               "best_success_rate": self.best[0] if self.best[0] > -math.inf else math.nan,
               "best_mean_reward": self.best[1],
               "wall_time_s": float(record.get("wall_time_s", 0.0)), "final": final}
        self.last = out
        return out

    def report(self, record: Mapping[str, Any], final: bool) -> None:
        from ray import tune

        metrics = self.metrics(record, final)
        if not (self.new_checkpoint or final):
            tune.report(metrics)
            return
        with tempfile.TemporaryDirectory(prefix="kkgym-ckpt-") as tmp:
            snapshot_run(self.run_dir, Path(tmp))
            tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(tmp))
        self.new_checkpoint = False


def trial_args(config: Mapping[str, Any], spec: Mapping[str, Any], run_dir: Path,
               hp_file: Path) -> sb3_trainer.Args:
    """The options of a new trial's run: the sweep's ``train`` section, the trial's seed and its
    hyperparameter file, no heuristics in the final table, no progress bar nor TensorBoard."""
    return options.from_mapping(sb3_trainer.Args, {
        **spec["train"], "algo": spec["algo"], "env": spec["env"], "hyperparams": str(hp_file),
        "run_dir": str(run_dir), "seed": int(config.get("seed", spec["seed"])), "compare": False,
        "progress_bar": False, "tensorboard": False}, "the sweep's train section")


def run_trial(config: dict[str, Any], spec: dict[str, Any]) -> None:
    """One Tune trial: :func:`kkgym.training.sb3_trainer.run` with the trial's hyperparameters (a
    new run, or the continuation of the one in the trial's Tune checkpoint)."""
    from ray import tune

    ctx = tune.get_context()
    run_dir = Path.cwd() / f"{RUN_FOLDER_PREFIX}{ctx.get_trial_id()}"
    reporter = TrialReporter(run_dir)
    ckpt = tune.get_checkpoint()
    args: sb3_trainer.Args | None
    if ckpt is not None:
        shutil.rmtree(run_dir, ignore_errors=True)
        ckpt.to_directory(str(run_dir))
        if runs.run_status(run_dir).get("state") == "finished":
            args = None  # it had finished: only its last report was lost
        else:
            args = sb3_trainer.Args(resume=str(run_dir), progress_bar=False, tensorboard=False)
    else:
        # A trial restarted without a checkpoint (interrupted before its first one) finds its
        # earlier attempt's folder in the same trial working directory: it starts again from step 0.
        shutil.rmtree(run_dir, ignore_errors=True)
        entry = apply_params(spec["base"], config.get("params", {}))
        hp_file = Path.cwd() / f"hyperparams-{ctx.get_trial_id()}.yml"
        write_best_yaml(hp_file, spec["env"], entry, f"trial {ctx.get_trial_id()}")
        args = trial_args(config, spec, run_dir, hp_file)
    if args is not None:
        result = sb3_trainer.run(args, on_event=reporter)
        if result.interrupted:
            raise RuntimeError(f"the run {run_dir} was interrupted ({result.signal})")
    reporter.report(final_record(run_dir), final=True)


def final_record(run_dir: Path) -> dict[str, Any]:
    """A finished run's result for Tune: its final evaluation's figures (this run's row)
    if it made one, else its last periodic evaluation's."""
    ev = json.loads((run_dir / "evaluation.json").read_text()) if (
        run_dir / "evaluation.json").is_file() else None
    status = json.loads((run_dir / "status.json").read_text())
    if ev is not None:
        row = next(s for s in ev["summaries"] if s["controller"].endswith("(this run)"))
        return {"num_timesteps": status["num_timesteps"], "wall_time_s": status["wall_time_s"],
                "success_rate": row["success_rate"], "mean_reward": row["return_mean"]}
    import numpy as np

    files = sorted(run_dir.glob("evaluations/*/evaluations.npz"))
    if not files:
        raise RuntimeError(f"{run_dir} has neither a final evaluation nor periodic ones: set "
                           f"train.final_eval_episodes or train.eval_freq in the sweep file")
    with np.load(files[-1]) as d:
        succ = float(d["successes"][-1].mean()) if d["successes"].size else None
        return {"num_timesteps": status["num_timesteps"], "wall_time_s": status["wall_time_s"],
                "success_rate": succ, "mean_reward": float(d["results"][-1].mean())}


# ----- the driver --------------------------------------------------------------------------------------
@dataclass
class SweepArgs:
    """sweep options"""

    sweep: str = ""
    """the sweep file (YAML; see kkgym.training.sweep), or the name of one the package ships"""
    num_samples: int | None = None
    """trials to run (default: the file's num_samples)"""
    seeds: int | None = None
    """make it a seed sweep of N seeds of the base hyperparameters (no search, no early stopping)"""
    hyperparams: str | None = None
    """the zoo file whose entry the trials start from (default: the sweep file's hyperparams, else
    the package's kkgym/training/hyperparams/{algo}.yml)"""
    total_timesteps: int | None = None
    """each trial's budget (default: the file's train.total_timesteps)"""
    name: str | None = None
    """the sweep's name, its folder under STORAGE_PATH (default: the sweep file's stem)"""
    storage_path: str = "runs/sweeps"
    """where sweep folders go: a local path, or shared storage (NFS, s3://...) on a cluster"""
    resume: bool = False
    """continue the interrupted sweep of this name (finished trials are kept)"""
    address: str | None = None
    """Ray cluster to join (default: $RAY_ADDRESS; none: start a local Ray with every core)"""
    num_cpus: int | None = None
    """CPUs of the local Ray (default: the machine's)"""
    object_store_mb: int | None = None
    """object store of the local Ray, MiB (default: Ray's)"""
    cpus_per_trial: float | None = None
    """CPUs reserved for each trial (default: the file's, else 1)"""
    max_concurrent: int | None = None
    """at most this many trials at once (default: as many as the CPUs allow)"""
    out: str | None = None
    """where to write the best hyperparameters (default: the sweep folder's best.yml)"""
    check: bool = False
    """read and check the sweep file, print what would run, and stop (Ray is not started)"""


def build_parser(prog: str = "kkgym sweep") -> argparse.ArgumentParser:
    """The options of :class:`SweepArgs`, the sweep file as the first argument (``--sweep FILE``
    also, train.py's spelling)."""
    p = options.build_parser_for(SweepArgs, prog=prog, description=__doc__.split("\n\n")[0],
                                 epilog=f"shipped sweep files (FILE|NAME): {', '.join(shipped_sweeps())}")
    for a in p._actions:
        if a.dest == "sweep":  # the flag stays for train.py --sweep FILE; the help shows FILE|NAME
            a.help = argparse.SUPPRESS
    p.add_argument("file", nargs="?", metavar="FILE|NAME", default=None,
                   help="the sweep file, or the name of a shipped one (e.g. ppo-land-flat)")
    return p


def parse_args(argv: Sequence[str], prog: str = "kkgym sweep") -> SweepArgs:
    """:class:`SweepArgs` from a command line (the file given as FILE|NAME or ``--sweep FILE``)."""
    parser = build_parser(prog)
    ns_args, _ = options.parse_args_for(SweepArgs, parser, argv)
    file = parser.parse_args(argv).file
    if file is not None and ns_args.sweep and file != ns_args.sweep:
        raise TrainError(f"two sweep files: {ns_args.sweep} and {file}")
    ns_args.sweep = file or ns_args.sweep
    return ns_args


@dataclass
class SweepResult:
    """What :func:`run_sweep` returns."""

    path: Path  # the sweep folder (with shared storage such as s3://, its URI as a path)
    best_yaml: Path | None
    best: dict[str, Any] | None  # the best trial's params and last result
    trials: list[dict[str, Any]]  # every trial: id, params/seed, last result, status, error
    summary: dict[str, Any]


def prepare(args: SweepArgs) -> tuple[SweepSpec, str, str]:
    """The sweep file read and checked with the command line's overrides (TrainError on a bad
    one, before Ray starts), the sweep's name and its storage path."""
    if not args.sweep:
        raise TrainError("give the sweep file: kkgym sweep FILE|NAME")
    if args.total_timesteps is not None and args.total_timesteps < 1:
        raise TrainError(f"--total-timesteps must be >= 1, got {args.total_timesteps}")
    try:
        spec = load_sweep(args.sweep, {
            "num_samples": args.num_samples, "seeds": args.seeds, "hyperparams": args.hyperparams,
            "cpus_per_trial": args.cpus_per_trial, "max_concurrent": args.max_concurrent},
            train={"total_timesteps": args.total_timesteps})
    except ValueError as err:
        raise TrainError(str(err)) from None
    name = args.name or Path(args.sweep).stem
    storage = args.storage_path if "://" in args.storage_path else str(
        Path(args.storage_path).resolve())
    return spec, name, storage


def describe(spec: SweepSpec, name: str, storage: str) -> str:
    """What a sweep will run, in a few lines (``kkgym sweep --check``)."""
    trials = (f"{spec.seeds} seeds ({spec.seed}..{spec.seed + int(spec.seeds or 0) - 1})"
              if spec.is_seed_sweep else f"{spec.num_samples} trials")
    lines = [f"sweep {name} ({spec.source}): {trials} of {spec.algo} on {spec.env}, "
             f"{_budget(spec)} steps each -> {storage.rstrip('/')}/{name}",
             f"  hyperparameters from {spec.hyperparams}[{spec.env}]",
             f"  train: {json.dumps(spec.train)}",
             f"  metric: {spec.metric} ({spec.mode}); {spec.cpus_per_trial:g} CPU per trial"]
    if not spec.is_seed_sweep:
        lines += [f"  search ({spec.search_alg}): {json.dumps(spec.search)}",
                  f"  scheduler: {json.dumps(spec.scheduler)}"]
    return "\n".join(lines)


def run_sweep(args: SweepArgs | Sequence[str], callbacks: Sequence[Any] = ()) -> SweepResult:
    """Run (or resume) the sweep ``args`` (or a command line) say; see the module docstring.
    ``callbacks``: Tune callbacks (``ray.tune.Callback``) of a new sweep (a resumed one keeps
    those it was started with)."""
    if not isinstance(args, SweepArgs):
        args = parse_args(args)
    spec, name, storage = prepare(args)
    with ray_session(args.address, args.num_cpus, args.object_store_mb):
        return _fit(spec, name, storage, args, list(callbacks))


def _budget(spec: SweepSpec) -> int:
    return budget_of(spec.train, spec.base)


def _fit(spec: SweepSpec, name: str, storage: str, args: SweepArgs,
         callbacks: list[Any]) -> SweepResult:
    from ray import tune

    exp_path = f"{storage.rstrip('/')}/{name}"
    trainable = tune.with_resources(
        tune.with_parameters(run_trial, spec={"base": spec.base, "env": spec.env,
                                              "algo": spec.algo, "train": spec.train,
                                              "seed": spec.seed}),
        {"cpu": spec.cpus_per_trial})
    if args.resume:
        if not tune.Tuner.can_restore(exp_path):
            raise TrainError(f"--resume: no sweep to resume at {exp_path}")
        tuner = tune.Tuner.restore(exp_path, trainable=trainable, resume_unfinished=True,
                                   resume_errored=True)
        print(f"resuming the sweep in {exp_path}", flush=True)
    else:
        if tune.Tuner.can_restore(exp_path):
            raise TrainError(f"a sweep named {name!r} exists in {storage}: continue it with "
                             f"--resume, or give another --name")
        tuner = tune.Tuner(trainable, param_space=_param_space(spec),
                           tune_config=_tune_config(spec),
                           run_config=tune.RunConfig(
                               name=name, storage_path=storage, verbose=1, callbacks=callbacks,
                               checkpoint_config=tune.CheckpointConfig(num_to_keep=2),
                               failure_config=tune.FailureConfig(max_failures=0)))
        print(f"sweep {name}: {spec.num_samples if not spec.is_seed_sweep else spec.seeds} "
              f"trials of {spec.algo} on {spec.env}, {_budget(spec)} steps each -> {exp_path}",
              flush=True)
    t0 = time.time()
    grid = tuner.fit()
    return _summarize(spec, name, exp_path, grid, args, time.time() - t0)


def _param_space(spec: SweepSpec) -> dict[str, Any]:
    from ray import tune

    if spec.is_seed_sweep:
        return {"seed": tune.grid_search(list(range(spec.seed, spec.seed + int(spec.seeds or 0)))),
                "params": {}}
    return {"params": tune_space(spec.search), "seed": spec.seed}


def _tune_config(spec: SweepSpec) -> Any:
    from ray import tune

    if spec.is_seed_sweep:  # every seed to the end, in any order: no search, no early stopping
        return tune.TuneConfig(metric=spec.metric, mode=spec.mode, num_samples=1,
                               max_concurrent_trials=spec.max_concurrent)
    search_alg: Any = None
    if spec.search_alg == "optuna" and spec.search:
        from ray.tune.search import ConcurrencyLimiter
        from ray.tune.search.optuna import OptunaSearch

        search_alg = OptunaSearch(seed=spec.seed)
        if spec.max_concurrent:
            search_alg = ConcurrencyLimiter(search_alg, max_concurrent=spec.max_concurrent)
    return tune.TuneConfig(metric=spec.metric, mode=spec.mode, num_samples=spec.num_samples,
                           search_alg=search_alg, scheduler=_scheduler(spec),
                           max_concurrent_trials=None if search_alg else spec.max_concurrent)


def _scheduler(spec: SweepSpec) -> Any:
    """The early-stopping scheduler, on the trials' reported num_timesteps."""
    from ray.tune.schedulers import ASHAScheduler, FIFOScheduler, MedianStoppingRule

    cfg = dict(spec.scheduler)
    kind = cfg.pop("type", "asha")
    budget = _budget(spec)
    eval_freq = int(spec.train.get("eval_freq", 100_000))
    if kind == "asha":
        # ASHA stops a trial whose time reaches max_t, and a trial's last periodic evaluation can
        # fall on the budget itself: one step more lets the final report (the run's final
        # evaluation and the run folder) through.
        return ASHAScheduler(time_attr="num_timesteps", max_t=budget + 1,
                             grace_period=int(cfg.pop("grace_period", min(2 * eval_freq, budget))),
                             reduction_factor=float(cfg.pop("reduction_factor", 3)), **cfg)
    if kind == "median":
        return MedianStoppingRule(time_attr="num_timesteps",
                                  grace_period=float(cfg.pop("grace_period", 2 * eval_freq)),
                                  **cfg)
    return FIFOScheduler()


def _summarize(spec: SweepSpec, name: str, exp_path: str, grid: Any, args: SweepArgs,
               wall: float) -> SweepResult:
    trials: list[dict[str, Any]] = []
    for r in grid:
        m = dict(r.metrics or {})
        cfg = r.config or {}
        trials.append({
            "trial_id": m.get("trial_id"), "params": {k: _plain(v) for k, v in
                                                      cfg.get("params", {}).items()},
            "seed": cfg.get("seed"), "num_timesteps": m.get("num_timesteps"),
            "success_rate": m.get("success_rate"), "mean_reward": m.get("mean_reward"),
            "best_success_rate": m.get("best_success_rate"), "final": bool(m.get("final")),
            "wall_time_s": m.get("wall_time_s"),
            "error": None if r.error is None else repr(r.error)[:500],
            "path": str(r.path)})
    done = [t for t in trials if t["final"] and t[spec.metric] is not None
            and not math.isnan(t[spec.metric])]
    local = "://" not in exp_path
    folder = Path(exp_path) if local else Path("runs/sweeps") / name
    summary: dict[str, Any] = {"name": name, "env": spec.env, "algo": spec.algo,
                               "metric": spec.metric, "mode": spec.mode, "wall_time_s": wall,
                               "trials": len(trials), "finished": len(done),
                               "errored": sum(t["error"] is not None for t in trials),
                               "stopped_early": sum(not t["final"] and t["error"] is None
                                                    for t in trials)}
    best = best_yaml = None
    if spec.is_seed_sweep:
        summary["seeds"] = seed_statistics([t[spec.metric] for t in done])
        summary["seeds"]["metric"] = spec.metric
        summary["seeds"]["per_seed"] = {str(t["seed"]): t[spec.metric] for t in done}
    if done:
        sign = 1.0 if spec.mode == "max" else -1.0
        best = max(done, key=lambda t: (sign * t[spec.metric], sign * (t["mean_reward"] or 0.0)))
        entry = apply_params(spec.base, best["params"])
        if "total_timesteps" in spec.train:
            entry["n_timesteps"] = int(spec.train["total_timesteps"])
        if "n_envs" in spec.train:
            entry["n_envs"] = int(spec.train["n_envs"])
        best_yaml = Path(args.out) if args.out else folder / BEST_YAML
        write_best_yaml(best_yaml, spec.env, entry, (
            f"The best of sweep {name} ({spec.source}): trial {best['trial_id']}, "
            f"{spec.metric} {best[spec.metric]:.4g} (mean reward {best['mean_reward']:.4g}) after "
            f"{best['num_timesteps']} steps, seed {best['seed']}.\n"
            f"{len(done)} of {len(trials)} trials finished; written by "
            f"kkgym sweep {spec.source}.\n"
            f"Train it: kkgym train --algo {spec.algo} --env {spec.env} --hyperparams "
            f"{best_yaml}"))
        summary["best"] = best
        summary["best_yaml"] = str(best_yaml)
    summary["trials_table"] = trials
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{SUMMARY}.json").write_text(json.dumps(summary, indent=2, default=str) + "\n")
    md = summary_markdown(spec, summary)
    (folder / f"{SUMMARY}.md").write_text(md + "\n")
    print("\n" + md + "\n", flush=True)
    if best_yaml is not None:
        print(f"best hyperparameters -> {best_yaml}", flush=True)
    return SweepResult(Path(exp_path), best_yaml, best, trials, summary)


def seed_statistics(values: Sequence[float]) -> dict[str, Any]:
    """Mean of per-seed results with its two-sided 95 % Student-t interval (n - 1 degrees of
    freedom; the spread between training seeds, not the episodes' binomial noise)."""
    import numpy as np
    from scipy import stats

    v = np.asarray([x for x in values if x is not None and not math.isnan(x)], dtype=np.float64)
    n = int(v.size)
    if n == 0:
        return {"n": 0, "mean": math.nan, "std": math.nan, "ci95": [math.nan, math.nan]}
    mean = float(v.mean())
    if n == 1:
        return {"n": 1, "mean": mean, "std": math.nan, "ci95": [math.nan, math.nan]}
    sd = float(v.std(ddof=1))
    half = float(stats.t.ppf(0.975, n - 1)) * sd / math.sqrt(n)
    return {"n": n, "mean": mean, "std": sd, "ci95": [mean - half, mean + half]}


def summary_markdown(spec: SweepSpec, summary: Mapping[str, Any]) -> str:
    """The sweep's trials as a table (best first), and a seed sweep's mean with its interval."""
    sign = 1.0 if spec.mode == "max" else -1.0

    def key(t: Mapping[str, Any]) -> tuple[int, float]:
        v = t.get(spec.metric)
        if v is None or (isinstance(v, float) and math.isnan(v)):
            return (0 if t.get("final") else 1, math.inf)
        return (0 if t.get("final") else 1, -sign * float(v))

    def num(v: Any, fmt: str) -> str:
        return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)

    params = sorted({k for t in summary["trials_table"] for k in t["params"]})
    head = ["trial", *params, "seed", "steps", spec.metric, "mean reward", "status"]
    lines = [f"**Sweep {summary['name']}** ({spec.algo} on {spec.env}): {summary['trials']} "
             f"trials, {summary['finished']} finished, {summary['stopped_early']} stopped early, "
             f"{summary['errored']} errored; {summary['wall_time_s']:.0f} s.", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for t in sorted(summary["trials_table"], key=key):
        status = "error" if t["error"] else ("finished" if t["final"] else "stopped early")
        row = [str(t["trial_id"]), *(num(t["params"].get(k), ".4g") for k in params),
               str(t["seed"]), str(t["num_timesteps"]), num(t[spec.metric], ".3f"),
               num(t["mean_reward"], ".2f"), status]
        lines.append("| " + " | ".join(row) + " |")
    if "seeds" in summary:
        s = summary["seeds"]
        lines += ["", f"Over {s['n']} seeds: {spec.metric} {num(s['mean'], '.3f')} ± "
                      f"{num(s['std'], '.3f')} (sd), 95 % interval [{num(s['ci95'][0], '.3f')}, "
                      f"{num(s['ci95'][1], '.3f')}] (Student t, {max(s['n'] - 1, 0)} dof)."]
    return "\n".join(lines)


def cli(argv: Sequence[str] | None = None, prog: str = "kkgym sweep") -> int:
    """``kkgym sweep``: 0 when at least one trial finished (or ``--check`` found the file good),
    1 when none did, 2 on a usage error."""
    try:
        args = parse_args(list(sys.argv[1:] if argv is None else argv), prog)
        if args.check:
            print(describe(*prepare(args)))
            return 0
        result = run_sweep(args)
    except (TrainError, ImportError, ValueError) as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2
    if result.summary["finished"] == 0:
        print(f"{prog}: no trial finished", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(cli(prog="python -m kkgym.training.sweep"))
