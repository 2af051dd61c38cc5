"""Path-regime classification of falling-body trajectories (pure numpy/scipy, no gymnasium).

See ``docs/regimes.md`` for the features, thresholds and decision order.
"""

from kkgym.regimes.classifier import (
    ClassificationResult,
    Regime,
    RegimeFeatures,
    SustainedResult,
    Thresholds,
    Trajectory,
    classify,
    classify_sustained,
    confusion,
    features,
    format_confusion,
    per_class_recall,
    zero_one_test,
)
from kkgym.regimes.lyapunov import (
    EuclideanMetric,
    LyapunovResult,
    StateMetric,
    TorusMetric,
    lyapunov_exponent,
    lyapunov_exponents,
    median_interval,
)
from kkgym.regimes.synthetic import make_labelled_set, make_one

__all__ = [
    "ClassificationResult",
    "EuclideanMetric",
    "LyapunovResult",
    "Regime",
    "RegimeFeatures",
    "StateMetric",
    "SustainedResult",
    "Thresholds",
    "TorusMetric",
    "Trajectory",
    "classify",
    "classify_sustained",
    "confusion",
    "features",
    "format_confusion",
    "lyapunov_exponent",
    "lyapunov_exponents",
    "make_labelled_set",
    "make_one",
    "median_interval",
    "per_class_recall",
    "zero_one_test",
]
