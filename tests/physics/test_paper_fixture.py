"""The paper's model is unchanged bit for bit: kernel runs (every paper-model option, the block,
threaded, scalar and single-state paths, landings included) and seeded env episodes (single and
vector) give exactly the numbers recorded before the Kirchhoff model was added
(``scripts/record_paper_fixture.py``, run on main at d280bb3).

The kernel runs start from the states and torques stored in the fixture. They were added to it on
2026-12-17, as the recording machine (AVX-512) had made them: its BLAS normalised each quaternion with
a fused multiply-add dot product, and an AMD EPYC (AVX2) gets the last bit of 32 of the 1300 state
numbers otherwise; started from the stored ones, the kernel reproduced every recorded number there.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
FIXTURE = ROOT / "tests" / "physics" / "data" / "paper_model_fixture.npz"


def _recorder() -> ModuleType:
    spec = importlib.util.spec_from_file_location("record_paper_fixture",
                                                  ROOT / "scripts" / "record_paper_fixture.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def recorded() -> dict[str, np.ndarray]:
    with np.load(FIXTURE) as d:
        return {k: d[k] for k in d.files}


def _compare(now: dict[str, np.ndarray], recorded: dict[str, np.ndarray], prefix: str) -> None:
    keys = sorted(k for k in recorded if k.startswith(prefix))
    assert keys, f"no {prefix} arrays in the fixture"
    assert sorted(k for k in now if k.startswith(prefix)) == keys
    for k in keys:
        assert now[k].shape == recorded[k].shape, k
        diff = np.flatnonzero(now[k].ravel() != recorded[k].ravel())
        assert diff.size == 0, (
            f"{k}: {diff.size} of {now[k].size} numbers differ from the recorded paper model, "
            f"first at flat index {diff[0]}: {now[k].ravel()[diff[0]]!r} != "
            f"{recorded[k].ravel()[diff[0]]!r}"
        )


def test_kernel_runs_bitwise(recorded: dict[str, np.ndarray]) -> None:
    inputs = {k: v for k, v in recorded.items() if k.startswith("input/")}
    _compare(_recorder().record_kernel(inputs), recorded, "kernel/")


def test_the_stored_inputs_are_the_recorders_states(recorded: dict[str, np.ndarray]) -> None:
    """The stored starting states are kernel_states' up to the last bit of the quaternion's
    normalisation (BLAS's dot differs by CPU); the torques, drawn by NumPy's generator, exactly."""
    now = _recorder().kernel_inputs()
    assert sorted(now) == sorted(k for k in recorded if k.startswith("input/"))
    for k, v in now.items():
        if k.endswith("/torque"):
            np.testing.assert_array_equal(v, recorded[k], err_msg=k)
        else:
            np.testing.assert_array_max_ulp(v, recorded[k], maxulp=1)


def test_env_episodes_bitwise(recorded: dict[str, np.ndarray]) -> None:
    now = _recorder().record_envs()
    _compare(now, recorded, "env/")
    _compare(now, recorded, "venv/")
