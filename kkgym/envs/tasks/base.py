"""What a task is: the contract every module in :mod:`kkgym.envs.tasks` fulfils.

A task (one module, see ``docs/tasks.md``) declares a :class:`TaskSpec`:

- its reward **terms**, each a :class:`Term` with a name and a default weight: per-step terms are
  computed by the task's compiled ``reward``; end-of-episode terms by its Python ``end_reward``;
- its compiled per-row **reward** ``reward(i, m, b, cfg, w, work, terms)``, called after every
  control step of row i (see :func:`reward_signature`), and optionally a compiled **start**
  ``start(i, m, b, cfg, work)`` that sets up its own per-row state at an episode's start;
- its own per-row state, ``work`` float64 columns (the layout is the task's, an enum in its module;
  zeroed at every start before ``start`` runs);
- its **success** rule, reported as ``info["success"]`` and ``info["is_success"]`` (SB3's name)
  when an episode ends: either compiled, ``success(i, m, b, cfg, work) -> bool`` of the row after
  its last step, evaluated in the step; or, for a rule that needs what only Python has (the
  classifier's verdict on the recorded path), a Python function of the :class:`EpisodeEnd`. A
  task has one rule, in one of the two forms; at 1024 envs the Python form costs ~3 % of the
  vector env's step; and the rule in words, ``success_text``;
- its episode settings (whether episodes are classified into regimes, ``info["regime"]``, and
  which ``regime`` its success asks for) and its registration (env id, default keyword arguments,
  ``max_episode_steps``);
- what the training and evaluation side needs of it: the heuristics shown beside trained policies,
  the success rate a published policy must reach (``target_success``) and the entry of the
  hyperparameter files it trains with (``hyperparams_key``).

Everything else is derived from the specs: the registered ids, the infos (``reward_<term>``), the
weights (:class:`kkgym.envs.rewards.RewardWeights`), SB3's ``is_success``, the heuristics table,
the model cards' task line and the publish targets; no table elsewhere is keyed by task name.
"""

from __future__ import annotations

import hashlib
import inspect
import sys
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple


class Motion(NamedTuple):
    """What a row's step measured, as the reward sees it (after the step, or at the start)."""

    tilt: float  # angle of the symmetry axis from the vertical, rad in [0, pi/2]
    cos_tilt: float  # its cosine
    vx: float  # world-frame horizontal velocity, m/s
    vy: float
    speed: float  # |U|, m/s
    effort: float  # |a|^2 of the clipped action, -
    landed: bool  # the step ended touching the bottom


@dataclass(frozen=True)
class Term:
    """A named reward term and its default weight."""

    name: str
    weight: float
    doc: str
    #: Paid once when an episode ends (by ``end_reward``, in Python) rather than at every step.
    at_end: bool = False


class EpisodeEnd(NamedTuple):
    """An ended episode, as a Python success rule and ``end_reward`` see it: scalars in the single env,
    arrays (one entry per row, meaningful where the row's episode ended) in the vector env."""

    landed: Any  # bool: the episode ended touching the bottom
    tilt_deg: Any  # the tilt at the end, degrees
    time: Any  # the time since release, s
    regime: Any  # the classifier's verdict (str) on tasks that classify, else ""
    config: Any  # the EnvConfig


@dataclass(frozen=True, eq=False)
class TaskSpec:
    """A task (see the module docstring). ``name`` is the ``task=`` argument (and the ``Task``
    member ``name.upper()``); identity is the spec object itself."""

    name: str
    summary: str
    terms: tuple[Term, ...]
    reward: Any  # a compiled function, see reward_signature
    success: Any  # compiled success(i, m, b, cfg, work), or a Python rule of the EpisodeEnd
    env_id: str
    max_episode_steps: int
    defaults: Mapping[str, Any] = field(default_factory=dict)
    start: Any = None  # a compiled function start(i, m, b, cfg, work), or None
    work: int = 0  # columns of per-row state
    end_reward: Callable[[EpisodeEnd], Mapping[str, Any]] | None = None
    classify: bool = False
    #: What the task asks and what counts as success, one line (model cards, ``kkgym list``).
    success_text: str = ""
    #: The regime the classifier must report for success (``info["regime"]``), or None for a task
    #: whose success is not the classifier's verdict; a task with a regime classifies.
    regime: str | None = None
    heuristics: tuple[str, ...] = ("zero", "random")
    #: The success rate a published (pretrained) policy of the task must reach, or None.
    target_success: float | None = None
    #: The env id whose entries in kkgym's hyperparameter files (``<algo>.yml``, keyed by env id)
    #: the task trains with; None: its own ``env_id`` (see :attr:`hyperparams_key`).
    hyperparams: str | None = None
    #: A digest of the task's source (see _fingerprint), set on construction.
    fingerprint: str = field(init=False, default="")

    def __post_init__(self) -> None:
        if not self.name.isidentifier() or self.name != self.name.lower():
            raise ValueError(f"task name must be a lower-case identifier, got {self.name!r}")
        names = [t.name for t in self.terms]
        if len(set(names)) != len(names):
            raise ValueError(f"task {self.name!r}: term names must be unique, got {names}")
        if not any(not t.at_end for t in self.terms):
            raise ValueError(f"task {self.name!r} must have at least one per-step term")
        if any(t.at_end for t in self.terms) and self.end_reward is None:
            raise ValueError(f"task {self.name!r} has end-of-episode terms but no end_reward")
        if isinstance(self.work, bool) or not isinstance(self.work, int) or self.work < 0:
            raise ValueError(f"task {self.name!r}: work must be an integer >= 0, got {self.work!r}")
        if isinstance(self.max_episode_steps, bool) or not isinstance(self.max_episode_steps, int) \
                or self.max_episode_steps < 1:
            raise ValueError(f"task {self.name!r}: max_episode_steps must be an integer >= 1, "
                             f"got {self.max_episode_steps!r}")
        if not isinstance(self.success_text, str) or not self.success_text.strip() \
                or "\n" in self.success_text:
            raise ValueError(f"task {self.name!r}: success_text must be one line saying what the "
                             f"task asks and what counts as success, got {self.success_text!r}")
        if self.regime is not None:
            if not isinstance(self.regime, str) or not self.regime:
                raise ValueError(f"task {self.name!r}: regime must be a regime name or None, got "
                                 f"{self.regime!r}")
            if not self.classify:
                raise ValueError(f"task {self.name!r}: regime {self.regime!r} needs classify=True "
                                 f"(the classifier's verdict is what the regime is read from)")
        if self.target_success is not None and (
                isinstance(self.target_success, bool)
                or not isinstance(self.target_success, (int, float))
                or not 0.0 < self.target_success <= 1.0):
            raise ValueError(f"task {self.name!r}: target_success must be a success rate in (0, 1] "
                             f"or None, got {self.target_success!r}")
        if self.hyperparams is not None and (not isinstance(self.hyperparams, str)
                                             or not self.hyperparams):
            raise ValueError(f"task {self.name!r}: hyperparams must be an env id or None, got "
                             f"{self.hyperparams!r}")
        if not callable(self.success):
            raise ValueError(f"task {self.name!r}: success must be a compiled function "
                             f"success(i, m, b, cfg, work) or a Python function of the "
                             f"EpisodeEnd, got {self.success!r}")
        for fn, what in ((self.reward, "reward"), (self.start, "start")):
            if fn is not None and not hasattr(fn, "py_func"):
                raise ValueError(f"task {self.name!r}: {what} must be a numba-compiled function "
                                 f"(decorated with kkgym._jit's jit_inline), got {fn!r}")
        object.__setattr__(self, "fingerprint", _fingerprint(self))

    # ----- derived --------------------------------------------------------------------------------
    @property
    def value(self) -> str:
        """The task's name (as an enum member's value)."""
        return self.name

    @property
    def compiled_success(self) -> bool:
        """Whether the success rule is compiled (evaluated in the step) rather than Python."""
        return hasattr(self.success, "py_func")

    @property
    def step_terms(self) -> tuple[Term, ...]:
        """The terms the compiled reward writes, in its column order."""
        return tuple(t for t in self.terms if not t.at_end)

    @property
    def end_terms(self) -> tuple[Term, ...]:
        return tuple(t for t in self.terms if t.at_end)

    @property
    def hyperparams_key(self) -> str:
        """The key of the task's entries in kkgym's hyperparameter files (``hyperparams`` if set,
        else ``env_id``)."""
        return self.hyperparams or self.env_id

    def __repr__(self) -> str:
        return f"<Task {self.name}>"

    def __reduce__(self) -> tuple[Any, ...]:
        # Pickled by name: the registry's spec in the process that unpickles it.
        return (registered_spec, (self.name,))


#: The registered tasks by name, filled by :func:`kkgym.envs.tasks.registry.register_task` (kept
#: here, below the registry, so that unpickling a spec needs no import of the registry).
REGISTERED: dict[str, TaskSpec] = {}


def registered_spec(name: str) -> TaskSpec:
    """The registered task called ``name`` (what a pickled :class:`TaskSpec` becomes)."""
    spec = REGISTERED.get(name)
    if spec is None:
        raise ValueError(f"task must be one of {', '.join(map(repr, REGISTERED))}, got {name!r}")
    return spec


def _compiled_callees(fn: Any) -> Iterator[Any]:
    """The compiled functions ``fn`` (a numba dispatcher) names: those it closes over (a factory's
    arguments) and the globals it reads, directly or as an attribute of a module it reads."""
    py = fn.py_func
    cells = [c.cell_contents for c in py.__closure__ or () if _filled(c)]
    names = py.__code__.co_names
    found = [py.__globals__.get(n) for n in names]
    for obj in list(found):
        if inspect.ismodule(obj):
            found += [getattr(obj, n, None) for n in names]
    yield from (o for o in cells + found if hasattr(o, "py_func"))


def _filled(cell: Any) -> bool:
    try:
        cell.cell_contents  # noqa: B018
    except ValueError:  # an empty cell
        return False
    return True


def _fingerprint(spec: TaskSpec) -> str:
    """A digest of the source of the modules that define the task's compiled functions and the
    compiled functions they call, closures included (a factory's module and the module of each
    function it was given): part of their compiled code's cache key, so that editing a task, or a
    factory or helper it is built from, recompiles the steps that inline it."""
    h = hashlib.sha256(spec.name.encode())
    seen: set[str] = set()
    done: set[int] = set()
    todo = [fn for fn in (spec.reward, spec.start, spec.success if spec.compiled_success else None)
            if fn is not None]
    while todo:
        fn = todo.pop(0)
        if id(fn) in done:
            continue
        done.add(id(fn))
        todo += list(_compiled_callees(fn))
        mod = sys.modules.get(fn.py_func.__module__)
        if mod is None or mod.__name__ in seen:
            continue
        seen.add(mod.__name__)
        try:
            h.update(inspect.getsource(mod).encode())
        except (OSError, TypeError):
            h.update(fn.py_func.__code__.co_code)
    return h.hexdigest()[:16]


def reward_signature() -> str:
    """The contract of a task's compiled functions (also in docs/tasks.md)."""
    return (
        "reward(i, m, b, cfg, w, work, terms) -> None: row i's per-step terms of this step, each "
        "already weighted (w[k], the weight of per-step term k) and times the control step where "
        "it is a rate, into terms[i, k]; m is the row's Motion after the step, b the batch buffer "
        "(the state b[i, S.*] after the step), cfg the per-row settings (kkgym.envs.layout.Cfg), "
        "work the task's own per-row state (N, spec.work). "
        "start(i, m, b, cfg, work) -> None: set up row i's work columns at an episode's start (m: "
        "the Motion of the initial state). "
        "success(i, m, b, cfg, work) -> bool, if the success rule is compiled: whether row i's "
        "episode met the task's objective, given its state after the step that ended it (m: the "
        "Motion after that step)."
    )
