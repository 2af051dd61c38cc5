"""Copy a finished training run into a folder of policies and record it in its ``manifest.json``.

    kkgym publish runs/FallingTorus-v0__ppo__0__20250101-120000          # into kkgym/pretrained
    kkgym publish --out my-policies runs/FallingTorus-v0__ppo__0__20250101-120000

(``python -m kkgym.training.publish`` is the same command.) The folder is ``--out``, by default the
package's own ``kkgym/pretrained`` (what ``kkgym.pretrained.load`` and ``--policy pretrained``
read) when it is writable: in a checkout, publishing a policy there is how it gets shipped; in a
pip-installed package it adds the policy to that environment's kkgym (a reinstall drops it), and
where the package is read-only (a system install) ``--out`` is required. With ``--best``, the run's
best periodic-evaluation model (``best_model.zip``, kept by ``kkgym train`` by success rate) is
published instead of the final one. ``--reevaluate`` evaluates every published
policy again (after a change of the verdicts or of the dynamics) and rewrites its figures.

A policy that ships already (same algorithm and env id) is replaced only with ``--force``: without
it, the shipped and the new evaluation are shown side by side and nothing changes.

The model goes to ``OUT/{algo}-{env}.zip`` (and its VecNormalize statistics to
``{algo}-{env}.vecnormalize.pkl``), is evaluated on held-out seeded episodes (default 200 from seed
10000: training resets start at seeds 0..n_envs-1), and its manifest entry holds the env id,
algorithm, training steps and wall time, seed, hyperparameters and the evaluation figures.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from kkgym._files import read_json
from kkgym.control.evaluate import (
    HELD_OUT_EPISODES,
    HELD_OUT_SEED,
    _jsonable,
    evaluate_controllers,
)
from kkgym.control.models import PRETRAINED_DIR, VECNORMALIZE_FILE, SB3Controller
from kkgym.envs.tasks import task_for_env

EVAL_EPISODES = HELD_OUT_EPISODES
EVAL_SEED = HELD_OUT_SEED


class ReplaceRefusedError(ValueError):
    """A shipped policy of that name exists and ``force`` was not given (nothing was changed)."""


def _row(ev: dict[str, Any], key: str, scale: float = 1.0, fmt: str = "{:.3g}") -> str:
    v = ev.get(key)
    return "-" if v is None else fmt.format(scale * v)


def compare(old: dict[str, Any] | None, new: dict[str, Any]) -> str:
    """The shipped entry and the candidate side by side (markdown): evaluation and provenance."""
    def success(e: dict[str, Any]) -> str:
        ev = e["eval"]
        lo, hi = ev.get("success_ci95") or (math.nan, math.nan)
        return f"{100 * ev['success_rate']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]"

    rows = [
        ("success (95 % interval)", success),
        ("landed", lambda e: _row(e["eval"], "landed_rate", 100, "{:.1f} %")),
        ("tilt at landing, mean (deg)", lambda e: _row(e["eval"], "tilt_mean_deg")),
        ("landing speed, mean (m/s)", lambda e: _row(e["eval"], "landing_speed_mean")),
        ("return, mean", lambda e: _row(e["eval"], "return_mean")),
        ("episodes, first seed", lambda e: f"{e['eval']['episodes']}, {e['eval'].get('seed')}"),
        ("training steps", lambda e: f"{e['training_steps']:,}"),
        ("run", lambda e: f"`{e.get('run')}`"),
    ]
    head = "| | shipped | candidate |\n|---|---|---|"
    body = [f"| {label} | {f(old) if old else '(none)'} | {f(new)} |" for label, f in rows]
    return "\n".join([head, *body])


def publish(run_dir: str | Path, episodes: int = EVAL_EPISODES, seed: int = EVAL_SEED,
            dest: Path = PRETRAINED_DIR, best: bool = False, force: bool = False,
            report: Any = None) -> dict[str, Any]:
    """Publish the run's final model, or with ``best`` the best model of its periodic evaluations
    (``best_model.zip``, by success rate; see kkgym.training.sb3_trainer), with its VecNormalize
    statistics.

    The candidate is evaluated from the run folder first. When ``dest`` already ships a policy of
    the same name, the two evaluations are compared (printed to ``report``, a file, default
    stderr) and the shipped one is replaced only with ``force``; otherwise :class:`ReplaceRefusedError` is
    raised and nothing changes. The model cards in ``dest`` are regenerated from the manifest.
    """
    import kkgym.pretrained

    report = sys.stderr if report is None else report
    d = Path(run_dir)
    args = read_json(d / "args.json", "run arguments")
    status = read_json(d / "status.json", "run status")
    if status.get("state") != "finished" or not (d / "model.zip").is_file():
        raise ValueError(f"{d} is not a finished run (status {status.get('state')!r})")
    algo, env_id = args["args"]["algo"], args["args"]["env"]
    name = f"{algo}-{env_id}"
    model_file, vn_file = d / "model.zip", d / VECNORMALIZE_FILE
    steps, wall = int(status["num_timesteps"]), float(status["wall_time_s"])
    selected = None
    if best:
        rec = read_json(d / "best_model.json", "best-model record")
        model_file = d / rec["model"]
        vn_file = d / rec["vecnormalize"] if rec.get("vecnormalize") else d / "-"
        if not model_file.is_file():
            raise ValueError(f"{d} has no best model ({model_file} is missing)")
        steps, wall = int(rec["num_timesteps"]), float(rec["wall_time_s"])
        selected = {"by": "periodic evaluation success rate, then mean reward",
                    "eval_success_rate": rec["success_rate"], "eval_mean_reward": rec["mean_reward"],
                    "run_total_steps": int(status["num_timesteps"]),
                    "run_wall_time_s": round(float(status["wall_time_s"]), 1),
                    # which models were candidates: the command must repeat it to select the same
                    "eval_freq": int(args["args"]["eval_freq"]),
                    "eval_episodes": int(args["args"]["eval_episodes"])}
    vn = f"{name}.vecnormalize.pkl" if vn_file.is_file() else None
    ctrl = SB3Controller.load(algo, model_file, vecnormalize=vn_file if vn else False)
    env_kwargs = args["resolved"].get("env_kwargs") or {}
    entry = {
        "name": name, "env_id": env_id, "task": task_for_env(env_id).name, "algo": algo,
        "model": f"{name}.zip", "vecnormalize": vn,
        "training_steps": steps,
        "wall_time_s": round(wall, 1),
        "seed": args["args"]["seed"], "n_envs": args["resolved"]["n_envs"],
        "hyperparams": args["hyperparams"], "env_kwargs": args["resolved"].get("env_kwargs"),
        "versions": args.get("versions"), "run": d.name,
        "target_success": task_for_env(env_id).target_success,
        **_evaluation(ctrl, name, env_id, episodes, seed, env_kwargs),
    }
    if selected is not None:  # the best periodic evaluation's model, not the last one
        entry["selected"] = selected
    if args["args"].get("init_from"):  # started from another policy (kkgym train --init-from)
        entry["init_from"] = args["args"]["init_from"]
    manifest_path = dest / "manifest.json"
    manifest = read_json(manifest_path, "manifest") if manifest_path.is_file() else {
        "policies": []}
    old = next((p for p in manifest["policies"] if p["name"] == name), None)
    if old is not None:
        print(f"{name}: the shipped policy and this candidate\n{compare(old, entry)}", file=report)
        if not force:
            raise ReplaceRefusedError(f"{dest / name}.zip is shipped already: not replaced (compare "
                                      f"the evaluations above; pass --force to replace it)")
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(model_file, dest / f"{name}.zip")
    if vn:
        shutil.copyfile(vn_file, dest / vn)
    else:
        (dest / f"{name}.vecnormalize.pkl").unlink(missing_ok=True)
    manifest["policies"] = [p for p in manifest["policies"] if p["name"] != name] + [entry]
    manifest["policies"].sort(key=lambda p: (p["env_id"], p["algo"]))
    manifest["note"] = ("Generated by `kkgym publish RUN_DIR`; eval: held-out episodes, "
                        "reset seeds seed..seed+episodes-1.")
    manifest_path.write_text(json.dumps(manifest, indent=2) + "\n")
    kkgym.pretrained.write_cards(dest)
    return entry


def _evaluation(ctrl: Any, name: str, env_id: str, episodes: int, seed: int,
                env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """The manifest's ``eval`` (the held-out summary, with the Lyapunov exponent on a regime task)
    and ``meets_target`` of a policy."""
    ev = evaluate_controllers({name: ctrl}, env_id, episodes, seed, env_kwargs)
    s = ev.summaries[0]
    target = task_for_env(env_id).target_success
    figures = {k: v for k, v in asdict(s).items() if k not in ("controller", "task")}
    return {"eval": _jsonable(figures),
            "meets_target": None if target is None else bool(s.success_rate >= target)}


def reevaluate(episodes: int = EVAL_EPISODES, seed: int = EVAL_SEED,
               dest: Path = PRETRAINED_DIR) -> list[dict[str, Any]]:
    """Evaluate every policy of the manifest again (same held-out seeds) and rewrite its
    ``eval`` and ``meets_target``; training records are left as they are."""
    import kkgym.pretrained

    manifest_path = dest / "manifest.json"
    manifest = kkgym.pretrained.manifest(manifest_path)
    for entry in manifest["policies"]:
        ctrl = SB3Controller.load(entry["algo"], dest / str(entry["model"]))
        entry["target_success"] = task_for_env(entry["env_id"]).target_success
        entry.update(_evaluation(ctrl, entry["name"], entry["env_id"], episodes, seed,
                                 entry.get("env_kwargs") or {}))
    manifest_path.write_text(json.dumps(manifest, indent=2) + "\n")
    return list(manifest["policies"])


def default_out(folder: Path = PRETRAINED_DIR) -> Path:
    """The package's policies folder, when this process may write it (ValueError asking for
    ``--out`` otherwise)."""
    writable = os.access(folder, os.W_OK) and all(
        os.access(p, os.W_OK) for p in (folder / "manifest.json",) if p.exists())
    if not writable:
        raise ValueError(f"the package's policies folder {folder} is not writable: give the folder "
                         f"to publish into with --out DIR")
    return folder


def build_parser(prog: str = "kkgym publish") -> argparse.ArgumentParser:
    """The command line of ``kkgym publish`` (agents/*.sh recipes are checked against it)."""
    p = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir", nargs="*", help="finished run folders")
    p.add_argument("--episodes", type=int, default=EVAL_EPISODES)
    p.add_argument("--seed", type=int, default=EVAL_SEED)
    p.add_argument("--out", "--dest", dest="dest", type=Path, default=None, metavar="DIR",
                   help=f"the folder of policies to publish into (default: the package's own, "
                        f"{PRETRAINED_DIR}, when it is writable)")
    p.add_argument("--force", action="store_true",
                   help="replace a shipped policy of the same name (otherwise refused, after "
                        "showing the shipped and the new evaluation side by side)")
    p.add_argument("--best", action="store_true",
                   help="publish the run's best periodic-evaluation model (best_model.zip, by "
                        "success rate) instead of its final model")
    p.add_argument("--reevaluate", action="store_true",
                   help="evaluate every published policy again and rewrite its figures")
    return p


def main(argv: Sequence[str] | None = None, prog: str = "python -m kkgym.training.publish") -> int:
    p = build_parser(prog)
    a = p.parse_args(argv)
    if not a.run_dir and not a.reevaluate:
        p.error("give run folders to publish, or --reevaluate")
    try:
        if a.dest is None:
            a.dest = default_out()
        if a.reevaluate:
            for e in reevaluate(a.episodes, a.seed, a.dest):
                ev = e["eval"]
                lam = ("" if not ev.get("lyapunov_episodes") else
                       f", lambda {ev['lyapunov_median']:.3f} {ev['lyapunov_ci95']} /s")
                print(f"{e['name']}: success {100 * ev['success_rate']:.1f} % on "
                      f"{ev['episodes']} episodes{lam}; meets target: {e['meets_target']}")
        for d in a.run_dir:
            e = publish(d, a.episodes, a.seed, dest=a.dest, best=a.best, force=a.force)
            ev = e["eval"]
            lo, hi = ev["success_ci95"]
            print(f"{e['name']}: {e['training_steps']} steps, {e['wall_time_s']} s; success "
                  f"{100 * ev['success_rate']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}] on "
                  f"{ev['episodes']} episodes")
    except ValueError as err:
        print(f"{prog}: error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
