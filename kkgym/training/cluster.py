"""Connecting to Ray, for the sweeps (:mod:`kkgym.training.sweep`) and RLlib training
(:mod:`kkgym.training.rllib`).

One rule for both: ``--address`` (or Ray's own ``RAY_ADDRESS``) joins a running cluster, and the
``kkgym`` package this process runs (an installed wheel's or a checkout's, with its hyperparameter
and sweep files) is shipped to it as the job's ``py_modules``, so a node needs only kkgym's
dependencies installed, not kkgym itself nor a checkout: the trials and env runners import the
driver's code. The sweep file and the hyperparameter file are read by the driver, which sends the
trials their entries. Without an address, a local Ray starts with the machine's cores (or
``num_cpus``). Ray, Tune and RLlib are the ``scale`` extra: a missing one fails here with the
command that installs it.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

#: The ``kkgym`` package folder this process imported: what a cluster job ships as a py_module.
PACKAGE_DIR = Path(__file__).resolve().parents[1]
#: Never shipped: compiled bytecode and numba's compile cache (each node compiles its own, for
#: its CPU), and what tools leave beside the sources.
SHIP_EXCLUDES = ["**/__pycache__", "**/*.pyc", "**/*.nbi", "**/*.nbc", ".pytest_cache",
                 ".mypy_cache", ".ruff_cache", ".hypothesis"]


def runtime_env() -> dict[str, Any]:
    """The Ray runtime environment of a job on a cluster: this kkgym package as a py_module."""
    return {"py_modules": [str(PACKAGE_DIR)], "excludes": list(SHIP_EXCLUDES)}


def require_ray() -> Any:
    """``import ray`` (with Tune and RLlib's requirements), or an ImportError naming the extra."""
    try:
        import ray
        import ray.tune
    except ImportError as err:
        raise ImportError(
            f'Ray Tune and RLlib need the scale extra: pip install -e ".[scale]" ({err})'
        ) from err
    return ray


def cluster_address(address: str | None) -> str | None:
    """The cluster to join: ``address`` if given, else ``$RAY_ADDRESS``, else None (start a local
    Ray). ``"local"`` forces a local Ray even when RAY_ADDRESS is set."""
    if address is None:
        address = os.environ.get("RAY_ADDRESS") or None
    if address == "local":
        return None
    return address


@contextmanager
def ray_session(address: str | None = None, num_cpus: int | None = None,
                object_store_mb: int | None = None, ship_code: bool | None = None
                ) -> Iterator[dict[str, Any]]:
    """Connect to (or start) Ray for the duration of the block, and shut it down after, also on
    an error. Yields the cluster's resources (``{"CPU": 2.0, ...}``).

    ``num_cpus`` and ``object_store_mb`` size a local Ray (ValueError with an address: a running
    cluster has its own). ``ship_code``: send this kkgym package to the job (:func:`runtime_env`;
    default: when joining a cluster, whose nodes may not have it).
    """
    ray = require_ray()
    addr = cluster_address(address)
    if num_cpus is not None and (isinstance(num_cpus, bool) or num_cpus < 1):
        raise ValueError(f"num_cpus must be an integer >= 1, got {num_cpus!r}")
    if object_store_mb is not None and object_store_mb < 75:
        raise ValueError(f"object_store_mb must be >= 75 (Ray's minimum), got {object_store_mb!r}")
    if addr is not None and (num_cpus is not None or object_store_mb is not None):
        raise ValueError(f"num_cpus and object_store_mb size a local Ray; the cluster at "
                         f"{addr!r} has its own resources (got num_cpus={num_cpus!r}, "
                         f"object_store_mb={object_store_mb!r})")
    if ray.is_initialized():  # an enclosing session (tests, a notebook): use it, leave it up
        yield ray.cluster_resources()
        return
    kwargs: dict[str, Any] = {}
    if addr is None:
        kwargs["include_dashboard"] = False
        kwargs["num_cpus"] = num_cpus or os.cpu_count() or 1
        if object_store_mb is not None:
            kwargs["object_store_memory"] = int(object_store_mb) * 1024 * 1024
    else:
        kwargs["address"] = addr
    if ship_code if ship_code is not None else addr is not None:
        kwargs["runtime_env"] = runtime_env()
    ray.init(**kwargs)
    try:
        yield ray.cluster_resources()
    finally:
        ray.shutdown()
