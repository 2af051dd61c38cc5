"""Controllers and how they are judged, above the environments (``pip install "kkgym[train]"`` for
the trained ones).

- :mod:`kkgym.control.heuristics`: hand-written controllers with SB3's ``predict`` interface.
- :mod:`kkgym.control.models`: trained SB3 models (and their observation statistics) as
  controllers; :mod:`kkgym.control.rllib_policy`: the same for an RLlib checkpoint.
- :mod:`kkgym.control.env_ids`: environments by id, built the fastest way the id allows.
- :mod:`kkgym.control.evaluate`: paired-seed evaluation of any controllers, tables, learning curves.

Training is :mod:`kkgym.training`; the shipped policies are :mod:`kkgym.pretrained`. Nothing here is
imported by ``import kkgym``.
"""
