"""A run of kkgym's compiled code, for the cache tests (tests/robustness/test_cache.py): each
argument is a workload, run in order, and each prints ``<workload> <digest>``, the digest a hash of
every number it produced, so that a process that loaded the cache can be compared with the one that
compiled it. ``rule`` prints every compiled function whose code calls numba's parallel launcher
without being parallel itself (kkgym._jit, rule 1). Run as ``python probe_cache.py WORKLOAD...``
with KKGYM_CACHE_DIR set."""

from __future__ import annotations

import hashlib
import sys
from collections.abc import Callable

import numpy as np

#: Released low so that 60 steps of 1-8 rows cross episode ends (autoresets) too.
KW = {"release_height": 0.3, "obs_noise": 0.01}
STEPS = 60


def _digest(*arrays: object) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def _actions(n: int) -> np.ndarray:
    return np.random.default_rng(7).uniform(-1, 1, (STEPS, n, 3)).astype(np.float32)


def single() -> str:
    import gymnasium as gym

    import kkgym  # noqa: F401

    env = gym.make("FallingTorus-v0", **KW)
    out = [env.reset(seed=3)[0]]
    for a in _actions(1):
        obs, rew, term, trunc, _ = env.step(a[0])
        out += [obs, np.float64(rew)]
        if term or trunc:
            out.append(env.reset()[0])
    return _digest(*out)


def _vector(n: int, parallel: bool | None = None) -> str:
    import gymnasium as gym

    import kkgym  # noqa: F401

    if parallel is None:  # exactly the README's call
        env = gym.make_vec("FallingTorus-v0", num_envs=n, **KW)
    else:
        from kkgym.envs import FallingTorusVectorEnv

        env = FallingTorusVectorEnv(num_envs=n, parallel=parallel, **KW)
    out = [env.reset(seed=3)[0]]
    for a in _actions(n):
        obs, rew, term, trunc, _ = env.step(a)
        out += [obs, rew, term, trunc]
    return _digest(*out)


def kernel() -> str:
    from kkgym.physics import kernel as kernel_module
    from kkgym.physics.params import TorusParams
    from kkgym.physics.state import make_state, quat_from_tilt

    p = TorusParams().pack()
    b = kernel_module.new_buffer(64)
    for i in range(64):
        b[i, kernel_module.B_Y:kernel_module.B_Y + 13] = make_state(
            omega=(0.1, 0.2, 1.0 + 0.01 * i), quat=quat_from_tilt(0.01 * i), position=(0, 0, 0.5))
        b[i, kernel_module.B_P:] = p
    c = b.copy()
    kernel_module.advance_parallel(b, 1.0 / 120, 30, True)
    kernel_module.advance(c, 1.0 / 120, 30, True)
    if not np.array_equal(b, c):
        raise SystemExit("advance_parallel and advance differ")
    return _digest(b)


def kernel_callee() -> str:
    """The parallel loop of advance_parallel alone, called from Python (issue 12's third trigger:
    before the fix it was the separate advance_rows_parallel; now the loop is advance_parallel's)."""
    from kkgym.physics import kernel as kernel_module

    b = kernel_module.new_buffer(16)
    fn = getattr(kernel_module, "advance_rows_parallel", None)
    if fn is not None:
        fn(b, kernel_module.flying_rows(b), 1.0 / 120, 1, False)
    else:
        kernel_module.advance_parallel(b, 1.0 / 120, 1, False)
    return _digest(b)


def train() -> str:
    import tempfile
    from pathlib import Path

    import yaml

    from kkgym.training import sb3_trainer as train_module

    with tempfile.TemporaryDirectory() as d:
        hp = Path(d) / "ppo.yml"
        hp.write_text(yaml.safe_dump({"FallingTorus-v0": {
            "n_envs": 8, "n_timesteps": 256, "policy": "MlpPolicy", "n_steps": 16,
            "batch_size": 64, "n_epochs": 1, "policy_kwargs": "dict(net_arch=[8])"}}))
        r = train_module.main(["--hyperparams", str(hp), "--run-dir", str(Path(d) / "run"),
                    "--no-progress-bar", "--final-eval-episodes", "2", "--no-compare",
                    "--eval-freq", "0", "--no-tensorboard", "--verbose", "0"])
        return f"{r.num_timesteps}"


def rule() -> str:
    """Compiled functions that call numba's parallel launcher but are not parallel=True."""
    from numba.core.registry import CPUDispatcher

    bad = []
    for name, mod in list(sys.modules.items()):
        if not name.startswith("kkgym"):
            continue
        for attr, obj in vars(mod).items():
            if isinstance(obj, CPUDispatcher) and obj.__module__ == name:
                for sig in obj.signatures:
                    if ("numba_parallel_for" in obj.inspect_llvm(sig)
                            and not obj.targetoptions.get("parallel")):
                        bad.append(f"{name}.{attr}")
    return ",".join(sorted(set(bad))) or "none"


WORKLOADS: dict[str, Callable[[], str]] = {
    "single": single,
    "vec1": lambda: _vector(1),
    "vec8": lambda: _vector(8),
    "vec1024": lambda: _vector(1024),
    "vec1024par": lambda: _vector(1024, parallel=True),
    "kernel": kernel,
    "kernel_callee": kernel_callee,
    "train": train,
    "rule": rule,
}

if __name__ == "__main__":
    for w in sys.argv[1:]:
        print(w, WORKLOADS[w](), flush=True)
