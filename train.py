"""Train a stable-baselines3 agent on a kkgym task, and compare it with the heuristics.

    python train.py                                  # PPO on FallingTorus-v0, ~5 min on 2 cores
    python train.py --algo sac --total-timesteps 200000
    python train.py --resume runs/FallingTorus-v0__ppo__0__20250101-120000

The checkout's spelling of ``kkgym train`` (the same options, run folders and exit statuses; the
code is the installed package's :mod:`kkgym.training.command`, whose docstring tells what a run
writes): ``--backend rllib`` trains PPO on RLlib instead, ``--sweep FILE`` runs a Ray Tune sweep
(``kkgym sweep FILE``). Exit status: 0 when done, 130/143 after a clean stop on SIGINT/SIGTERM (a
checkpoint was written: continue with ``--resume``), 2 on a usage or checkpoint error.
"""

import sys

from kkgym.training.command import train

if __name__ == "__main__":
    sys.exit(train(prog="train.py"))
