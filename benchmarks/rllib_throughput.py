"""Rollout throughput of PPO on RLlib (1 and 2 env runners) against SB3 on kkgym's SB3 adapter.

    python benchmarks/rllib_throughput.py [--repeats 2] [--iterations 3] [--doc docs/scale.md]

The same task (FallingTorus-v0), the same 64 tori in all (SB3: one FallingTorusSB3VecEnv of 64;
RLlib: 1 runner of 64, or 2 runners of 32, each a FallingTorusVectorEnv), the same network (two
64-unit tanh layers) and 4096 steps per PPO update (kkgym/training/hyperparams/ppo.yml and
rllib_ppo.yml), measured in one process one after the other:

- **rollout** env-steps/s: steps collected over the time spent collecting them. SB3: between its
  callback's ``_on_rollout_start`` and ``_on_rollout_end`` (stepping, policy inference, buffer);
  RLlib: one ``synchronous_parallel_sample`` of a train batch after each timed update, as PPO's
  ``training_step`` calls it (runner actors stepping, running their connector pipelines and
  inferring in parallel, episodes sent back to the driver);
- **training** env-steps/s: steps over the whole iteration or update, gradient steps included (one
  learner, in the driver, 1 torch thread, for both).

Ratios are against the SB3 adapter measured in the same run; each figure is the best of
``--repeats`` (the machine is shared: note its load, printed with the results). A local Ray with
the machine's cores is started once. Results go to ``results/rllib_throughput.json``; ``--doc``
rewrites the table between ``<!-- rllib-bench:start -->`` and ``<!-- rllib-bench:end -->``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

ENV = "FallingTorus-v0"
TOTAL_ENVS = 64


def sb3_throughput(iterations: int) -> dict[str, float]:
    """SB3 PPO (ppo.yml's land-flat entry) on the adapter: rollout and training env-steps/s."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize

    from kkgym.control import env_ids, models
    from kkgym.training import zoo_format

    torch.set_num_threads(1)
    hp = zoo_format.load_hyperparams(zoo_format.default_hyperparams_file(models.Algo.PPO), ENV,
                                 models.Algo.PPO)
    venv = VecNormalize(env_ids.keep_torch_threads(env_ids.make_sb3_env(ENV, TOTAL_ENVS, 0)),
                        gamma=hp.algo_kwargs["gamma"], **(hp.normalize or {}))
    model = models.Algo.PPO.sb3_class()(hp.policy, venv, seed=0, device="cpu", verbose=0,
                                        **hp.algo_kwargs)

    class Timer(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.rollout_s: list[float] = []
            self.t = 0.0

        def _on_rollout_start(self) -> None:
            self.t = time.perf_counter()

        def _on_rollout_end(self) -> None:
            self.rollout_s.append(time.perf_counter() - self.t)

        def _on_step(self) -> bool:
            return True

    per_update = TOTAL_ENVS * int(hp.algo_kwargs["n_steps"])
    model.learn(per_update, callback=Timer())  # warm-up: compile-cache loads, allocations
    timer = Timer()
    t0 = time.perf_counter()
    model.learn(per_update * iterations, callback=timer, reset_num_timesteps=False)
    wall = time.perf_counter() - t0
    venv.close()
    return {"rollout": per_update / min(timer.rollout_s),
            "training": per_update * len(timer.rollout_s) / wall}


def rllib_throughput(num_env_runners: int, iterations: int) -> dict[str, float]:
    """RLlib PPO (rllib_ppo.yml) with ``num_env_runners`` runners sharing the 64 tori."""
    import torch
    from ray.rllib.execution.rollout_ops import synchronous_parallel_sample

    from kkgym.training import rllib

    torch.set_num_threads(1)
    hp = rllib.load_rllib_hyperparams(rllib.HYPERPARAMS_FILE, ENV)
    config = rllib.build_config(ENV, hp, num_env_runners=num_env_runners,
                            num_envs_per_env_runner=TOTAL_ENVS // num_env_runners, seed=0)
    algo = config.build_algo()
    try:
        algo.train()  # warm-up
        rollout, training = [], []
        steps_before = rllib._steps(algo.train())
        for _ in range(iterations):
            t0 = time.perf_counter()
            res = algo.train()
            wall = time.perf_counter() - t0
            steps = rllib._steps(res)
            n, steps_before = steps - steps_before, steps
            training.append(n / wall)
        # then the rollout alone, as PPO's training_step samples (RLlib's own sampling timer in
        # the results is a moving average over iterations, the warm-up's included). After the
        # timed updates: these samples count in the runners' lifetime steps.
        for _ in range(iterations):
            t0 = time.perf_counter()
            episodes = synchronous_parallel_sample(
                worker_set=algo.env_runner_group, max_agent_steps=config.total_train_batch_size,
                sample_timeout_s=config.sample_timeout_s, _uses_new_env_runners=True)
            sample_s = time.perf_counter() - t0
            rollout.append(sum(e.env_steps() for e in episodes) / sample_s)
    finally:
        algo.stop()
    return {"rollout": max(rollout), "training": max(training)}


def table(res: dict[str, Any]) -> str:
    base = res["sb3_adapter"]
    rows = ["| collector | rollout env-steps/s | vs SB3 adapter | training env-steps/s | vs SB3 adapter |",
            "|---|---|---|---|---|",
            f"| SB3 PPO, `FallingTorusSB3VecEnv` of 64 (baseline) | {base['rollout']:.0f} | 1.00 "
            f"| {base['training']:.0f} | 1.00 |"]
    for k in ("1", "2"):
        r = res["rllib"][k]
        rows.append(f"| RLlib PPO, {k} env runner{'s' if k != '1' else ''} × {TOTAL_ENVS // int(k)} "
                    f"tori | {r['rollout']:.0f} | {r['rollout'] / base['rollout']:.2f} "
                    f"| {r['training']:.0f} | {r['training'] / base['training']:.2f} |")
    m = res["machine"]
    rows += ["", f"Best of {res['repeats']} repeats of {res['iterations']} updates of 4096 steps; "
                 f"{m['cpu']}, {m['cores']} cores, load average {res['load_before']} before and "
                 f"{res['load_after']} after (a machine shared with other jobs), ray "
                 f"{res['versions']['ray']}, stable-baselines3 {res['versions']['sb3']} "
                 f"({res['date']}), by `python benchmarks/rllib_throughput.py --doc docs/scale.md`."]
    return "\n".join(rows)


def write_doc(doc: Path, text: str) -> None:
    from env_speed import write_between_markers

    write_between_markers(doc, "rllib-bench", text)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=2, help="repeats of every figure (best kept)")
    ap.add_argument("--iterations", type=int, default=3, help="timed PPO updates per repeat")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    ap.add_argument("--doc", type=Path, default=None, help="rewrite the table in this markdown file")
    args = ap.parse_args(argv)
    if args.repeats < 1 or args.iterations < 1:
        raise SystemExit(f"--repeats and --iterations must be >= 1, got {args.repeats}, "
                         f"{args.iterations}")
    import ray
    import stable_baselines3
    from env_speed import machine

    from kkgym.training.cluster import ray_session

    load_before = " ".join(f"{x:.1f}" for x in os.getloadavg())
    sb3: list[dict[str, float]] = []
    rl: dict[str, list[dict[str, float]]] = {"1": [], "2": []}
    with ray_session(None):
        for rep in range(args.repeats):
            sb3.append(sb3_throughput(args.iterations))
            print(f"repeat {rep + 1}: SB3 adapter {sb3[-1]['rollout']:.0f} rollout steps/s", flush=True)
            for k in rl:
                rl[k].append(rllib_throughput(int(k), args.iterations))
                print(f"repeat {rep + 1}: RLlib {k} runner(s) {rl[k][-1]['rollout']:.0f} rollout "
                      f"steps/s", flush=True)

    def best(rs: list[dict[str, float]]) -> dict[str, float]:
        return {key: max(r[key] for r in rs) for key in ("rollout", "training")}

    res = {"sb3_adapter": best(sb3), "rllib": {k: best(v) for k, v in rl.items()},
           "all": {"sb3_adapter": sb3, "rllib": rl}, "repeats": args.repeats,
           "iterations": args.iterations, "machine": machine(), "load_before": load_before,
           "load_after": " ".join(f"{x:.1f}" for x in os.getloadavg()),
           "versions": {"ray": ray.__version__, "sb3": stable_baselines3.__version__},
           "date": time.strftime("%Y-%m-%d")}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "rllib_throughput.json").write_text(json.dumps(res, indent=2) + "\n")
    text = table(res)
    print("\n" + text)
    if args.doc:
        write_doc(args.doc, text)
    return res


if __name__ == "__main__":
    main()
