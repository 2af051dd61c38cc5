"""Path-regime classification of falling-body trajectories (pure numpy/scipy, no gymnasium).

See ``docs/regimes.md`` for the features, thresholds and decision order.
"""

from kkgym.regimes.classifier import (
    ClassificationResult,
    Regime,
    RegimeFeatures,
    Thresholds,
    Trajectory,
    classify,
    confusion,
    features,
    format_confusion,
    per_class_recall,
    zero_one_test,
)
from kkgym.regimes.synthetic import make_labelled_set, make_one

__all__ = [
    "ClassificationResult",
    "Regime",
    "RegimeFeatures",
    "Thresholds",
    "Trajectory",
    "classify",
    "confusion",
    "features",
    "format_confusion",
    "make_labelled_set",
    "make_one",
    "per_class_recall",
    "zero_one_test",
]
