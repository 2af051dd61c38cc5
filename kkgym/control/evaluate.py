"""Evaluate controllers (heuristics or trained SB3 models) on any kkgym task, paired by seed.

Episode k of every controller is reset with seed ``seed + k``, so all controllers face the same
initial states (and, the disturbance being drawn from the env's seeded generator, the same
disturbance as long as the episode lasts): differences between rows of the table are paired.

Command line::

    python -m kkgym.control.evaluate --task FallingTorus-v0 --controllers zero random pd \\
        ppo:runs/<run>/model.zip --episodes 200 --out results/
    python -m kkgym.control.evaluate --plot runs/<run>       # learning curve -> runs/<run>/learning_curve.png

Episode k is reset with seed 10000 + k unless ``--seed`` says otherwise: the held-out seeds of the
shipped policies' tables (``python -m kkgym.pretrained --tables``) and the model cards (training
resets start at 0, its periodic evaluations at 1000000), so a trained policy is not scored on the
starts it learned from.

A controller spec is a heuristic name (``zero``, ``random``, ``pd``, ``sinusoidal``, ``rotating``,
``chaotic``), optionally with constructor arguments (``pd:kp=5,kd=2``), or ``algo:path`` for a saved
SB3 model (``ppo``, ``sac``, ``td3``, ``a2c``); VecNormalize statistics saved with the model
(``<stem>.vecnormalize.pkl`` or ``vecnormalize.pkl`` beside it, or the RL Zoo's
``<env_id>/vecnormalize.pkl``) are applied to its observations, and a model trained on normalised
observations whose statistics are missing is an error. The task may be ``MODULE:ID``, an id that
importing MODULE registers.
``rllib:PATH`` is an RLlib PPO run folder or algorithm checkpoint (:mod:`kkgym.training.rllib`).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import sys
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from kkgym.control import heuristics
from kkgym.control.env_ids import check_env_id, env_construction, make_gym_vector_env
from kkgym.control.models import Algo, SB3Controller
from kkgym.envs.tasks import task_for_env
from kkgym.regimes import LyapunovResult, lyapunov_exponents, median_interval

#: The controller spec of an RLlib policy (``rllib:RUN_OR_CHECKPOINT``, :mod:`kkgym.training.rllib`).
RLLIB = "rllib"
#: Normal quantile of a two-sided 95 % interval.
Z95 = 1.959963984540054
#: Largest batch the evaluator steps at once (episodes beyond it reuse finished rows).
MAX_BATCH = 256
#: Smallest Lyapunov exponent counted as chaos, 1/s: over the 55 s after a regime task's release
#: transient, 0.05 /s is under three e-foldings, and a neutral direction whose separation grows
#: algebraically (as t: log(60 / 5) / 55 s = 0.045 /s) gets this close. Zero torque: 0.005 /s.
MIN_CHAOTIC_EXPONENT = 0.05
#: Held-out episodes: the shipped policies' evaluations (manifest, model cards,
#: :mod:`kkgym.pretrained.tables`), a training run's final table and ``kkgym evaluate``'s default,
#: since training resets start at seeds 0..n_envs-1 and the periodic evaluations at 1_000_000.
HELD_OUT_EPISODES = 200
HELD_OUT_SEED = 10_000


# ----- episodes ----------------------------------------------------------------------------------
@dataclass
class Episode:
    """One evaluated episode. Landing figures are None when the torus did not land.

    ``success`` is the task's: landed flat (``info["success"]``) on the land-flat task; on a regime
    task, the classifier called the path the task's regime (``info["regime"]``).
    """

    index: int
    seed: int
    success: bool
    landed: bool
    truncated: bool
    steps: int
    episode_return: float
    effort: float  # mean |a|^2 per step, a the clipped action in [-1, 1]^3
    tilt_at_landing_deg: float | None = None
    landing_speed: float | None = None  # m/s
    fall_time: float | None = None  # s
    regime: str | None = None
    numerical_error: bool = False
    lyapunov: float | None = None  # 1/s, the episode's finite-time largest Lyapunov exponent
    lyapunov_stderr: float | None = None  # 1/s

    @property
    def sensitive(self) -> bool:
        """Whether the episode shows sensitive dependence: its Lyapunov exponent exceeds 0 by more
        than 1.96 standard errors, and reaches MIN_CHAOTIC_EXPONENT."""
        return (self.lyapunov is not None and self.lyapunov_stderr is not None
                and math.isfinite(self.lyapunov) and math.isfinite(self.lyapunov_stderr)
                and self.lyapunov - Z95 * self.lyapunov_stderr > 0.0
                and self.lyapunov >= MIN_CHAOTIC_EXPONENT)


def _info_at(infos: Mapping[str, Any], key: str, i: Any) -> Any:
    """infos[key][i] if the vector env set it for row i (Gymnasium's ``_key`` mask), else None."""
    if key not in infos:
        return None
    mask = infos.get("_" + key)
    if mask is not None and not bool(mask[i]):
        return None
    v = infos[key][i]
    return v.item() if isinstance(v, np.generic) else v


def run_episodes(
    controller: Any,
    env_id: str,
    episodes: int,
    seed: int = 0,
    env_kwargs: Mapping[str, Any] | None = None,
    batch: int | None = None,
) -> list[Episode]:
    """Run ``episodes`` episodes of ``controller`` on ``env_id``; episode k is reset with seed
    ``seed + k``. Episodes run side by side in one vector env of ``batch`` rows (default:
    min(episodes, 256)); a finished row is reset with the next seed, so the results do not depend on
    the batch size (except for stochastic controllers, whose draws are shared by the rows).
    """
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    n = int(min(episodes, batch or MAX_BATCH))
    venv: Any = make_gym_vector_env(env_id, n, env_kwargs)
    try:
        obs, _ = venv.reset(seed=[seed + k for k in range(n)])
        row_ep = np.arange(n)
        next_k = n
        active = np.ones(n, dtype=bool)
        starts = np.ones(n, dtype=bool)
        steps = np.zeros(n, dtype=np.int64)
        effort = np.zeros(n)
        ret = np.zeros(n)
        state: Any = None
        out: list[Episode] = []
        while active.any():
            action, state = controller.predict(obs, state=state, episode_start=starts,
                                               deterministic=True)
            a = np.clip(np.asarray(action, dtype=np.float32).reshape(n, -1), -1.0, 1.0)
            a[~active] = 0.0
            obs, rewards, term, trunc, infos = venv.step(a)
            starts = np.zeros(n, dtype=bool)
            steps += active
            effort += np.where(active, np.sum(a.astype(np.float64) ** 2, axis=1), 0.0)
            ret += np.where(active, rewards, 0.0)
            done = (term | trunc) & active
            if not done.any():
                continue
            for i in np.flatnonzero(done):
                k = int(row_ep[i])
                landed = _info_at(infos, "landed", i)
                regime = _info_at(infos, "regime", i) or None
                # The task's own success (kkgym's envs report it as is_success, SB3's name).
                ok = bool(_info_at(infos, "is_success" if "is_success" in infos else "success", i)
                          or False)
                out.append(Episode(
                    index=k, seed=seed + k, success=ok,
                    landed=bool(term[i]) if landed is None else bool(landed),
                    truncated=bool(trunc[i] and not term[i]),
                    steps=int(steps[i]), episode_return=float(ret[i]),
                    effort=float(effort[i] / max(steps[i], 1)),
                    tilt_at_landing_deg=_opt_float(_info_at(infos, "tilt_at_landing_deg", i)),
                    landing_speed=_opt_float(_info_at(infos, "landing_speed", i)),
                    fall_time=_opt_float(_info_at(infos, "fall_time", i)),
                    regime=regime,
                    numerical_error=bool(_info_at(infos, "numerical_error", i) or False),
                ))
            again = done & (next_k + np.cumsum(done) - 1 < episodes)
            active &= ~(done & ~again)
            if again.any():
                rows = np.flatnonzero(again)
                seeds: list[int | None] = [None] * n
                for i in rows:
                    row_ep[i] = next_k
                    seeds[i] = seed + next_k
                    next_k += 1
                obs, _ = venv.reset(seed=seeds, options={"reset_mask": again.copy()})
                starts = again.copy()
                steps[rows] = 0
                effort[rows] = 0.0
                ret[rows] = 0.0
    finally:
        venv.close()
    out.sort(key=lambda e: e.index)
    return out


def lyapunov_env_factory(env_id: str, env_kwargs: Mapping[str, Any] | None = None) -> Any:
    """A function making single envs of ``env_id`` for the twin runs of
    :func:`kkgym.regimes.lyapunov_exponents`: the task's dynamics, observations, episode length
    and time limit, with the land-flat task's bookkeeping (no path record, no classification at
    the end, which the twins do not need and which would cost more than their steps; the task
    changes only rewards and infos)."""
    kwargs, steps, native = env_construction(env_id, env_kwargs)
    if not native:
        import gymnasium as gym

        return lambda: gym.make(env_id, **dict(env_kwargs or {}))
    from gymnasium.wrappers import TimeLimit

    from kkgym.envs import FallingTorusEnv

    kwargs = {**kwargs, "task": "land_flat"}
    return lambda: TimeLimit(FallingTorusEnv(**kwargs), steps) if steps else FallingTorusEnv(**kwargs)


def measure_lyapunov(controller: Any, env_id: str, episodes: int, seed: int = 0,
                     env_kwargs: Mapping[str, Any] | None = None) -> list[LyapunovResult]:
    """The largest finite-time Lyapunov exponent of ``controller`` on episodes k = 0..episodes-1
    (reset seeds ``seed + k``, as :func:`run_episodes`), by twin runs with renormalisation with the
    defaults of :func:`kkgym.regimes.lyapunov_exponents` (perturbation 1e-4 of the torus's
    gravitational scales, renormalised every 0.5 s, accumulated after the 5 s release transient),
    MAX_BATCH episodes side by side."""
    make_env = lyapunov_env_factory(env_id, env_kwargs)
    out: list[LyapunovResult] = []
    for lo in range(0, episodes, MAX_BATCH):
        seeds = [seed + k for k in range(lo, min(episodes, lo + MAX_BATCH))]
        out += lyapunov_exponents(controller, make_env, seeds)
    return out


def target_regime(env_id: str, env_kwargs: Mapping[str, Any] | None = None) -> str | None:
    """The regime ``env_id``'s task asks for (``"zigzag"`` for FallingTorusZigzag-v0), None for a
    task that is not classified (land-flat): the task's own answer (:attr:`TaskSpec.regime`)."""
    return task_for_env(env_id, env_kwargs).regime


def _opt_float(v: Any) -> float | None:
    return None if v is None else float(v)


# ----- summaries ---------------------------------------------------------------------------------
def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % by default; ``z`` is the normal
    quantile of the two-sided level), by scipy (``binomtest(k, n).proportion_ci(method="wilson")``);
    (0, 1) when there are no trials."""
    if n <= 0:
        return (0.0, 1.0)
    from scipy.stats import binomtest

    ci = binomtest(int(successes), int(n)).proportion_ci(
        confidence_level=math.erf(z / math.sqrt(2.0)), method="wilson")
    return (float(ci.low), float(ci.high))


@dataclass
class Summary:
    """Aggregate figures of one controller on one task (NaN where no episode landed)."""

    controller: str
    task: str
    episodes: int
    seed: int
    success_rate: float
    success_ci95: tuple[float, float]
    landed_rate: float
    tilt_mean_deg: float
    tilt_std_deg: float
    tilt_median_deg: float
    landing_speed_mean: float
    landing_speed_std: float
    effort_mean: float
    effort_std: float
    fall_time_mean: float
    fall_time_std: float
    return_mean: float
    return_std: float
    regimes: dict[str, float] = field(default_factory=dict)
    #: Lyapunov exponents (1/s) of the episodes measured (NaN if none): their median and its
    #: distribution-free 95 % interval, how many, and the share whose exponent exceeds 0 by more
    #: than 1.96 of its standard error.
    lyapunov_episodes: int = 0
    lyapunov_median: float = math.nan
    lyapunov_ci95: tuple[float, float] = (math.nan, math.nan)
    lyapunov_positive_rate: float = math.nan
    #: Chaotic task: the share of the measured episodes whose path is chaotic in every window AND
    #: whose exponent is positive beyond its uncertainty (NaN elsewhere).
    chaos_confirmed_rate: float = math.nan

    @property
    def induces_chaos(self) -> bool:
        """Chaotic in every window in >= 90 % of the episodes, a median Lyapunov exponent of at
        least MIN_CHAOTIC_EXPONENT and its 95 % interval above 0 (issue #14's targets)."""
        return (self.regimes.get("chaotic", 0.0) >= 0.9 and math.isfinite(self.lyapunov_ci95[0])
                and self.lyapunov_ci95[0] > 0.0 and self.lyapunov_median >= MIN_CHAOTIC_EXPONENT)


def _stats(xs: Sequence[float | None]) -> tuple[float, float, float]:
    v = np.array([x for x in xs if x is not None], dtype=np.float64)
    if v.size == 0:
        return (math.nan, math.nan, math.nan)
    return (float(v.mean()), float(v.std()), float(np.median(v)))


def summarize(name: str, task: str, episodes: Sequence[Episode], seed: int) -> Summary:
    n = len(episodes)
    k = sum(e.success for e in episodes)
    tilt = _stats([e.tilt_at_landing_deg for e in episodes])
    speed = _stats([e.landing_speed for e in episodes])
    eff = _stats([e.effort for e in episodes])
    fall = _stats([e.fall_time for e in episodes])
    rets = _stats([e.episode_return for e in episodes])
    counts = Counter(e.regime for e in episodes if e.regime)
    measured = [e for e in episodes if e.lyapunov is not None and math.isfinite(e.lyapunov)]
    lam_med, lam_lo, lam_hi = median_interval([float(e.lyapunov) for e in measured
                                               if e.lyapunov is not None])
    m = len(measured)
    lyap: dict[str, Any] = {
        "lyapunov_episodes": m, "lyapunov_median": lam_med, "lyapunov_ci95": (lam_lo, lam_hi),
        "lyapunov_positive_rate": sum(e.sensitive for e in measured) / m if m else math.nan,
        "chaos_confirmed_rate": (sum(e.sensitive and e.regime == "chaotic" for e in measured) / m
                                 if m and _target_or_none(task) == "chaotic" else math.nan),
    }
    return Summary(
        controller=name, task=task, episodes=n, seed=seed,
        success_rate=k / n if n else math.nan, success_ci95=wilson_interval(k, n),
        landed_rate=sum(e.landed for e in episodes) / n if n else math.nan,
        tilt_mean_deg=tilt[0], tilt_std_deg=tilt[1], tilt_median_deg=tilt[2],
        landing_speed_mean=speed[0], landing_speed_std=speed[1],
        effort_mean=eff[0], effort_std=eff[1],
        fall_time_mean=fall[0], fall_time_std=fall[1],
        return_mean=rets[0], return_std=rets[1],
        regimes={r: c / n for r, c in sorted(counts.items())}, **lyap,
    )


def _target_or_none(env_id: str) -> str | None:
    try:
        return target_regime(env_id)
    except ValueError:  # not a registered id (a summary built by hand)
        return None


def _pm(m: float, s: float, digits: int) -> str:
    return "-" if math.isnan(m) else f"{m:.{digits}f} ± {s:.{digits}f}"


def _lyapunov_cell(s: Summary) -> str:
    if not s.lyapunov_episodes:
        return "-"
    lo, hi = s.lyapunov_ci95
    return f"{s.lyapunov_median:.3f} [{lo:.3f}, {hi:.3f}]"


def markdown_table(summaries: Sequence[Summary]) -> str:
    """One row per controller: success with its 95 % Wilson interval, landing figures, effort."""
    with_regimes = any(s.regimes for s in summaries)
    with_lyapunov = any(s.lyapunov_episodes for s in summaries)
    with_confirmed = any(math.isfinite(s.chaos_confirmed_rate) for s in summaries)
    head = ["controller", "success (95 % CI)", "tilt at landing °", "median tilt °",
            "landing speed m/s", "effort ⟨\\|a\\|²⟩", "fall time s", "return"]
    if with_regimes:
        head.append("regimes")
    if with_lyapunov:
        head.append("λ 1/s, median [95 % CI]")
    if with_confirmed:
        head.append("chaotic and λ > 0")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in summaries:
        lo, hi = s.success_ci95
        row = [
            f"`{s.controller}`",
            f"{100 * s.success_rate:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]",
            _pm(s.tilt_mean_deg, s.tilt_std_deg, 1),
            "-" if math.isnan(s.tilt_median_deg) else f"{s.tilt_median_deg:.1f}",
            _pm(s.landing_speed_mean, s.landing_speed_std, 3),
            _pm(s.effort_mean, s.effort_std, 3),
            _pm(s.fall_time_mean, s.fall_time_std, 2),
            _pm(s.return_mean, s.return_std, 2),
        ]
        if with_regimes:
            row.append(", ".join(f"{r} {100 * f:.0f} %" for r, f in s.regimes.items()) or "-")
        if with_lyapunov:
            row.append(_lyapunov_cell(s))
        if with_confirmed:
            c = s.chaos_confirmed_rate
            row.append("-" if not math.isfinite(c) else f"{100 * c:.1f} %")
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def table_caption(task: str, episodes: int, seed: int) -> str:
    target = _target_or_none(task)  # None also for an id not registered (a table built by hand)
    what = (f"success: the path is classified `{target}` in each third after the 5 s release "
            f"transient; λ: the closed loop's largest finite-time Lyapunov exponent (twin runs)"
            + ("; chaotic and λ > 0: both on the same episode, λ beyond 1.96 standard errors and "
               "≥ 0.05 /s" if target == "chaotic" else "") if target else
            "success: tilt ≤ 5° at contact")
    return (f"**{task}**: {episodes} episodes per controller, reset seeds {seed}…"
            f"{seed + episodes - 1} (the same for every controller); {what}.")


# ----- controllers -------------------------------------------------------------------------------
def _parse_value(text: str) -> Any:
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text.lower(), text)


def controller_label(spec: str) -> str:
    """A short name for a controller spec (``ppo:runs/x/model.zip`` -> ``ppo:x``,
    ``ppo:runs/x/best_model.zip`` -> ``ppo:x/best``)."""
    name, _, arg = spec.partition(":")
    if name.lower() == RLLIB and arg:
        return f"rllib:{Path(arg).name}"
    if name.lower() in {a.value for a in Algo} and arg:
        p = Path(arg)
        stem = p.name[:-4] if p.name.endswith(".zip") else p.name
        short = {"model": p.parent.name, "best_model": f"{p.parent.name}/best"}.get(stem, stem)
        return f"{name.lower()}:{short}"
    return spec


def controller_labels(specs: Sequence[str]) -> list[str]:
    """:func:`controller_label` of each spec, or the spec itself where two short names collide
    (two runs' ``model.zip`` in folders of the same name), so that no row replaces another."""
    short = [controller_label(s) for s in specs]
    return [s if short.count(x) > 1 else x for s, x in zip(specs, short, strict=True)]


def make_controller(spec: str, env_id: str, seed: int = 0,
                    env_kwargs: Mapping[str, Any] | None = None) -> Any:
    """A controller from a spec (see the module docstring). Open-loop heuristics get the task's
    ``control_dt``; ``random`` gets ``seed`` unless the spec gives one."""
    name, _, arg = spec.partition(":")
    if name.lower() in {a.value for a in Algo}:
        if not arg:
            raise ValueError(f"controller {spec!r}: give the model file, as {name}:PATH")
        return SB3Controller.load(name.lower(), arg)
    if name.lower() == RLLIB:
        if not arg:
            raise ValueError(f"controller {spec!r}: give the run or checkpoint folder, as "
                             f"rllib:PATH")
        from kkgym.control.rllib_policy import RLlibController  # the scale extra

        return RLlibController.load(arg)
    kwargs: dict[str, Any] = {}
    if arg:
        for item in arg.split(","):
            key, eq, value = item.partition("=")
            if not eq:
                raise ValueError(f"controller {spec!r}: arguments are key=value, got {item!r}")
            kwargs[key.strip()] = _parse_value(value.strip())
    h = heuristics.Heuristic(name) if name in {x.value for x in heuristics.Heuristic} else None
    if h is None:
        valid = ", ".join([x.value for x in heuristics.Heuristic] + [f"{a.value}:PATH" for a in Algo]
                          + ["rllib:PATH"])
        raise ValueError(f"unknown controller {spec!r}; valid: {valid}")
    if h is heuristics.Heuristic.RANDOM:
        kwargs.setdefault("seed", seed)
    if h in (heuristics.Heuristic.SINUSOIDAL, heuristics.Heuristic.ROTATING, heuristics.Heuristic.CHAOTIC,
             heuristics.Heuristic.ZIGZAG_TILT, heuristics.Heuristic.SWING, heuristics.Heuristic.CHAOTIC_TILT,
             heuristics.Heuristic.CHAOTIFYING_TILT):
        kw, _, _ = env_construction(env_id, env_kwargs)
        kwargs.setdefault("control_dt", float(kw.get("control_dt", 0.025)))
    try:
        return heuristics.make_heuristic(h, **kwargs)
    except TypeError as err:
        raise ValueError(f"controller {spec!r}: {err}") from None


def heuristics_for(env_id: str, env_kwargs: Mapping[str, Any] | None = None) -> tuple[str, ...]:
    """The controller specs of the heuristics shown beside trained policies on ``env_id``'s task:
    the task's own (:attr:`TaskSpec.heuristics`), ``("zero",)`` for a task that names none."""
    return task_for_env(env_id, env_kwargs).heuristics or ("zero",)


# ----- evaluation of a set of controllers ---------------------------------------------------------
@dataclass
class Evaluation:
    """Every controller's episodes and summary on one task."""

    task: str
    episodes: int
    seed: int
    env_kwargs: dict[str, Any]
    summaries: list[Summary]
    records: dict[str, list[Episode]]

    def markdown(self) -> str:
        return table_caption(self.task, self.episodes, self.seed) + "\n\n" + markdown_table(
            self.summaries)

    def to_json(self) -> dict[str, Any]:
        return {
            "task": self.task, "episodes": self.episodes, "seed": self.seed,
            "env_kwargs": self.env_kwargs, "paired_seeds": f"episode k: reset seed {self.seed} + k",
            "summaries": [asdict(s) for s in self.summaries],
            "episodes_by_controller": {k: [asdict(e) for e in v] for k, v in self.records.items()},
        }

    def write(self, out_dir: str | Path, stem: str = "evaluation") -> list[Path]:
        """Write ``{stem}.md``, ``{stem}.json``, ``{stem}.csv`` (the table) and
        ``{stem}_episodes.csv`` (one row per controller and episode)."""
        d = Path(out_dir)
        d.mkdir(parents=True, exist_ok=True)
        paths = [d / f"{stem}.md", d / f"{stem}.json", d / f"{stem}.csv", d / f"{stem}_episodes.csv"]
        paths[0].write_text(self.markdown() + "\n")
        paths[1].write_text(json.dumps(_jsonable(self.to_json()), indent=2) + "\n")
        with paths[2].open("w", newline="") as f:
            w = csv.writer(f)
            pairs = ("success_ci95", "lyapunov_ci95", "regimes")
            cols = [k for k in asdict(self.summaries[0]) if k not in pairs]
            w.writerow([*cols, "success_ci95_low", "success_ci95_high", "lyapunov_ci95_low",
                        "lyapunov_ci95_high", "regimes"])
            for s in self.summaries:
                row = asdict(s)
                w.writerow([row[c] for c in cols] + [*s.success_ci95, *s.lyapunov_ci95,
                                                     json.dumps(s.regimes)])
        with paths[3].open("w", newline="") as f:
            w = csv.writer(f)
            cols = list(Episode.__dataclass_fields__)
            w.writerow(["controller", *cols])
            for name, eps in self.records.items():
                for e in eps:
                    row = asdict(e)
                    w.writerow([name] + ["" if row[c] is None else row[c] for c in cols])
        return paths


def _jsonable(x: Any) -> Any:
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x


def evaluate_controllers(
    controllers: Mapping[str, Any] | Sequence[str],
    env_id: str,
    episodes: int = 100,
    seed: int = HELD_OUT_SEED,
    env_kwargs: Mapping[str, Any] | None = None,
    verbose: bool = False,
    lyapunov_episodes: int | None = None,
) -> Evaluation:
    """Evaluate each controller (a name -> controller mapping, or specs for
    :func:`make_controller`) on the same seeded episodes of ``env_id``.

    On a regime task the largest Lyapunov exponent is measured too (:func:`measure_lyapunov`),
    on the first ``lyapunov_episodes`` episodes (default: all of them on a regime task, none on
    land-flat; 0 turns it off)."""
    check_env_id(env_id)
    if lyapunov_episodes is None:
        lyapunov_episodes = episodes if target_regime(env_id, env_kwargs) else 0
    if isinstance(lyapunov_episodes, bool) or not isinstance(lyapunov_episodes, (int, np.integer)) \
            or not 0 <= lyapunov_episodes <= episodes:
        raise ValueError(f"lyapunov_episodes must be an integer in [0, episodes={episodes}], got "
                         f"{lyapunov_episodes!r}")
    if not isinstance(controllers, Mapping):
        specs = list(controllers)
        controllers = {label: make_controller(s, env_id, seed, env_kwargs)
                       for label, s in zip(controller_labels(specs), specs, strict=True)}
    summaries, records = [], {}
    for name, ctrl in controllers.items():
        eps = run_episodes(ctrl, env_id, episodes, seed, env_kwargs)
        if lyapunov_episodes:
            for e, r in zip(eps, measure_lyapunov(ctrl, env_id, int(lyapunov_episodes), seed,
                                                  env_kwargs), strict=False):
                e.lyapunov, e.lyapunov_stderr = r.exponent, r.stderr
        records[name] = eps
        summaries.append(summarize(name, env_id, eps, seed))
        if verbose:
            s = summaries[-1]
            lam = "" if not s.lyapunov_episodes else f", lambda {_lyapunov_cell(s)} /s"
            print(f"  {name}: success {100 * s.success_rate:.1f} %{lam}", file=sys.stderr)
    return Evaluation(task=env_id, episodes=episodes, seed=seed,
                      env_kwargs=dict(env_kwargs or {}), summaries=summaries, records=records)


# ----- learning curves ---------------------------------------------------------------------------
def _monitor_files(run_dir: Path) -> list[Path]:
    return sorted(run_dir.glob("**/*.monitor.csv"))


def load_learning_curve(run_dir: str | Path) -> dict[str, np.ndarray]:
    """Training-episode figures from a run folder: ``timesteps``, ``return``, ``success`` from the
    monitor files (one per training session; resumed sessions continue the count) and, if
    present, ``eval_timesteps``, ``eval_return`` (mean), ``eval_success`` from evaluations.npz."""
    d = Path(run_dir)
    steps, rets, succ = [], [], []
    for f in _monitor_files(d):
        with f.open() as fh:
            first = fh.readline()
            header = json.loads(first[1:]) if first.startswith("#") else {}
            rows = list(csv.DictReader(fh))
        m = re.search(r"_(\d+)\.monitor\.csv$", f.name)  # train.py names them by start step
        start = int(header.get("start_timesteps") or (m.group(1) if m else 0))
        acc = start
        for r in rows:
            acc += int(float(r["l"]))
            steps.append(acc)
            rets.append(float(r["r"]))
            succ.append(_as_rate(r.get("is_success")))
    out: dict[str, np.ndarray] = {}
    if steps:
        order = np.argsort(steps, kind="stable")
        out["timesteps"] = np.asarray(steps)[order]
        out["return"] = np.asarray(rets)[order]
        out["success"] = np.asarray(succ)[order]
    ts, er, es = [], [], []
    for f in sorted(d.glob("**/evaluations.npz")):  # one per training session
        with np.load(f) as data:
            ts.append(data["timesteps"])
            er.append(data["results"].mean(axis=1))
            if "successes" in data and data["successes"].size:
                es.append(data["successes"].mean(axis=1))
    if ts:
        t = np.concatenate(ts)
        order = np.argsort(t, kind="stable")
        out["eval_timesteps"] = t[order]
        out["eval_return"] = np.concatenate(er)[order]
        if len(es) == len(ts):
            out["eval_success"] = np.concatenate(es)[order]
    if not out:
        raise ValueError(f"{d} has no monitor files (*.monitor.csv) nor evaluations.npz")
    return out


def _as_rate(v: str | None) -> float:
    """A monitor CSV's is_success cell ("True", "False", "1", "0.0", or empty) as 1, 0 or NaN."""
    if v is None or v == "":
        return math.nan
    low = v.strip().lower()
    if low in ("true", "false"):
        return float(low == "true")
    return float(low)


def plot_learning_curve(run_dir: str | Path, out: str | Path | None = None,
                        window: int = 100) -> Path:
    """Plot return and success against timesteps (rolling mean over ``window`` training episodes,
    and the periodic evaluations) to a PNG; returns its path (default run_dir/learning_curve.png)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as err:
        raise ImportError('plotting needs matplotlib: pip install "kkgym[plots]"') from err
    d = Path(run_dir)
    c = load_learning_curve(d)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.8))
    if "timesteps" in c:
        w = max(1, min(window, len(c["return"]) // 5 or 1))
        k = np.ones(w) / w
        t = c["timesteps"][w - 1:]
        ax1.plot(c["timesteps"], c["return"], ".", ms=1, alpha=0.2, color="C0")
        ax1.plot(t, np.convolve(c["return"], k, "valid"), color="C0", label=f"training (mean of {w})")
        if np.isfinite(c["success"]).any():
            ax2.plot(t, np.convolve(np.nan_to_num(c["success"]), k, "valid"), color="C0",
                     label="training")
    if "eval_timesteps" in c:
        ax1.plot(c["eval_timesteps"], c["eval_return"], "o-", color="C1", label="evaluation")
        if "eval_success" in c:
            ax2.plot(c["eval_timesteps"], c["eval_success"], "o-", color="C1", label="evaluation")
    ax1.set(xlabel="timesteps", ylabel="episode return", title=d.name[:60])
    ax2.set(xlabel="timesteps", ylabel="success rate", ylim=(-0.02, 1.02))
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    path = Path(out) if out is not None else d / "learning_curve.png"
    if path.suffix != ".png":
        path = path / "learning_curve.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


# ----- command line ------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    from kkgym._cli_help import HelpFormatter

    p = argparse.ArgumentParser(
        prog="python -m kkgym.control.evaluate", description=__doc__.split("\n\n")[0],
        formatter_class=HelpFormatter)
    p.add_argument("--task", default="FallingTorus-v0",
                   help="registered env id, or MODULE:ID for one that importing MODULE registers")
    p.add_argument("--controllers", nargs="+", default=None,
                   help="controller specs: heuristic names (zero random pd ...) or algo:PATH "
                        "(default: the task's heuristics)")
    p.add_argument("--episodes", type=int, default=100,
                   help="episodes per controller")
    p.add_argument("--seed", type=int, default=HELD_OUT_SEED,
                   help="episode k is reset with seed + k (held-out seeds by default, as in the "
                        "shipped policies' tables and model cards; training uses 0, 1, ...)")
    p.add_argument("--env-kwargs", type=json.loads, default={},
                   help='JSON of env arguments, e.g. \'{"disturbance": 0.0}\' (default: none)')
    p.add_argument("--lyapunov-episodes", type=int, default=None, metavar="N",
                   help="measure the largest Lyapunov exponent on the first N episodes (default: "
                        "all of them on a regime task, none on land-flat; 0: off)")
    p.add_argument("--out", default=None, help="folder for evaluation.{md,json,csv}")
    p.add_argument("--plot", default=None, metavar="RUN_DIR",
                   help="plot the learning curve of a run folder to PNG (to --out or the run folder)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.plot:
            print(plot_learning_curve(args.plot, args.out))
            return 0
        specs = args.controllers or list(heuristics_for(args.task, args.env_kwargs))
        ev = evaluate_controllers(specs, args.task, args.episodes, args.seed, args.env_kwargs,
                                  verbose=True, lyapunov_episodes=args.lyapunov_episodes)
    except (ValueError, ImportError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(ev.markdown())
    if args.out:
        for path in ev.write(args.out):
            print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
