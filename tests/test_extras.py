"""The ``train`` extra carries what the RL Zoo's loop imports (``make`` and ``.ci/run`` install it),
including what rl_zoo3 uses without declaring it, and the versions installed here satisfy it."""

from __future__ import annotations

import tomllib
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
EXTRAS = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]

#: rl_zoo3's train/enjoy/-optimize on kkgym: the Zoo itself, SB3 and torch, the YAML reader, and
#: what the Zoo imports without declaring it (requests in enjoy, pandas in -optimize's report) or
#: declares below the version it uses (optuna: JournalFileBackend, 4.0).
ZOO_LOOP = ("rl_zoo3", "stable-baselines3", "torch", "pyyaml", "requests", "pandas", "optuna")


def test_train_extra_has_the_zoo_loop() -> None:
    train = {canonicalize_name(Requirement(r).name): Requirement(r) for r in EXTRAS["train"]}
    missing = sorted(set(map(canonicalize_name, ZOO_LOOP)) - set(train))
    assert not missing, f"the train extra lacks {missing}"
    # the Makefile installs these extras, so `make test` and .ci/run get the train extra
    assert ".[train," in (ROOT / "Makefile").read_text()


def test_installed_versions_satisfy_the_train_extra() -> None:
    for spec in EXTRAS["train"]:
        req = Requirement(spec)
        try:
            installed = version(req.name)
        except PackageNotFoundError:
            continue  # the extra is not installed here
        assert req.specifier.contains(installed, prereleases=True), f"{req.name} {installed} vs {spec}"
