"""kkgym.control.evaluate: paired seeds, the vector runner against a single-env loop, tables and files."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the repo root: agents/ is not installed

import kkgym  # noqa: F401
from kkgym.control import evaluate, heuristics
from kkgym.control.models import PRETRAINED_DIR


def test_wilson_interval_known_values() -> None:
    lo, hi = evaluate.wilson_interval(95, 100)
    assert lo == pytest.approx(0.8882, abs=1e-4) and hi == pytest.approx(0.9785, abs=1e-4)
    lo, hi = evaluate.wilson_interval(0, 20)
    assert lo == 0.0 and hi == pytest.approx(0.1611, abs=1e-4)
    assert evaluate.wilson_interval(10, 10)[1] == pytest.approx(1.0)


def _hand_wilson(k: int, n: int, z: float) -> tuple[float, float]:
    """The interval as it was written out by hand before scipy's replaced it."""
    import math

    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def test_wilson_interval_is_scipys_and_the_same_as_the_hand_written_one() -> None:
    import json

    # every figure of the tables: the manifest's held-out evaluations (the README's headline) ...
    manifest = json.loads((PRETRAINED_DIR / "manifest.json").read_text())
    for entry in manifest["policies"]:
        ev = entry["eval"]
        k = round(ev["success_rate"] * ev["episodes"])
        assert evaluate.wilson_interval(k, ev["episodes"]) == pytest.approx(ev["success_ci95"], abs=1e-12)
    # ... and every k of n up to 200, at 95 % and at z = 2.576 (test_pretrained's 99 %)
    for z in (evaluate.Z95, 2.576):
        for n in (1, 2, 5, 30, 100, 200):
            for k in range(n + 1):
                assert evaluate.wilson_interval(k, n, z) == pytest.approx(_hand_wilson(k, n, z), abs=1e-12)
    # edges: none and all succeed, no trials
    assert evaluate.wilson_interval(0, 200)[0] == 0.0 and evaluate.wilson_interval(200, 200)[1] == 1.0
    assert evaluate.wilson_interval(0, 0) == (0.0, 1.0)
    assert all(type(x) is float for x in evaluate.wilson_interval(3, 7))


def test_vector_runner_equals_single_env_loop() -> None:
    """Episode k of the batched runner is the single env reset with seed + k, step for step."""
    pd = heuristics.PDLeveler()
    eps = evaluate.run_episodes(pd, "FallingTorus-v0", 4, seed=10, batch=2)
    env = gym.make("FallingTorus-v0")
    for e in eps:
        obs, _ = env.reset(seed=e.seed)
        ret, n, effort = 0.0, 0, 0.0
        while True:
            a, _ = pd.predict(obs)
            obs, r, term, trunc, info = env.step(a)
            ret, n, effort = ret + r, n + 1, effort + float(np.sum(a.astype(np.float64) ** 2))
            if term or trunc:
                break
        assert e.seed == 10 + e.index
        assert (e.steps, e.success) == (n, info["success"])
        assert e.episode_return == pytest.approx(ret, rel=1e-9, abs=1e-12)
        assert e.effort == pytest.approx(effort / n)
        assert e.tilt_at_landing_deg == pytest.approx(info["tilt_at_landing_deg"])


def test_results_do_not_depend_on_the_batch_size() -> None:
    ctrl = heuristics.SinusoidalTorque(0.5, 1.0)  # open loop: the per-row clocks must restart on reuse
    a = evaluate.run_episodes(ctrl, "FallingTorus-v0", 5, seed=3, batch=5)
    b = evaluate.run_episodes(ctrl, "FallingTorus-v0", 5, seed=3, batch=2)
    assert [x.index for x in a] == list(range(5))
    assert a == b


def test_evaluate_controllers_writes_the_table(tmp_path: Path) -> None:
    ev = evaluate.evaluate_controllers(["zero", "pd:kp=10,kd=10"], "FallingTorus-v0", episodes=3, seed=0)
    names = [s.controller for s in ev.summaries]
    assert names == ["zero", "pd:kp=10,kd=10"]
    md = ev.markdown()
    assert "success (95 % CI)" in md and "`pd:kp=10,kd=10`" in md
    paths = ev.write(tmp_path)
    assert [p.name for p in paths] == ["evaluation.md", "evaluation.json", "evaluation.csv",
                                       "evaluation_episodes.csv"]
    data = json.loads(paths[1].read_text())
    assert data["summaries"][0]["episodes"] == 3
    assert len(data["episodes_by_controller"]["zero"]) == 3
    assert paths[2].read_text().count("\n") == 3  # header + 2 controllers
    assert paths[3].read_text().count("\n") == 7  # header + 2 x 3 episodes


def test_regime_tasks_report_the_lyapunov_exponent(tmp_path: Path) -> None:
    ev = evaluate.evaluate_controllers(["zero", "chaotifying_tilt"], "FallingTorusChaotic-v0",
                                episodes=3, seed=20_000, lyapunov_episodes=2)
    zero, chaos = ev.summaries
    assert zero.lyapunov_episodes == chaos.lyapunov_episodes == 2
    assert [e.lyapunov is not None for e in ev.records["zero"]] == [True, True, False]
    assert abs(zero.lyapunov_median) < 0.02 and zero.chaos_confirmed_rate == 0.0
    lam = [e.lyapunov for e in ev.records["chaotifying_tilt"][:2]]
    assert min(lam) > 1.0 and chaos.lyapunov_median > 1.0 and chaos.lyapunov_positive_rate == 1.0
    # two episodes are too few for a 95 % interval of the median (the whole range covers it with
    # chance 1/2): unbounded, not [min, max]
    assert chaos.lyapunov_ci95 == (-math.inf, math.inf) and not chaos.induces_chaos
    assert chaos.chaos_confirmed_rate == sum(e.regime == "chaotic" for e in
                                             ev.records["chaotifying_tilt"][:2]) / 2
    md = ev.markdown()
    assert "λ 1/s, median [95 % CI]" in md and "chaotic and λ > 0" in md
    assert f"{chaos.lyapunov_median:.3f} [" in md
    paths = ev.write(tmp_path)
    assert "lyapunov_ci95_low" in paths[2].read_text().splitlines()[0]
    assert "lyapunov_stderr" in paths[3].read_text().splitlines()[0]
    # land-flat: none by default, and no column
    flat = evaluate.evaluate_controllers(["zero"], "FallingTorus-v0", episodes=2, seed=0)
    assert flat.summaries[0].lyapunov_episodes == 0 and "λ" not in flat.markdown()
    with pytest.raises(ValueError, match="lyapunov_episodes"):
        evaluate.evaluate_controllers(["zero"], "FallingTorusChaotic-v0", episodes=2,
                               lyapunov_episodes=3)


def _episode(regime: str, lam: float, se: float) -> evaluate.Episode:
    return evaluate.Episode(index=0, seed=0, success=regime == "chaotic", landed=False, truncated=True,
                     steps=1200, episode_return=0.0, effort=0.0, regime=regime, lyapunov=lam,
                     lyapunov_stderr=se)


def test_chaos_counts_only_with_sensitive_dependence() -> None:
    # an episode is sensitive when lambda exceeds 0 by 1.96 standard errors and reaches 0.05 /s
    assert _episode("chaotic", 0.3, 0.1).sensitive
    assert not _episode("chaotic", 0.3, 0.2).sensitive
    assert not _episode("chaotic", 0.04, 0.001).sensitive
    # a controller induces chaos: chaotic in >= 90 %, median >= 0.05 /s, its 95 % interval > 0
    good = [_episode("chaotic", 0.3 + 0.01 * k, 0.05) for k in range(20)]
    s = evaluate.summarize("c", "FallingTorusChaotic-v0", good, 0)
    assert s.induces_chaos and s.chaos_confirmed_rate == 1.0
    insensitive = [_episode("chaotic", 0.01 * (k - 10), 0.01) for k in range(20)]
    s = evaluate.summarize("c", "FallingTorusChaotic-v0", insensitive, 0)
    assert not s.induces_chaos and s.regimes == {"chaotic": 1.0}
    mixed = good[:17] + [_episode("helical", 0.3, 0.05)] * 3
    assert not evaluate.summarize("c", "FallingTorusChaotic-v0", mixed, 0).induces_chaos


def test_controller_specs() -> None:
    assert isinstance(evaluate.make_controller("pd:kp=5,kd=2", "FallingTorus-v0"), heuristics.PDLeveler)
    s = evaluate.make_controller("sinusoidal:frequency_hz=3", "FallingTorus-v0",
                          env_kwargs={"control_dt": 0.05})
    assert isinstance(s, heuristics.SinusoidalTorque) and s.control_dt == 0.05 and s.frequency_hz == 3
    with pytest.raises(ValueError, match="unknown controller"):
        evaluate.make_controller("lqr", "FallingTorus-v0")
    with pytest.raises(ValueError, match="does not exist"):
        evaluate.make_controller("ppo:/nonexistent/model.zip", "FallingTorus-v0")
    with pytest.raises(ValueError, match="not registered"):
        evaluate.evaluate_controllers(["zero"], "NoSuchTask-v0", episodes=1)
    assert evaluate.controller_label("ppo:runs/abc/model.zip") == "ppo:abc"
    assert evaluate.controller_label("ppo:runs/abc/best_model.zip") == "ppo:abc/best"
    # Short names that would collide fall back to the specs, so no row replaces another.
    specs = ["ppo:a/run/model.zip", "ppo:b/run/model.zip", "ppo:a/run/best_model.zip", "pd"]
    assert evaluate.controller_labels(specs) == [*specs[:2], "ppo:run/best", "pd"]


def test_learning_curve_from_monitor_files(tmp_path: Path) -> None:
    mon = tmp_path / "monitor"
    mon.mkdir()
    for start in (0, 1000):
        rows = "".join(f"{r},{250},{i},{r > 0}\n" for i, r in enumerate([-5.0, 1.0, 9.0]))
        (mon / f"train_{start:010d}.monitor.csv").write_text(
            '#{"t_start": 0, "env_id": "x"}\nr,l,t,is_success\n' + rows)
    c = evaluate.load_learning_curve(tmp_path)
    np.testing.assert_array_equal(c["timesteps"], [250, 500, 750, 1250, 1500, 1750])
    np.testing.assert_array_equal(c["success"], [0, 1, 1, 0, 1, 1])
    pytest.importorskip("matplotlib")
    png = evaluate.plot_learning_curve(tmp_path)
    assert png.name == "learning_curve.png" and png.stat().st_size > 1000
    with pytest.raises(ValueError, match="no monitor files"):
        evaluate.load_learning_curve(tmp_path / "monitor" / "nothing")
