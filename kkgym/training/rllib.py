"""PPO on RLlib over kkgym's native vector env: one training, experience collected on many cores.

    kkgym train --backend rllib --env FallingTorus-v0                  # 2 env runners on a local Ray
    kkgym train --backend rllib --env FallingTorus-v0 --address auto   # on a running cluster
    python -m kkgym.training.rllib --env FallingTorus-v0               # the same command
    kkgym evaluate FallingTorus-v0 --policy pd rllib:runs/<run>        # the run beside a heuristic

Each kkgym id is registered with RLlib (:func:`register_rllib_envs`) under its own name, by a
creator that returns a :class:`kkgym.envs.FallingTorusVectorEnv`: every env runner steps its
``num_envs_per_env_runner`` tori with one compiled call per step (RLlib's
``gym_env_vectorize_mode="vector_entry_point"``), not a Gymnasium ``SyncVectorEnv`` of single envs.
Hyperparameters come from the package's ``kkgym/training/hyperparams/rllib_ppo.yml`` (keyed by env
id; one section per ``PPOConfig`` method). A trained policy answers the project's ``predict()`` protocol
(:class:`RLlibController`), so :mod:`kkgym.control.evaluate` tables it beside every other controller.

A run folder ``runs/{env}__rllib-ppo__{seed}__{timestamp}/`` holds ``args.json``,
``status.json``, ``progress.csv`` (one row per training iteration), ``checkpoint/`` (RLlib's
algorithm checkpoint, the latest), ``best_checkpoint/`` (the best periodic evaluation's, by
success rate then mean reward, as the SB3 trainer keeps its best model), ``evaluations.json`` and
the final ``evaluation.{md,json,csv}``; the options, the run folder, its files, resuming and the
final table are those of :mod:`kkgym.training.options` and :mod:`kkgym.training.runs`, shared with
the SB3 trainer. Exit status: 0 when done, 130/143 after SIGINT/SIGTERM (a checkpoint was
written: continue with ``--resume RUN_DIR``), 2 on a usage error.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import shutil
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from kkgym import _files
from kkgym.control import env_ids
from kkgym.control.rllib_policy import CHECKPOINT, RLlibController
from kkgym.training import options, runs, zoo_format
from kkgym.training.options import RunOptions
from kkgym.training.runs import TrainError

HYPERPARAMS_FILE = zoo_format.HYPERPARAMS_DIR / "rllib_ppo.yml"
#: Sections of an entry of the hyperparameter file, each given to the PPOConfig method of its name
#: (``model`` to ``rl_module(model_config=DefaultModelConfig(**model))``).
SECTIONS = ("env_runners", "training", "model")
BEST_CHECKPOINT = "best_checkpoint"
#: Episodes of the periodic evaluations start at this seed (+ the run's seed), as in the SB3 trainer.
EVAL_SEED_OFFSET = 1_000_000


# ----- environments ------------------------------------------------------------------------------
class VectorEnvCreator:
    """RLlib's env creator for one kkgym id: ``creator(env_config)`` with ``env_config["num_envs"]``
    (RLlib's vector entry point) returns the native vector env of that many rows; without it, one
    single env (for ``gym_env_vectorize_mode="sync"``). The rest of ``env_config`` are env
    arguments over the registration's. A plain class, so Ray pickles it to every env runner."""

    def __init__(self, env_id: str) -> None:
        self.env_id = env_id

    def __call__(self, env_config: Mapping[str, Any]) -> Any:
        import gymnasium as gym

        import kkgym  # noqa: F401  (registers the ids in this worker process)

        cfg = dict(env_config)
        num_envs = cfg.pop("num_envs", None)
        # An env runner holds one CPU (num_cpus_per_env_runner): numba's threads would only
        # contend with it, and they reset torch's thread count (see env_ids.keep_torch_threads).
        parallel = cfg.pop("parallel", False)
        kwargs, steps, native = env_ids.env_construction(self.env_id, cfg)
        if num_envs is None:
            return gym.make(self.env_id, **cfg)
        if not native:
            raise ValueError(f"{self.env_id!r} has no native vector env; use "
                             f"gym_env_vectorize_mode='sync'")
        from kkgym.envs.vector import FallingTorusVectorEnv

        venv = FallingTorusVectorEnv(num_envs=int(num_envs), max_episode_steps=steps,
                                     parallel=parallel, **kwargs)
        return DisjointSeeds(venv, int(getattr(env_config, "worker_index", 0)))


def _vector_wrapper_base() -> type:
    import gymnasium as gym

    return gym.vector.VectorWrapper


class DisjointSeeds(_vector_wrapper_base()):  # type: ignore[misc]
    """Give each env runner's rows their own seeds. RLlib resets runner w's vector env with the int
    ``seed + w``, which a Gymnasium vector env spreads over its rows as ``seed + w + i``: runners 1
    and 2 would then share all but one of their episodes. This maps that int to ``seed + w * n``,
    so row i of runner w starts from ``seed + w * n + i``."""

    def __init__(self, env: Any, worker_index: int) -> None:
        super().__init__(env)
        self.worker_index = worker_index

    def reset(self, *, seed: Any = None, options: Any = None) -> Any:
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            seed = int(seed) + self.worker_index * (self.num_envs - 1)
        return self.env.reset(seed=seed, options=options)


def register_rllib_envs() -> list[str]:
    """Register every kkgym id with RLlib (Ray Tune's registry) under its own name; returns them.
    Call it in the driver before building an algorithm (Ray sends the registry to the workers)."""
    from ray.tune.registry import register_env

    import kkgym

    for env_id in kkgym.ENV_IDS:
        register_env(env_id, VectorEnvCreator(env_id))
    return list(kkgym.ENV_IDS)


class SuccessLogger:
    """RLlib ``on_episode_end`` callback: log each ended episode's task success (``kkgym/success``:
    landed flat, or on a regime task the classifier naming ``regime``) and, when it landed, its
    tilt, as means over the last 100 episodes. A plain class, so Ray pickles it to the runners."""

    def __init__(self, regime: str | None = None) -> None:
        self.regime = regime

    def __call__(self, *, episode: Any, metrics_logger: Any = None, **kwargs: Any) -> None:
        info = episode.get_infos(-1) or {}
        if metrics_logger is None or "success" not in info:
            return
        ok = info.get("regime") == self.regime if self.regime else bool(info["success"])
        metrics_logger.log_value("kkgym/success", float(ok), reduce="mean", window=100)
        if info.get("landed", True) and info.get("tilt_at_landing_deg") is not None:
            metrics_logger.log_value("kkgym/tilt_at_landing_deg",
                                     float(info["tilt_at_landing_deg"]), reduce="mean",
                                     window=100)


# ----- hyperparameters ---------------------------------------------------------------------------
@dataclass
class RLlibHyperparams:
    """One entry of ``rllib_ppo.yml``."""

    n_timesteps: int
    normalize_obs: bool
    env_runners: dict[str, Any]
    training: dict[str, Any]
    model: dict[str, Any]
    raw: dict[str, Any] = field(default_factory=dict)


def load_rllib_hyperparams(path: str | Path, env_id: str) -> RLlibHyperparams:
    """The entry for ``env_id``; ValueError naming the file and key on anything unexpected."""
    p = Path(path)
    data = _files.read_yaml(p, "RLlib hyperparameter file")
    key = zoo_format.entry_key(data, env_id)
    if key is None:
        keys = sorted(data) if isinstance(data, dict) else []
        raise ValueError(f"RLlib hyperparameter file {p} has no entry for {env_id!r} "
                         f"(entries: {keys})")
    entry = dict(data[key])
    bad = sorted(set(entry) - {"n_timesteps", "normalize_obs", *SECTIONS})
    if bad:
        raise ValueError(f"{p}[{env_id}]: unknown key(s) {bad}; valid: n_timesteps, "
                         f"normalize_obs, {', '.join(SECTIONS)}")
    for s in SECTIONS:
        if not isinstance(entry.get(s, {}), dict):
            raise ValueError(f"{p}[{env_id}]: {s} must be a mapping, got {entry[s]!r}")
    try:
        n = int(float(entry["n_timesteps"]))
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"{p}[{env_id}]: n_timesteps must be a number, got "
                         f"{entry.get('n_timesteps')!r}") from None
    return RLlibHyperparams(n_timesteps=n, normalize_obs=bool(entry.get("normalize_obs", True)),
                            env_runners=dict(entry.get("env_runners") or {}),
                            training=dict(entry.get("training") or {}),
                            model=dict(entry.get("model") or {}), raw=entry)


def build_config(env_id: str, hp: RLlibHyperparams, *, num_env_runners: int | None = None,
                 num_envs_per_env_runner: int | None = None, seed: int | None = 0,
                 env_kwargs: Mapping[str, Any] | None = None) -> Any:
    """The ``PPOConfig`` of a run: ``env_id`` on the native vector env, the file's sections, the
    success-logging callback, and (if ``normalize_obs``) RLlib's MeanStdFilter on observations."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    from kkgym.envs.tasks import task_for_env

    env_ids.check_env_id(env_id)
    register_rllib_envs()
    runners = dict(hp.env_runners)
    if num_env_runners is not None:
        if num_env_runners < 0:
            raise ValueError(f"num_env_runners must be >= 0, got {num_env_runners}")
        runners["num_env_runners"] = num_env_runners
    if num_envs_per_env_runner is not None:
        if num_envs_per_env_runner < 1:
            raise ValueError(f"num_envs_per_env_runner must be >= 1, got {num_envs_per_env_runner}")
        runners["num_envs_per_env_runner"] = num_envs_per_env_runner
    runners.setdefault("num_cpus_per_env_runner", 1)
    runners["gym_env_vectorize_mode"] = "vector_entry_point"
    if hp.normalize_obs:
        runners["env_to_module_connector"] = _mean_std_filter
    config = (
        PPOConfig()
        .environment(env_id, env_config=dict(env_kwargs or {}))
        .framework("torch")
        .env_runners(**runners)
        .training(**hp.training)
        .rl_module(model_config=DefaultModelConfig(**hp.model))
        .learners(num_learners=0)
        .callbacks(on_episode_end=SuccessLogger(task_for_env(env_id, env_kwargs).regime))
        .debugging(seed=seed)
    )
    return config


def _mean_std_filter(env: Any = None, spaces: Any = None, device: Any = None) -> Any:
    from ray.rllib.connectors.env_to_module import MeanStdFilter

    return MeanStdFilter()


# ----- training ----------------------------------------------------------------------------------
@dataclass
class Args(RunOptions):
    """RLlib options"""

    num_env_runners: int | None = None
    """env runners (Ray actors, one CPU each) collecting experience (default: the file's)"""
    num_envs_per_env_runner: int | None = None
    """tori per env runner, stepped by one compiled call (default: the file's); runner w's row i
    starts from seed + w n + i"""
    address: str | None = None
    """Ray cluster to join (default: $RAY_ADDRESS; none: start a local Ray)"""
    num_cpus: int | None = None
    """CPUs of the local Ray (default: the machine's)"""
    object_store_mb: int | None = None
    """object store of the local Ray, MiB (default: Ray's)"""
    verbose: int = 1
    """0: quiet; 1: a line per 10 iterations; 2: a line per iteration"""

    RESUME_OVERRIDES: ClassVar[tuple[str, ...]] = ("address", "num_cpus", "object_store_mb",
                                                   "threads", "verbose", "resume")


#: The algorithm's part of a run folder's name: ``{env}__rllib-ppo__{seed}__{timestamp}``.
RUN_ALGO = "rllib-ppo"
#: Packages whose versions args.json records.
VERSIONED = ("kkgym", "gymnasium", "ray", "torch", "numpy")


def build_parser(prog: str = "kkgym train --backend rllib") -> argparse.ArgumentParser:
    return options.build_parser_for(Args, prog=prog, description=__doc__.split("\n\n")[0], helps={
        "hyperparams": f"RLlib hyperparameter file (default: {HYPERPARAMS_FILE})",
        "run_dir": f"the run folder (default: RUNS_ROOT/{{env}}__{RUN_ALGO}__{{seed}}__{{timestamp}})",
        "seed": "seed of the module, the learner and the environments"})


@dataclass
class RLlibRunResult:
    """What :func:`run` returns."""

    run_dir: Path
    checkpoint: Path
    num_timesteps: int
    total_timesteps: int
    wall_time_s: float
    interrupted: bool
    evaluation: dict[str, Any] | None = None
    iterations: int = 0
    signal: str | None = None  # "SIGINT" or "SIGTERM" when interrupted


def _save(algo: Any, target: Path) -> Path:
    """Write an algorithm checkpoint to ``target``, replacing the old one only once complete."""
    return runs.atomic_replace_dir(target, lambda tmp: algo.save_to_path(str(tmp.resolve())))


def _steps(result: Mapping[str, Any]) -> int:
    from ray.rllib.utils.metrics import ENV_RUNNER_RESULTS, NUM_ENV_STEPS_SAMPLED_LIFETIME

    env = result.get(ENV_RUNNER_RESULTS, {})
    return int(env.get(NUM_ENV_STEPS_SAMPLED_LIFETIME, result.get(NUM_ENV_STEPS_SAMPLED_LIFETIME, 0)))


def _row(result: Mapping[str, Any], steps: int, wall: float, fps: float) -> dict[str, Any]:
    env = result.get("env_runners", {})
    return {"iteration": int(result.get("training_iteration", 0)), "num_timesteps": steps,
            "wall_time_s": round(wall, 2), "fps": round(fps, 1),
            "episode_return_mean": env.get("episode_return_mean"),
            "episode_len_mean": env.get("episode_len_mean"),
            "success_rate": env.get("kkgym/success"),
            "tilt_at_landing_deg": env.get("kkgym/tilt_at_landing_deg")}


def run(args: Args, *, given: set[str] | None = None,
        command: list[str] | None = None) -> RLlibRunResult:
    """Train (or, with ``args.resume``, resume) PPO on RLlib as ``args`` say; return where
    everything went. ``given`` and ``command``: as :func:`kkgym.training.sb3_trainer.run`'s."""
    from kkgym.training.cluster import ray_session

    args = dataclasses.replace(args)
    if given is None:
        given = options.given_fields(args)
    if command is None:
        command = ["kkgym", "train", "--backend", "rllib", *options.to_argv(args)]
    if args.resume:
        run_dir = Path(args.resume)
        args, saved = runs.load_resume_args(Args, run_dir, args, given)
        args.resume = str(run_dir)
        if not (run_dir / CHECKPOINT).is_dir():
            raise TrainError(f"cannot resume {run_dir}: it has no {CHECKPOINT}/ folder")
        try:
            hp = load_rllib_hyperparams(args.hyperparams or HYPERPARAMS_FILE, args.env)
            total = int(saved["resolved"]["total_timesteps"])
        except (ValueError, KeyError, TypeError) as err:
            raise TrainError(f"cannot resume {run_dir}: {err!r}") from None
    else:
        try:
            env_ids.check_env_id(args.env)
            hp = load_rllib_hyperparams(args.hyperparams or HYPERPARAMS_FILE, args.env)
        except ValueError as err:
            raise TrainError(str(err)) from None
        total = int(args.total_timesteps if args.total_timesteps is not None else hp.n_timesteps)
        if total < 1:
            raise TrainError(f"total_timesteps must be >= 1, got {total}")
        run_dir = runs.new_run_dir(args.run_dir, args.runs_root, args.env, RUN_ALGO, args.seed)
        run_dir.mkdir(parents=True, exist_ok=True)
        args.run_dir = str(run_dir)
    run_dir = run_dir.resolve()

    import torch

    torch.set_num_threads(max(1, args.threads))
    try:
        config = build_config(args.env, hp, num_env_runners=args.num_env_runners,
                              num_envs_per_env_runner=args.num_envs_per_env_runner,
                              seed=args.seed, env_kwargs=args.env_kwargs)
    except (ValueError, TypeError) as err:
        raise TrainError(f"RLlib configuration: {err}") from None
    if not args.resume:
        runs.write_args(run_dir, args, {
            "total_timesteps": total, "num_env_runners": config.num_env_runners,
            "num_envs_per_env_runner": config.num_envs_per_env_runner,
            "train_batch_size_per_learner": config.train_batch_size_per_learner,
            "hyperparams_file": str(args.hyperparams or HYPERPARAMS_FILE)},
            hp.raw, runs.versions(*VERSIONED), command)

    with ray_session(args.address, args.num_cpus, args.object_store_mb) as resources:
        need = config.num_env_runners * config.num_cpus_per_env_runner
        if need > resources.get("CPU", 0):
            raise TrainError(f"{config.num_env_runners} env runners need {need} CPUs; the Ray "
                             f"cluster has {resources.get('CPU', 0):g}: pass --num-env-runners or "
                             f"--num-cpus")
        return _train(args, config, run_dir, total)


def main(argv: Sequence[str] | None = None) -> RLlibRunResult:
    """Train (or resume) PPO on RLlib as the command line says: :func:`run` of the parsed
    :class:`Args`."""
    args, given = options.parse_args_for(Args, build_parser(), argv)
    command = [sys.executable, *sys.argv] if argv is None else [
        "kkgym", "train", "--backend", "rllib", *argv]
    return run(args, given=given, command=command)


def _train(args: Args, config: Any, run_dir: Path, total: int) -> RLlibRunResult:
    from kkgym.control.evaluate import run_episodes, summarize

    if args.resume:
        from ray.rllib.algorithms.algorithm import Algorithm

        algo = Algorithm.from_checkpoint(str(run_dir / CHECKPOINT))
    else:
        algo = config.build_algo()
    status = runs.run_status(run_dir) if args.resume else {}
    prior_wall = float(status.get("wall_time_s", 0.0))
    evals_path = run_dir / "evaluations.json"
    evals: list[dict[str, Any]] = json.loads(evals_path.read_text()) if evals_path.is_file() else []
    best = max(evals, key=_eval_key) if evals else None
    steps = int(status.get("num_timesteps", 0))
    last_eval = steps if args.resume else 0
    last_ckpt = steps
    t0 = time.time()
    prog_new = not (run_dir / "progress.csv").exists()
    stop = runs.StopFlag()
    interrupted = False
    iterations = 0
    print(f"training rllib ppo on {args.env}: {run_dir} (steps {steps} -> {total}, "
          f"{config.num_env_runners} env runners x {config.num_envs_per_env_runner} envs)",
          flush=True)
    runs.write_status(run_dir, "training", num_timesteps=steps, total_timesteps=total,
                      wall_time_s=prior_wall)
    try:
        with (run_dir / "progress.csv").open("a", newline="") as prog, stop.installed():
            writer: Any = None
            while steps < total and not stop:
                t_it = time.time()
                before = steps
                try:
                    result = algo.train()
                except KeyboardInterrupt:  # a second Ctrl-C, in the middle of an iteration
                    interrupted = True
                    break
                iterations += 1
                steps = _steps(result)
                row = _row(result, steps, prior_wall + time.time() - t0,
                           (steps - before) / max(time.time() - t_it, 1e-9))
                if writer is None:
                    writer = csv.DictWriter(prog, fieldnames=list(row))
                    if prog_new:
                        writer.writeheader()
                writer.writerow(row)
                prog.flush()
                if args.verbose >= 2 or (args.verbose and iterations % 10 == 1):
                    print(_progress_line(row), flush=True)
                if args.eval_freq > 0 and steps - last_eval >= args.eval_freq:
                    last_eval = steps
                    _save(algo, run_dir / CHECKPOINT)
                    last_ckpt = steps
                    ctrl = RLlibController.load(run_dir / CHECKPOINT)
                    eps = run_episodes(ctrl, args.env, args.eval_episodes,
                                       args.seed + EVAL_SEED_OFFSET, args.env_kwargs)
                    s = summarize("rllib", args.env, eps, args.seed + EVAL_SEED_OFFSET)
                    rec = {"num_timesteps": steps, "wall_time_s": row["wall_time_s"],
                           "success_rate": s.success_rate, "mean_reward": s.return_mean}
                    evals.append(rec)
                    runs.atomic_write_json(evals_path, evals)
                    print(f"eval at {steps} steps: success {100 * s.success_rate:.1f} %, "
                          f"return {s.return_mean:.2f}", flush=True)
                    if best is None or _eval_key(rec) > _eval_key(best):
                        best = rec
                        runs.atomic_replace_dir(run_dir / BEST_CHECKPOINT, lambda tmp: shutil.copytree(
                            run_dir / CHECKPOINT, tmp))
                        runs.atomic_write_json(run_dir / "best_checkpoint.json", best)
                elif args.checkpoint_freq > 0 and steps - last_ckpt >= args.checkpoint_freq:
                    _save(algo, run_dir / CHECKPOINT)
                    last_ckpt = steps
        interrupted = interrupted or bool(stop)
        _save(algo, run_dir / CHECKPOINT)
    finally:
        algo.stop()
    wall = prior_wall + time.time() - t0
    sig = (stop.name or "SIGINT") if interrupted else None
    runs.write_status(run_dir, "interrupted" if interrupted else "finished", num_timesteps=steps,
                      total_timesteps=total, wall_time_s=wall,
                      **({"signal": sig} if interrupted else {}))
    if interrupted:
        print(f"stopped at {steps} steps; checkpoint {run_dir / CHECKPOINT}; continue with "
              f"kkgym train --backend rllib --resume {run_dir}", file=sys.stderr, flush=True)
        return RLlibRunResult(run_dir, run_dir / CHECKPOINT, steps, total, wall, True,
                              iterations=iterations, signal=sig)
    print(f"trained {steps} steps in {wall:.0f} s -> {run_dir / CHECKPOINT}", flush=True)
    evaluation = None
    if args.final_eval_episodes > 0:
        ctrls: dict[str, Any] = {"rllib ppo (this run)": RLlibController.load(run_dir / CHECKPOINT)}
        if best is not None and best["num_timesteps"] != steps:
            ctrls[f"rllib ppo (best, {best['num_timesteps']} steps)"] = RLlibController.load(
                run_dir / BEST_CHECKPOINT)
        evaluation = runs.final_evaluation(
            run_dir, args.env, args.env_kwargs, args.final_eval_episodes, ctrls,
            compare=args.compare, training={"num_timesteps": steps, "wall_time_s": wall,
                                            "backend": "rllib"})
    return RLlibRunResult(run_dir, run_dir / CHECKPOINT, steps, total, wall, False, evaluation,
                          iterations)


def _eval_key(rec: Mapping[str, Any]) -> tuple[float, float]:
    """The SB3 trainer's order of evaluations: success rate, then mean reward."""
    return runs.eval_key(rec.get("success_rate"), rec["mean_reward"])


def _progress_line(row: Mapping[str, Any]) -> str:
    def f(v: Any, fmt: str) -> str:
        return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)

    return (f"iter {row['iteration']:4d}  steps {row['num_timesteps']:>9d}  "
            f"{row['fps']:8.0f} steps/s  return {f(row['episode_return_mean'], '7.2f')}  "
            f"success {f(row['success_rate'], '.2f')}  tilt {f(row['tilt_at_landing_deg'], '.1f')}°")


def cli(argv: Sequence[str] | None = None, prog: str = "kkgym train --backend rllib") -> int:
    """The command: exit status 0, 130/143 after SIGINT/SIGTERM (a checkpoint was written), 2 on
    a usage error."""
    return runs.run_command(Args, build_parser(prog), run, argv, prog)


if __name__ == "__main__":
    sys.exit(cli(prog="python -m kkgym.training.rllib"))
