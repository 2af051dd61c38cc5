"""kkgym/_jit.py subclasses numba's private caching classes: numba is pinned to the minor series
tested, and a numba without those classes is refused at import with its version (issue 29)."""

from __future__ import annotations

import re
import tomllib
import types
from pathlib import Path

import numba
import pytest
from numba.core import caching

from kkgym import _jit

ROOT = Path(__file__).resolve().parents[2]


def test_pyproject_pins_numba_to_the_tested_series() -> None:
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    assert _jit.TESTED_NUMBA in deps
    lo, hi = re.fullmatch(r"numba>=(\d+\.\d+),<(\d+\.\d+)", _jit.TESTED_NUMBA).groups()
    major, minor = map(int, lo.split("."))
    assert hi == f"{major}.{minor + 1}"  # one minor series
    assert numba.__version__.startswith(f"{lo}.")  # the one installed here, that the tests pass on


def test_every_private_name_used_is_there() -> None:
    _jit._check_numba_private(caching)
    for name in _jit._NUMBA_PRIVATE:
        assert issubclass(getattr(_jit, {"_CacheLocator": "_Locator", "CompileResultCacheImpl": "_Impl",
                                         "IndexDataCacheFile": "_LockedIndex",
                                         "FunctionCache": "_Cache"}[name]), getattr(caching, name))


def test_a_numba_without_them_is_refused_with_its_version() -> None:
    fake = types.SimpleNamespace(**{n: getattr(caching, n) for n in _jit._NUMBA_PRIVATE})
    del fake.IndexDataCacheFile
    with pytest.raises(ImportError, match=re.escape(numba.__version__)) as err:
        _jit._check_numba_private(fake)
    assert "IndexDataCacheFile" in str(err.value) and _jit.TESTED_NUMBA in str(err.value)

    class Locator:  # a class that lost a method
        get_cache_path = get_source_stamp = from_function = None

    fake = types.SimpleNamespace(**{n: getattr(caching, n) for n in _jit._NUMBA_PRIVATE})
    fake._CacheLocator = Locator
    with pytest.raises(ImportError, match=r"_CacheLocator\.get_disambiguator"):
        _jit._check_numba_private(fake)
