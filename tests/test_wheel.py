"""The wheel as a new user installs it: built from the sources, installed into a fresh venv outside
the checkout, with the pretrained policies, cards, LICENSE and the ``kkgym`` command in it, which
trains (``kkgym train``), reads a shipped sweep file (``kkgym sweep NAME --check``) and publishes.

The venv reuses this interpreter's installed dependencies (a ``.pth`` line naming its
site-packages, whose own ``.pth`` files, such as the editable kkgym's, are not run) and gets kkgym
itself only from the wheel (``pip install --no-deps``), so the test needs no network.
"""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytest.importorskip("stable_baselines3")
pytest.importorskip("setuptools")

SCRIPT = textwrap.dedent("""
    import sys
    from pathlib import Path
    import gymnasium as gym
    import kkgym, kkgym.pretrained
    assert Path(kkgym.__file__).resolve().is_relative_to(Path(sys.prefix).resolve()), kkgym.__file__
    try:
        import agents
    except ModuleNotFoundError:
        pass
    else:
        raise SystemExit(f"a top-level 'agents' is importable: {agents.__file__}")
    policies = kkgym.pretrained.list()
    assert policies and all(p.model.is_file() and p.card.is_file() for p in policies)
    policy = kkgym.pretrained.load("FallingTorus-v0", algo="ppo")
    env = gym.make("FallingTorus-v0")
    obs, _ = env.reset(seed=10000)
    while True:
        obs, _, term, trunc, info = env.step(policy.predict(obs, deterministic=True)[0])
        if term or trunc:
            break
    print("tilt", info["tilt_at_landing_deg"], "landed", info["landed"])
    assert info["landed"] and info["tilt_at_landing_deg"] <= 5.0
    assert "## Evaluation" in kkgym.pretrained.card("FallingTorusZigzag-v0")
    print("ok")
""")


def _run(cmd: list[str], cwd: Path, env: dict[str, str] | None = None) -> str:
    out = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, check=False, env=env)
    assert out.returncode == 0, f"{cmd}\n{out.stdout}\n{out.stderr}"
    return out.stdout


def test_wheel_in_a_fresh_venv(tmp_path: Path) -> None:
    # Build from a copy of the sources: an in-tree build would leave build/ in the checkout.
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, src / name)
    shutil.copytree(ROOT / "kkgym", src / "kkgym",
                    ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    dist = tmp_path / "dist"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
          "--disable-pip-version-check", "-q", "-w", str(dist), str(src)], cwd=tmp_path)
    (wheel,) = dist.glob("kkgym-*.whl")

    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names}
    assert {t for t in top if not t.endswith(".dist-info")} == {"kkgym"}, top
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    shipped = {n.split("/")[-1] for n in names if n.startswith("kkgym/pretrained/")}
    for p in (ROOT / "kkgym" / "pretrained").iterdir():
        if p.suffix in (".zip", ".pkl", ".md", ".json"):
            assert p.name in shipped, p.name
    assert any(n.startswith("kkgym/training/hyperparams/") and n.endswith(".yml") for n in names)
    assert any(n.startswith("kkgym/training/sweeps/") and n.endswith(".yml") for n in names)
    entry_points = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
    assert "kkgym = kkgym.cli:main" in zipfile.ZipFile(wheel).read(entry_points).decode()

    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=tmp_path)
    py = venv / "bin" / "python"
    purelib = _run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                   cwd=tmp_path).strip()
    (Path(purelib) / "_deps_of_the_test.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    _run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "-q",
          "--disable-pip-version-check", str(wheel)], cwd=tmp_path)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    work = tmp_path / "elsewhere"
    work.mkdir()
    out = _run([str(py), "-c", SCRIPT], cwd=work, env=env)
    assert out.strip().endswith("ok"), out
    listing = _run([str(venv / "bin" / "kkgym"), "list"], cwd=work, env=env)
    assert "FallingTorusChaotic-v0" in listing and "pretrained policies" in listing

    # Training from the wheel, in a folder with no checkout: the shipped hyperparameters, a run
    # folder with its model and final table, a shipped sweep file by name, publishing elsewhere.
    kkgym = str(venv / "bin" / "kkgym")
    run_dir = work / "run"
    _run([kkgym, "train", "--total-timesteps", "2048", "--n-envs", "8", "--eval-freq", "0",
          "--final-eval-episodes", "2", "--no-progress-bar", "--no-tensorboard", "--run-dir",
          str(run_dir)], cwd=work, env=env)
    assert (run_dir / "model.zip").is_file() and (run_dir / "evaluation.json").is_file()
    record = json.loads((run_dir / "args.json").read_text())
    hp_file = Path(record["resolved"]["hyperparams_file"])
    assert hp_file.name == "ppo.yml" and hp_file.resolve().is_relative_to(venv.resolve()), hp_file
    assert record["resolved"]["n_envs"] == 8 and record["resolved"]["total_timesteps"] == 2048
    check = _run([kkgym, "sweep", "ppo-land-flat", "--check"], cwd=work, env=env)
    assert "16 trials of ppo on FallingTorus-v0, 300000 steps each" in check, check
    assert str(venv.resolve()) in check or str(venv) in check  # the package's hyperparams file
    _run([kkgym, "publish", "--out", str(work / "policies"), "--episodes", "2", str(run_dir)],
         cwd=work, env=env)
    card = (work / "policies" / "ppo-FallingTorus-v0.md").read_text()
    assert "kkgym train --algo ppo --env FallingTorus-v0" in card
