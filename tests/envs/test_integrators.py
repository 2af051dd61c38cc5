"""The integrator an env compiles is chosen by its tori (kkgym.envs.integrators), and every choice
gives each row the numbers of the kernel's general scalar path (kkgym.physics.kernel.advance_row),
including envs whose rows hold tori of different kinds after ``reset(options={"params": ...})``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import kkgym  # noqa: F401  (registers the ids)
from kkgym.envs.engine import torus_kind
from kkgym.envs.integrators import Integrator
from kkgym.physics import TorusParams, kernel, preset
from kkgym.physics.params import MemoryMode

ELAPSED = TorusParams(memory=MemoryMode.ELAPSED)


def test_kinds_and_their_union() -> None:
    assert torus_kind(TorusParams()) == "paper-fixed"
    assert torus_kind(ELAPSED) == "paper"
    assert torus_kind(preset("kirchhoff")) == "kirchhoff"
    assert kernel.union_kind("paper-fixed", "paper") == "paper"
    assert kernel.union_kind("paper", "paper-fixed") == "paper"
    assert kernel.union_kind("paper-fixed", "kirchhoff") == "any"
    assert kernel.union_kind("kirchhoff", "paper") == "any"
    assert kernel.union_kind("any", "paper-fixed") == "any"
    assert set(kernel.INTEGRATORS) == {"paper-fixed", "paper", "kirchhoff", "any"}
    with pytest.raises(ValueError, match="kind must be one of"):
        Integrator("fast", False)


def _check_steps(engine: Any, step: Callable[[], None], steps: int) -> int:
    """Step ``steps`` times; after each, every row that was flying must hold exactly what the
    general scalar path gives from the row before the step with the torque the step applied."""
    h, nsub = engine.config.h, engine.config.substeps
    checked = 0
    for _ in range(steps):
        before = engine.buf.copy()
        step()
        after = engine.buf
        flying = before[:, kernel.B_STATUS] == kernel.FLYING
        ref = before.copy()
        # the torque held over the step
        ref[:, kernel.B_U:kernel.B_U + 3] = after[:, kernel.B_U:kernel.B_U + 3]
        ref[~flying, kernel.B_STATUS] = kernel.LANDED  # rows that restart are not stepped
        kernel.advance_scalar(ref, h, nsub, True)
        for i in np.flatnonzero(flying):
            assert after[i, kernel.B_STATUS] == ref[i, kernel.B_STATUS], i
            assert np.array_equal(after[i, :kernel.B_T + 1], ref[i, :kernel.B_T + 1]), i
            checked += 1
    return checked


@pytest.mark.parametrize("case", ["paper-fixed", "paper", "kirchhoff", "paper+elapsed",
                                  "kirchhoff+paper"])
@pytest.mark.parametrize("n", [1, 9])
def test_each_integrator_gives_the_general_scalar_paths_numbers(case: str, n: int) -> None:
    nominal = {"paper-fixed": {}, "paper": {"params": ELAPSED},
               "kirchhoff": {"params": "kirchhoff"}, "paper+elapsed": {},
               "kirchhoff+paper": {"params": "kirchhoff"}}[case]
    other = {"paper+elapsed": ELAPSED, "kirchhoff+paper": TorusParams()}.get(case)
    kw = dict(nominal, release_height=0.3, max_episode_steps=80)
    rng = np.random.default_rng(7)
    if n == 1:
        env = gym.make("FallingTorus-v0", **kw)
        env.reset(seed=3)
        engine = env.unwrapped._engine
        if other is not None:
            env.reset(seed=4, options={"params": other})

        def step() -> None:
            env.step(rng.uniform(-1, 1, 3).astype(np.float32))
    else:
        venv = gym.make_vec("FallingTorus-v0", num_envs=n, **kw)
        venv.reset(seed=3)
        engine = venv.unwrapped._engine
        if other is not None:  # about half the rows get the other torus
            mask = np.arange(n) % 2 == 0
            venv.reset(options={"reset_mask": mask, "params": other})

        def step() -> None:
            venv.step(rng.uniform(-1, 1, (n, 3)).astype(np.float32))
    want = {"paper-fixed": "paper-fixed", "paper": "paper", "kirchhoff": "kirchhoff",
            "paper+elapsed": "paper", "kirchhoff+paper": "any"}[case]
    assert engine.kind == want
    assert _check_steps(engine, step, 40) >= 20 * n
