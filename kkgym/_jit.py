"""TEMPORARY stand-in for the issue-12 decorator module (replaced by main's on merge)."""

from __future__ import annotations

from typing import Any

import numba as nb

_jit = nb.njit(cache=True, nogil=True, error_model="numpy")
_jit_inline = nb.njit(cache=True, nogil=True, inline="always", error_model="numpy")
_jit_parallel = nb.njit(cache=True, nogil=True, parallel=True, error_model="numpy")
_NO_NRT: dict[str, Any] = {"_nrt": False}
_jit_rows = nb.njit(cache=True, nogil=True, error_model="numpy", **_NO_NRT)
