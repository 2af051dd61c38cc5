"""numba compilation for kkgym: the decorators every compiled module uses, and kkgym's own cache.

Every compiled function of kkgym is made by one of the decorators here (:data:`jit`,
:data:`jit_inline`, :data:`jit_rows`, :data:`jit_parallel`, or :func:`njit` for other options), and
each is cached on disk by :class:`_Cache`, not by numba's ``cache=True``. numba's own cache has five
behaviours that each broke, or could break, or slowed a later run (``docs/robustness.md``, "The
compile cache"):

1. **A caller loses the parallel reload hook** (numba issues 8578, 4807). A ``parallel=True``
   function's cache entry carries a hook that starts numba's threading layer when the entry is
   loaded. A function that *calls* a parallel one inherits the hook when it is compiled, but only
   from a callee compiled in the same process: a callee loaded from the cache hands on none. The
   caller is then saved without the hook, and a later process that loads it without having started
   the threading layer calls an unresolved ``numba_parallel_for`` and dies (SIGSEGV). The rule that
   prevents it: **every compiled function that calls a parallel function is itself
   ``parallel=True``** (numba records the hook for each parallel function's own compile), so
   :data:`jit_parallel` is the decorator for both. ``tests/robustness/test_cache.py`` checks the
   rule over every compiled function of the package, and reproduces the crashes.
2. **Entries go stale across modules.** numba stamps each file's entries with that file alone, so a
   function that inlines another module's code keeps the old code when only that module changes.
   kkgym stamps every entry with one hash of all its source files (and of the numba, llvmlite and
   numpy versions) and keeps each stamp's entries in a folder of their own.
3. **Concurrent saves can mix entries up.** numba adds an entry by reading the function's index,
   choosing the first unused data-file number and writing both back, without a lock: two processes
   compiling different signatures of one function at the same time can both pick ``.1.nbc``, and the
   index can end up naming one signature's code for the other. kkgym's saves hold an exclusive lock
   on the index file while they update it, and write the data before the index that names it.
4. **No writable folder is an error.** Where neither the package folder nor ``$HOME`` is writable
   numba raises ``cannot cache function ...: no locator available``. kkgym chooses its folder once,
   falling back to a private temporary folder and then to no cache, with one warning; a cache file
   that cannot be read or written costs a compile, never an exception.

5. **A function that closes over a compiled function is never found again.** numba keys an
   entry by, among others, a hash of the pickled closure, and a pickled dispatcher carries a UUID
   that is new in every process. So the kernel's integrators (made by factories over the row and
   block functions) were compiled afresh by every process that needed them uncached, and saved
   again as one more entry each time. kkgym's key names a closure's functions by module, name,
   line, bytecode and options instead (:func:`_stable`; the rest of the source is in the stamp).

On a cold cache, the envs compile the step's integrator, about a third of a first step's compile,
in a second process while the calling one compiles the rest (:func:`compile_ahead`; the step's
compile waits for it and loads it: ``KKGYM_COMPILE_AHEAD=0`` turns this off). On 2 cores that
took a cold first step of one env from 17-20 s to 14-15 s and of ``make_vec(..., 1024)`` from
37-42 s to 24-28 s (interleaved runs, ``docs/robustness.md`` section 7).

The cache folder: ``$KKGYM_CACHE_DIR`` if set, else ``$NUMBA_CACHE_DIR/kkgym`` if numba's variable is
set, else ``$XDG_CACHE_HOME/kkgym`` (``~/.cache/kkgym``), else ``<tempdir>/kkgym-<uid>``; inside it,
one ``numba-<stamp>`` folder per version of the sources. :func:`cache_folder` tells which is in use,
:func:`clear_cache` empties it. Folders of other stamps unused for :data:`PRUNE_DAYS` days are
deleted when a new one is made.
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import os
import shutil
import stat
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

import llvmlite
import numba as nb
import numpy as np
from numba.core import caching
from numba.core.serialize import dumps

#: numba's private caching API that kkgym's cache subclasses and calls (class -> attributes); it
#: is not numba's public interface and may change in any release, so pyproject.toml pins numba to
#: the minor series tested (TESTED_NUMBA) and an import on another numba without them fails here,
#: naming the version, instead of somewhere inside a compile.
TESTED_NUMBA = "numba>=0.68,<0.69"
_NUMBA_PRIVATE = {
    "_CacheLocator": ("get_cache_path", "get_source_stamp", "get_disambiguator", "from_function"),
    "CompileResultCacheImpl": ("get_filename_base", "locator", "filename_base"),
    "IndexDataCacheFile": ("_load_index", "_save_index", "_save_data", "_data_name", "save"),
    "FunctionCache": ("load_overload", "save_overload", "_index_key"),
}


def _check_numba_private(module: Any = caching) -> None:
    """ImportError naming numba's version when ``module`` (numba.core.caching) lacks a class or
    method kkgym's cache builds on."""
    missing = []
    for name, attrs in _NUMBA_PRIVATE.items():
        cls = getattr(module, name, None)
        if cls is None:
            missing.append(name)
        else:
            missing += [f"{name}.{attr}" for attr in attrs if not hasattr(cls, attr)]
    if missing:
        raise ImportError(
            f"kkgym's compile cache subclasses numba's private caching classes, and numba "
            f"{nb.__version__} lacks {', '.join(missing)} (in numba.core.caching); kkgym is "
            f"tested with {TESTED_NUMBA}: pip install \"{TESTED_NUMBA}\"")


_check_numba_private()

try:  # the lock is advisory and POSIX-only; elsewhere saves are as numba's own
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

F = TypeVar("F", bound=Callable[..., Any])

#: Folders of other source stamps not used for this many days are deleted when a new one is made.
PRUNE_DAYS = 7
#: The package whose sources stamp the cache.
_PACKAGE = Path(__file__).resolve().parent
_MARK = "last-used"


class CacheWarning(RuntimeWarning):
    """kkgym's compile cache is somewhere unusual or off (the message says why and what to set)."""


def source_stamp(package: Path = _PACKAGE) -> str:
    """A hash of every source file of the kkgym package (or of the one in ``package``) and of the
    numba, llvmlite, numpy and Python versions: any change to any of them gives new entries."""
    h = hashlib.sha256()
    for v in (nb.__version__, llvmlite.__version__, np.__version__, sys.version):
        h.update(v.encode())
        h.update(b"\0")
    for path in sorted(package.rglob("*.py")):
        h.update(path.relative_to(package).as_posix().encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


#: This process's stamp (the sources do not change under a running process's compiled code).
_STAMP = source_stamp()


def _usable(path: Path, private: bool = False) -> bool:
    """Whether ``path`` can be made (mode 700) and written; with ``private``, also that it is ours
    and nobody else can write it (a shared temporary folder: a cache holds pickles, and loading
    someone else's pickle runs their code)."""
    try:
        path.mkdir(mode=0o700, parents=True, exist_ok=True)
        if private:
            st = path.lstat()
            if (not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid()
                    or st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)):
                return False
        tempfile.TemporaryFile(dir=path).close()
    except OSError:
        return False
    return True


def _candidates() -> list[tuple[Path, str | None]]:
    """Root folders in order of preference, each with the warning its use deserves (None: none)."""
    env = os.environ
    out: list[tuple[Path, str | None]] = []
    if env.get("KKGYM_CACHE_DIR"):
        out.append((Path(env["KKGYM_CACHE_DIR"]), None))
    elif env.get("NUMBA_CACHE_DIR"):
        out.append((Path(env["NUMBA_CACHE_DIR"]) / "kkgym", None))
    else:
        xdg = env.get("XDG_CACHE_HOME")
        base = Path(xdg) if xdg else Path.home() / ".cache"
        out.append((base / "kkgym", None))
    tmp = Path(tempfile.gettempdir()) / f"kkgym-{os.getuid() if hasattr(os, 'getuid') else 0}"
    out.append((tmp, "it is in a temporary folder, which the system may empty"))
    return out


def _resolve() -> Path | None:
    """The stamped folder this process caches into, made and checked; None when none is writable."""
    stamp = _STAMP[:16]
    tried: list[str] = []
    for root, why in _candidates():
        folder = root / f"numba-{stamp}"
        if _usable(root, private=why is not None) and _usable(folder):
            if why is not None:
                warnings.warn(
                    f"kkgym: {tried[0] if tried else 'the usual cache folder'} is not writable, so "
                    f"compiled code is cached in {folder} ({why}); set KKGYM_CACHE_DIR to a "
                    f"writable folder to choose the place",
                    CacheWarning, stacklevel=3)
            _prune(root, folder)
            with contextlib.suppress(OSError):
                (folder / _MARK).touch()
            return folder
        tried.append(str(root))
    warnings.warn(
        f"kkgym: no writable folder for its compile cache (tried {', '.join(tried)}), so caching "
        f"is off and every process compiles afresh (about 90 s on 2 cores); set KKGYM_CACHE_DIR to a "
        f"writable folder", CacheWarning, stacklevel=3)
    return None


def _prune(root: Path, keep: Path) -> None:
    """Delete the stamped folders under ``root`` other than ``keep`` not used for PRUNE_DAYS days
    (best effort: a folder another process is using has a fresh mark and stays)."""
    if (keep / _MARK).exists():
        return  # not a new folder: pruning was done when it was made
    limit = time.time() - PRUNE_DAYS * 86400.0
    with contextlib.suppress(OSError):
        for other in root.glob("numba-*"):
            if other == keep or not other.is_dir():
                continue
            mark = other / _MARK
            try:
                used = mark.stat().st_mtime
            except OSError:
                used = other.stat().st_mtime
            if used < limit:
                shutil.rmtree(other, ignore_errors=True)


_FOLDER: Path | None = None
_RESOLVED = False


def cache_folder() -> Path | None:
    """The folder kkgym's compiled code is cached in (None: caching is off, see the warning)."""
    global _FOLDER, _RESOLVED
    if not _RESOLVED:
        _FOLDER = _resolve()
        _RESOLVED = True
    return _FOLDER


def clear_cache() -> Path | None:
    """Delete every cached entry of every source version (the whole root folder's ``numba-*``
    folders); returns the folder that was in use. Running processes keep what they loaded."""
    folder = cache_folder()
    if folder is not None:
        for other in folder.parent.glob("numba-*"):
            shutil.rmtree(other, ignore_errors=True)
    return folder


@contextlib.contextmanager
def _locked(path: str) -> Iterator[None]:
    """An exclusive advisory lock on ``path`` (made if missing) for the duration of the block."""
    if fcntl is None:  # pragma: no cover - Windows
        yield
        return
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the lock


class _Locator(caching._CacheLocator):
    """Every kkgym function's entries in the stamped folder, one subfolder per module."""

    def __init__(self, py_func: Callable[..., Any], py_file: str, folder: Path) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        module = py_func.__module__ or Path(py_file).stem
        self._cache_path = str(folder / module)
        self._stamp = _STAMP

    def get_cache_path(self) -> str:
        return self._cache_path

    def get_source_stamp(self) -> str:
        return self._stamp

    def get_disambiguator(self) -> str:
        return str(self._lineno)

    @classmethod
    def from_function(cls, py_func: Callable[..., Any], py_file: str) -> _Locator | None:
        folder = cache_folder()
        return None if folder is None else cls(py_func, py_file, folder)


class _Impl(caching.CompileResultCacheImpl):
    """numba's compile-result cache with kkgym's locator (whatever NUMBA_CACHE_LOCATOR_CLASSES says)."""

    def __init__(self, py_func: Callable[..., Any]) -> None:
        import inspect

        self._lineno = py_func.__code__.co_firstlineno
        qualname = getattr(py_func, "__qualname__", py_func.__name__)
        source = inspect.getfile(py_func)
        locator = _Locator.from_function(py_func, source)
        if locator is None:
            raise RuntimeError("kkgym's compile cache is off")  # callers check cache_folder() first
        self._locator = locator
        modname = os.path.splitext(os.path.basename(source))[0]
        self._filename_base = self.get_filename_base(f"{modname}.{qualname}",
                                                     getattr(sys, "abiflags", ""))


class _LockedIndex(caching.IndexDataCacheFile):
    """numba's index and data files, with each save done under an exclusive lock on the index; an
    index that cannot be read (damaged) counts as empty, with one warning, and is rewritten."""

    def _load_index(self) -> dict[Any, str]:
        try:
            return super()._load_index()  # type: ignore[no-any-return]
        except Exception as err:
            _warn_once("read", err)
            return {}

    def save(self, key: Any, data: Any) -> None:
        with _locked(self._index_path + ".lock"):
            overloads = self._load_index()
            name = overloads.get(key)
            if name is None:
                used = set(overloads.values())
                name = next(n for n in map(self._data_name, itertools.count(1)) if n not in used)
                overloads[key] = name
            self._save_data(name, data)  # first the data, then the index that names it
            self._save_index(overloads)


_WARNED: set[str] = set()
#: Printed once per process, at its first compile: a first step that compiles for half a minute
#: must not look hung. It says what it compiles first and that it is once per process, not once
#: for good: the cache holds only what has run, so a later process that uses a part not compiled
#: yet (another task, integrator or kind of env) compiles that part, and says so again. The times
#: are docs/robustness.md section 7's, benchmarks/cold_start.py on 2 idle cores (make + reset +
#: step, the integrator compiled ahead: 13.9-15.1 s for one env, 24.2-27.8 s for a vector env of
#: 1024, and 18.6-18.8 s and 31.7-36.1 s at a slower hour): "14-19 s", "24-36 s".
COMPILE_MESSAGE = ("kkgym: compiling numba code for this machine, starting with {function} (a "
                   "first step: 14-19 s for one env, 24-36 s for a vector env of 1024, on 2 "
                   "cores). It is cached in {folder} (`kkgym cache` shows it, `kkgym cache "
                   "--clear` clears it): later runs load it in seconds, and compile only the "
                   "parts not used before (another task, integrator or kind of env), with this "
                   "message again")
_ANNOUNCED = False


def _announce_compile(function: str = "kkgym's code") -> None:
    """Say once per process, on the ``kkgym`` logger (WARNING, so that it shows without any logging
    set up; ``logging.getLogger("kkgym").setLevel(logging.ERROR)`` silences it), that a compile
    starts (of ``function`` first), how long it takes and where its result goes."""
    global _ANNOUNCED
    if not _ANNOUNCED:
        _ANNOUNCED = True
        import logging

        logging.getLogger("kkgym").warning(COMPILE_MESSAGE.format(function=function,
                                                                  folder=cache_folder()))


def _warn_once(what: str, err: BaseException) -> None:
    if what not in _WARNED:
        _WARNED.add(what)
        warnings.warn(f"kkgym: could not {what} its compile cache in {cache_folder()} ({err!r}); "
                      f"compiling instead", CacheWarning, stacklevel=4)


class _Cache(caching.FunctionCache):
    """numba's per-function cache with kkgym's folder, stamp and locked saves; an entry that cannot
    be read or written is a cache miss (with one warning), never an error."""

    _impl_class = _Impl

    def __init__(self, py_func: Callable[..., Any]) -> None:
        super().__init__(py_func)
        self._cache_file = _LockedIndex(cache_path=self._cache_path,
                                        filename_base=self._impl.filename_base,
                                        source_stamp=self._impl.locator.get_source_stamp())

    def _index_key(self, sig: Any, codegen: Any) -> Any:
        """numba's key of an entry (signature, CPU, bytecode, closure), but with a closure's
        compiled functions named by what they are (:func:`_stable`): numba pickles them, and a
        pickled dispatcher carries a UUID new in every process, so the entry of any function that
        closes over one (the kernel's integrators, made by factories) could never be found by
        another process: it was compiled afresh, and saved again as a new entry, every time."""
        closure = self._py_func.__closure__
        if closure is None:
            return super()._index_key(sig, codegen)
        code = hashlib.sha256(self._py_func.__code__.co_code).hexdigest()
        cells = hashlib.sha256(dumps(tuple(_stable(c.cell_contents) for c in closure))).hexdigest()
        return (sig, codegen.magic_tuple(), (code, cells))

    def load_overload(self, sig: Any, target_context: Any) -> Any:
        try:
            found = super().load_overload(sig, target_context)
        except Exception as err:  # a damaged or foreign file: compile instead
            _warn_once("read", err)
            found = None
        if found is None:
            f = self._py_func
            _announce_compile(f"{f.__module__}.{getattr(f, '__qualname__', f.__name__)}")
        return found

    def save_overload(self, sig: Any, data: Any) -> None:
        try:
            super().save_overload(sig, data)
        except OSError as err:
            _warn_once("write", err)


def _stable(value: Any) -> Any:
    """``value`` (a closure's cell) with every function in it, compiled or not, replaced by a
    description that is the same in every process: its module, name, line, bytecode, simple
    constants, compile options and, recursively, its own closure. The rest of its source is in the
    cache folder's stamp."""
    from numba.core.dispatcher import Dispatcher

    options: Any = ()
    if isinstance(value, Dispatcher):
        options = tuple(sorted((k, repr(v)) for k, v in value.targetoptions.items()))
        value = value.py_func
    if isinstance(value, type(_stable)):
        code = value.__code__
        consts = tuple(c for c in code.co_consts if isinstance(c, (int, float, str, bytes, bool))
                       or c is None)
        cells = tuple(_stable(c.cell_contents) for c in value.__closure__ or ())
        return ("function", value.__module__, value.__qualname__, code.co_firstlineno,
                code.co_code, consts, options, cells)
    if isinstance(value, (tuple, list)):
        return (type(value).__name__, tuple(_stable(v) for v in value))
    return value


def njit(**options: Any) -> Callable[[F], F]:
    """``numba.njit(**options)`` with kkgym's cache (``cache`` is not an option: always on unless
    no folder is writable)."""
    if "cache" in options:
        raise ValueError("njit: kkgym's decorators always cache; do not pass cache=")

    def decorate(fn: F) -> F:
        disp = nb.njit(**options)(fn)
        if cache_folder() is not None:
            disp._cache = _Cache(disp.py_func)  # numba's enable_caching() does the same
        return disp  # type: ignore[no-any-return]

    return decorate


#: No fastmath: plain IEEE arithmetic, so a state's numbers never depend on the batch around it.
#: error_model="numpy": a division by zero gives inf/NaN, which the finite checks catch, instead of
#: a branch to raise ZeroDivisionError in every division (which also stops LLVM vectorising).
jit = njit(nogil=True, error_model="numpy")
#: Inlined into the caller at numba-IR level (no call, and without NRT no reference counting).
#: numba types and lowers a copy at every call site, which a first compile pays for: a small helper
#: is better a :data:`jit_rows` function, which LLVM inlines when it links it in (the kernel's
#: helpers, kkgym.physics.kernel); keep this for bodies a vectorised loop must hold whole and for
#: per-row code that takes the batch's records (measured: +20 % instructions per vector step when
#: the envs' row functions were calls).
jit_inline = njit(nogil=True, error_model="numpy", inline="always")
#: For every function that has a ``prange`` loop **and for every function that calls such a
#: function** (rule 1 of the module docstring).
jit_parallel = njit(nogil=True, parallel=True, error_model="numpy")
#: Without numba's reference counting (NRT), for functions that allocate no array: with it, every
#: array argument of a function (and of each inlined helper) costs an atomic increment and decrement
#: per call (~25 % of the batch step, contended between threads). ``_nrt`` is numba's own flag, not
#: in its type stubs; a function compiled so that allocates fails to compile, so misuse cannot pass.
jit_rows = njit(nogil=True, error_model="numpy", _nrt=False)


# ----- compiling ahead, in a second process -----------------------------------------------------
#: Set to ``0`` to compile everything in the process that needs it (see :func:`compile_ahead`).
AHEAD_VARIABLE = "KKGYM_COMPILE_AHEAD"
#: How long a compile waits for the second process before compiling itself (s).
AHEAD_TIMEOUT = 300.0
#: dispatcher -> (the pid that started the compile, its process); the process is None once waited for.
_AHEAD: dict[Any, tuple[int, subprocess.Popen[bytes] | None]] = {}
_STOP_REGISTERED = False


def is_cached(disp: Any, sig: tuple[Any, ...]) -> bool:
    """Whether kkgym's cache holds ``disp`` compiled for ``sig`` (argument types), for this
    machine and these sources; True also when there is no cache to look in."""
    cache = getattr(disp, "_cache", None)
    if not isinstance(cache, _Cache):
        return True
    try:
        key = cache._index_key(sig, disp.targetctx.codegen())
        return key in cache._cache_file._load_index()
    except Exception:  # an unreadable index: leave the compile to the caller
        return True


def compile_ahead(disp: Any, sig: tuple[Any, ...], module: str, function: str, *args: str) -> bool:
    """Start compiling ``disp`` for ``sig`` in a second process, which saves it to the cache, so
    that this process can compile the code around it meanwhile and then load it (issue 16: a cold
    first step on 2 cores). The second process runs ``module.function(*args)``, which must compile
    exactly that (:func:`await_ahead`'s caller then finds it in the cache).

    Nothing is started when it is cached already, when caching is off, when ``KKGYM_COMPILE_AHEAD``
    is ``0``, or when this process started it once already. Returns whether a process was started.
    The second process is stopped if this one exits first (its half-done compile is lost, not
    saved: saves are atomic).
    """
    folder = cache_folder()
    if disp in _AHEAD or folder is None or os.environ.get(AHEAD_VARIABLE, "1") == "0":
        return False
    _AHEAD[disp] = (os.getpid(), None)  # looked at once per process
    if not sys.executable or is_cached(disp, sig):
        return False
    code = (f"import sys; import kkgym._jit as J\n"
            f"if J._STAMP != {_STAMP!r}: sys.exit(3)\n"  # another kkgym would cache elsewhere
            f"import importlib; importlib.import_module({module!r}).{function}(*{args!r})\n")
    path = os.pathsep.join(p for p in (str(_PACKAGE.parent), os.environ.get("PYTHONPATH")) if p)
    env = dict(os.environ, KKGYM_CACHE_DIR=str(folder.parent), PYTHONPATH=path)
    env[AHEAD_VARIABLE] = "0"
    try:
        proc = subprocess.Popen([sys.executable, "-c", code], env=env, stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except OSError:
        return False
    global _STOP_REGISTERED
    if not _STOP_REGISTERED:
        import atexit

        atexit.register(_stop_ahead)
        _STOP_REGISTERED = True
    _AHEAD[disp] = (os.getpid(), proc)
    return True


def await_ahead(disp: Any, timeout: float = AHEAD_TIMEOUT) -> bool:
    """Wait for the second process compiling ``disp`` (:func:`compile_ahead`), if this process
    started one; returns whether it finished and saved its compile. After at most ``timeout``
    seconds it is stopped, and the caller compiles ``disp`` itself as it would have anyway."""
    pid, proc = _AHEAD.get(disp, (None, None))
    if proc is None or pid != os.getpid():  # none, waited for already, or a forked copy's
        return False
    _AHEAD[disp] = (pid, None)
    try:
        code = proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        code = None
    if code != 0:
        import logging

        logging.getLogger("kkgym").debug("kkgym: the compile of %s in a second process failed "
                                         "(exit %s); compiling it here", disp, code)
    return code == 0


def _stop_ahead() -> None:
    for pid, proc in _AHEAD.values():
        if proc is not None and pid == os.getpid() and proc.poll() is None:
            proc.kill()
            proc.wait()


def register_marker(py_cls: type, nb_type: type, to_type: Callable[[Any], Any]) -> None:
    """Let instances of ``py_cls`` be passed to compiled functions as compile-time markers: each
    value is typed ``to_type(value)`` (an instance of the numba type class ``nb_type``, keyed by
    name so that the same marker has the same type, and the same cache entry, in every process),
    carries no data (an opaque model, unboxed as a dummy) and selects code through ``overload``s
    on its type. kkgym's tasks (kkgym.envs.tasks.dispatch) and integrators
    (kkgym.envs.integrators) are such markers."""
    from numba.extending import NativeValue, models, register_model, typeof_impl, unbox

    typeof_impl.register(py_cls)(lambda val, c: to_type(val))
    register_model(nb_type)(models.OpaqueModel)
    unbox(nb_type)(lambda typ, obj, c: NativeValue(c.context.get_dummy_value()))
