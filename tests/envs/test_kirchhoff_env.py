"""The environments on the Kirchhoff model (docs/physics.md §10): the route in (``params``, a
TorusParams or a preset name), the model's own equations in the env's steps, the same numbers single
and vector, observations inside the declared bounds, and uncontrolled falls landing flat."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import kkgym  # noqa: F401  (registers the env ids)
from kkgym.envs import FallingTorusVectorEnv
from kkgym.physics import kernel, simulate
from kkgym.physics.params import TorusParams, preset
from kkgym.physics.state import tilt_of

KIRCH = TorusParams(model="kirchhoff")


def test_params_route_takes_a_kirchhoff_torus_or_its_preset_name() -> None:
    env = gym.make("FallingTorus-v0", params=KIRCH)
    env.reset(seed=0)
    assert env.unwrapped.torus == KIRCH
    env = gym.make("FallingTorusHelical-v0", params="kirchhoff_spiral")
    env.reset(seed=0)
    assert env.unwrapped.torus == preset("kirchhoff_spiral")


def test_env_steps_are_the_kirchhoff_kernel_and_the_tilt_changes_on_its_own() -> None:
    # No control and no disturbance: the env's state after each control step is the kernel's
    # (Kirchhoff rows, substeps of control_dt / substeps), bit for bit; and the Munk moment turns
    # the torus, where the paper model keeps its tilt.
    env = gym.make("FallingTorus-v0", params=KIRCH, disturbance=0.0)
    env.reset(seed=3, options={"tilt_deg": 40.0, "omega": [0.0, 0.0, 1.0]})
    cfg = env.unwrapped.config
    y0 = env.unwrapped.state.copy()
    b = simulate.make_buffer(KIRCH, y0[None, :])
    paper = simulate.make_buffer(TorusParams(), y0[None, :])
    for _ in range(40):
        env.step(np.zeros(3, dtype=np.float32))
        kernel.advance(b, cfg.h, cfg.substeps, True)
        kernel.advance(paper, cfg.h, cfg.substeps, True)
        assert np.array_equal(env.unwrapped.state, b[0, :13])
    assert tilt_of(b[0, 6:10]) < np.radians(35.0)
    assert tilt_of(paper[0, 6:10]) == pytest.approx(np.radians(40.0), abs=1e-6)


@pytest.mark.parametrize("params", ["kirchhoff", "kirchhoff_tumbling"])
def test_vector_rows_equal_single_envs_on_the_kirchhoff_model(params: str) -> None:
    n = 3
    kw = dict(params=params, release_height=0.3, max_episode_steps=60)  # autoresets
    venv = gym.make_vec("FallingTorus-v0", num_envs=n, **kw)
    obs, _ = venv.reset(seed=100)
    singles = [gym.make("FallingTorus-v0", **kw) for _ in range(n)]
    for i, e in enumerate(singles):
        so, _ = e.reset(seed=100 + i)
        assert np.array_equal(so, obs[i])
    done = [False] * n
    rng = np.random.default_rng(1)
    ends = 0
    for _ in range(150):
        a = rng.uniform(-1.2, 1.2, (n, 3)).astype(np.float32)
        o, r, te, tr, info = venv.step(a)
        for i, e in enumerate(singles):
            if done[i]:
                so, sinfo = e.reset()
                sr, ste, strn = 0.0, False, False
                done[i] = False
            else:
                so, sr, ste, strn, sinfo = e.step(a[i])
                done[i] = ste or strn
                ends += done[i]
            assert np.array_equal(so, o[i]) and sr == r[i] and ste == te[i] and strn == tr[i]
            assert info["tilt_deg"][i] == sinfo["tilt_deg"]
    assert ends >= n


def test_observations_stay_inside_the_kirchhoff_bounds_while_tumbling() -> None:
    # The tumbling preset at full torque and disturbance: the energy bound of
    # EnvConfig._kirchhoff_bounds (through reachable) must hold (the paper model's bound does not
    # apply to this model).
    env = gym.make("FallingTorus-v0", params="kirchhoff_tumbling", release_height=3.0,
                   torque_fraction=0.05)
    obs, _ = env.reset(seed=7)
    rng = np.random.default_rng(2)
    for _ in range(300):
        obs, _, te, tr, _ = env.step(rng.choice([-1.0, 1.0], 3).astype(np.float32))
        assert env.observation_space.contains(obs)
        if te or tr:
            obs, _ = env.reset()


def test_a_reset_torus_beyond_the_kirchhoff_bounds_is_refused() -> None:
    env = gym.make("FallingTorus-v0", params=KIRCH)
    with pytest.raises(ValueError, match="must not reach beyond the observation bounds"):
        env.reset(seed=0, options={"params": preset("kirchhoff_chaotic")})
    env.reset(seed=0, options={"params": KIRCH.replace(gamma=1.15)})  # lighter: inside


def test_uncontrolled_vetchanin_tori_mostly_land_flat_on_the_kirchhoff_model() -> None:
    # docs/physics.md §10.5: on the Kirchhoff model the Munk moment turns released tori broadside
    # (> 90 % land within 5 deg); on the paper model few do. No control, no disturbance.
    frac = {}
    for model in ("kirchhoff", "paper"):
        p = preset("vetchanin_12cm").replace(model=model)
        venv = FallingTorusVectorEnv(num_envs=24, params=p, disturbance=0.0)
        venv.reset(seed=11)
        landed = np.zeros(24, dtype=bool)
        success = np.zeros(24, dtype=bool)
        for _ in range(800):
            _, _, te, tr, info = venv.step(np.zeros((24, 3), dtype=np.float32))
            new = (te | tr) & ~landed
            if (new & te).any():  # "success" is in the infos of steps where an episode ended
                success[new & te] = info["success"][new & te]
            landed |= te | tr
            if landed.all():
                break
        assert landed.all()
        frac[model] = success.mean()
    assert frac["kirchhoff"] >= 0.8
    assert frac["paper"] <= 0.25
