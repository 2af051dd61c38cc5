"""From an episode's recorded states to the classifier's verdict (``info["regime"]``)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from kkgym.physics.state import rotation_matrix
from kkgym.regimes import Regime, Trajectory, classify_sustained


def trajectory_of(states: NDArray[np.float64], dt: float, D: float) -> Trajectory:
    """A classifier :class:`~kkgym.regimes.Trajectory` from states (M, 13) sampled every dt (s)."""
    s = np.asarray(states, dtype=np.float64)
    R = rotation_matrix(s[:, 6:10])
    v_world = np.einsum("mij,mj->mi", R, s[:, 0:3])
    t = dt * np.arange(len(s), dtype=np.float64)
    return Trajectory(t=t, position=s[:, 10:13], velocity=v_world, quat=s[:, 6:10], D=D)


#: The release transient (the torus starts from rest and takes a few seconds to settle into its
#: path) is left out of the classification, as docs/regimes.md advises for falls from rest.
TRANSIENT_S = 5.0


def classify_path(states: NDArray[np.float64], dt: float, D: float) -> Regime:
    """The regime that persists in a recorded episode after its first TRANSIENT_S seconds: it must
    hold in each third of the rest (:func:`kkgym.regimes.classify_sustained`); UNDETERMINED when
    what is left is too short to judge."""
    if len(states) * dt <= TRANSIENT_S + 2 * dt:
        return Regime.UNDETERMINED
    return classify_sustained(trajectory_of(states, dt, D), transient=TRANSIENT_S).regime
