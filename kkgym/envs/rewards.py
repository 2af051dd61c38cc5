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
- CHAOTIC: irregular reversals of sizeable swings of f (same 4 s mean). A reversal is f pointing
  more than 90 degrees away from its direction at the previous reversal; each pays
  w_lateral * max(0, |T - T'| - 2 dt) / (T + T') * min(1, (s / 25 mm)^2), with T, T' the last two
  intervals between reversals (less two control steps of sampling jitter) and s the length of the
  swing, the integral of |f| since the previous reversal (25 mm is half the default diameter). A
  periodic swing, planar or circular, reverses at equal intervals and earns about nothing; small
  swings, noise included, earn little. Earlier versions were gamed by PPO: paying the size of f
  with no persistent turning (slow loops earned more than the Lorenz-driven inducer), irregular
  reversals of any size (1.5 Hz jitter of 0.05 D), and reversals counted only above a speed
  threshold (small circles hovering at the threshold). This one is gamed too: loops with a varying
  turning rate (quasi-periodic, classified helical) have uneven reversal intervals and earned PPO
  more than the Lorenz-driven inducer. An interval statistic cannot certify chaos; that is the
  classifier's bonus. The published chaotic PPO policy therefore does not come from this reward
  alone: it is fine-tuned with it (1M steps) from a policy that already made chaotic paths
  (``train.py --init-from``, see docs/baselines.md). The fine-tuning keeps the chaos (100 % on the
  held-out episodes for seeds 0 and 1) while its dense return falls, and continued to 3M steps it
  drifts back to helical loops (42.5 % chaotic), so this term pulls away from chaos; the
  terminal bonus, discounted by 0.995^1200 ~ 0.003 from the start of an episode, is weak too.
- ``regime`` at the end of the episode: +regime_bonus (10) when the classifier's verdict on the path,
  after the 5 s release transient (``info["regime"]``), is the task's regime. This is the objective;
  the dense terms only point toward it.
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
        return cls(tilt=1.0, rate=0.0, effort=0.05, landing_bonus=0.0, lateral=1.0, regime_bonus=10.0)

    def regime_reward(self, task: Task, regime: str) -> float:
        """The end-of-episode ``regime`` term: regime_bonus when the classifier's verdict on the
        episode's path (after its release transient) is the task's regime, else 0."""
        return self.regime_bonus if task is not Task.LAND_FLAT and regime == task.value else 0.0
