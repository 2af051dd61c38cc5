"""kkgym.pretrained: the loader, list(), and the model cards generated from the manifest."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import kkgym  # noqa: F401
import kkgym.pretrained as pretrained

pytest.importorskip("stable_baselines3")


def test_list_is_the_manifest_and_every_file_ships() -> None:
    entries = json.loads(pretrained.MANIFEST.read_text())["policies"]
    policies = pretrained.list()
    assert [p.name for p in policies] == [e["name"] for e in entries]
    for p in policies:
        assert p.model.is_file() and p.card.is_file(), p.name
        assert p.vecnormalize is None or p.vecnormalize.is_file(), p.name
        assert p.model.parent == pretrained.FOLDER
        lo, hi = p.success_ci95  # the Wilson bounds, to rounding (a lower bound of 1.7e-18 at 0 %)
        assert -1e-12 <= lo <= p.success_rate + 1e-12 and p.success_rate <= hi + 1e-12 <= 1.0 + 2e-12, p.name
    assert {p.algo for p in pretrained.list("FallingTorus-v0")} >= {"ppo", "sac", "td3"}
    assert all(p.env_id == "FallingTorusZigzag-v0" for p in pretrained.list("FallingTorusZigzag-v0"))
    assert [p.name for p in pretrained.list(algo="SAC")] == ["sac-FallingTorus-v0"]


def test_load_normalises_observations_like_training() -> None:
    """The controller's actions are those of plain ``PPO.load`` on observations normalised by the
    shipped VecNormalize statistics, and differ from the model on raw observations."""
    from stable_baselines3 import PPO

    from kkgym.control.models import load_vecnormalize_stats

    policy = pretrained.load("FallingTorus-v0", algo="ppo")
    assert policy.name == "ppo (pretrained)"
    env = gym.make("FallingTorus-v0")
    obs = np.stack([env.reset(seed=s)[0] for s in range(8)])
    p = pretrained.find("FallingTorus-v0", "ppo")
    assert p.vecnormalize is not None
    model = PPO.load(p.model, device="cpu")
    stats = load_vecnormalize_stats(p.vecnormalize)
    expected, _ = model.predict(stats.normalize_obs(obs).astype(np.float32), deterministic=True)
    got, _ = policy.predict(obs, deterministic=True)
    assert got.dtype == np.float32 and got.shape == (8, 3)
    np.testing.assert_allclose(got, np.clip(expected, -1, 1), atol=1e-6)
    raw, _ = model.predict(obs.astype(np.float32), deterministic=True)
    assert not np.allclose(got, np.clip(raw, -1, 1), atol=1e-3)
    single, _ = policy.predict(obs[0], deterministic=True)
    assert single.shape == (3,) and env.action_space.contains(single)


def test_load_lands_flat() -> None:
    """One held-out episode of the shipped land-flat PPO lands within the success tilt."""
    policy = pretrained.load("FallingTorus-v0")
    env = gym.make("FallingTorus-v0")
    obs, _ = env.reset(seed=10_000)
    while True:
        action, _ = policy.predict(obs, deterministic=True)
        obs, _, term, trunc, info = env.step(action)
        if term or trunc:
            break
    assert info["landed"] and info["tilt_at_landing_deg"] <= env.unwrapped.config.success_tilt_deg  # type: ignore[attr-defined]


@pytest.mark.parametrize(("env_id", "algo"), [("FallingTorusZigzag-v0", "sac"), ("CartPole-v1", "ppo"),
                                              ("FallingTorus-v0", "dqn")])
def test_unknown_pair_names_what_ships(env_id: str, algo: str) -> None:
    with pytest.raises(ValueError, match=r"no pretrained .*shipped: .*FallingTorus-v0 \(ppo\)"):
        pretrained.load(env_id, algo=algo)


def test_shipped_cards_are_generated_from_the_manifest() -> None:
    assert pretrained.write_cards(check=True) == [], "run python -m kkgym.pretrained --cards"
    for p in pretrained.list():
        text = p.card.read_text()
        lo, hi = p.success_ci95
        assert f"{100 * p.success_rate:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}]" in text, p.name
        assert f"kkgym train --algo {p.algo} --env {p.env_id}" in text
        assert "kkgym publish" in text  # commands a pip user can run
        assert f'kkgym.pretrained.load("{p.env_id}", algo="{p.algo}")' in text
        assert f"{p.training_steps:,} environment steps" in text
        for k, v in p.entry["versions"].items():
            assert f"{k} {v}" in text


def test_card_check_sees_a_changed_manifest(tmp_path: Path) -> None:
    shutil.copy(pretrained.MANIFEST, tmp_path / "manifest.json")
    written = pretrained.write_cards(tmp_path)
    assert len(written) == len(pretrained.list()) and pretrained.write_cards(tmp_path, check=True) == []
    m = json.loads((tmp_path / "manifest.json").read_text())
    m["policies"][0]["eval"]["success_rate"] = 0.5
    (tmp_path / "manifest.json").write_text(json.dumps(m))
    assert pretrained.write_cards(tmp_path, check=True) == [tmp_path / f"{m['policies'][0]['name']}.md"]


def test_train_command_reproduces_the_run_length() -> None:
    """A run longer than its hyperparameter file's n_timesteps gets --total-timesteps."""
    zz = pretrained.find("FallingTorusZigzag-v0").entry
    assert zz["training_steps"] > zz["hyperparams"]["n_timesteps"]
    assert pretrained.train_command(zz).endswith(f"--total-timesteps {zz['training_steps']}")
    assert "--total-timesteps" not in pretrained.train_command(pretrained.find("FallingTorus-v0").entry)



def test_train_command_repeats_a_best_selections_evaluations() -> None:
    """A policy published with --best was chosen among the run's periodic evaluations: its command
    repeats their frequency and size where they were not kkgym train's defaults (which are checked
    against its own)."""
    from kkgym.training.sb3_trainer import Args

    defaults = Args()
    assert (defaults.eval_freq, defaults.eval_episodes) == (pretrained._TRAIN_EVAL_FREQ,
                                                            pretrained._TRAIN_EVAL_EPISODES)
    entry = dict(pretrained.find("FallingTorus-v0").entry)
    entry["selected"] = {"run_total_steps": entry["training_steps"], "eval_freq": 50_000,
                         "eval_episodes": 32}
    cmd = pretrained.train_command(entry)
    assert cmd.endswith("--eval-freq 50000") and "--eval-episodes" not in cmd
    entry["selected"] = {**entry["selected"], "eval_freq": 100_000, "eval_episodes": 16}
    assert pretrained.train_command(entry).endswith("--eval-episodes 16")

def test_corrupt_manifest_is_a_value_error(tmp_path: Path) -> None:
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"manifest.*corrupt"):
        pretrained.manifest(tmp_path / "manifest.json")
    (tmp_path / "manifest.json").write_text("{}")
    with pytest.raises(ValueError, match="no 'policies' list"):
        pretrained.manifest(tmp_path / "manifest.json")


def test_module_lists_and_checks() -> None:
    out = subprocess.run([sys.executable, "-m", "kkgym.pretrained", "--check"], capture_output=True,
                         text=True, check=False)
    assert out.returncode == 0, out.stdout + out.stderr
    out = subprocess.run([sys.executable, "-m", "kkgym.pretrained"], capture_output=True, text=True,
                         check=True)
    assert len(out.stdout.splitlines()) == len(pretrained.list())


# ----- the evaluation and headline tables (kkgym.pretrained.tables) -------------------------------
def test_table_markers() -> None:
    from kkgym.pretrained import tables

    s, e = tables.EVAL_START, tables.EVAL_END
    text = f"# T\n\nbefore\n{s}\nold table\n{e}\nafter\n"
    assert tables.replace_between_markers(text, "| new |") == f"# T\n\nbefore\n{s}\n| new |\n{e}\nafter\n"
    assert tables.between_markers(text) == "old table"
    assert tables.replace_between_markers("no markers here", "x") is None
    h = f"{tables.HEADLINE_START}\nx\n{tables.HEADLINE_END}"
    assert tables.replace_between_markers(h, "y", tables.HEADLINE_START, tables.HEADLINE_END) == \
        f"{tables.HEADLINE_START}\ny\n{tables.HEADLINE_END}"


def test_baselines_tables_cover_every_shipped_policy() -> None:
    """docs/baselines.md's tables (``--tables``) have a row for each shipped policy, with the
    manifest's success figure, on the manifest's episodes and seeds."""
    from kkgym.pretrained import tables

    read = tables.read_tables(tables.BASELINES_MD.read_text())
    for p in pretrained.list():
        n, seed, rows = read[p.env_id]
        assert (n, seed) == (p.episodes, p.entry["eval"]["seed"])
        row = next(r for r in rows if r.controller == f"{p.algo}{tables.PRETRAINED_LABEL}")
        assert row.success == round(100 * p.success_rate, 1), p.name


def test_readme_headline_is_generated() -> None:
    """The README's headline table is what ``python -m kkgym.pretrained --headline README.md``
    writes from the manifest and docs/baselines.md, so neither can change without it."""
    from kkgym.pretrained import tables

    readme = tables.BASELINES_MD.parents[1] / "README.md"
    assert tables.between_markers(readme.read_text(), tables.HEADLINE_START, tables.HEADLINE_END) == \
        tables.headline_table(), "run python -m kkgym.pretrained --headline README.md"


def test_headline_command_writes_between_the_markers(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from kkgym.pretrained import tables

    page = tmp_path / "R.md"
    page.write_text(f"# R\n\n{tables.HEADLINE_START}\nold\n{tables.HEADLINE_END}\n\nafter\n")
    assert pretrained.main(["--headline", str(page)]) == 0
    assert page.read_text() == (f"# R\n\n{tables.HEADLINE_START}\n{tables.headline_table()}\n"
                                f"{tables.HEADLINE_END}\n\nafter\n")
    assert pretrained.main(["--headline", str(tmp_path / "missing.md")]) == 1  # printed instead
    assert pretrained.main(["--headline", str(page), "--baselines", str(page)]) == 2  # no tables
    assert "no <!-- eval-table:start -->" in capsys.readouterr().err


def test_best_heuristic_ranks_chaos_confirmed_first() -> None:
    from kkgym.pretrained.tables import Row, _best_heuristic

    rows = [Row("chaotic_tilt", 92.0, "92.0 % [87.4, 95.0]", "-0.742 [-0.748, -0.731]", 0.0),
            Row("chaotifying_tilt", 90.0, "90.0 %", "1.7 [1.6, 1.8]", 90.0),
            Row("ppo (pretrained)", 99.0, "99.0 %", None, 99.0)]
    assert _best_heuristic(rows, chaotic=True).controller == "chaotifying_tilt"
    assert _best_heuristic(rows, chaotic=False).controller == "chaotic_tilt"
    assert _best_heuristic(rows[2:], chaotic=False) is None


def test_headline_refuses_tables_of_other_seeds(tmp_path: Path) -> None:
    from kkgym.pretrained import tables

    page = tmp_path / "b.md"
    page.write_text(tables.BASELINES_MD.read_text().replace("reset seeds 10000…", "reset seeds 0…"))
    with pytest.raises(ValueError, match="from seed 0"):
        tables.headline_table(page)
    page.write_text("no tables")
    with pytest.raises(ValueError, match="markers"):
        tables.headline_table(page)
