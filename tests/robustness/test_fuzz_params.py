"""Fuzzing TorusParams (hypothesis): every valid torus runs whole episodes cleanly, and every invalid
value is a ValueError whose message starts with the field's name.

"Valid" means the documented ranges, extremes included: D from 1 mm to 1 m, D/d - 1 over all of
Table 1 ([1.01, 100], ends exact) with the paper's torque model, d/D up to just below
8 exp(-13/6) = 0.9165 with the slender-body one, gamma from 1e-3 to 1e3 with 0.999 and 1.001, fluids
from air-like (1 kg/m^3) to mercury-like (2e4 kg/m^3), nu from 1e-7 to 1e-3 m^2/s, g from 0.1 to
100 m/s^2, both inertia conventions, both memory modes.
"""

from __future__ import annotations

import math
import re
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import kkgym  # noqa: F401  (registers the ids)
from kkgym.physics import InertiaModel, MemoryMode, TorqueModel, TorusParams, kernel
from kkgym.physics.params import EPS_MAX_T3
from kkgym.physics.table import GXY_RANGE

#: Shared hypothesis settings: no deadline (shared slow cores), no example database on disk.
FUZZ = settings(deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])


def log_uniform(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(math.log(lo), math.log(hi)).map(lambda x: min(max(math.exp(x), lo), hi))


def or_extremes(base: st.SearchStrategy[Any], *values: Any) -> st.SearchStrategy[Any]:
    """``base``, or one of the hand-picked extremes (hypothesis also shrinks toward them)."""
    return st.one_of(st.sampled_from(values), base)


LO, HI = GXY_RANGE
X_TABLE = or_extremes(log_uniform(LO, HI), LO, LO * (1 + 1e-9), 4.0, HI * (1 - 1e-9), HI)
EPS_SLENDER = or_extremes(log_uniform(1e-3, 0.9164), 1e-3, 0.5, 0.9164, EPS_MAX_T3 * (1 - 1e-9))
GAMMA = or_extremes(log_uniform(1e-3, 1e3).map(lambda g: 1.001 if g == 1.0 else g),
                    1e-3, 0.5, 0.999, 1.0 + 1e-6, 1.001, 1.2, 7.8, 1e3)


@st.composite
def torus_kwargs(draw: st.DrawFn) -> dict[str, Any]:
    """Keyword arguments of a valid TorusParams, spread over every field's documented range."""
    model = draw(st.sampled_from(TorqueModel))
    D = draw(or_extremes(log_uniform(1e-3, 1.0), 1e-3, 0.05, 1.0))
    if model is TorqueModel.PAPER:
        d = D / (1.0 + draw(X_TABLE))
    else:
        d = D * draw(EPS_SLENDER)
    return {
        "D": D, "d": d, "gamma": draw(GAMMA),
        "rho_f": draw(or_extremes(log_uniform(1.0, 2e4), 1.2, 1000.0, 13_500.0)),
        "nu": draw(or_extremes(log_uniform(1e-7, 1e-3), 1.5e-5, 1e-6)),
        "g": draw(or_extremes(log_uniform(0.1, 100.0), 1.62, 9.81)),
        "B_U": draw(or_extremes(st.floats(0.0, 100.0), 0.0, 18.0)),
        "k_circ": draw(or_extremes(st.floats(-1.0, 1.0), 0.0)),
        "drag": draw(st.booleans()),
        "C_ax": draw(or_extremes(st.floats(0.0, 5.0), 0.0, 1.2)),
        "C_ip": draw(or_extremes(st.floats(0.0, 5.0), 0.0, 1.0)),
        "inertia": draw(st.sampled_from([*InertiaModel, *(m.value for m in InertiaModel)])),
        "torque_model": draw(st.sampled_from([model, model.value])),
        "memory": draw(st.sampled_from([*MemoryMode, *(m.value for m in MemoryMode)])),
        "tau": draw(st.one_of(st.none(), log_uniform(1e-4, 1e3))),
    }


def _finite_info(info: dict[str, Any]) -> bool:
    return all(math.isfinite(v) for v in info.values() if isinstance(v, float))


@settings(FUZZ, max_examples=600)
@given(kw=torus_kwargs(), seed=st.integers(0, 2**32 - 1))
def test_every_valid_torus_runs_whole_episodes_with_finite_bounded_output(
    kw: dict[str, Any], seed: int
) -> None:
    params = TorusParams(**kw)
    env = gym.make("FallingTorus-v0", params=params)
    space = env.observation_space
    assert np.all(np.isfinite(space.high)), "the bounds of a torus in range must be finite"
    rng = np.random.default_rng(seed)
    obs, info = env.reset(seed=seed)
    assert space.contains(obs)
    term = trunc = False
    n = 0
    while not (term or trunc):
        obs, r, term, trunc, info = env.step(rng.uniform(-1.0, 1.0, 3).astype(np.float32))
        n += 1
        assert space.contains(obs), (n, obs, space.high)
        assert math.isfinite(r)
        assert _finite_info(info), info
        assert n <= 800
    # A NUMERICAL_ERROR is the integrator refusing a stiff torus, and only that: it happens exactly
    # when the viscous decay alone needs more RK4 steps per substep than MAX_SUBDIVISION (a
    # millimetre torus in a viscous fluid), and never when it needs a quarter of them or fewer.
    k_damp = (params.omega1 + params.omega3) * env.unwrapped.config.h / kernel.STEP_DECAY
    event("numerical error" if "numerical_error" in info else "landed" if term else "time limit")
    if k_damp > kernel.MAX_SUBDIVISION:
        assert n == 1 and trunc and info["numerical_error"]
    if k_damp <= kernel.MAX_SUBDIVISION / 4:
        assert "numerical_error" not in info, (k_damp, params)


# ----- invalid values -------------------------------------------------------------------------
POSITIVE = ("D", "d", "gamma", "rho_f", "nu", "g")
NON_NEGATIVE = ("B_U", "C_ax", "C_ip")
NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf, np.float64(np.nan), np.float32(np.inf)])
NEGATIVE = log_uniform(1e-300, 1e300).map(lambda x: -x)
NOT_A_NUMBER = st.sampled_from(
    ["0.05", "", None, [0.05], (0.05,), {"v": 0.05}, 0.05 + 0j, np.array(0.05), np.array([0.05]),
     object()]
)
BOOLS = st.sampled_from([True, False, np.bool_(True), np.bool_(False)])


def _raises_naming(name: str, **kwargs: Any) -> None:
    with pytest.raises(ValueError, match=rf"^{re.escape(name)} must"):
        TorusParams(**kwargs)


@settings(FUZZ, max_examples=200)
@given(kw=torus_kwargs(), name=st.sampled_from(POSITIVE),
       bad=st.one_of(st.sampled_from([0, 0.0, -0.0]), NEGATIVE, NON_FINITE, NOT_A_NUMBER, BOOLS))
def test_positive_field_rejects_non_positive_non_finite_and_non_numbers(
    kw: dict[str, Any], name: str, bad: Any
) -> None:
    _raises_naming(name, **{**kw, name: bad})


@settings(FUZZ, max_examples=60)
@given(kw=torus_kwargs(), name=st.sampled_from(NON_NEGATIVE),
       bad=st.one_of(NEGATIVE, NON_FINITE, NOT_A_NUMBER, BOOLS))
def test_non_negative_field_rejects_negative_non_finite_and_non_numbers(
    kw: dict[str, Any], name: str, bad: Any
) -> None:
    _raises_naming(name, **{**kw, name: bad})


@settings(FUZZ, max_examples=40)
@given(kw=torus_kwargs(), bad=st.one_of(NON_FINITE, NOT_A_NUMBER))
def test_k_circ_rejects_non_finite_and_non_numbers(kw: dict[str, Any], bad: Any) -> None:
    _raises_naming("k_circ", **{**kw, "k_circ": bad})


def test_k_circ_rejects_bools_like_every_other_numeric_field() -> None:
    """BUG (kkgym/physics/params.py, TorusParams.__post_init__, the k_circ check): D=True, tau=True,
    B_U=True ... are rejected, and so is k_circ=np.True_, but k_circ=True is accepted as 1.0 because
    the check tests isinstance(..., int) without excluding bool."""
    _raises_naming("k_circ", k_circ=True)


@settings(FUZZ, max_examples=40)
@given(kw=torus_kwargs(),
       bad=st.one_of(st.sampled_from([0, 0.0]), NEGATIVE, NON_FINITE,
                     NOT_A_NUMBER.filter(lambda v: v is not None), BOOLS))  # None: tau = t_g
def test_tau_rejects_non_positive_non_finite_and_non_numbers(kw: dict[str, Any], bad: Any) -> None:
    _raises_naming("tau", **{**kw, "tau": bad})


@settings(FUZZ, max_examples=30)
@given(kw=torus_kwargs(), bad=st.sampled_from([0, 1, 1.0, "True", "yes", None, [True], 0.5]))
def test_drag_rejects_anything_but_a_bool(kw: dict[str, Any], bad: Any) -> None:
    _raises_naming("drag", **{**kw, "drag": bad})


@settings(FUZZ, max_examples=60)
@given(kw=torus_kwargs(), name=st.sampled_from(["memory", "inertia", "torque_model"]),
       bad=st.one_of(st.text(max_size=12), st.sampled_from([None, 0, 1, 1.5, [], {}, True])))
def test_enum_field_rejects_unknown_values(kw: dict[str, Any], name: str, bad: Any) -> None:
    valid = {m.value for e in (MemoryMode, InertiaModel, TorqueModel) for m in e}
    if isinstance(bad, str) and bad in valid:
        return
    _raises_naming(name, **{**kw, name: bad})


@settings(FUZZ, max_examples=20)
@given(kw=torus_kwargs(),
       one=st.sampled_from([1, 1.0, np.float64(1.0), np.float32(1.0), np.int64(1), 1.0 + 1e-17]))
def test_gamma_equal_to_one_is_rejected(kw: dict[str, Any], one: Any) -> None:
    with pytest.raises(ValueError, match=r"^gamma must differ from 1"):
        TorusParams(**{**kw, "gamma": one})


@settings(FUZZ, max_examples=40)
@given(kw=torus_kwargs(), model=st.sampled_from(TorqueModel),
       eps=or_extremes(st.floats(EPS_MAX_T3, 50.0), EPS_MAX_T3, 0.9165, 1.0, 2.0))
def test_eps_at_or_beyond_the_damping_limit_is_rejected(
    kw: dict[str, Any], model: TorqueModel, eps: float
) -> None:
    # d = eps D is rounded: keep only draws whose stored ratio is still at or beyond the limit.
    d = eps * kw["D"]
    if not d / kw["D"] >= EPS_MAX_T3:
        return
    with pytest.raises(ValueError, match=r"^d/D must be <"):
        TorusParams(**{**kw, "d": d, "torque_model": model})


@settings(FUZZ, max_examples=40)
@given(kw=torus_kwargs(),
       x=st.one_of(st.floats(1.0 / EPS_MAX_T3 - 1.0 + 1e-6, LO * (1 - 1e-9)),
                   st.floats(HI * (1 + 1e-9), 1e6),
                   st.sampled_from([1.0, 1.0099, 100.0001, 101.0, 1e3])))
def test_D_over_d_outside_table_1_is_rejected_with_the_paper_model_only(
    kw: dict[str, Any], x: float
) -> None:
    geometry = {"d": kw["D"] / (1.0 + x)}
    with pytest.raises(ValueError, match=r"^D/d - 1 must lie in Table 1's range"):
        TorusParams(**{**kw, **geometry, "torque_model": "paper"})
    # The same torus is fine with the slender-body law, which does not read Table 1.
    TorusParams(**{**kw, **geometry, "torque_model": "slender_body"})


def test_a_torus_whose_derived_quantities_underflow_is_rejected_naming_D_and_d() -> None:
    # D = 1e-100 m is finite and positive, but its mass and moments of inertia underflow to 0.
    with pytest.raises(ValueError, match=r"D=1e-100, d=2e-101"):
        TorusParams(D=1e-100, d=2e-101)
