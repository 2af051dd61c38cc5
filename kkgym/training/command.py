"""The ``kkgym train`` command (and ``python train.py``): one command line, three trainers.

Without ``--backend`` (or with ``--backend sb3``) it is a stable-baselines3 run
(:func:`kkgym.training.sb3_trainer.cli`); ``--backend rllib`` hands the rest of the command line
to
the RLlib trainer (:mod:`kkgym.training.rllib`, the scale extra); ``--sweep FILE`` is train.py's
spelling of ``kkgym sweep FILE`` (:mod:`kkgym.training.sweep`). Kept apart from the trainers so
that a sweep, which calls a trainer's run, is not imported by it.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from kkgym.training import sb3_trainer


def train(argv: Sequence[str] | None = None, prog: str = "kkgym train") -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); returns its exit status."""
    args = list(sys.argv[1:] if argv is None else argv)
    if any(a == "--sweep" or a.startswith("--sweep=") for a in args):
        from kkgym.training.sweep import cli as sweep_cli

        return sweep_cli(args, prog=f"{prog} --sweep")
    pre = argparse.ArgumentParser(prog=prog, add_help=False, allow_abbrev=False)
    pre.add_argument("--backend", choices=sb3_trainer.BACKENDS, default="sb3")
    backend, rest = pre.parse_known_args(args)
    if backend.backend == "rllib":
        from kkgym.training.rllib import cli as rllib_cli

        return rllib_cli(rest, prog=f"{prog} --backend rllib")
    return sb3_trainer.cli(argv, prog)
