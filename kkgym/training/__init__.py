"""Training: one run layer for stable-baselines3, RLlib and Ray Tune sweeps, and the files it reads
(``hyperparams/*.yml`` in the RL Zoo's format, example ``sweeps/*.yml``), installed with the package
(``pip install "kkgym[train]"``; ``kkgym[scale]`` for Ray).

- :mod:`kkgym.training.options`: options as dataclasses (one docstring per field is its --help), and
  :class:`~kkgym.training.options.RunOptions`, those every trainer shares.
- :mod:`kkgym.training.runs`: the run layer: run folders, atomic writes, checkpoints, signals,
  resuming, the final evaluation table.
- :mod:`kkgym.training.sb3_trainer`: stable-baselines3 training, ``kkgym train`` (``run(Args)``).
- :mod:`kkgym.training.zoo_format`: the hyperparameter files.
- :mod:`kkgym.training.sweep`: hyperparameter and seed sweeps on Ray Tune, ``kkgym sweep``.
- :mod:`kkgym.training.rllib`: PPO on RLlib, ``kkgym train --backend rllib``;
  :mod:`kkgym.training.cluster`: connecting to Ray (shipping this package to a cluster's job).
- :mod:`kkgym.training.publish`: a finished run into a policies folder, with its card,
  ``kkgym publish``.

Nothing here is imported by ``import kkgym``.
"""
