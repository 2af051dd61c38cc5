"""Draw falls of a kkgym task under controllers: the 3D path with its horizontal projection, the
tilt over time and, on a regime task, the regime the episode was scored with (``info["regime"]``),
side by side. This also makes the README's picture.

    python scripts/plot_fall.py --env FallingTorus-v0 --controllers zero pd --seed 3 --out docs/img/fall.png
    python scripts/plot_fall.py --env FallingTorusZigzag-v0 --controllers zero zigzag_tilt --out zz.png

Controllers are the heuristics of ``kkgym.control.heuristics`` by name (with arguments, as in
``sinusoidal:amplitude=1,frequency_hz=0.5``), ``pretrained`` (the shipped PPO) or
``algo:path/to/model.zip``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym

import kkgym  # noqa: F401
from kkgym.plotting import plot_falls


def run(env_id: str, controller: object, seed: int, options: dict | None) -> tuple[np.ndarray, dict]:
    """The recorded states of one episode and its last info."""
    env = gym.make(env_id, render_mode="rgb_array")  # render_mode keeps the path
    obs, _ = env.reset(seed=seed, options=options)
    state = None
    start = np.ones(1, dtype=bool)
    while True:
        action, state = controller.predict(obs, state=state, episode_start=start, deterministic=True)  # type: ignore[attr-defined]
        start = np.zeros(1, dtype=bool)
        obs, _, term, trunc, info = env.step(np.asarray(action, dtype=np.float32))
        if term or trunc:
            return env.unwrapped.path, info  # type: ignore[attr-defined]


def main(argv: list[str] | None = None) -> None:
    from kkgym.cli import resolve_policy

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", default="FallingTorus-v0")
    ap.add_argument("--controllers", nargs="+", default=["zero", "pd"])
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--tilt-deg", type=float, default=None, help="initial tilt (reset option)")
    ap.add_argument("--out", type=Path, default=Path("docs/img/fall.png"))
    args = ap.parse_args(argv)
    options = None if args.tilt_deg is None else {"tilt_deg": args.tilt_deg}
    env = gym.make(args.env)
    cfg = env.unwrapped.config  # type: ignore[attr-defined]
    land_flat = cfg.task.value == "land_flat"
    falls, regimes = [], []
    for name in args.controllers:
        label, ctrl = resolve_policy(name, args.env)
        states, info = run(args.env, ctrl, args.seed, options)
        falls.append((label, states))
        regimes.append(info.get("regime"))
    plot_falls(falls, cfg.control_dt, cfg.nominal.D, path=args.out, classify=False,
               regimes=None if land_flat else regimes,
               success_tilt_deg=cfg.success_tilt_deg if land_flat else None,
               title=f"{args.env}, seed {args.seed}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
