"""Training: one run layer for stable-baselines3, RLlib and Ray Tune sweeps, and the files it reads
(``hyperparams/*.yml`` in the RL Zoo's format, example ``sweeps/*.yml``), installed with the package
(``pip install "kkgym[train]"``; ``kkgym[scale]`` for Ray).

- :mod:`kkgym.training.zoo_format`: the hyperparameter files.
- :mod:`kkgym.training.sweep`: hyperparameter and seed sweeps on Ray Tune.
- :mod:`kkgym.training.rllib`: PPO on RLlib; :mod:`kkgym.training.cluster`: connecting to Ray.
- :mod:`kkgym.training.publish`: a finished run into the shipped policies' folder, with its card.

Nothing here is imported by ``import kkgym``.
"""
