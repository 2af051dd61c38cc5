"""Training-side tools of the checkout (not installed): :mod:`agents.publish`.

The controllers, the evaluation and the model loading moved into the installed package as
:mod:`kkgym.agents` (``heuristics``, ``evaluate``, ``common``). ``agents.heuristics``,
``agents.evaluate`` and ``agents.common`` still import (and ``python -m agents.evaluate`` still
runs): each is the :mod:`kkgym.agents` module itself, not a copy, so their classes and enums are the
same objects.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys
from types import CodeType, ModuleType

#: Old name -> the module that now holds it.
MOVED = {f"agents.{m}": f"kkgym.agents.{m}" for m in ("common", "evaluate", "heuristics")}


class _Alias(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Imports ``agents.X`` as the already-imported ``kkgym.agents.X``; runs it for ``python -m``."""

    def find_spec(self, name: str, path: object = None, target: object = None
                  ) -> importlib.machinery.ModuleSpec | None:
        if name not in MOVED:
            return None
        real = importlib.util.find_spec(MOVED[name])
        return importlib.util.spec_from_loader(name, self, origin=real.origin if real else None)

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        return importlib.import_module(MOVED[spec.name])

    def exec_module(self, module: ModuleType) -> None:
        pass  # executed once, under its own name, by create_module's import

    def get_code(self, name: str) -> CodeType | None:  # what runpy runs for `python -m agents.X`
        real = importlib.util.find_spec(MOVED[name])
        loader = real.loader if real else None
        return loader.get_code(MOVED[name]) if isinstance(loader, importlib.abc.InspectLoader) else None


if not any(isinstance(f, _Alias) for f in sys.meta_path):
    sys.meta_path.insert(0, _Alias())
