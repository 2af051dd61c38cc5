"""The trained policies that ship with kkgym, and their model cards.

    import kkgym.pretrained
    kkgym.pretrained.list()                                   # what ships: env id, algorithm, success
    policy = kkgym.pretrained.load("FallingTorus-v0", algo="ppo")
    action, _ = policy.predict(obs, deterministic=True)       # raw observations in, actions in [-1, 1]
    print(kkgym.pretrained.card("FallingTorus-v0", "ppo"))   # the model card (markdown)

The files are package data of kkgym (this folder): ``{algo}-{env_id}.zip`` (a stable-baselines3 model,
loadable with plain ``PPO.load`` too), ``{algo}-{env_id}.vecnormalize.pkl`` (the observation
statistics of training, applied by :func:`load`), ``{algo}-{env_id}.md`` (the model card, generated
from ``manifest.json`` by :func:`write_cards`) and ``manifest.json`` (how each was trained and how it
evaluates: written by ``kkgym publish``). Loading needs the ``train`` extra
(``pip install "kkgym[train]"``: stable-baselines3 and torch).

The evaluation tables of docs/baselines.md and the README's headline table are written by
:mod:`kkgym.pretrained.tables`: ``python -m kkgym.pretrained --tables docs/baselines.md`` (evaluates
every policy beside its task's heuristics) and ``--headline README.md`` (from the manifest and those
tables, evaluating nothing).
"""

from __future__ import annotations

import builtins
import json
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from kkgym.control.models import SB3Controller

#: The folder of the shipped files.
FOLDER = Path(__file__).resolve().parent
MANIFEST = FOLDER / "manifest.json"


@dataclass(frozen=True)
class Policy:
    """One shipped policy, as the manifest records it."""

    name: str
    """``{algo}-{env_id}``"""
    env_id: str
    task: str
    algo: str
    model: Path
    """the SB3 model archive"""
    vecnormalize: Path | None
    """its observation statistics (None: trained without VecNormalize)"""
    card: Path
    """its model card (markdown)"""
    success_rate: float
    """on the held-out episodes of the manifest's evaluation"""
    success_ci95: tuple[float, float]
    episodes: int
    training_steps: int
    entry: Mapping[str, Any]
    """the whole manifest entry"""


def manifest(path: Path = MANIFEST) -> dict[str, Any]:
    """The manifest (``{"policies": [...], "note": ...}``); ValueError naming the file if unreadable."""
    try:
        m = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ValueError(f"pretrained manifest {path} is missing or corrupt: {err}") from None
    if not isinstance(m, dict) or not isinstance(m.get("policies"), builtins.list):
        raise ValueError(f"pretrained manifest {path} has no 'policies' list")
    return m


def _policy(entry: Mapping[str, Any], folder: Path) -> Policy:
    ev = entry.get("eval") or {}
    ci = ev.get("success_ci95") or (math.nan, math.nan)
    vn = entry.get("vecnormalize")
    return Policy(
        name=str(entry["name"]), env_id=str(entry["env_id"]), task=str(entry["task"]),
        algo=str(entry["algo"]), model=folder / str(entry["model"]),
        vecnormalize=folder / str(vn) if vn else None, card=folder / f"{entry['name']}.md",
        success_rate=float(ev.get("success_rate", math.nan)),
        success_ci95=(float(ci[0]), float(ci[1])), episodes=int(ev.get("episodes", 0)),
        training_steps=int(entry.get("training_steps", 0)), entry=entry,
    )


def list(env_id: str | None = None, algo: str | None = None) -> builtins.list[Policy]:
    """The shipped policies (of ``env_id`` and/or ``algo`` if given), in manifest order."""
    out = [_policy(e, FOLDER) for e in manifest()["policies"]]
    return [p for p in out if (env_id is None or p.env_id == env_id)
            and (algo is None or p.algo == algo.lower())]


def find(env_id: str = "FallingTorus-v0", algo: str = "ppo") -> Policy:
    """The shipped policy of ``env_id`` and ``algo``; ValueError listing what ships otherwise."""
    found = list(env_id, algo)
    if not found:
        have = ", ".join(f"{p.env_id} ({p.algo})" for p in list()) or "none"
        raise ValueError(f"no pretrained {algo!r} policy for {env_id!r}; shipped: {have}")
    return found[0]


def load(env_id: str = "FallingTorus-v0", algo: str = "ppo") -> SB3Controller:
    """The shipped policy of ``env_id`` and ``algo`` as a controller
    (:class:`kkgym.control.models.SB3Controller`): ``predict(obs, state=None, episode_start=None,
    deterministic=True) -> (action, state)`` on raw observations (13,) or (N, 13), which it
    normalises with the training statistics; actions float32 in [-1, 1].

    Raises ValueError when nothing ships for that pair, ImportError naming the extra without
    stable-baselines3.
    """
    from kkgym.control.models import SB3Controller

    p = find(env_id, algo)
    ctrl = SB3Controller.load(p.algo, p.model, vecnormalize=p.vecnormalize or False)
    ctrl.name = f"{p.algo} (pretrained)"
    return ctrl


def card(env_id: str = "FallingTorus-v0", algo: str = "ppo") -> str:
    """The model card of a shipped policy (markdown)."""
    return model_card(find(env_id, algo).entry)


# ----- model cards -------------------------------------------------------------------------------
def _task_line(name: str) -> str:
    """The task's own one-line statement (:attr:`TaskSpec.success_text`), or its name for a task
    this kkgym does not register."""
    from kkgym.envs.tasks import get_task

    try:
        return get_task(name).success_text
    except ValueError:
        return name


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def _pct(v: Any) -> str:
    """A fraction as a percentage with one decimal ("-" when missing)."""
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{100 * float(v):.1f}"


def _count(v: Any) -> str:
    return f"{v:,}" if isinstance(v, int) else "-"


def train_command(entry: Mapping[str, Any]) -> str:
    """The command that trained the policy: the manifest's ``train_command`` when
    ``kkgym.training.publish`` recorded it, else the one its recorded arguments imply."""
    if entry.get("train_command"):
        return str(entry["train_command"])
    cmd = f"kkgym train --algo {entry['algo']} --env {entry['env_id']} --seed {entry['seed']}"
    # The run's length, when it was not the hyperparameter file's n_timesteps: SB3 stops at the
    # first rollout boundary past the total, so the recorded step count reproduces the same run.
    sel = entry.get("selected") or {}
    total = int(sel.get("run_total_steps") or entry.get("training_steps") or 0)
    planned = float((entry.get("hyperparams") or {}).get("n_timesteps") or 0)
    rollout = int((entry.get("hyperparams") or {}).get("n_steps") or 1) * int(entry.get("n_envs") or 1)
    if total and abs(total - planned) >= rollout:
        cmd += f" --total-timesteps {total}"
    # The best periodic evaluation depends on when and on how many episodes the run evaluated
    # (recorded by kkgym publish --best since 2026-12-17; kkgym train's defaults otherwise).
    if sel.get("eval_freq") not in (None, _TRAIN_EVAL_FREQ):
        cmd += f" --eval-freq {sel['eval_freq']}"
    if sel.get("eval_episodes") not in (None, _TRAIN_EVAL_EPISODES):
        cmd += f" --eval-episodes {sel['eval_episodes']}"
    if entry.get("env_kwargs"):
        cmd += f" --env-kwargs '{json.dumps(entry['env_kwargs'])}'"
    return cmd


#: kkgym train's defaults of --eval-freq and --eval-episodes (tests/agents/test_pretrained_loader.py checks
#: them against kkgym.training.sb3_trainer.Args).
_TRAIN_EVAL_FREQ = 100_000
_TRAIN_EVAL_EPISODES = 32


def publish_command(entry: Mapping[str, Any]) -> str:
    """The command that published it (``--best``: the run's best periodic evaluation)."""
    best = " --best" if entry.get("selected") else ""
    return f"kkgym publish{best} runs/{entry.get('run', '<run>')}"


def model_card(entry: Mapping[str, Any]) -> str:
    """A model card (markdown) for a manifest entry: task, use, training (command, budget,
    hyperparameters), evaluation with its 95 % interval, versions."""
    name, env_id, algo = entry["name"], entry["env_id"], entry["algo"]
    ev = entry.get("eval") or {}
    lines = [
        f"# {name}",
        "",
        "_Generated from `kkgym/pretrained/manifest.json` by `python -m kkgym.pretrained --cards`; "
        "do not edit._",
        "",
        f"A {algo.upper()} policy (stable-baselines3) for **{env_id}**: "
        f"{_task_line(entry.get('task', ''))}.",
        "",
        "## Use",
        "",
        "```python",
        "import gymnasium as gym",
        "import kkgym.pretrained",
        "",
        f'policy = kkgym.pretrained.load("{env_id}", algo="{algo}")',
        f'env = gym.make("{env_id}")',
        "obs, info = env.reset(seed=0)",
        "action, _ = policy.predict(obs, deterministic=True)",
        "```",
        "",
        f"Or `kkgym watch {env_id} --policy pretrained --algo {algo}` (add `--gif out.gif` to record "
        f"it), `kkgym evaluate {env_id} --policy pretrained --algo {algo}`. The archive "
        f"`{entry['model']}` loads with plain `{algo.upper()}.load`; "
        + (f"its observations must then be normalised with the statistics in "
           f"`{entry['vecnormalize']}` (`VecNormalize.load`), which `kkgym.pretrained.load` applies."
           if entry.get("vecnormalize") else "it was trained without observation normalisation.")
        + (" Both files are pickles, which run code when they are loaded: load them only from a "
           "source you trust (these ship inside kkgym)." if entry.get("vecnormalize") else
           " It is a pickle, which runs code when it is loaded: load it only from a source you "
           "trust (this one ships inside kkgym)."),
        "",
        "## Training",
        "",
        "```bash",
        train_command(entry),
        publish_command(entry),
        "```",
        "",
        f"The recipe `agents/{entry['name']}.sh` of a kkgym checkout runs these two commands from "
        f"nothing (publishing into a scratch folder) and records this run.",
        "",
        "| | |",
        "|---|---|",
        f"| budget | {_count(entry.get('training_steps'))} environment steps in "
        f"{_fmt(entry.get('wall_time_s'), 4)} s of wall time, {entry.get('n_envs', '-')} parallel "
        f"envs |",
    ]
    sel = entry.get("selected")
    if sel:
        lines.append(
            f"| selection | the best periodic evaluation of the run ({sel.get('by', '')}: "
            f"{_fmt(100 * float(sel.get('eval_success_rate', math.nan)), 3)} % success), out of "
            f"{_count(sel.get('run_total_steps'))} steps in {_fmt(sel.get('run_wall_time_s'), 4)} s |")
    if entry.get("init_from"):
        lines.append(f"| started from | `{entry['init_from']}` |")
    lines += [
        f"| seed | {entry.get('seed', '-')} |",
        f"| env arguments | `{json.dumps(entry.get('env_kwargs') or {})}` (beyond the registration's) |",
        f"| run | `{entry.get('run', '-')}` |",
        "",
        f"Hyperparameters (the `{env_id}` entry of `kkgym/training/hyperparams/{algo}.yml` as it was "
        f"read):",
        "",
        "| key | value |",
        "|---|---|",
    ]
    for k, v in (entry.get("hyperparams") or {}).items():
        lines.append(f"| `{k}` | `{v}` |")
    n, seed = ev.get("episodes"), ev.get("seed")
    lo, hi = (ev.get("success_ci95") or [math.nan, math.nan])[:2]
    lines += [
        "",
        "## Evaluation",
        "",
        f"{n} held-out episodes, reset seeds {seed}…{(seed or 0) + (n or 0) - 1} (training resets "
        f"use seeds from 0, periodic evaluations from 1 000 000), deterministic actions:",
        "",
        "| figure | value |",
        "|---|---|",
        f"| success (95 % Wilson interval) | {_pct(ev.get('success_rate'))} % "
        f"[{_pct(lo)}, {_pct(hi)}] |",
    ]
    if entry.get("target_success") is not None:
        target = 100 * float(entry["target_success"])
        meets = entry.get("meets_target")
        meets = (ev.get("success_rate", 0.0) >= entry["target_success"]) if meets is None else meets
        lines.append(f"| target | {target:g} % ({'met' if meets else '**not met**'}) |")
    rows = [
        ("landed", "landed_rate", 100, " %"),
        ("tilt at landing (mean ± std)", ("tilt_mean_deg", "tilt_std_deg"), 1, "°"),
        ("landing speed (mean ± std)", ("landing_speed_mean", "landing_speed_std"), 1, " m/s"),
        ("effort ⟨\\|a\\|²⟩ (mean ± std)", ("effort_mean", "effort_std"), 1, ""),
        ("fall time (mean ± std)", ("fall_time_mean", "fall_time_std"), 1, " s"),
        ("return (mean ± std)", ("return_mean", "return_std"), 1, ""),
    ]
    for label, key, scale, unit in rows:
        if isinstance(key, tuple):
            m, s = ev.get(key[0]), ev.get(key[1])
            if m is None:
                continue
            lines.append(f"| {label} | {_fmt(m, 3)} ± {_fmt(s, 2)}{unit} |")
        elif ev.get(key) is not None:
            lines.append(f"| {label} | {_fmt(scale * ev[key], 4)}{unit} |")
    if ev.get("regimes"):
        regimes = ", ".join(f"{r} {100 * f:.1f} %" for r, f in ev["regimes"].items())
        lines.append(f"| regimes named by the classifier | {regimes} |")
    if ev.get("lyapunov_median") is not None:
        ci = ev.get("lyapunov_ci95") or (None, None)
        lines.append(f"| largest Lyapunov exponent (median, 95 % interval) | "
                     f"{_fmt(ev['lyapunov_median'])} [{_fmt(ci[0])}, {_fmt(ci[1])}] /s |")
    versions = entry.get("versions") or {}
    lines += [
        "",
        "## Versions",
        "",
        "Trained with " + ", ".join(f"{k} {v}" for k, v in versions.items()) + ".",
        "",
        "## Limits",
        "",
        f"Evaluated only on {env_id} with its registered arguments; any other torus, disturbance or "
        f"time step is outside what it was trained and checked on. See docs/baselines.md.",
        "",
    ]
    return "\n".join(lines)


def write_cards(folder: Path = FOLDER, check: bool = False) -> builtins.list[Path]:
    """Write (or with ``check``, compare) every policy's model card beside its archive; returns
    the cards written, or with ``check`` those that are missing or differ."""
    out = []
    for entry in manifest(folder / "manifest.json")["policies"]:
        path = folder / f"{entry['name']}.md"
        text = model_card(entry)
        if check:
            if not path.is_file() or path.read_text() != text:
                out.append(path)
            continue
        path.write_text(text)
        out.append(path)
    return out


def main(argv: builtins.list[str] | None = None) -> int:
    import argparse

    from kkgym._cli_help import HelpFormatter

    ap = argparse.ArgumentParser(
        prog="python -m kkgym.pretrained", formatter_class=HelpFormatter,
        description="List the shipped policies, regenerate their cards, or write their tables: "
                    "--tables evaluates every policy beside its task's heuristics on held-out "
                    "episodes (docs/baselines.md); --headline writes the README's one-row-per-id "
                    "table from the manifest and those tables, evaluating nothing.")
    ap.add_argument("--cards", action="store_true", help="rewrite every model card from the manifest")
    ap.add_argument("--check", action="store_true", help="exit 1 if a model card is out of date")
    ap.add_argument("--tables", nargs="+", default=None, metavar="FILE",
                    help="evaluate once and write the evaluation tables between the eval-table "
                         "markers of each FILE (docs/baselines.md)")
    ap.add_argument("--episodes", type=int, default=None,
                    help="with --tables: episodes per controller (default 200)")
    ap.add_argument("--seed", type=int, default=None,
                    help="with --tables: episode k is reset with seed + k (default 10000, held out)")
    ap.add_argument("--lyapunov-episodes", type=int, default=None, metavar="N",
                    help="with --tables: Lyapunov exponent on the first N episodes (default: all "
                         "of them on a regime task, none on land-flat)")
    ap.add_argument("--headline", nargs="+", default=None, metavar="FILE",
                    help="write the headline table between the headline markers of each FILE "
                         "(README.md), from the manifest and the --baselines tables")
    ap.add_argument("--baselines", default=None, metavar="FILE",
                    help="with --headline: the page whose evaluation tables give the heuristics' "
                         "figures (default: the checkout's docs/baselines.md)")
    a = ap.parse_args(argv)
    if a.tables or a.headline:
        from kkgym.pretrained import tables

        try:
            ok = True
            if a.tables:
                ok = tables.update_tables(
                    a.tables, tables.HELD_OUT_EPISODES if a.episodes is None else a.episodes,
                    tables.HELD_OUT_SEED if a.seed is None else a.seed, verbose=True,
                    lyapunov_episodes=a.lyapunov_episodes)
            if a.headline:
                ok = tables.update_headline(a.headline, a.baselines or tables.BASELINES_MD) and ok
        except (ValueError, ImportError, OSError) as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        return 0 if ok else 1
    if a.cards or a.check:
        paths = write_cards(check=a.check)
        for path in paths:
            print(("out of date: " if a.check else "wrote ") + str(path))
        return 1 if a.check and paths else 0
    for p in list():
        print(f"{p.env_id:26s} {p.algo:4s} success {100 * p.success_rate:5.1f} % "
              f"[{100 * p.success_ci95[0]:.1f}, {100 * p.success_ci95[1]:.1f}] on {p.episodes} episodes")
    return 0


__all__ = ["FOLDER", "Policy", "card", "find", "list", "load", "manifest", "model_card",
           "write_cards"]
