"""Reward definitions of the tasks. The arithmetic lives in :mod:`kkgym.envs.core` (compiled, shared
by the single and vector env); this module holds the weights and documents every term.

Land flat (``Task.LAND_FLAT``), per control step of length dt (s), with tilt theta (rad):

- ``tilt``     = -w_tilt (1 - cos theta) dt: dense guidance toward flat at every height, so the agent
  learns to level early rather than at the last instant; (1 - cos) is smooth at 0 and saturates.
- ``rate``     = -w_rate ((Omega1^2 + Omega2^2) / (5 rad/s)^2) dt: a level torus that still rocks will
  not be level at contact; this damps the rocking.
- ``effort``   = -w_effort |a|^2 dt: prefer small torques (a is the clipped action in [-1, 1]^3).
- ``terminal`` at contact: +landing_bonus if theta <= success_tilt, else
  -landing_bonus (theta - success_tilt) / (90 deg - success_tilt). This is the objective; the dense
  terms only shape it (together they are at most ~-1 over a fall, the bonus is 10).

Regime tasks (``ZIGZAG``, ``HELICAL``, ``CHAOTIC``): ``tilt`` becomes a mild penalty on tilt beyond 45
degrees (so the agent does not simply tumble), ``rate`` is 0, ``effort`` as above, and ``task`` is a
dense per-second term on the world horizontal velocity v_h (scaled by 0.25 m/s, capped at 1):

- HELICAL: w_lateral * s * dphi/dt * min(|v_h|, 1), dphi the turning of v_h over the step and s the
  sense of the accumulated turning: steady turning one way while moving sideways.
- ZIGZAG: with f = v_h - <v_h>_4s the fluctuation about a 4 s running mean,
  w_lateral * (min(|f_along|, 1) - min(|f_across|, 1) - 0.5 min(|<v_h>|, 1)) along / across a
  running principal axis of f (averaged over 30 s): back-and-forth motion on one line, without
  drift. A steady glide earns nothing (its fluctuation is zero), which an earlier version that
  rewarded |v_along| did not ensure: PPO learned to glide instead of zigzag. With the axis averaged
  over 2.5 s, it turned with an elliptic swing and paid it as planar: PPO learned ellipses that the
  classifier called undetermined.
- CHAOTIC: broadband lateral motion, the classifier's spectral criterion made dense. The
  fluctuation f (same 4 s mean), as the complex signal f_x + i f_y, feeds 24 exponentially
  windowed (10 s) Fourier bins at +-0.1, +-0.2, ..., +-1.2 Hz, P_k = |z_k|^2; the term is
  w_lateral * (sum P_k - the 4 largest P_k and their same-sign neighbours) / max(sum P_k,
  (0.05 m/s)^2). A periodic or two-frequency path, planar or circular, puts its power in a few
  bins and earns about nothing however large (< 0.05 per second: the window's leakage); a small
  swing earns little; a Lorenz-driven one spreads its power and earns 5-10 times more
  (tests/envs/test_chaotic_reward.py). It replaces a series of interval statistics that PPO gamed:
  paying the size of f (slow loops), irregular reversals of any size (1.5 Hz jitter), reversals
  above a speed threshold (circles at the threshold), and irregular reversal intervals of sizeable
  swings (loops with a varying turning rate, quasi-periodic, classified helical; best 14.5 %
  chaotic from scratch). The chaotic task's regime bonus is 50, not 10: with the 10 s window the
  dense term alone does not certify chaos either (PPO's late policies earn more of it than the
  inducer while classified helical or undetermined), so the classifier's verdict has to dominate
  the return. Even so PPO does not keep a chaotic policy: it finds one and loses it within
  ~0.1-0.9M steps, so the published policy is the best periodic evaluation of its run
  (``train.py`` keeps it, ``agents.publish --best``; docs/baselines.md, "Chaotic"). That policy
  earned the bonus with a decaying chirp that the whole-record verdict called chaotic; under the
  sustained verdict (issue 14) it earns it in no episode.
- ``regime`` at the end of the episode: +regime_bonus (10; 50 for CHAOTIC) when the classifier's
  sustained verdict on the path after the 5 s release transient (``info["regime"]``: the regime
  in each third of it, ``kkgym.regimes.classify_sustained``) is the task's regime. This is the
  objective; the dense terms only point toward it.
"""

from __future__ import annotations

from dataclasses import dataclass

from kkgym.envs.config import Task


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms (see the module docstring), per second of simulated time."""

    tilt: float = 2.0
    rate: float = 0.5
    effort: float = 0.05
    landing_bonus: float = 10.0
    lateral: float = 1.0
    regime_bonus: float = 0.0

    @classmethod
    def for_task(cls, task: Task) -> RewardWeights:
        if task is Task.LAND_FLAT:
            return cls()
        bonus = 50.0 if task is Task.CHAOTIC else 10.0
        return cls(tilt=1.0, rate=0.0, effort=0.05, landing_bonus=0.0, lateral=1.0, regime_bonus=bonus)

    def regime_reward(self, task: Task, regime: str) -> float:
        """The end-of-episode ``regime`` term: regime_bonus when the classifier's verdict on the
        episode's path (after its release transient) is the task's regime, else 0."""
        return self.regime_bonus if task is not Task.LAND_FLAT and regime == task.value else 0.0
