"""Speed of kkgym against baselines run in the same process, printed as ratios.

    python benchmarks/env_speed.py [--quick] [--out benchmarks/results] [--doc [docs/speed.md]]

a. gym.make("FallingTorus-v0") step time over gym.make("Pendulum-v1") step time (target <= 1.0);
b. make_vec("FallingTorus-v0", 1024) env-steps/s over Gymnasium's CartPoleVectorEnv(1024) (>= 0.5);
c. the integrator per control step against scipy's solve_ivp (RK45, rtol 1e-8) of the same right-hand
   side, at equal or better accuracy (>= 200 times faster);
d. SB3 PPO training frames/s on FallingTorus-v0 over Pendulum-v1 with the same hyperparameters (>= 0.9);
e. how the vector step's cost grows with N (1 to 65536) and with the substeps per control step.

Each figure is the best of several repeats (the machines are shared and noisy). Results go to
``results/env_speed.json`` and a plot ``results/env_speed.png``; ``--doc FILE`` (``--doc`` alone:
docs/speed.md) rewrites the table between ``<!-- bench-table:start -->`` and
``<!-- bench-table:end -->`` of FILE.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def best_of(fn: Callable[[], float], repeats: int) -> float:
    """Smallest of ``repeats`` calls of fn (each returns seconds per unit)."""
    return min(fn() for _ in range(repeats))


def single_step_time(env_id: str, steps: int, **kw: Any) -> float:
    import gymnasium as gym

    env = gym.make(env_id, **kw)
    env.reset(seed=0)
    acts = np.random.default_rng(0).uniform(-1, 1, (steps, *env.action_space.shape)).astype(
        env.action_space.dtype
    )
    for a in acts[:200]:  # warm-up (compilation, caches)
        if any(env.step(a)[2:4]):
            env.reset()
    t0 = time.perf_counter()
    for a in acts:
        _, _, te, tr, _ = env.step(a)
        if te or tr:
            env.reset()
    return (time.perf_counter() - t0) / steps


def vector_step_time(make: Callable[[], Any], n: int, steps: int, action_fn: Callable[[], Any]) -> float:
    env = make()
    env.reset(seed=0)
    a = action_fn()
    for _ in range(20):
        env.step(a)
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(a)
    return (time.perf_counter() - t0) / steps


def kkgym_vec(n: int, **kw: Any) -> Callable[[], Any]:
    import gymnasium as gym

    import kkgym  # noqa: F401 (registers the ids)

    return lambda: gym.make_vec("FallingTorus-v0", num_envs=n, **kw)


def bench_a(quick: bool, rep: int) -> dict[str, float]:
    import kkgym  # noqa: F401

    steps = 5_000 if quick else 30_000
    ours = best_of(lambda: single_step_time("FallingTorus-v0", steps), rep)
    pend = best_of(lambda: single_step_time("Pendulum-v1", steps), rep)
    return {"falling_torus_us": ours * 1e6, "pendulum_us": pend * 1e6, "ratio": ours / pend,
            "target": 1.0, "met": ours / pend <= 1.0}


def bench_b(quick: bool, rep: int) -> dict[str, float]:
    from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

    n = 1024
    steps = 100 if quick else 400
    rng = np.random.default_rng(0)
    ours = best_of(lambda: vector_step_time(
        kkgym_vec(n), n, steps, lambda: rng.uniform(-1, 1, (n, 3)).astype(np.float32)), rep)
    cart = best_of(lambda: vector_step_time(
        lambda: CartPoleVectorEnv(num_envs=n), n, steps, lambda: rng.integers(0, 2, n)), rep)
    r = (n / ours) / (n / cart)
    return {"falling_torus_env_steps_per_s": n / ours, "cartpole_env_steps_per_s": n / cart,
            "ratio": r, "target": 0.5, "met": r >= 0.5}


def bench_c(quick: bool, rep: int) -> dict[str, float]:
    from scipy.integrate import solve_ivp

    from kkgym.physics import TorusParams, kernel, make_state, quat_from_tilt
    from kkgym.physics.reference import solve_reference
    from kkgym.physics.simulate import make_buffer

    p = TorusParams()
    u = np.array([6e-6, -4e-6, 2e-6])  # about half the default torque bound: a controlled tumble
    y0 = make_state((0.01, -0.02, -0.1), (0.8, -0.5, 3.0), quat_from_tilt(0.6, 0.3), (0, 0, 1.0))
    from kkgym.envs.config import EnvConfig

    dt, nsub = EnvConfig().control_dt, EnvConfig().substeps
    # Accuracy over one control step against a tight DOP853 reference.
    _, ref = solve_reference(p, y0, [0.0, dt], torque=u, rtol=1e-13, atol=1e-15)
    pk = p.pack()

    def f(t: float, y: np.ndarray) -> np.ndarray:
        return kernel.rhs_py(t, y, pk, u)

    # The straightforward call the issue names: RK45 at rtol 1e-8 (scipy's default atol).
    sol = solve_ivp(f, (0.0, dt), y0, method="RK45", rtol=1e-8)
    err_rk45 = float(np.max(np.abs(sol.y[:, -1] - ref[-1])))

    def rk4_error(n: int) -> float:
        b = make_buffer(p, y0, torque=u)
        kernel.advance(b, dt / n, n, False)
        return float(np.max(np.abs(b[0, :13] - ref[-1])))

    # "At equal or better accuracy": add substeps until the kernel is at least as accurate.
    err_default = rk4_error(nsub)
    while rk4_error(nsub) > err_rk45 and nsub < 1000:
        nsub += 1
    err_rk4 = rk4_error(nsub)
    step = kernel.fast_advance()
    n = 20_000 if quick else 100_000

    def ours() -> float:
        # The state goes on evolving from call to call, as in an episode (time included: the
        # default torus's memory term does not depend on it).
        buf = make_buffer(p, y0, torque=u)
        h = dt / nsub
        t0 = time.perf_counter()
        for _ in range(n):
            step(buf, h, nsub, False)
        return (time.perf_counter() - t0) / n

    def scipy_rk45() -> float:
        m = 50 if quick else 200
        t0 = time.perf_counter()
        for _ in range(m):
            solve_ivp(f, (0.0, dt), y0, method="RK45", rtol=1e-8)
        return (time.perf_counter() - t0) / m

    t_ours = best_of(ours, rep)
    t_scipy = best_of(scipy_rk45, rep)
    r = t_scipy / t_ours
    return {"kernel_us_per_control_step": t_ours * 1e6, "solve_ivp_us_per_control_step": t_scipy * 1e6,
            "max_error_rk4": err_rk4, "max_error_rk45": err_rk45, "speedup": r, "target": 200.0,
            "substeps": nsub, "error_at_default_substeps": err_default,
            "met": r >= 200.0 and err_rk4 <= err_rk45}


def bench_d(quick: bool, rep: int) -> dict[str, float]:
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecMonitor

    from kkgym.sb3 import FallingTorusSB3VecEnv

    torch.set_num_threads(1)
    total = 4096 if quick else 16_384
    hp = dict(n_steps=256, batch_size=256, n_epochs=4, seed=0, device="cpu",
              policy_kwargs={"net_arch": [64, 64]})

    def fps(make_env: Callable[[], Any]) -> float:
        model = PPO("MlpPolicy", make_env(), **hp)
        t0 = time.perf_counter()
        model.learn(total)
        return -total / (time.perf_counter() - t0)  # negative so that best_of takes the fastest

    ours = -best_of(lambda: fps(lambda: VecMonitor(FallingTorusSB3VecEnv(num_envs=8))), rep)
    pend = -best_of(lambda: fps(lambda: make_vec_env(lambda: gym.make("Pendulum-v1"), n_envs=8)), rep)
    return {"falling_torus_fps": ours, "pendulum_fps": pend, "ratio": ours / pend, "target": 0.9,
            "met": ours / pend >= 0.9}


def bench_e(quick: bool, rep: int) -> dict[str, Any]:
    rng = np.random.default_rng(0)
    ns = [1, 4, 16, 64, 256, 1024, 4096, 16384] + ([] if quick else [65536])
    by_n = {}
    for n in ns:
        steps = max(3, min(300, 200_000 // n))
        t = best_of(lambda n=n, steps=steps: vector_step_time(
            kkgym_vec(n), n, steps, lambda: rng.uniform(-1, 1, (n, 3)).astype(np.float32)), rep)
        by_n[n] = {"step_us": t * 1e6, "env_steps_per_s": n / t}
    by_sub = {}
    for s in (1, 2, 5, 10, 20):
        t = best_of(lambda s=s: vector_step_time(
            kkgym_vec(1024, substeps=s, control_dt=0.005 * s), 1024, 50,
            lambda: rng.uniform(-1, 1, (1024, 3)).astype(np.float32)), rep)
        by_sub[s] = {"step_us": t * 1e6, "us_per_env_substep": t * 1e6 / 1024 / s}
    return {"by_num_envs": by_n, "by_substeps_at_1024": by_sub}


def machine() -> dict[str, str]:
    import numba

    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": str(os.cpu_count()), "python": platform.python_version(),
            "numba": numba.__version__, "numpy": np.__version__, "platform": platform.platform()}


def table(res: dict[str, Any]) -> str:
    a, b, c, d = res["a"], res["b"], res["c"], res["d"]
    m = res["machine"]
    ok = {True: "yes", False: "**no**"}
    rows = [
        "| benchmark | kkgym | baseline | ratio | target | met |",
        "|---|---|---|---|---|---|",
        f"| a. single-env step | {a['falling_torus_us']:.1f} µs | Pendulum-v1 {a['pendulum_us']:.1f} µs "
        f"| {a['ratio']:.2f} | ≤ 1.0 | {ok[a['met']]} |",
        f"| b. vector env, 1024 envs | {b['falling_torus_env_steps_per_s'] / 1e6:.2f} M steps/s "
        f"| CartPoleVectorEnv {b['cartpole_env_steps_per_s'] / 1e6:.2f} M steps/s | {b['ratio']:.2f} "
        f"| ≥ 0.5 | {ok[b['met']]} |",
        f"| c. one control step ({res['c'].get('substeps', 3)} RK4 substeps) | {c['kernel_us_per_control_step']:.2f} µs, "
        f"error {c['max_error_rk4']:.1e} | solve_ivp RK45 {c['solve_ivp_us_per_control_step']:.0f} µs, "
        f"error {c['max_error_rk45']:.1e} | {c['speedup']:.0f}× | ≥ 200× | {ok[c['met']]} |",
        f"| d. SB3 PPO training | {d['falling_torus_fps']:.0f} fps | Pendulum-v1 {d['pendulum_fps']:.0f} fps "
        f"| {d['ratio']:.2f} | ≥ 0.9 | {ok[d['met']]} |",
    ]
    e = res["e"]["by_num_envs"]
    rows += ["", "| num_envs | " + " | ".join(str(n) for n in e) + " |",
             "|---|" + "---|" * len(e),
             "| env-steps/s | " + " | ".join(f"{v['env_steps_per_s'] / 1e6:.2f} M" for v in e.values()) + " |"]
    s = res["e"]["by_substeps_at_1024"]
    rows += ["", "| substeps per control step (1024 envs) | " + " | ".join(str(k) for k in s) + " |",
             "|---|" + "---|" * len(s),
             "| ns per env-substep | " + " | ".join(f"{v['us_per_env_substep'] * 1e3:.0f}" for v in s.values()) + " |"]
    rows += ["", f"Measured on {m['cpu']}, {m['cores']} cores, Python {m['python']}, numba {m['numba']} "
             f"({res['date']}), by `python benchmarks/env_speed.py --doc docs/speed.md`."]
    return "\n".join(rows)


def plot(res: dict[str, Any], path: Path) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib missing (pip install \"kkgym[plots]\"): no plot written")
        return
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    e = res["e"]["by_num_envs"]
    ns = [int(k) for k in e]
    ax[0].loglog(ns, [v["env_steps_per_s"] for v in e.values()], "o-")
    ax[0].axhline(res["b"]["cartpole_env_steps_per_s"], color="gray", ls="--", label="CartPoleVectorEnv(1024)")
    ax[0].set_xlabel("num_envs")
    ax[0].set_ylabel("env-steps / s")
    ax[0].legend()
    s = res["e"]["by_substeps_at_1024"]
    ax[1].plot([int(k) for k in s], [v["step_us"] for v in s.values()], "o-")
    ax[1].set_xlabel("substeps per control step")
    ax[1].set_ylabel("vector step time at 1024 envs (µs)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def write_between_markers(doc: Path, marker: str, text: str) -> None:
    """Replace what stands between ``<!-- {marker}:start -->`` and ``<!-- {marker}:end -->`` in
    ``doc`` by ``text`` (a note, and nothing written, where the markers are missing)."""
    start, end = f"<!-- {marker}:start -->", f"<!-- {marker}:end -->"
    src = doc.read_text()
    if start not in src or end not in src:
        print(f"{doc} has no {start} ... {end} markers; table not written")
        return
    head, rest = src.split(start, 1)
    _, tail = rest.split(end, 1)
    doc.write_text(f"{head}{start}\n{text}\n{end}{tail}")


def write_doc(doc: Path, text: str) -> None:
    write_between_markers(doc, "bench-table", text)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="fewer steps and repeats (a smoke run)")
    ap.add_argument("--repeats", type=int, default=None, help="repeats per figure (default 3, quick 1)")
    ap.add_argument("--only", default="abcde", help="which benchmarks to run, e.g. 'ab'")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    ap.add_argument("--doc", type=Path, nargs="?", default=None, const=ROOT / "docs" / "speed.md",
                    metavar="FILE", help="rewrite this file's benchmark table (FILE omitted: "
                                         "docs/speed.md)")
    args = ap.parse_args(argv)
    rep = args.repeats or (1 if args.quick else 3)
    res: dict[str, Any] = {"machine": machine(), "date": time.strftime("%Y-%m-%d"), "quick": args.quick}
    for key, fn in (("a", bench_a), ("b", bench_b), ("c", bench_c), ("d", bench_d), ("e", bench_e)):
        if key in args.only:
            t0 = time.perf_counter()
            res[key] = fn(args.quick, rep)
            print(f"[{key}] {json.dumps(res[key], default=str)[:400]}  ({time.perf_counter() - t0:.0f} s)",
                  flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    if all(k in res for k in "abcde"):
        (args.out / "env_speed.json").write_text(json.dumps(res, indent=2, default=str))
        plot(res, args.out / "env_speed.png")
        text = table(res)
        print(text)
        if args.doc is not None:
            write_doc(args.doc, text)
    return res


if __name__ == "__main__":
    main()
