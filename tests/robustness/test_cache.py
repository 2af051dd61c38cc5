"""kkgym's compile cache (kkgym._jit) from every cache state (issue 12): the processes that crashed
on a cache written by earlier ones now load and run it, with the numbers of the process that
compiled it. Each test runs the workloads of probe_cache.py in fresh subprocesses over its own
cache folder (KKGYM_CACHE_DIR; NUMBA_CACHE_DIR too, so that code without kkgym's cache is isolated
the same way). Before the fix, test_recompiled_callers..., test_kernel_callee... and test_rule...
failed (SIGSEGV, -11, in the third process; the rule listed core.vector_step and
kernel.advance_parallel)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PROBE = Path(__file__).with_name("probe_cache.py")
ALL = ["single", "vec1", "vec8", "vec1024", "vec1024par", "kernel"]
NAMES = {*ALL, "kernel_callee", "train", "rule"}


def _digests(stdout: str) -> dict[str, str]:
    """The probe's ``<workload> <digest>`` lines (train.py prints its own lines too)."""
    pairs = (line.split(" ", 1) for line in stdout.splitlines() if " " in line)
    return {k: v for k, v in pairs if k in NAMES}


def _env(cache: Path, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("KKGYM_CACHE_DIR", "NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    env.update(KKGYM_CACHE_DIR=str(cache), NUMBA_CACHE_DIR=str(cache / "numba-default"),
               PYTHONPATH=str(ROOT), PYTHONDONTWRITEBYTECODE="1", **extra)
    return env


def _run(cache: Path, *workloads: str, env: dict[str, str] | None = None) -> dict[str, str]:
    """Run the workloads in one fresh process; their digests (fails on any non-zero exit)."""
    p = subprocess.run([sys.executable, str(PROBE), *workloads], env=env or _env(cache),
                       capture_output=True, text=True, timeout=1200)
    assert p.returncode == 0, (f"{workloads} exited with {p.returncode}\n"
                               f"stdout:\n{p.stdout}\nstderr:\n{p.stderr[-3000:]}")
    return _digests(p.stdout)


def _start(cache: Path, *workloads: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, str(PROBE), *workloads], env=_env(cache),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _finish(p: subprocess.Popen[str]) -> dict[str, str]:
    out, err = p.communicate(timeout=1800)
    assert p.returncode == 0, f"{p.args} exited with {p.returncode}\n{err[-3000:]}"
    return _digests(out)


@pytest.fixture(scope="module")
def filled(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, str]]:
    """A cache written by one process that compiled every workload from nothing, its digests, and
    (run in the same process, where every function was compiled, not loaded) the rule's verdict."""
    cache = tmp_path_factory.mktemp("filled")
    return cache, _run(cache, *ALL, "rule")


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def test_rule_every_caller_of_a_parallel_function_is_parallel(
        filled: tuple[Path, dict[str, str]]) -> None:
    """kkgym._jit's rule 1, over every compiled function the workloads compiled: one that calls
    numba's parallel launcher (itself or through a callee) must be parallel=True, so that its own
    cache entry starts the threading layer when it is loaded."""
    assert filled[1]["rule"] == "none"


def test_recompiled_callers_over_cached_callees_load_and_run(
        filled: tuple[Path, dict[str, str]], tmp_path: Path) -> None:
    """Issue 12's second trigger: drop the entries of the functions that run threads from a good
    cache; the next process recompiles them over cached callees; the one after must load and run
    them (it crashed in vector_step with 8 rows, which never start the threads themselves)."""
    cache = _copy(filled[0], tmp_path / "cache")
    dropped = [f for f in cache.rglob("*.nb[ic]")
               if "vector_step" in f.name or "advance_parallel" in f.name]
    assert dropped
    for f in dropped:
        f.unlink()
    assert _run(cache, *ALL) == {k: filled[1][k] for k in ALL}
    for w in ("vec8", "vec1", "single", "kernel", "vec1024"):
        assert _run(cache, w) == {w: filled[1][w]}


def test_kernel_callee_then_caller_then_caller(tmp_path: Path) -> None:
    """Issue 12's third trigger, kernel only: the parallel loop called from Python in one process,
    advance_parallel in the next two; the third crashed."""
    cache = tmp_path / "cache"
    _run(cache, "kernel_callee")
    first = _run(cache, "kernel")
    assert _run(cache, "kernel") == first


def test_two_concurrent_compiles_then_every_workload_loads(tmp_path: Path) -> None:
    """Two processes compile into one empty cache at the same time (in opposite orders, so each
    loads some of what the other just saved, as two pytest workers do), then a third process per
    workload loads the result: single env, vector envs of 1, 8 and 1024 rows, and train.py with
    8 envs. Every process gives the same numbers."""
    cache = tmp_path / "cache"
    a = _start(cache, *ALL)
    b = _start(cache, *reversed(ALL))
    ra, rb = _finish(a), _finish(b)
    assert ra == rb
    for w in ("single", "vec1", "vec8", "vec1024"):
        assert _run(cache, w) == {w: ra[w]}
    assert _run(cache, "train") == {"train": "256"}


def test_damaged_cache_files_cost_a_compile_not_a_crash(
        filled: tuple[Path, dict[str, str]], tmp_path: Path) -> None:
    """Every index and data file of a good cache overwritten with garbage or emptied: the next
    process warns and compiles (the numbers unchanged), and the one after loads what it wrote."""
    cache = _copy(filled[0], tmp_path / "cache")
    for k, f in enumerate(sorted(cache.rglob("*.nb[ic]"))):
        f.write_bytes(b"" if k % 2 else b"not a pickle")
    env = _env(cache)
    p = subprocess.run([sys.executable, str(PROBE), "vec8", "single"], env=env,
                       capture_output=True, text=True, timeout=1200)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "could not read its compile cache" in p.stderr
    assert _run(cache, "vec8", "single") == {w: filled[1][w] for w in ("vec8", "single")}


def _unusable_home(tmp_path: Path) -> Path:
    """A $HOME in which nothing can be made, whoever we are (root ignores permission bits, not a
    file standing where a folder must be)."""
    home = tmp_path / "home-is-a-file"
    home.write_text("")
    return home


def _package_copy(tmp_path: Path) -> tuple[Path, set[Path]]:
    """kkgym's sources copied into a folder of their own (read-only where permissions apply), and
    the list of its files."""
    site = tmp_path / "site"
    shutil.copytree(ROOT / "kkgym", site / "kkgym",
                    ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    files = {p for p in site.rglob("*")}
    for p in files | {site}:
        if p.is_dir():
            p.chmod(0o555)
    return site, files


def test_read_only_install_caches_in_a_private_temporary_folder(
        filled: tuple[Path, dict[str, str]], tmp_path: Path) -> None:
    """The package folder and $HOME not writable, no KKGYM_CACHE_DIR or NUMBA_CACHE_DIR:
    gym.make works, with one CacheWarning naming the temporary folder it caches in, and nothing is
    written beside the sources. (The temporary folder is given the good cache first, so the run
    loads rather than compiles.)"""
    site, files = _package_copy(tmp_path)
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    root = tmp / f"kkgym-{os.getuid()}"
    shutil.copytree(filled[0], root)
    root.chmod(0o700)
    env = {k: v for k, v in os.environ.items()
           if k not in ("KKGYM_CACHE_DIR", "NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    env.update(HOME=str(_unusable_home(tmp_path)), TMPDIR=str(tmp), PYTHONPATH=str(site),
               PYTHONDONTWRITEBYTECODE="1")
    try:
        p = subprocess.run([sys.executable, "-W", "always::RuntimeWarning", str(PROBE), "single",
                            "vec8"], env=env, capture_output=True, text=True, timeout=1200)
        assert p.returncode == 0, p.stderr[-3000:]
        assert p.stderr.count("CacheWarning") == 1, p.stderr
        assert f"compiled code is cached in {root}" in p.stderr
        assert _digests(p.stdout) == {
            w: filled[1][w] for w in ("single", "vec8")}
        assert {q for q in site.rglob("*")} == files  # nothing written beside the sources
    finally:
        for q in {site} | files:
            if q.is_dir():
                q.chmod(0o755)


def test_no_writable_folder_at_all_turns_caching_off(tmp_path: Path) -> None:
    """Neither $HOME nor the temporary folder usable: compiled code runs uncached, with one warning
    that says so and what to set."""
    notdir = tmp_path / "not-a-folder"
    notdir.write_text("")
    # tempfile falls back to /tmp when $TMPDIR is unusable; its own override says "use this".
    code = ("import warnings; warnings.simplefilter('always')\n"
            f"import tempfile; tempfile.tempdir = {str(notdir)!r}\n"
            "from kkgym import _jit\n"
            "from kkgym.physics import kernel\n"
            "import numpy as np\n"
            "from kkgym.physics.params import TorusParams\n"
            "y = np.zeros(13); y[6] = 1.0; y[12] = 1.0\n"
            "print(_jit.cache_folder(), kernel.clearance(y, TorusParams().pack()))\n")
    env = {k: v for k, v in os.environ.items()
           if k not in ("KKGYM_CACHE_DIR", "NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    env.update(HOME=str(notdir), TMPDIR=str(notdir), PYTHONPATH=str(ROOT),
               PYTHONDONTWRITEBYTECODE="1")
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    assert p.stdout.split()[0] == "None"
    assert float(p.stdout.split()[1]) == pytest.approx(1.0 - 0.005)  # z - R sin 0 - r, r = 5 mm
    assert p.stderr.count("caching is off") == 1, p.stderr


_SAVER = """
import sys
from kkgym import _jit
f = _jit._LockedIndex(cache_path=sys.argv[1], filename_base="f", source_stamp="s")
for k in range(int(sys.argv[2]), int(sys.argv[2]) + 40):
    f.save(("key", k), ("value", k))
"""


def test_concurrent_saves_keep_every_entry_with_its_own_data(tmp_path: Path) -> None:
    """Four processes add 40 entries each to one index at the same time: all 160 are there, each
    with its own data. (numba's IndexDataCacheFile, which reads the index, picks the first unused
    data-file number and writes both without a lock, loses entries and gives two keys one file
    here.)"""
    env = _env(tmp_path / "unused")
    procs = [subprocess.Popen([sys.executable, "-c", _SAVER, str(tmp_path), str(40 * j)], env=env)
             for j in range(4)]
    assert [p.wait(300) for p in procs] == [0, 0, 0, 0]
    from kkgym import _jit

    f = _jit._LockedIndex(cache_path=str(tmp_path), filename_base="f", source_stamp="s")
    index = f._load_index()
    assert len(index) == 160
    assert len(set(index.values())) == 160
    for k in range(160):
        assert f.load(("key", k)) == ("value", k)


@pytest.mark.parametrize("changed", ["physics/kernel/models/paper.py",
                                     "physics/kernel/models/kirchhoff.py",
                                     "physics/kernel/common.py", "envs/row.py"])
def test_stamp_changes_with_any_source_file(tmp_path: Path, changed: str) -> None:
    """One stamp for all of kkgym's sources: a change to one file alone gives every function that
    inlines its code new entries too (numba stamps each file by itself): a model module's right-hand
    side is inlined into the row and block integrators (kernel/rows.py, kernel/blocks.py) and,
    through them, into the envs' compiled steps (kkgym/envs/batch.py)."""
    from kkgym import _jit

    site = tmp_path / "kkgym"
    shutil.copytree(ROOT / "kkgym", site, ignore=shutil.ignore_patterns("__pycache__"))
    before = _jit.source_stamp(site)
    with open(site / changed, "a") as fh:
        fh.write("\n# changed\n")
    assert _jit.source_stamp(site) != before
    assert _jit.source_stamp(ROOT / "kkgym") == _jit.source_stamp()


def test_cache_folder_is_kkgyms_and_every_compiled_function_uses_it() -> None:
    """The decorators give every compiled function of the package kkgym's cache, in the stamped
    folder (not numba's per-file cache beside the sources)."""
    from numba.core.registry import CPUDispatcher

    import kkgym.envs
    import kkgym.physics.kernel  # noqa: F401
    from kkgym import _jit

    folder = _jit.cache_folder()
    assert folder is not None and folder.name == f"numba-{_jit._STAMP[:16]}"
    n = 0
    for name, mod in list(sys.modules.items()):
        if name.startswith("kkgym"):
            for obj in vars(mod).values():
                if isinstance(obj, CPUDispatcher) and obj.__module__ == name:
                    assert isinstance(obj._cache, _jit._Cache), obj
                    assert obj._cache.cache_path.startswith(str(folder))
                    n += 1
    assert n > 40


def test_njit_refuses_a_cache_option() -> None:
    from kkgym import _jit

    with pytest.raises(ValueError, match="cache="):
        _jit.njit(cache=True)


_KEYS = """
import gc, json
import kkgym, kkgym.envs.batch, kkgym.envs.vector, kkgym.physics.kernel  # noqa: F401
from numba.core.registry import CPUDispatcher
from kkgym import _jit
keys = {}
for d in gc.get_objects():
    if isinstance(d, CPUDispatcher) and isinstance(getattr(d, "_cache", None), _jit._Cache):
        f = d.py_func
        name = f"{f.__module__}.{f.__qualname__}:{f.__code__.co_firstlineno}"
        keys.setdefault(name, []).append(repr(d._cache._index_key((), d.targetctx.codegen())[2]))
print(json.dumps({k: sorted(v) for k, v in keys.items()}))
"""


def test_every_compiled_function_has_one_cache_key_in_every_process(tmp_path: Path) -> None:
    """The key of each compiled function's cache entries is the same in two fresh processes, so a
    process finds what another compiled; and the functions a factory makes at one line of source
    (the kernel's integrators, over different rows and blocks) have keys of their own. Before
    kkgym._jit._stable, every function that closes over a compiled one (the integrators among
    them) got a new key in every process: never found again, and saved anew each time."""
    import json

    runs = [json.loads(subprocess.run([sys.executable, "-c", _KEYS], env=_env(tmp_path),
                                      capture_output=True, text=True, check=True).stdout)
            for _ in range(2)]
    assert runs[0] == runs[1]
    assert len(runs[0]) > 40
    shared = {name: keys for name, keys in runs[0].items() if len(keys) > 1}
    assert any("integrator" in name for name in shared)
    for name, keys in shared.items():
        assert len(set(keys)) == len(keys), name


_AHEAD_PROBE = """
import sys
import gymnasium as gym, numpy as np
import kkgym
from kkgym import _jit
from kkgym.envs import integrators
out = []
for make, n, vector in ((gym.make, None, False), (gym.make_vec, 8, True)):
    env = make("FallingTorus-v0") if n is None else make("FallingTorus-v0", num_envs=n)
    fn = integrators.function(integrators.Integrator("paper-fixed", vector))
    out.append(_jit._AHEAD.get(fn, (0, None))[1] is not None)
    if sys.argv[1] == "step":
        env.reset(seed=0)
        env.step(np.zeros(env.action_space.shape, dtype=np.float32))
    out += [sum(fn.stats.cache_hits.values()), sum(fn.stats.cache_misses.values())]
print(*out)
"""


def test_a_cold_first_step_loads_the_integrator_a_second_process_compiled(tmp_path: Path) -> None:
    """On an empty cache, gym.make (then make_vec) starts compiling the step's integrator in a
    second process (kkgym._jit.compile_ahead); the first step then loads it from the cache instead
    of compiling it: one cache hit and no miss for the single env's integrator and for the vector
    env's (whose row part the single env's compile left in the cache, found by its stable key). On
    the cache that leaves, or with KKGYM_COMPILE_AHEAD=0, no second process is started."""

    def probe(cache: Path, what: str, **extra: str) -> list[str]:
        p = subprocess.run([sys.executable, "-c", _AHEAD_PROBE, what], env=_env(cache, **extra),
                           capture_output=True, text=True, timeout=1200)
        assert p.returncode == 0, p.stderr[-3000:]
        return p.stdout.split()

    assert probe(tmp_path / "a", "step") == ["True", "1", "0", "True", "1", "0"]
    nothing = ["False", "0", "0", "False", "0", "0"]
    assert probe(tmp_path / "a", "make") == nothing  # cached: nothing to start
    assert probe(tmp_path / "b", "make", KKGYM_COMPILE_AHEAD="0") == nothing


def test_a_second_process_that_fails_or_hangs_costs_nothing_but_its_time() -> None:
    """compile_ahead's process exits with an error, or outlasts the wait: await_ahead returns False
    (the caller then compiles as it would have), stopping the one that hangs; a second wait does
    not wait again, and compile_ahead does not start the same compile twice."""
    from kkgym import _jit

    for code, timeout, exit_code in (("raise SystemExit(4)", 60.0, 4),
                                     ("import time; time.sleep(600)", 0.5, -9)):
        fn = _jit.jit(lambda x: x + 1)
        proc = subprocess.Popen([sys.executable, "-c", code])
        _jit._AHEAD[fn] = (os.getpid(), proc)
        try:
            assert _jit.await_ahead(fn, timeout=timeout) is False
            assert proc.returncode == exit_code
            assert _jit.await_ahead(fn) is False  # waited for already
            assert _jit.compile_ahead(fn, (), "no.such.module", "f") is False
        finally:
            _jit._AHEAD.pop(fn, None)
