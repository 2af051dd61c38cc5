"""Path-regime classifier for a falling body: VERTICAL, ZIGZAG, HELICAL, CHAOTIC, TUMBLING.

Pure numpy/scipy; it reads a sampled trajectory (time, world position and velocity, orientation)
and knows nothing about the dynamics that produced it, so it classifies simulated and measured
falls alike. Every formula and threshold is written out in ``docs/regimes.md``.

Pipeline: :class:`Trajectory` (validated samples) -> :func:`features` (a :class:`RegimeFeatures`
of scale-free numbers, each invariant under horizontal translation and rotation about the
vertical) -> :func:`classify` (a fixed decision order over :class:`Thresholds`).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import scipy.fft as sfft
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

# ----- feature constants (part of the feature definitions, not decision thresholds) ---------------

#: |e3 . z| the body axis must reach on each side for a sign change to count as a flip: the axis
#: has to come back within arccos(0.25) = 75.5 deg of the vertical, so rocking near edge-on
#: (tilt ~ 90 deg, e3 . z ~ 0) is not counted as a flip over and over.
FLIP_BAND = 0.25
#: Number of spectral peaks whose power counts as "periodic": 4 covers a planar two-frequency
#: (quasi-periodic) path, whose complex lateral-velocity spectrum has lines at +-f1 and +-f2.
N_PEAKS = 4
#: Half-width of a peak, in FFT bins: the Hann main lobe is +-2 bins; one more absorbs a slow
#: amplitude or frequency drift (a spiral settling, a zigzag growing from rest).
PEAK_HALF_WIDTH = 3
#: The 0-1 test's input is subsampled to about this many points per mean lateral period, so its
#: random frequencies c in (pi/5, 4pi/5) rad/sample probe 0.8-3.2 times the mean frequency, where a
#: chaotic signal has a continuous spectrum. Denser sampling ("oversampling") pushes every c into
#: the empty high-frequency tail and drives K to 0 even for chaos (Gottwald & Melbourne 2009).
ZERO_ONE_SAMPLES_PER_PERIOD = 8.0
#: Longest input given to the 0-1 test; longer records keep their last points (past any transient).
ZERO_ONE_MAX_POINTS = 1000
#: Fewest subsampled points (about 10 mean periods) for which the 0-1 test is run at all.
ZERO_ONE_MIN_POINTS = 80
#: Number of random c values of the 0-1 test, and the seed that draws them (results reproducible).
ZERO_ONE_N_C = 100
ZERO_ONE_SEED = 0

#: Degree of the least-squares polynomial drift removed from the horizontal velocity: 0 removes
#: only the mean (a steady glide); 2 also removes a slowly turning or decelerating glide, which a
#: fall from rest often shows, while taking little from an oscillation of >= 2 cycles.
VELOCITY_DRIFT_DEGREE = 2
#: Degree of the drift removed from the horizontal position: one more than the velocity's.
POSITION_DRIFT_DEGREE = VELOCITY_DRIFT_DEGREE + 1

# Relative tolerance on sampling intervals below which the samples are taken as uniform.
_UNIFORM_RTOL = 1e-3
# Relative tolerance on quaternion norms.
_QUAT_NORM_TOL = 1e-3


class Regime(enum.Enum):
    """Path regime of a falling body (definitions in ``docs/regimes.md``)."""

    #: Straight fall, vertical or oblique (steady glide): lateral excursion about a line < D/4.
    VERTICAL = "vertical"
    #: Planar lateral oscillation (fluttering), periodic or quasi-periodic.
    ZIGZAG = "zigzag"
    #: Steady rotation of the lateral motion in one sense (circle, helix, spiral, epicycle).
    HELICAL = "helical"
    #: Aperiodic lateral motion: 0-1 test K near 1 and a broadband spectrum.
    CHAOTIC = "chaotic"
    #: The body axis turns over repeatedly (end-over-end rotation about a diameter).
    TUMBLING = "tumbling"
    #: Too short, too few oscillations, or degenerate: no regime is claimed.
    UNDETERMINED = "undetermined"


def _as_array(name: str, value: ArrayLike) -> FloatArray:
    try:
        arr = np.array(value, dtype=np.float64)  # a copy: the caller cannot mutate it later
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a numeric array, got {type(value).__name__}") from None
    return arr


def _check_finite(name: str, arr: FloatArray) -> None:
    bad = ~np.isfinite(arr)
    if bad.any():
        first = np.unravel_index(int(np.argmax(bad)), arr.shape)
        raise ValueError(
            f"{name} must contain only finite values, got {arr[first]!r} at index "
            f"{tuple(int(i) for i in first)}"
        )


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A sampled trajectory of a falling body, validated on construction (arrays are copied and
    made read-only).

    Attributes:
        t: (T,) sample times, s, strictly increasing, T >= 1. Non-uniform sampling is allowed
            (features resample onto a uniform grid).
        position: (T, 3) centre position in the world frame, m; z points up.
        velocity: (T, 3) centre velocity in the world frame, m/s; should be the derivative of
            ``position`` (analytic or finite differences).
        quat: (T, 4) unit quaternions (w, x, y, z), body -> world; body axis 3 is the symmetry axis.
            Norms must be 1 within 1e-3; they are renormalised. The sign of q is irrelevant.
        D: body diameter (torus centre-line diameter), m > 0: the length scale of all thresholds.
    """

    t: FloatArray
    position: FloatArray
    velocity: FloatArray
    quat: FloatArray
    D: float

    def __post_init__(self) -> None:
        t = _as_array("t", self.t)
        if t.ndim != 1 or t.size < 1:
            raise ValueError(f"t must be a 1-D array with at least 1 sample, got shape {t.shape}")
        _check_finite("t", t)
        if t.size > 1:
            dt = np.diff(t)
            if np.any(dt <= 0.0):
                k = int(np.argmax(dt <= 0.0))
                raise ValueError(
                    f"t must be strictly increasing, got t[{k}] = {t[k]!r} >= t[{k + 1}] = {t[k + 1]!r}"
                )
        n = t.size
        arrays = {}
        for name, width in (("position", 3), ("velocity", 3), ("quat", 4)):
            arr = _as_array(name, getattr(self, name))
            if arr.shape != (n, width):
                raise ValueError(
                    f"{name} must have shape (T, {width}) with T = len(t) = {n}, got {arr.shape}"
                )
            _check_finite(name, arr)
            arrays[name] = arr
        q = arrays["quat"]
        norms = np.linalg.norm(q, axis=1)
        worst = int(np.argmax(np.abs(norms - 1.0)))
        if abs(norms[worst] - 1.0) > _QUAT_NORM_TOL:
            raise ValueError(
                f"quat must hold unit quaternions (|q| = 1 within {_QUAT_NORM_TOL}), got "
                f"|q| = {norms[worst]!r} at index {worst}"
            )
        arrays["quat"] = q / norms[:, None]
        D = self.D
        if (
            isinstance(D, bool)
            or not isinstance(D, (int, float, np.floating, np.integer))
            or not math.isfinite(D)
            or D <= 0.0
        ):
            raise ValueError(f"D must be a finite length > 0 in m, got {D!r}; valid range (0, inf)")
        for arr in (t, *arrays.values()):
            arr.flags.writeable = False
        object.__setattr__(self, "t", t)
        for name, arr in arrays.items():
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "D", float(D))

    @property
    def n_samples(self) -> int:
        """Number of samples T."""
        return int(self.t.size)

    @property
    def duration(self) -> float:
        """t[-1] - t[0], s."""
        return float(self.t[-1] - self.t[0])

    def window(self, t_start: float, t_end: float | None = None) -> Trajectory:
        """The samples with t_start <= t <= t_end (t_end None: to the end), e.g. to drop the
        release transient of a fall from rest before classifying.

        Raises:
            ValueError: if the window holds no sample.
        """
        hi = math.inf if t_end is None else t_end
        keep = (self.t >= t_start) & (self.t <= hi)
        if not keep.any():
            raise ValueError(
                f"window [t_start={t_start!r}, t_end={t_end!r}] holds no sample; valid range "
                f"overlaps [{self.t[0]!r}, {self.t[-1]!r}] s"
            )
        return Trajectory(
            t=self.t[keep],
            position=self.position[keep],
            velocity=self.velocity[keep],
            quat=self.quat[keep],
            D=self.D,
        )


@dataclass(frozen=True)
class RegimeFeatures:
    """Scale-free features of a trajectory (formulas in ``docs/regimes.md``).

    All are invariant under a horizontal translation of the path and a rotation of the whole path
    (positions, velocities and orientations) about the vertical, except the sign of ``circularity``
    and ``turns``, which flips under a mirror image. ``nan`` marks a feature that is undefined for
    this input (too few samples, or no lateral velocity at all).

    Attributes:
        n_samples: number of samples T.
        duration: t[-1] - t[0], s.
        dt: sampling interval of the uniform grid the features use, s.
        extent: twice the largest distance of a position from the mean position, in units of D
            (unlike a path length, it hardly grows with measurement noise).
        mean_speed: |time-mean velocity| (3-D), m/s.
        descent_speed: -(time-mean vertical velocity), m/s (> 0 when falling).
        lateral_excursion: principal-axis amplitude sqrt(2 lambda_1) of the horizontal position
            after a least-squares linear drift (a steady glide) is removed, in units of D (a
            sinusoid of amplitude A gives A, a circle of radius R gives R).
        lateral_velocity_ratio: principal-axis amplitude of the mean-removed horizontal velocity
            divided by ``mean_speed``, - (inf if mean_speed is 0).
        oscillation_excursion: as ``lateral_excursion`` after a cubic drift is removed instead
            (a slowly turning or decelerating glide is drift, not oscillation), in D.
        oscillation_velocity_ratio: as ``lateral_velocity_ratio`` for the horizontal velocity
            minus its quadratic drift, the "oscillatory lateral velocity" u that all the features
            below are computed from, -.
        planarity: s2 / s1, ratio of the singular values of u, in [0, 1]: 0 for motion along a
            line, 1 for a circle.
        circularity: (P+ - P-) / (P+ + P-) of the power spectrum of u as a complex signal
            ux + i uy, in [-1, 1]: +1 counter-clockwise seen from above, -1 clockwise, 0 planar.
        turns: net number of turns of the vector u, signed
            (counter-clockwise > 0).
        rotation_steadiness: share of the total angular travel of that vector made in the net
            sense, in [0, 1]: 1 for a steady rotation.
        dominant_frequency: |f| of the strongest line of the lateral-velocity spectrum, Hz.
        mean_frequency: mean |f| of the spectrum of u weighted by its power, Hz: the frequency
            scale of the lateral velocity (sets the 0-1 test's subsampling).
        bandwidth: standard deviation of |f| about ``mean_frequency`` under the same weights, Hz:
            about the spectral resolution (1 / duration) for a periodic path, a sizeable fraction
            of ``mean_frequency`` for a broadband one.
        oscillation_frequency: mean |f| weighted by the power of the lateral displacement
            (velocity power / (2 pi f)^2), Hz: the frequency of the swings of the path.
        cycles: oscillation_frequency * duration, the number of lateral swings in the record.
        broadband_fraction: share of lateral-velocity power outside the 4 strongest lines
            (each +-3 bins), in [0, 1]: ~0 periodic or quasi-periodic, large for chaos.
        chaos_k: median K of the 0-1 test for chaos on the principal component of the lateral
            velocity, subsampled to ~8 points per mean period; nan if fewer than 80 points remain.
        zero_one_step: subsampling step (in uniform samples) used for ``chaos_k``; 0 if not run.
        tilt_max_deg: largest tilt arccos|e3 . z|, deg, in [0, 90].
        tilt_mean_deg: time-mean tilt, deg.
        flips: number of sign reversals of e3 . z, counted with a hysteresis band |e3 . z| >= 0.25.
    """

    n_samples: int
    duration: float
    dt: float
    extent: float
    mean_speed: float
    descent_speed: float
    lateral_excursion: float
    lateral_velocity_ratio: float
    oscillation_excursion: float
    oscillation_velocity_ratio: float
    planarity: float
    circularity: float
    turns: float
    rotation_steadiness: float
    dominant_frequency: float
    mean_frequency: float
    bandwidth: float
    oscillation_frequency: float
    cycles: float
    broadband_fraction: float
    chaos_k: float
    zero_one_step: int
    tilt_max_deg: float
    tilt_mean_deg: float
    flips: int

    def as_dict(self) -> dict[str, float]:
        """The features as a plain {name: value} dict (e.g. for logging)."""
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}


def _check_fraction(name: str, value: float, *, open_low: bool = False) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    lo_ok = value > 0.0 if open_low else value >= 0.0
    if not (math.isfinite(value) and lo_ok and value <= 1.0):
        rng = "(0, 1]" if open_low else "[0, 1]"
        raise ValueError(f"{name} must lie in {rng}, got {value!r}")


def _check_positive(name: str, value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}; valid range (0, inf)")


def _check_count(name: str, value: int, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")


@dataclass(frozen=True)
class Thresholds:
    """Decision thresholds of :func:`classify` (chosen by reasoning, not fitted; see
    ``docs/regimes.md`` for the justification of each).

    Attributes:
        min_samples: fewer samples than this -> UNDETERMINED (the spectra and the 0-1 test need
            enough points), -.
        min_extent: a body whose positions all lie within a ball of this diameter (in D) about
            their mean -> UNDETERMINED: it hardly moves.
        min_flips: this many reversals of e3 . z or more -> TUMBLING, -.
        vertical_excursion: lateral excursion below this (in D) ...
        vertical_velocity_ratio: ... and lateral velocity amplitude below this fraction of the mean
            speed -> VERTICAL.
        min_amplitude: lateral motion whose amplitude about a slow drift
            (``oscillation_excursion``) stays below this (in D) is no regime: VERTICAL if the path
            is straight within ``vertical_excursion``, else UNDETERMINED (a curved glide). It also
            has to be reached in every window of :func:`classify_sustained`.
        min_cycles: fewer lateral oscillations than this in the record -> UNDETERMINED (an
            oscillation cannot be told from a drift), -.
        chaos_k: 0-1 test K at or above this ...
        chaos_broadband: ... and broadband fraction at or above this -> CHAOTIC.
        helical_min_turns: |turns| at or above this ...
        helical_steadiness: ... and rotation steadiness at or above this ...
        helical_planarity: ... and planarity at or above this (the lateral velocity ellipse is
            not too flat) -> HELICAL.
        zigzag_planarity: planarity at or below this -> ZIGZAG.
        fallback_min_score: when no rule fires, the best fallback score must reach this, or the
            result is UNDETERMINED (no weak guess).
        sustain_ratio: :func:`classify_sustained` only: the lateral amplitude of the last window
            over the largest window's must reach this, or the motion decays and is not sustained
            (chaotic motion may wax and wane between windows; what matters is what persists).
        window_bandwidth_ratio: :func:`classify_sustained` only: a window of a CHAOTIC record
            must keep at least this share of the whole record's ``bandwidth`` (a narrow line whose
            frequency drifts from window to window, a chirp, is broad only over the whole record).
    """

    min_samples: int = 64
    min_extent: float = 1.0
    min_flips: int = 3
    vertical_excursion: float = 0.25
    vertical_velocity_ratio: float = 0.5
    min_cycles: float = 2.0
    chaos_k: float = 0.6
    chaos_broadband: float = 0.15
    helical_min_turns: float = 2.0
    helical_steadiness: float = 0.8
    helical_planarity: float = 0.3
    zigzag_planarity: float = 0.3
    fallback_min_score: float = 0.5
    min_amplitude: float = 0.25
    sustain_ratio: float = 0.5
    window_bandwidth_ratio: float = 0.35

    def __post_init__(self) -> None:
        _check_count("min_samples", self.min_samples, 16)
        _check_count("min_flips", self.min_flips, 1)
        for name in (
            "min_extent",
            "vertical_excursion",
            "vertical_velocity_ratio",
            "min_cycles",
            "helical_min_turns",
            "min_amplitude",
        ):
            _check_positive(name, getattr(self, name))
        for name in (
            "chaos_k",
            "chaos_broadband",
            "helical_steadiness",
            "helical_planarity",
            "zigzag_planarity",
            "fallback_min_score",
            "sustain_ratio",
            "window_bandwidth_ratio",
        ):
            _check_fraction(name, getattr(self, name), open_low=True)
        if self.zigzag_planarity > self.helical_planarity:
            raise ValueError(
                f"zigzag_planarity must be <= helical_planarity = {self.helical_planarity!r}, "
                f"got {self.zigzag_planarity!r}"
            )


@dataclass(frozen=True)
class ClassificationResult:
    """Outcome of :func:`classify`.

    Attributes:
        regime: the regime.
        features: the features the decision used.
        reason: one line saying which rule fired and on which values.
    """

    regime: Regime
    features: RegimeFeatures
    reason: str


# ----- the 0-1 test ------------------------------------------------------------------------------


def zero_one_test(
    phi: ArrayLike,
    *,
    n_c: int = ZERO_ONE_N_C,
    seed: int = ZERO_ONE_SEED,
    ncut: int | None = None,
) -> float:
    """The 0-1 test for chaos, modified mean-square-displacement form with the correlation method
    (Gottwald & Melbourne, Proc. R. Soc. A 460, 2004; SIAM J. Appl. Dyn. Syst. 8, 2009).

    For each of ``n_c`` random c in (pi/5, 4pi/5) it forms the translation variables
    p_c(n) + i q_c(n) = sum_{j<=n} phi(j) exp(i j c), their mean-square displacement M_c(n),
    subtracts the oscillatory term V_osc = (E phi)^2 (1 - cos nc) / (1 - cos c), and takes K_c as
    the correlation of the result with n = 1..ncut. Returns the median of K_c over c: ~0 for
    regular (periodic, quasi-periodic) data, ~1 for chaotic data. Vectorised over c; the
    displacement sums use one FFT autocorrelation per c, O(n_c N log N).

    Args:
        phi: (N,) observable, uniformly sampled, N >= 16. It must not be oversampled (see
            ``ZERO_ONE_SAMPLES_PER_PERIOD``).
        n_c: number of random c values, >= 1.
        seed: seed of the generator that draws the c values.
        ncut: largest displacement lag n; default min(max(N // 10, 20), N // 3). Gottwald &
            Melbourne use N / 10; the floor of 20 lags keeps the correlation meaningful on short
            records, where N / 10 would leave a handful of points.

    Returns:
        K in [-1, 1]; 0.0 for a constant signal.
    """
    x = np.asarray(phi, dtype=np.float64)
    if x.ndim != 1 or x.size < 16:
        raise ValueError(f"phi must be a 1-D array of at least 16 samples, got shape {x.shape}")
    _check_finite("phi", x)
    _check_count("n_c", n_c, 1)
    N = x.size
    if ncut is None:
        ncut = min(max(N // 10, 20), N // 3)
    _check_count("ncut", ncut, 2)
    if ncut > N // 2:
        raise ValueError(f"ncut must be <= N // 2 = {N // 2}, got {ncut!r}")
    if np.ptp(x) == 0.0:
        return 0.0
    c = np.random.default_rng(seed).uniform(math.pi / 5.0, 4.0 * math.pi / 5.0, n_c)
    j = np.arange(1, N + 1)
    z = np.cumsum(x[None, :] * np.exp(1j * np.outer(c, j)), axis=1)  # (n_c, N): p + i q
    n = np.arange(1, ncut + 1)
    a2 = z.real**2 + z.imag**2
    cs = np.cumsum(a2, axis=1)
    # sum_{j=0}^{N-1-n} |z(j+n) - z(j)|^2 = sum_{j>=n} |z|^2 + sum_{j<N-n} |z|^2 - 2 Re acf(n)
    tail = cs[:, -1:] - cs[:, n - 1]
    head = cs[:, N - 1 - n]
    L = sfft.next_fast_len(2 * N)
    F = sfft.fft(z, L, axis=1)
    acf = sfft.ifft(F.real**2 + F.imag**2, axis=1)[:, 1 : ncut + 1].real
    M = (tail + head - 2.0 * acf) / (N - n)
    v_osc = np.mean(x) ** 2 * (1.0 - np.cos(np.outer(c, n))) / (1.0 - np.cos(c))[:, None]
    Dm = M - v_osc
    xi = n - n.mean()
    dev = Dm - Dm.mean(axis=1, keepdims=True)
    denom = np.sqrt((dev**2).sum(axis=1) * (xi**2).sum())
    with np.errstate(invalid="ignore", divide="ignore"):
        kc = np.where(denom > 0.0, dev @ xi / denom, 0.0)
    return float(np.median(kc))


# ----- features ---------------------------------------------------------------------------------


def _uniform(traj: Trajectory) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """(t, position, velocity, e3z) on a uniform grid of the same length (linear interpolation if
    the samples are not uniform already)."""
    t = traj.t
    q = traj.quat
    e3z = 1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2)  # R(q)[2, 2] = e3 . z
    if t.size < 3:
        return t, traj.position, traj.velocity, e3z
    dt = np.diff(t)
    if np.ptp(dt) <= _UNIFORM_RTOL * np.median(dt):
        return t, traj.position, traj.velocity, e3z
    tu = np.linspace(t[0], t[-1], t.size)

    def interp(a: FloatArray) -> FloatArray:
        return np.stack([np.interp(tu, t, a[:, k]) for k in range(a.shape[1])], axis=1)

    return tu, interp(traj.position), interp(traj.velocity), np.interp(tu, t, e3z)


def _detrend(t: FloatArray, a: FloatArray, degree: int) -> FloatArray:
    """a (T, k) minus its least-squares polynomial fit of the given degree in t (Legendre basis on
    t mapped to [-1, 1], well conditioned for any record length)."""
    deg = min(degree, t.size - 1)
    s = 2.0 * (t - t[0]) / (t[-1] - t[0]) - 1.0
    basis = np.polynomial.legendre.legvander(s, deg)
    coef, *_ = np.linalg.lstsq(basis, a, rcond=None)
    return np.asarray(a - basis @ coef)


def _count_flips(e3z: FloatArray) -> int:
    """Sign reversals of e3 . z among the samples outside the band |e3 . z| < FLIP_BAND."""
    s = np.sign(e3z[np.abs(e3z) >= FLIP_BAND])
    return int(np.count_nonzero(s[1:] != s[:-1]))


def _peak_power_fraction(power: FloatArray) -> float:
    """Share of the power within +-PEAK_HALF_WIDTH bins of the N_PEAKS strongest lines."""
    p = power.copy()
    total = p.sum()
    n = p.size
    taken = 0.0
    for _ in range(N_PEAKS):
        k = int(np.argmax(p))
        if p[k] <= 0.0:
            break
        idx = np.arange(k - PEAK_HALF_WIDTH, k + PEAK_HALF_WIDTH + 1) % n  # FFT order is cyclic
        taken += p[idx].sum()
        p[idx] = 0.0
    return float(taken / total)


_NAN = float("nan")


def features(traj: Trajectory) -> RegimeFeatures:
    """Compute the :class:`RegimeFeatures` of a trajectory (see its docstring for definitions).

    Args:
        traj: the trajectory; any length >= 1 (short ones give nan spectral features).
    """
    t, pos, vel, e3z = _uniform(traj)
    n = t.size
    D = traj.D
    duration = traj.duration
    dt = duration / (n - 1) if n > 1 else _NAN

    speed = np.linalg.norm(vel, axis=1)
    extent = float(2.0 * np.linalg.norm(pos - pos.mean(axis=0), axis=1).max() / D)
    vmean = vel.mean(axis=0)
    mean_speed = float(np.linalg.norm(vmean))
    descent_speed = float(-vmean[2])

    tilt = np.degrees(np.arccos(np.clip(np.abs(e3z), 0.0, 1.0)))
    flips = _count_flips(e3z)

    nan_spectral: dict[str, Any] = {
        "planarity": _NAN,
        "circularity": _NAN,
        "turns": _NAN,
        "rotation_steadiness": _NAN,
        "dominant_frequency": _NAN,
        "mean_frequency": _NAN,
        "bandwidth": _NAN,
        "oscillation_frequency": _NAN,
        "cycles": _NAN,
        "broadband_fraction": _NAN,
        "chaos_k": _NAN,
        "zero_one_step": 0,
    }
    nan_lateral: dict[str, Any] = {
        "lateral_excursion": _NAN,
        "lateral_velocity_ratio": _NAN,
        "oscillation_excursion": _NAN,
        "oscillation_velocity_ratio": _NAN,
    }
    common: dict[str, Any] = {
        "n_samples": n,
        "duration": duration,
        "dt": dt,
        "extent": extent,
        "mean_speed": mean_speed,
        "descent_speed": descent_speed,
        "tilt_max_deg": float(tilt.max()),
        "tilt_mean_deg": float(tilt.mean()),
        "flips": flips,
    }
    if n < 3:
        return RegimeFeatures(**common, **nan_lateral, **nan_spectral)

    def amplitude(a: FloatArray) -> float:
        # principal-axis amplitude sqrt(2 lambda_1) of a (T, 2) zero-mean signal: the heading of
        # the motion does not matter, and a sinusoid of amplitude A gives A
        lam = np.linalg.eigvalsh(a.T @ a / n)
        return math.sqrt(2.0 * max(float(lam[-1]), 0.0))

    def per_speed(v: float) -> float:
        return v / mean_speed if mean_speed > 0.0 else math.inf

    # Straightness: residual of a least-squares line x(t), y(t), i.e. of a steady (possibly
    # oblique) glide, and the matching mean-removed velocity.
    lateral_excursion = amplitude(_detrend(t, pos[:, :2], 1)) / D
    lateral_velocity_ratio = per_speed(amplitude(_detrend(t, vel[:, :2], 0)))
    # Oscillation: residual of a slowly varying (polynomial) drift, which also takes out a glide
    # that turns or decelerates, as a fall from rest often does. All the shape features below
    # are computed on this oscillatory part u of the lateral velocity.
    resid_pos = _detrend(t, pos[:, :2], POSITION_DRIFT_DEGREE)
    oscillation_excursion = amplitude(resid_pos) / D
    u = _detrend(t, vel[:, :2], VELOCITY_DRIFT_DEGREE)
    oscillation_velocity_ratio = per_speed(amplitude(u))
    lateral: dict[str, Any] = {
        "lateral_excursion": lateral_excursion,
        "lateral_velocity_ratio": lateral_velocity_ratio,
        "oscillation_excursion": oscillation_excursion,
        "oscillation_velocity_ratio": oscillation_velocity_ratio,
    }
    _, sv, vt = np.linalg.svd(u, full_matrices=False)
    # No oscillatory lateral velocity at all (a straight or uniformly curving fall): the shape
    # features are undefined.
    if sv[0] <= 1e-12 * math.sqrt(n) * max(float(speed.max()), 1e-300):
        return RegimeFeatures(**common, **lateral, **nan_spectral)
    planarity = float(sv[1] / sv[0])

    # Complex lateral velocity: rotation about the vertical multiplies it by exp(i alpha), which
    # leaves its power spectrum unchanged, and separates the two senses of rotation (f > 0 is
    # counter-clockwise seen from above).
    w = u[:, 0] + 1j * u[:, 1]
    spec = sfft.fft(w * np.hanning(n))
    power = spec.real**2 + spec.imag**2
    freq = sfft.fftfreq(n, dt)
    total = float(power.sum())
    circularity = float((power[freq > 0].sum() - power[freq < 0].sum()) / total)
    dominant_frequency = float(abs(freq[int(np.argmax(power))]))
    absf = np.abs(freq)
    mean_frequency = float(absf @ power / total)
    bandwidth = float(math.sqrt(max(((absf - mean_frequency) ** 2) @ power / total, 0.0)))
    # Weighting by the displacement spectrum instead counts the swings of the path, and is not
    # inflated by harmonics or by a noise floor in the velocity.
    rho = resid_pos[:, 0] + 1j * resid_pos[:, 1]
    spec_pos = sfft.fft(rho * np.hanning(n))
    power_pos = spec_pos.real**2 + spec_pos.imag**2
    total_pos = float(power_pos.sum())
    # A path with no lateral displacement at all (an exactly straight fall) has no swing frequency:
    # NaN, as for a record too short to judge, said without numpy's 0/0 RuntimeWarning.
    oscillation_frequency = float(absf @ power_pos / total_pos) if total_pos > 0.0 else _NAN
    cycles = oscillation_frequency * duration
    broadband_fraction = max(0.0, 1.0 - _peak_power_fraction(power))

    # Winding of the lateral velocity vector: increments arg(w[k+1] / w[k]) in (-pi, pi].
    dtheta = np.angle(w[1:] * np.conj(w[:-1]))
    net = float(dtheta.sum())
    turns = net / (2.0 * math.pi)
    travel = float(np.abs(dtheta).sum())
    rotation_steadiness = (
        float(np.clip(np.copysign(1.0, net) * dtheta, 0.0, None).sum() / travel) if travel > 0.0 else _NAN
    )

    # 0-1 test on the principal component of the lateral velocity (a rotation-invariant scalar).
    phi = u @ vt[0]
    period_samples = 1.0 / (mean_frequency * dt) if mean_frequency > 0.0 else math.inf
    step = max(1, round(period_samples / ZERO_ONE_SAMPLES_PER_PERIOD)) if period_samples < n else n
    sub = phi[::step][-ZERO_ONE_MAX_POINTS:]
    if sub.size >= ZERO_ONE_MIN_POINTS:
        chaos_k = zero_one_test(sub)
        zero_one_step = int(step)
    else:
        chaos_k, zero_one_step = _NAN, 0

    return RegimeFeatures(
        **common,
        **lateral,
        planarity=planarity,
        circularity=circularity,
        turns=turns,
        rotation_steadiness=rotation_steadiness,
        dominant_frequency=dominant_frequency,
        mean_frequency=mean_frequency,
        bandwidth=bandwidth,
        oscillation_frequency=oscillation_frequency,
        cycles=cycles,
        broadband_fraction=broadband_fraction,
        chaos_k=chaos_k,
        zero_one_step=zero_one_step,
    )


# ----- decision ---------------------------------------------------------------------------------


def _fallback_scores(f: RegimeFeatures) -> dict[Regime, float]:
    """Scores in [0, 1] of the three lateral regimes, for paths no rule claims."""

    def z(x: float) -> float:
        return 0.0 if math.isnan(x) else min(max(x, 0.0), 1.0)

    return {
        Regime.CHAOTIC: min(z(f.chaos_k), z(f.broadband_fraction)),
        Regime.HELICAL: min(abs(z(f.circularity)), z(f.rotation_steadiness)),
        Regime.ZIGZAG: 1.0 - z(f.planarity),
    }


def classify(traj: Trajectory, thresholds: Thresholds | None = None) -> ClassificationResult:
    """Classify a trajectory's path regime.

    Decision order (the first rule that fires wins):

    1. UNDETERMINED if fewer than ``min_samples`` samples or a path less than ``min_extent`` D
       across.
    2. TUMBLING if the body axis reverses relative to the vertical ``min_flips`` times or more.
    3. VERTICAL if the lateral excursion about a straight line and the lateral velocity
       amplitude are both small.
    4. Below ``min_amplitude`` (the lateral amplitude about a slow cubic drift): VERTICAL if the
       path is straight within ``vertical_excursion`` (jitter or noise on a straight fall), else
       UNDETERMINED (a curved glide with no oscillation). Motion this small is no regime.
    5. CHAOTIC if the 0-1 test gives K >= ``chaos_k`` and the spectrum is broadband; if the
       spectrum is broadband but the record is too short for the 0-1 test: UNDETERMINED.
    6. UNDETERMINED if the record holds fewer than ``min_cycles`` lateral swings.
    7. HELICAL if the lateral velocity turns steadily one way, at least ``helical_min_turns``
       times, and its ellipse is not flat.
    8. ZIGZAG if the lateral velocity is nearly planar.
    9. Otherwise the best of the CHAOTIC, HELICAL and ZIGZAG fallback scores, if it reaches
       ``fallback_min_score``; else UNDETERMINED.

    Args:
        traj: the trajectory.
        thresholds: decision thresholds; default ``Thresholds()``.
    """
    th = Thresholds() if thresholds is None else thresholds
    if not isinstance(th, Thresholds):
        raise ValueError(f"thresholds must be a Thresholds instance, got {type(th).__name__}")
    f = features(traj)

    def result(regime: Regime, reason: str) -> ClassificationResult:
        return ClassificationResult(regime=regime, features=f, reason=reason)

    if f.n_samples < th.min_samples:
        return result(Regime.UNDETERMINED, f"only {f.n_samples} samples (< min_samples={th.min_samples})")
    if not f.extent >= th.min_extent:
        return result(
            Regime.UNDETERMINED,
            f"all positions within {f.extent:.3g} D < min_extent={th.min_extent:g} D: the body hardly moves",
        )
    if f.flips >= th.min_flips:
        return result(
            Regime.TUMBLING,
            f"body axis reversed {f.flips} times (>= min_flips={th.min_flips})",
        )
    if f.lateral_excursion < th.vertical_excursion and f.lateral_velocity_ratio < th.vertical_velocity_ratio:
        return result(
            Regime.VERTICAL,
            f"lateral excursion {f.lateral_excursion:.3g} D < {th.vertical_excursion:g} D and "
            f"lateral velocity ratio {f.lateral_velocity_ratio:.3g} < "
            f"{th.vertical_velocity_ratio:g}",
        )
    if not f.oscillation_excursion >= th.min_amplitude:
        if f.lateral_excursion < th.vertical_excursion:
            return result(
                Regime.VERTICAL,
                f"lateral motion {f.oscillation_excursion:.3g} D < min_amplitude="
                f"{th.min_amplitude:g} D on a straight path ({f.lateral_excursion:.3g} D < "
                f"{th.vertical_excursion:g} D): jitter, not a regime",
            )
        return result(
            Regime.UNDETERMINED,
            f"curved glide: lateral excursion {f.lateral_excursion:.3g} D about a straight line "
            f"but only {f.oscillation_excursion:.3g} D < min_amplitude={th.min_amplitude:g} D "
            f"about a slow (cubic) drift, no oscillation",
        )
    broadband = f.broadband_fraction >= th.chaos_broadband
    if broadband and math.isnan(f.chaos_k):
        return result(
            Regime.UNDETERMINED,
            f"broadband lateral motion (broadband fraction {f.broadband_fraction:.2f}) but only "
            f"{f.mean_frequency * f.duration:.3g} velocity oscillations, too few for the 0-1 "
            f"test (needs {ZERO_ONE_MIN_POINTS / ZERO_ONE_SAMPLES_PER_PERIOD:g})",
        )
    if broadband and f.chaos_k >= th.chaos_k:
        return result(
            Regime.CHAOTIC,
            f"0-1 test K = {f.chaos_k:.2f} >= {th.chaos_k:g} and broadband fraction "
            f"{f.broadband_fraction:.2f} >= {th.chaos_broadband:g}",
        )
    if not f.cycles >= th.min_cycles:
        return result(
            Regime.UNDETERMINED,
            f"only {f.cycles:.3g} lateral swings in {f.duration:.3g} s "
            f"(< min_cycles={th.min_cycles:g}): oscillation and drift cannot be told apart",
        )
    if (
        abs(f.turns) >= th.helical_min_turns
        and f.rotation_steadiness >= th.helical_steadiness
        and f.planarity >= th.helical_planarity
    ):
        sense = "counter-clockwise" if f.turns > 0 else "clockwise"
        return result(
            Regime.HELICAL,
            f"{abs(f.turns):.1f} {sense} turns, steadiness {f.rotation_steadiness:.2f}, "
            f"planarity {f.planarity:.2f} >= {th.helical_planarity:g}",
        )
    if f.planarity <= th.zigzag_planarity:
        return result(
            Regime.ZIGZAG,
            f"planar lateral motion: planarity {f.planarity:.2f} <= {th.zigzag_planarity:g}, "
            f"{f.cycles:.1f} swings",
        )
    scores = _fallback_scores(f)
    best = max(scores, key=lambda r: scores[r])
    listed = ", ".join(f"{r.value} {s:.2f}" for r, s in scores.items())
    if scores[best] < th.fallback_min_score:
        return result(
            Regime.UNDETERMINED,
            f"no rule fired and no fallback score reaches {th.fallback_min_score:g} ({listed})",
        )
    return result(best, f"no rule fired; closest by fallback scores ({listed})")


# ----- sustained verdicts -----------------------------------------------------------------------

#: Number of consecutive windows :func:`classify_sustained` splits a record into by default: each
#: third of the record after its transient.
N_WINDOWS = 3


@dataclass(frozen=True)
class SustainedResult:
    """Outcome of :func:`classify_sustained`.

    Attributes:
        regime: the regime that holds in every window (VERTICAL also when the lateral motion died
            out and the last two windows are straight falls), else UNDETERMINED.
        reason: one line: the rule that decided and, for a refusal, the first window that
            disagrees and why.
        whole: :func:`classify` of the whole record after the transient.
        windows: :func:`classify` of each window, in time order.
        edges: (n_windows + 1,) window boundaries, s (the samples with edges[k] <= t <= edges[k+1]
            make window k).
    """

    regime: Regime
    reason: str
    whole: ClassificationResult
    windows: tuple[ClassificationResult, ...]
    edges: FloatArray

    @property
    def window_regimes(self) -> tuple[Regime, ...]:
        """Each window's own verdict."""
        return tuple(w.regime for w in self.windows)


def _steady_rotation(f: RegimeFeatures, th: Thresholds, min_turns: float) -> bool:
    """The lateral velocity turns steadily one way (HELICAL's criteria, with ``min_turns``)."""
    return (
        abs(f.turns) >= min_turns
        and f.rotation_steadiness >= th.helical_steadiness
        and f.planarity >= th.helical_planarity
    )


def _window_disagrees(
    regime: Regime, w: ClassificationResult, whole: RegimeFeatures, th: Thresholds
) -> str | None:
    """Why window ``w`` does not show ``regime`` (the whole record's), or None if it does.

    A window is a third of the record: a rule that needs more than it holds (two swings, ten mean
    periods for the 0-1 test) is replaced by the regime's signature that the window can show."""
    f = w.features
    if regime is Regime.TUMBLING:
        return None if f.flips >= 1 else "the body does not turn over"
    if regime is Regime.VERTICAL or regime is Regime.UNDETERMINED:
        return None if w.regime is regime else f"{w.regime.value} ({w.reason})"
    # lateral regimes: the motion must be there, and be lateral motion
    if not f.oscillation_excursion >= th.min_amplitude:
        return (f"lateral motion {f.oscillation_excursion:.3g} D < min_amplitude="
                f"{th.min_amplitude:g} D")
    if w.regime in (Regime.VERTICAL, Regime.TUMBLING):
        return f"{w.regime.value} ({w.reason})"
    few_swings = not f.cycles >= th.min_cycles
    if regime is Regime.ZIGZAG:
        if w.regime is Regime.ZIGZAG or (few_swings and f.planarity <= th.zigzag_planarity):
            return None
        return f"{w.regime.value}, not a planar swing ({w.reason})"
    if regime is Regime.HELICAL:
        same_sense = math.copysign(1.0, f.turns) == math.copysign(1.0, whole.turns)
        if same_sense and (w.regime is Regime.HELICAL or (few_swings and _steady_rotation(f, th, 1.0))):
            return None
        return f"{w.regime.value}, not a steady rotation in the record's sense ({w.reason})"
    # CHAOTIC: the 0-1 test where the window is long enough for it, and the whole record's broad
    # band in each window (not made by a line drifting from window to window). A steady sense of
    # rotation says nothing here: Lorenz (x, y) paths turn one way round both lobes.
    if not math.isnan(f.chaos_k) and f.chaos_k < th.chaos_k:
        return f"0-1 test K = {f.chaos_k:.2f} < {th.chaos_k:g}: regular in this window"
    if not f.bandwidth >= th.window_bandwidth_ratio * whole.bandwidth:
        return (f"bandwidth {f.bandwidth:.3g} Hz < {th.window_bandwidth_ratio:g} x the record's "
                f"{whole.bandwidth:.3g} Hz: the band comes from a drift between windows")
    return None


def classify_sustained(
    traj: Trajectory,
    thresholds: Thresholds | None = None,
    *,
    transient: float = 0.0,
    n_windows: int = N_WINDOWS,
) -> SustainedResult:
    """The regime that persists: the verdict on the record after its first ``transient`` seconds
    must hold in each of ``n_windows`` consecutive windows of equal length (thirds by default).

    The record after the transient is classified as a whole (:func:`classify`), then every window
    must show that regime (``docs/regimes.md``, "Sustained verdicts"):

    - a lateral regime (ZIGZAG, HELICAL, CHAOTIC) needs lateral motion of at least
      ``min_amplitude`` D in every window, and the last window's amplitude must be at least
      ``sustain_ratio`` of the largest window's (no decay);
    - ZIGZAG, HELICAL: each window is classified so, or holds too few swings for the cycle rule
      but is planar (ZIGZAG) or turns steadily in the record's sense (HELICAL);
    - CHAOTIC: each window's 0-1 test, where the window is long enough for it, gives
      K >= ``chaos_k``, and each window keeps ``window_bandwidth_ratio`` of the record's
      bandwidth (a chirp is broadband only as a whole);
    - VERTICAL: every window is VERTICAL; TUMBLING: the body turns over in every window.

    Otherwise the result is UNDETERMINED, except that when the record moved (its amplitude as a
    whole reaches ``min_amplitude``) and the last two windows are VERTICAL, the regime that
    persists is VERTICAL (the lateral motion died out). So a transient, a decaying or a changing
    motion never gets the label of its transient.

    Args:
        traj: the trajectory.
        thresholds: decision thresholds; default ``Thresholds()``.
        transient: seconds dropped from the start (a fall from rest: 5 s for the default torus),
            >= 0.
        n_windows: number of windows, >= 2.
    """
    th = Thresholds() if thresholds is None else thresholds
    if not isinstance(th, Thresholds):
        raise ValueError(f"thresholds must be a Thresholds instance, got {type(th).__name__}")
    if isinstance(transient, bool) or not isinstance(transient, (int, float, np.integer, np.floating)) \
            or not math.isfinite(transient) or transient < 0.0:
        raise ValueError(f"transient must be a finite number of seconds >= 0, got {transient!r}")
    _check_count("n_windows", n_windows, 2)
    rec = traj.window(float(traj.t[0]) + float(transient)) if transient > 0.0 else traj
    whole = classify(rec, th)
    edges = np.linspace(float(rec.t[0]), float(rec.t[-1]), int(n_windows) + 1)
    windows = tuple(classify(_window_or_empty(rec, edges[k], edges[k + 1]), th)
                    for k in range(int(n_windows)))
    regime = whole.regime

    def out(r: Regime, reason: str) -> SustainedResult:
        return SustainedResult(regime=r, reason=reason, whole=whole, windows=windows, edges=edges)

    def persisting_vertical(why: str) -> SustainedResult:
        # only motion that died out: a curved glide (no lateral motion to begin with) stays
        # undetermined even if its windows, each nearly straight, are vertical
        moved = whole.features.oscillation_excursion >= th.min_amplitude
        if moved and all(w.regime is Regime.VERTICAL for w in windows[-2:]):
            return out(Regime.VERTICAL, f"the lateral motion died out: the last two windows are "
                                        f"vertical ({why})")
        return out(Regime.UNDETERMINED, why)

    if regime is Regime.UNDETERMINED:
        return persisting_vertical(f"the record as a whole is undetermined: {whole.reason}")
    for k, w in enumerate(windows):
        why = _window_disagrees(regime, w, whole.features, th)
        if why is not None:
            return persisting_vertical(f"{regime.value} as a whole, but not in window {k + 1} of "
                                       f"{len(windows)}: {why}")
    if regime in (Regime.ZIGZAG, Regime.HELICAL, Regime.CHAOTIC):
        amps = [w.features.oscillation_excursion for w in windows]
        if amps[-1] < th.sustain_ratio * max(amps):
            return persisting_vertical(
                f"{regime.value} in every window, but the motion decays: window amplitudes "
                f"{', '.join(f'{a:.2g}' for a in amps)} D (last / largest < sustain_ratio="
                f"{th.sustain_ratio:g})")
    return out(regime, f"{regime.value} in each of {len(windows)} windows; as a whole: "
                       f"{whole.reason}")


def _window_or_empty(traj: Trajectory, t0: float, t1: float) -> Trajectory:
    """The samples in [t0, t1]; a window this short that it holds none gets the nearest sample."""
    keep = (traj.t >= t0) & (traj.t <= t1)
    if keep.any():
        return traj.window(t0, t1)
    k = int(np.argmin(np.abs(traj.t - t0)))
    return traj.window(float(traj.t[k]), float(traj.t[k]))


# ----- evaluation helpers -----------------------------------------------------------------------


def confusion(
    pairs: Iterable[tuple[Regime, Regime]],
) -> tuple[list[Regime], NDArray[np.int64]]:
    """Confusion matrix of (true, predicted) pairs.

    Returns:
        labels: every :class:`Regime`, in declaration order.
        matrix: (6, 6) counts, rows true, columns predicted, in ``labels`` order.
    """
    labels = list(Regime)
    index = {r: k for k, r in enumerate(labels)}
    matrix = np.zeros((len(labels), len(labels)), dtype=np.int64)
    for k, pair in enumerate(pairs):
        try:
            true, pred = pair
            matrix[index[true], index[pred]] += 1
        except (KeyError, TypeError, ValueError):
            raise ValueError(f"pairs[{k}] must be a (Regime, Regime) tuple, got {pair!r}") from None
    return labels, matrix


def per_class_recall(labels: Sequence[Regime], matrix: NDArray[np.int64]) -> dict[Regime, float]:
    """Recall (diagonal / row sum) of each label with at least one true sample."""
    m = np.asarray(matrix)
    return {r: float(m[k, k] / m[k].sum()) for k, r in enumerate(labels) if m[k].sum() > 0}


def format_confusion(labels: Sequence[Regime], matrix: NDArray[np.int64]) -> str:
    """Plain-text table of a confusion matrix with per-class recall (rows true, columns
    predicted)."""
    m = np.asarray(matrix)
    names = [r.value for r in labels]
    width = max(len(s) for s in [*names, "true \\ pred"]) + 1
    col = max(len(s) for s in names) + 1
    lines = ["true \\ pred".ljust(width) + "".join(s.rjust(col) for s in names) + "  recall"]
    for k, name in enumerate(names):
        row_total = m[k].sum()
        rec = f"{m[k, k] / row_total:7.3f}" if row_total else "      -"
        lines.append(name.ljust(width) + "".join(str(int(v)).rjust(col) for v in m[k]) + " " + rec)
    total = m.sum()
    acc = np.trace(m) / total if total else float("nan")
    lines.append(f"accuracy {acc:.4f} ({int(np.trace(m))}/{int(total)})")
    return "\n".join(lines)
