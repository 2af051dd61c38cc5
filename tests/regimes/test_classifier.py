"""Tests of the path-regime classifier (kkgym.regimes)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.integrate import odeint

from kkgym.regimes import (
    Regime,
    RegimeFeatures,
    Thresholds,
    Trajectory,
    classify,
    confusion,
    features,
    format_confusion,
    make_labelled_set,
    make_one,
    per_class_recall,
    zero_one_test,
)

D = 0.05  # m
U = 0.15  # m/s, descent speed
DT = 0.025  # s, 40 Hz


def _identity_quats(n: int) -> NDArray[np.float64]:
    return np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))


def _path(
    t: NDArray[np.float64],
    h: NDArray[np.float64],
    dh: NDArray[np.float64],
    quat: NDArray[np.float64] | None = None,
) -> Trajectory:
    """A steady descent at U with the given horizontal position and velocity (T, 2)."""
    pos = np.column_stack([h, 5.0 - U * t])
    vel = np.column_stack([dh, np.full_like(t, -U)])
    q = _identity_quats(t.size) if quat is None else quat
    return Trajectory(t=t, position=pos, velocity=vel, quat=q, D=D)


def _circle(radius: float = 2 * D, period: float = 3.0, T: float = 30.0) -> Trajectory:
    t = np.arange(0.0, T, DT)
    w = 2 * math.pi / period
    h = radius * np.column_stack([np.cos(w * t), np.sin(w * t)])
    dh = radius * w * np.column_stack([-np.sin(w * t), np.cos(w * t)])
    return _path(t, h, dh)


def _sinusoid(amplitude: float = 3 * D, period: float = 2.5, T: float = 30.0) -> Trajectory:
    t = np.arange(0.0, T, DT)
    w = 2 * math.pi / period
    e = np.array([math.cos(0.7), math.sin(0.7)])
    h = np.outer(amplitude * np.sin(w * t), e)
    dh = np.outer(amplitude * w * np.cos(w * t), e)
    return _path(t, h, dh)


def _lorenz_path(T: float = 45.0, seed: int = 3) -> Trajectory:
    """Lorenz (x, y) as horizontal position, ~1 s mean lateral period, a few D across."""
    rng = np.random.default_rng(seed)
    tau = 1.0 / 0.7  # s per Lorenz time unit

    def rhs(y: NDArray[np.float64], _s: float) -> NDArray[np.float64]:
        return np.array([10 * (y[1] - y[0]), y[0] * (28 - y[2]) - y[1], y[0] * y[1] - 8 / 3 * y[2]])

    t = np.arange(0.0, T, DT)
    s = np.concatenate([[0.0], 30.0 + t / tau])
    y = odeint(rhs, np.array([1.0, 1.0, 20.0]) + rng.normal(0, 1, 3), s, rtol=1e-9, atol=1e-9, mxstep=50_000)[
        1:
    ]
    dy = np.array([rhs(row, 0.0) for row in y])
    scale = D / 4.0
    return _path(t, scale * y[:, :2], scale * dy[:, :2] / tau)


def _rotated(traj: Trajectory, alpha: float, offset: tuple[float, float]) -> Trajectory:
    """The whole trajectory rotated by alpha about the vertical and shifted horizontally."""
    c, s = math.cos(alpha), math.sin(alpha)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    qz = np.array([math.cos(alpha / 2), 0.0, 0.0, math.sin(alpha / 2)])
    qw, qx, qy, qzz = traj.quat.T
    # Hamilton product qz (x) q: rotate the body after its own orientation
    q = np.column_stack(
        [
            qz[0] * qw - qz[3] * qzz,
            qz[0] * qx - qz[3] * qy,
            qz[0] * qy + qz[3] * qx,
            qz[0] * qzz + qz[3] * qw,
        ]
    )
    pos = traj.position @ R.T + np.array([offset[0], offset[1], 0.0])
    return Trajectory(t=traj.t, position=pos, velocity=traj.velocity @ R.T, quat=q, D=traj.D)


# ----- the labelled set ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def labelled() -> list[tuple[Trajectory, Regime]]:
    return make_labelled_set(20, 12345)


def test_per_class_recall_on_seeded_set(labelled: list[tuple[Trajectory, Regime]]) -> None:
    pairs = [(label, classify(traj).regime) for traj, label in labelled]
    labels, matrix = confusion(pairs)
    recall = per_class_recall(labels, matrix)
    assert set(recall) == set(Regime)
    bad = {r.name: v for r, v in recall.items() if v < 0.9}
    assert not bad, f"recall < 0.9 for {bad}\n{format_confusion(labels, matrix)}"


def test_labelled_set_is_balanced_reproducible_and_consistent(
    labelled: list[tuple[Trajectory, Regime]],
) -> None:
    counts = {r: sum(1 for _, lab in labelled if lab is r) for r in Regime}
    assert all(c == 20 for c in counts.values())
    again = make_labelled_set(2, 12345)
    assert np.array_equal(again[0][0].position, labelled[0][0].position)
    for traj, label in labelled:
        assert 0.03 <= traj.D <= 0.1
        assert np.allclose(np.linalg.norm(traj.quat, axis=1), 1.0)
        if traj.n_samples < 64 or label is Regime.UNDETERMINED:
            continue
        # velocity is the derivative of position: Simpson's rule over two steps integrates it
        # to the position increments (to 1.6 % at worst, on the fastest Lorenz paths)
        h = traj.t[1] - traj.t[0]
        dx = traj.position[2:] - traj.position[:-2]
        v = traj.velocity
        simpson = h / 3.0 * (v[:-2] + 4.0 * v[1:-1] + v[2:])
        assert np.abs(dx - simpson).max() < 0.03 * np.abs(dx).max(), label
        if label is not Regime.TUMBLING:
            e3z = 1 - 2 * (traj.quat[:, 1] ** 2 + traj.quat[:, 2] ** 2)
            assert np.abs(e3z).min() > math.cos(math.radians(35.0)), "small tilts only"
        assert 0.08 <= -traj.velocity[:, 2].mean() <= 0.25


def test_make_labelled_set_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="n_per_class"):
        make_labelled_set(0, 1)
    with pytest.raises(ValueError, match="n_per_class"):
        make_labelled_set(2.5, 1)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="kind"):
        make_one(Regime.TUMBLING, 2, np.random.default_rng(0))


# ----- hand-made cases ----------------------------------------------------------------------------


def test_pure_circle_is_helical_with_its_sense() -> None:
    res = classify(_circle())
    assert res.regime is Regime.HELICAL, res.reason
    assert res.features.turns == pytest.approx(10.0, abs=0.1)
    assert res.features.circularity > 0.99
    assert res.features.lateral_excursion == pytest.approx(2.0, rel=0.05)
    mirror = _circle(period=-3.0)
    assert classify(mirror).features.turns < -9.9


def test_pure_sinusoid_is_zigzag() -> None:
    res = classify(_sinusoid())
    assert res.regime is Regime.ZIGZAG, res.reason
    assert res.features.planarity < 1e-6
    assert res.features.lateral_excursion == pytest.approx(3.0, rel=0.05)
    assert res.features.chaos_k < 0.2


@pytest.mark.parametrize("drift", [(0.0, 0.0), (0.05, -0.03)])
def test_straight_line_is_vertical(drift: tuple[float, float]) -> None:
    t = np.arange(0.0, 20.0, DT)
    v = np.array(drift)
    res = classify(_path(t, np.outer(t, v), np.tile(v, (t.size, 1))))
    assert res.regime is Regime.VERTICAL, res.reason


def test_no_lateral_displacement_has_no_swing_frequency_and_no_warning() -> None:
    """A record whose horizontal position never moves (velocity jitter only) has no swing
    frequency: NaN, not numpy's 0/0 with a RuntimeWarning (seen in the env fuzz tests)."""
    import warnings

    t = np.arange(0.0, 20.0, DT)
    jitter = 1e-4 * np.random.default_rng(0).standard_normal((t.size, 2))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = classify(_path(t, np.zeros((t.size, 2)), jitter))
    assert math.isnan(res.features.oscillation_frequency)
    assert res.regime is not Regime.ZIGZAG and res.regime is not Regime.CHAOTIC, res.reason


def test_upside_down_vertical_fall_is_not_tumbling() -> None:
    t = np.arange(0.0, 20.0, DT)
    q = np.tile([0.0, 1.0, 0.0, 0.0], (t.size, 1))  # e3 points down: same torus, turned over
    res = classify(_path(t, np.zeros((t.size, 2)), np.zeros((t.size, 2)), q))
    assert res.regime is Regime.VERTICAL, res.reason
    assert res.features.flips == 0


def test_end_over_end_rotation_is_tumbling() -> None:
    t = np.arange(0.0, 20.0, DT)
    a = 2 * math.pi * 0.5 * t  # half a turn per second about the world x axis
    q = np.column_stack([np.cos(a / 2), np.sin(a / 2), 0 * t, 0 * t])
    v = np.array([0.0, 0.08])
    res = classify(_path(t, np.outer(t, v), np.tile(v, (t.size, 1)), q))
    assert res.regime is Regime.TUMBLING, res.reason
    assert res.features.flips == 20


def test_lorenz_path_is_chaotic() -> None:
    res = classify(_lorenz_path())
    assert res.regime is Regime.CHAOTIC, res.reason
    assert res.features.chaos_k > 0.8


def test_ten_samples_is_undetermined() -> None:
    traj = _circle(T=10 * DT)
    assert traj.n_samples == 10
    res = classify(traj)
    assert res.regime is Regime.UNDETERMINED
    assert "samples" in res.reason


def test_single_sample_and_body_at_rest_are_undetermined() -> None:
    one = Trajectory(
        t=np.zeros(1),
        position=np.array([[0.0, 0.0, 1.0]]),
        velocity=np.zeros((1, 3)),
        quat=np.array([[1.0, 0.0, 0.0, 0.0]]),
        D=D,
    )
    assert classify(one).regime is Regime.UNDETERMINED
    t = np.arange(0.0, 20.0, DT)
    rest = Trajectory(
        t=t,
        position=np.tile([0.0, 0.0, 1.0], (t.size, 1)),
        velocity=np.zeros((t.size, 3)),
        quat=_identity_quats(t.size),
        D=D,
    )
    res = classify(rest)
    assert res.regime is Regime.UNDETERMINED
    assert "hardly moves" in res.reason


def test_less_than_two_oscillations_is_undetermined() -> None:
    res = classify(_sinusoid(amplitude=5 * D, period=25.0, T=30.0))
    assert res.regime is Regime.UNDETERMINED, res.reason


def test_non_uniform_sampling_is_resampled() -> None:
    rng = np.random.default_rng(0)
    t = np.sort(rng.uniform(0.0, 30.0, 1200))
    w = 2 * math.pi / 3.0
    h = 2 * D * np.column_stack([np.cos(w * t), np.sin(w * t)])
    dh = 2 * D * w * np.column_stack([-np.sin(w * t), np.cos(w * t)])
    res = classify(_path(t, h, dh))
    assert res.regime is Regime.HELICAL, res.reason


def test_window_drops_samples() -> None:
    traj = _circle()
    sub = traj.window(10.0, 20.0)
    assert sub.t[0] >= 10.0 and sub.t[-1] <= 20.0
    assert classify(sub).regime is Regime.HELICAL
    with pytest.raises(ValueError, match="window"):
        traj.window(100.0)


def test_custom_thresholds_change_the_decision() -> None:
    traj = _sinusoid(amplitude=0.4 * D)
    assert classify(traj).regime is Regime.ZIGZAG
    strict = Thresholds(vertical_excursion=0.5, vertical_velocity_ratio=5.0)
    assert classify(traj, strict).regime is Regime.VERTICAL


# ----- the 0-1 test -------------------------------------------------------------------------------


def test_zero_one_test_periodic_is_regular() -> None:
    j = np.arange(1000)
    assert zero_one_test(np.sin(2 * math.pi * j / 7.3)) < 0.2
    two = np.sin(2 * math.pi * j / 7.3) + 0.5 * np.cos(2 * math.pi * j / (7.3 * math.sqrt(2)))
    assert zero_one_test(two) < 0.2  # quasi-periodic


def test_zero_one_test_logistic_map_is_chaotic() -> None:
    x = np.empty(1000)
    x[0] = 0.3
    for k in range(1, x.size):
        x[k] = 4.0 * x[k - 1] * (1.0 - x[k - 1])
    assert zero_one_test(x) > 0.8


def test_zero_one_test_lorenz_is_chaotic_and_white_noise_too() -> None:
    traj = _lorenz_path(T=60.0, seed=11)
    vx = traj.velocity[::5, 0]  # ~8 samples per mean period
    assert zero_one_test(vx) > 0.8
    noise = np.random.default_rng(1).standard_normal(1000)
    assert zero_one_test(noise) > 0.8  # the test cannot tell noise from chaos


def test_zero_one_test_is_deterministic_and_validates() -> None:
    x = np.random.default_rng(2).standard_normal(500)
    assert zero_one_test(x) == zero_one_test(x)
    assert zero_one_test(np.ones(100)) == 0.0
    with pytest.raises(ValueError, match="phi"):
        zero_one_test(np.ones(10))
    with pytest.raises(ValueError, match="phi"):
        zero_one_test([1.0, math.nan] * 20)
    with pytest.raises(ValueError, match="ncut"):
        zero_one_test(x, ncut=400)
    with pytest.raises(ValueError, match="n_c"):
        zero_one_test(x, n_c=0)


# ----- invalid inputs -----------------------------------------------------------------------------


def _valid(n: int = 100) -> dict[str, object]:
    t = np.arange(n) * DT
    return {
        "t": t,
        "position": np.zeros((n, 3)),
        "velocity": np.zeros((n, 3)),
        "quat": _identity_quats(n),
        "D": D,
    }


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("t", np.zeros((100, 1))),
        ("t", np.arange(100)[::-1] * DT),
        ("t", np.zeros(100)),
        ("t", np.r_[np.nan, np.arange(99) * DT]),
        ("position", np.zeros((100, 2))),
        ("position", np.zeros((99, 3))),
        ("position", np.full((100, 3), np.inf)),
        ("velocity", np.zeros((100, 4))),
        ("velocity", np.full((100, 3), np.nan)),
        ("quat", np.zeros((100, 3))),
        ("quat", np.tile([1.0, 0.1, 0.0, 0.0], (100, 1))),
        ("quat", np.tile([np.nan, 0.0, 0.0, 0.0], (100, 1))),
        ("D", 0.0),
        ("D", -0.05),
        ("D", math.nan),
        ("D", True),
        ("position", "abc"),
    ],
)
def test_invalid_trajectory_raises_naming_the_field(field: str, value: object) -> None:
    kwargs = _valid()
    kwargs[field] = value
    with pytest.raises(ValueError, match=field):
        Trajectory(**kwargs)  # type: ignore[arg-type]


def test_empty_trajectory_raises() -> None:
    with pytest.raises(ValueError, match="t must"):
        Trajectory(**_valid(0))  # type: ignore[arg-type]


def test_trajectory_arrays_are_copied_and_read_only() -> None:
    kwargs = _valid()
    pos = kwargs["position"]
    traj = Trajectory(**kwargs)  # type: ignore[arg-type]
    assert isinstance(pos, np.ndarray)
    pos[0, 0] = 1.0
    assert traj.position[0, 0] == 0.0
    with pytest.raises(ValueError):
        traj.position[0, 0] = 2.0


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("min_samples", 8),
        ("min_samples", 64.0),
        ("min_flips", 0),
        ("min_extent", -1.0),
        ("vertical_excursion", 0.0),
        ("vertical_velocity_ratio", math.inf),
        ("min_cycles", math.nan),
        ("chaos_k", 1.5),
        ("chaos_broadband", 0.0),
        ("helical_steadiness", -0.1),
        ("helical_min_turns", "2"),
        ("zigzag_planarity", 0.5),  # above helical_planarity = 0.3
    ],
)
def test_invalid_thresholds_raise_naming_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        Thresholds(**{field: value})  # type: ignore[arg-type]


def test_classify_rejects_non_thresholds() -> None:
    with pytest.raises(ValueError, match="thresholds"):
        classify(_circle(), {"chaos_k": 0.5})  # type: ignore[arg-type]


# ----- invariances --------------------------------------------------------------------------------

_ORIENTATION_SENSITIVE = {"turns", "rotation_steadiness"}


def _assert_features_close(a: RegimeFeatures, b: RegimeFeatures, skip: set[str]) -> None:
    for f in dataclasses.fields(RegimeFeatures):
        if f.name in skip:
            continue
        x, y = float(getattr(a, f.name)), float(getattr(b, f.name))
        assert x == pytest.approx(y, rel=1e-6, abs=1e-9, nan_ok=True), f.name


@pytest.mark.parametrize("alpha", [0.3, 2.0, -2.7])
@pytest.mark.parametrize(
    ("regime", "kind"),
    [
        (Regime.ZIGZAG, 1),
        (Regime.ZIGZAG, 2),
        (Regime.HELICAL, 2),
        (Regime.CHAOTIC, 0),
        (Regime.TUMBLING, 1),
        (Regime.VERTICAL, 2),
    ],
)
def test_features_invariant_under_horizontal_translation_and_rotation(
    regime: Regime, kind: int, alpha: float
) -> None:
    traj = make_one(regime, kind, np.random.default_rng(kind + 10))
    moved = _rotated(traj, alpha, (3.0, -1.5))
    # exactly planar paths (ZIGZAG 2) have a velocity passing through zero, where the winding
    # angle jumps by +-pi with a sign set by rounding: only there is turns ill-conditioned
    skip = _ORIENTATION_SENSITIVE if (regime, kind) == (Regime.ZIGZAG, 2) else set()
    _assert_features_close(features(traj), features(moved), skip)
    assert classify(moved).regime is classify(traj).regime


def test_mirror_image_flips_the_rotation_sense() -> None:
    traj = make_one(Regime.HELICAL, 0, np.random.default_rng(4))
    mirror = Trajectory(
        t=traj.t,
        position=traj.position * [1.0, -1.0, 1.0],
        velocity=traj.velocity * [1.0, -1.0, 1.0],
        quat=traj.quat,
        D=traj.D,
    )
    a, b = features(traj), features(mirror)
    assert a.turns == pytest.approx(-b.turns)
    assert a.circularity == pytest.approx(-b.circularity)
    assert classify(mirror).regime is Regime.HELICAL


# ----- helpers ------------------------------------------------------------------------------------


def test_confusion_counts_and_validates() -> None:
    pairs = [
        (Regime.ZIGZAG, Regime.ZIGZAG),
        (Regime.ZIGZAG, Regime.HELICAL),
        (Regime.HELICAL, Regime.HELICAL),
    ]
    labels, m = confusion(pairs)
    assert labels == list(Regime)
    iz, ih = labels.index(Regime.ZIGZAG), labels.index(Regime.HELICAL)
    assert m[iz, iz] == 1 and m[iz, ih] == 1 and m[ih, ih] == 1 and m.sum() == 3
    rec = per_class_recall(labels, m)
    assert rec == {Regime.ZIGZAG: 0.5, Regime.HELICAL: 1.0}
    assert "accuracy 0.6667" in format_confusion(labels, m)
    with pytest.raises(ValueError, match="pairs"):
        confusion([(Regime.ZIGZAG, "zigzag")])  # type: ignore[list-item]


def test_features_as_dict_and_reason() -> None:
    res = classify(_circle())
    d = res.features.as_dict()
    assert d["n_samples"] == res.features.n_samples
    assert res.reason and "turns" in res.reason


def _figure_eight(b: float) -> Trajectory:
    """x = A sin(wt), y = b A sin(2wt): a figure-eight, no steady rotation."""
    t = np.arange(0.0, 30.0, DT)
    w, A = 2 * math.pi / 3.0, 3 * D
    h = np.column_stack([A * np.sin(w * t), b * A * np.sin(2 * w * t)])
    dh = np.column_stack([A * w * np.cos(w * t), 2 * b * A * w * np.cos(2 * w * t)])
    return _path(t, h, dh)


def test_fallback_decides_only_when_a_score_is_high_enough() -> None:
    slim = classify(_figure_eight(0.2))  # planarity 0.4: no rule, but mostly along x
    assert slim.regime is Regime.ZIGZAG
    assert "fallback" in slim.reason
    round_ = classify(_figure_eight(0.5))  # equal velocity amplitudes on both axes
    assert round_.regime is Regime.UNDETERMINED
    assert "no rule fired" in round_.reason
