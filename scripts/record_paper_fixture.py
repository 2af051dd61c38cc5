"""Record seeded outputs of the paper model (kernel runs and env episodes) into a fixture that
``tests/physics/test_paper_fixture.py`` compares against bit for bit.

Run once on the code whose numbers are to be kept (it was run on main at d280bb3, before the
Kirchhoff model was added), and again only when a change to the paper model's numbers is intended:

    python scripts/record_paper_fixture.py [--out tests/physics/data/paper_model_fixture.npz]

The kernel runs' starting states and torques are stored with their results (``input/...``), and the
test starts the kernel from the stored ones: the states are normalised quaternions, and
``np.linalg.norm`` goes through BLAS, whose dot kernel is chosen per CPU (OpenBLAS's AVX-512 one
accumulates with fused multiply-adds), so :func:`kernel_inputs` can differ in the last bit from one
machine to another while the compiled kernel does not.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

#: Kernel cases: (name, TorusParams keywords). Every paper-model option appears at least once.
KERNEL_CASES: list[tuple[str, dict[str, Any]]] = [
    ("default", {}),
    ("vetchanin_bryan", {"D": 0.07, "d": 0.03, "gamma": 1.1, "k_circ": 0.05}),
    ("slender_body", {"D": 0.1, "d": 0.005, "torque_model": "slender_body"}),
    ("printed_rising", {"inertia": "paper", "gamma": 0.8, "drag": False}),
    ("elapsed", {"memory": "elapsed"}),
]
#: Env episodes: (env id, seed, steps).
ENV_CASES: list[tuple[str, int, int]] = [
    ("FallingTorus-v0", 3, 400),
    ("FallingTorusZigzag-v0", 5, 300),
    ("FallingTorusHelical-v0", 7, 300),
]
N_ROWS = 20  # a batch that takes the block path (two full blocks and a partial one)
N_CALLS = 40
#: Calls after which the batch is stored (every call is compared implicitly through the last).
KEEP = (1, 5, 20, 40)
SUBSTEPS = 3
H = 0.025 / 3


def kernel_states(n: int, seed: int) -> np.ndarray:
    """n tilted, spinning, moving states, some near the bottom so that some land."""
    from kkgym.physics.state import make_state, quat_from_tilt

    rng = np.random.default_rng(seed)
    ys = []
    for k in range(n):
        q = quat_from_tilt(rng.uniform(0.0, 1.4), rng.uniform(0, 2 * np.pi), rng.uniform(0, 6.3))
        height = 0.08 + 0.02 * k if k % 3 == 0 else 2.0
        ys.append(make_state(velocity=rng.normal(0.0, 0.1, 3), omega=rng.normal(0.0, 2.0, 3),
                             quat=q, position=(0.0, 0.0, height)))
    return np.array(ys)


def kernel_inputs() -> dict[str, np.ndarray]:
    """Each kernel case's starting states ``input/{case}/y0`` and torques ``input/{case}/torque``."""
    from kkgym.physics.params import TorusParams

    out: dict[str, np.ndarray] = {}
    for c, (name, kw) in enumerate(KERNEL_CASES):
        p = TorusParams(**kw)
        out[f"input/{name}/y0"] = kernel_states(N_ROWS, seed=100 + c)
        rng = np.random.default_rng(200 + c)
        out[f"input/{name}/torque"] = rng.normal(0.0, 0.01 * p.T_g, (N_ROWS, 3))
    return out


def record_kernel(inputs: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """The kernel runs of every case from ``inputs`` (default: :func:`kernel_inputs`)."""
    from kkgym.physics import kernel
    from kkgym.physics.params import TorusParams
    from kkgym.physics.simulate import make_buffer

    inputs = kernel_inputs() if inputs is None else inputs
    out: dict[str, np.ndarray] = {}
    for name, kw in KERNEL_CASES:
        p = TorusParams(**kw)
        y0 = inputs[f"input/{name}/y0"]
        torque = inputs[f"input/{name}/torque"]
        for path, fn in (("serial", kernel.advance), ("parallel", kernel.advance_parallel),
                         ("scalar", kernel.advance_scalar)):
            b = make_buffer(p, y0, torque=torque)
            frames = []
            for call in range(1, N_CALLS + 1):
                fn(b, H, SUBSTEPS, True)
                if call in KEEP:
                    frames.append(b[:, : kernel.B_P].copy())
            out[f"kernel/{name}/{path}"] = np.array(frames)
        # One state alone (the single env's path).
        b1 = make_buffer(p, y0[1:2], torque=torque[1])
        frames = []
        for call in range(1, N_CALLS + 1):
            kernel.advance(b1, H, SUBSTEPS, True)
            if call in KEEP:
                frames.append(b1[:, : kernel.B_P].copy())
        out[f"kernel/{name}/single"] = np.array(frames)
    return out


def record_envs() -> dict[str, np.ndarray]:
    import gymnasium as gym

    import kkgym  # noqa: F401  (registers the ids)

    out: dict[str, np.ndarray] = {}
    for env_id, seed, steps in ENV_CASES:
        env = gym.make(env_id)
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        obs_l, rew_l, flags = [obs], [], []
        for _ in range(steps):
            a = env.action_space.sample()
            obs, r, term, trunc, _ = env.step(a)
            obs_l.append(obs)
            rew_l.append(r)
            flags.append((term, trunc))
            if term or trunc:
                obs, _ = env.reset()
                obs_l.append(obs)
        out[f"env/{env_id}/obs"] = np.array(obs_l)
        out[f"env/{env_id}/reward"] = np.array(rew_l, dtype=np.float64)
        out[f"env/{env_id}/flags"] = np.array(flags, dtype=bool)
        env.close()
        # The vector env too, 16 envs, seeded.
        venv = gym.make_vec(env_id, num_envs=16, vectorization_mode="vector_entry_point")
        obs, _ = venv.reset(seed=seed)
        rng = np.random.default_rng(seed)
        obs_l, rew_l = [obs], []
        for _ in range(steps // 6):
            a = rng.uniform(-1.0, 1.0, (16, 3)).astype(np.float32)
            obs, r, term, trunc, _ = venv.step(a)
            obs_l.append(obs)
            rew_l.append(r)
        out[f"venv/{env_id}/obs"] = np.array(obs_l)
        out[f"venv/{env_id}/reward"] = np.array(rew_l, dtype=np.float64)
        venv.close()
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("tests/physics/data/paper_model_fixture.npz"))
    args = ap.parse_args(argv)
    inputs = kernel_inputs()
    data = {**inputs, **record_kernel(inputs), **record_envs()}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.out, **data)
    print(f"wrote {len(data)} arrays to {args.out} ({args.out.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    main()
