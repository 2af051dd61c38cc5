"""Controllers, training helpers and evaluation for kkgym's tasks (the layer above the envs).

- :mod:`agents.heuristics`: hand-written controllers with SB3's ``predict`` interface.
- :mod:`agents.evaluate`: paired-seed evaluation of any controllers, tables, learning curves.
- :mod:`agents.common`: algorithms, environments by id, zoo-format hyperparameters, model loading.
- ``agents/hyperparams/*.yml``: RL Baselines3 Zoo hyperparameter files; ``agents/pretrained``:
  trained policies with a ``manifest.json``.
"""
