"""Controllers and their evaluation, above the environments (``pip install "kkgym[train]"`` for the
trained ones).

- :mod:`kkgym.agents.heuristics`: hand-written controllers with SB3's ``predict`` interface.
- :mod:`kkgym.agents.evaluate`: paired-seed evaluation of any controllers, tables, learning curves.
- :mod:`kkgym.agents.common`: algorithms, environments by id, zoo-format hyperparameters
  (``kkgym/agents/hyperparams/*.yml``, the files the shipped policies were trained with), trained
  SB3 models as controllers.

The shipped policies are :mod:`kkgym.pretrained`. Nothing here is imported by ``import kkgym``.
"""
