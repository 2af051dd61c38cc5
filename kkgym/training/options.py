"""Command-line options as dataclasses: one docstring under each field becomes its ``--help``, with
the default shown, and :class:`RunOptions` holds the options every trainer shares (the task, the
budget, the run folder, evaluations, checkpoints, resuming), which the stable-baselines3 trainer
(:mod:`kkgym.training.sb3_trainer`) and the RLlib one (:mod:`kkgym.training.rllib`) extend with
their own.

A trainer is called with a dataclass (``run(Args(env=..., seed=3))``) or from a command line
(:func:`parse_args_for` turns one into the dataclass, and the names of the options given);
:func:`to_argv` is the inverse, for recording the command a run is equivalent to.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import itertools
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, TypeVar, get_type_hints

_D = TypeVar("_D")


@dataclass
class RunOptions:
    """options of every trainer"""

    env: str = "FallingTorus-v0"
    """the registered environment id (any of kkgym.ENV_IDS)"""
    total_timesteps: int | None = None
    """environment steps to train for (default: n_timesteps of the hyperparameter file)"""
    seed: int = 0
    """seed of python, numpy, torch and the environments"""
    run_dir: str | None = None
    """the run folder (default: RUNS_ROOT/{env}__{algo}__{seed}__{timestamp})"""
    runs_root: str = "runs"
    """where run folders are created"""
    eval_freq: int = 100_000
    """periodic evaluation every this many environment steps (0: none)"""
    eval_episodes: int = 32
    """episodes per periodic evaluation (the same seeds every time)"""
    final_eval_episodes: int = 100
    """episodes of the final evaluation table (0: none), on the held-out reset seeds 10000... that
    the shipped policies' tables use, the same for every run"""
    compare: bool = True
    """put the task's heuristics (zero, random, pd for land-flat) in the final table"""
    checkpoint_freq: int = 200_000
    """checkpoint every this many environment steps (0: only at the end or on a signal)"""
    hyperparams: str | None = None
    """hyperparameter file, keyed by env id (default: the trainer's, in the package's
    kkgym/training/hyperparams)"""
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    """JSON object of environment arguments, e.g. '{"disturbance": 0.0}' (over the file's env_kwargs)"""
    threads: int = 1
    """torch CPU threads of the learner (1 is fastest for small networks on a shared machine)"""
    resume: str | None = None
    """continue the run in this folder from its latest checkpoint, to the total_timesteps in its args.json"""

    #: Options that may be given together with ``resume`` (the rest come from the run's args.json).
    RESUME_OVERRIDES: ClassVar[tuple[str, ...]] = ("threads", "resume")


# ----- dataclass to argparse -------------------------------------------------------------------------
def _own_fields(klass: type) -> list[str]:
    """The fields a dataclass declares itself (not those it inherits)."""
    own = inspect.get_annotations(klass)
    return [f.name for f in dataclasses.fields(klass) if f.name in own]


def field_docs(cls: type) -> dict[str, str]:
    """The docstring under each field of a dataclass and of the dataclasses it extends (the string
    statement after an annotation; a subclass's redefinition wins)."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        tree = ast.parse(inspect.getsource(klass))
        body = tree.body[0].body  # type: ignore[attr-defined]
        for prev, node in itertools.pairwise(body):
            if (isinstance(prev, ast.AnnAssign) and isinstance(prev.target, ast.Name)
                    and isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)
                    and isinstance(node.value.value, str)):
                docs[prev.target.id] = " ".join(node.value.value.split())
    return docs


def flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def build_parser_for(cls: type, prog: str, description: str,
                     choices: dict[str, list[str]] | None = None,
                     epilog: str | None = None,
                     metavars: Mapping[str, str] | None = None,
                     helps: Mapping[str, str] | None = None) -> argparse.ArgumentParser:
    """An argparse parser with a flag per field of the dataclass ``cls``, its docstring as help:
    bools get ``--x/--no-x``, dicts take JSON; every default is None, so that
    :func:`parse_args_for` can tell which were given. The options are grouped by the class that
    declares them, the most derived first (its docstring's first line is the group's title).
    ``helps`` replaces fields' docstrings (a trainer's own words for a shared option)."""
    parser = argparse.ArgumentParser(
        prog=prog, description=description, epilog=epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    docs = {**field_docs(cls), **(helps or {})}
    hints = get_type_hints(cls)
    defaults = cls()
    fields = {f.name: f for f in dataclasses.fields(cls)}
    meta = {"resume": "RUN_DIR", "init_from": "MODEL_ZIP", "hyperparams": "FILE", **(metavars or {})}
    klasses = [k for k in cls.__mro__ if dataclasses.is_dataclass(k)]
    assigned: set[str] = set()
    for klass in klasses:
        names = [n for n in _own_fields(klass) if n not in assigned] if len(klasses) > 1 else list(
            fields)
        assigned.update(names)
        if not names:
            continue
        title = (klass.__doc__ or "").strip().splitlines()[0] if klass.__doc__ else None
        group: Any = parser.add_argument_group(title) if len(klasses) > 1 else parser
        for name in names:
            kind = hints[name]
            default = getattr(defaults, name)
            shown = "" if default is None or default == {} else f" (default: {default!r})"
            kw: dict[str, Any] = {"dest": name, "default": None, "help": docs.get(name, "") + shown}
            if kind is bool:
                group.add_argument(flag(name), action=argparse.BooleanOptionalAction, **kw)
                continue
            if kind in (dict[str, Any], dict):
                kw["type"] = _json_object
                kw["metavar"] = "JSON"
            elif choices and name in choices:
                kw["choices"] = choices[name]
            elif kind in (int, int | None):
                kw["type"] = int
            elif kind in (float, float | None):
                kw["type"] = float
            else:
                kw["type"] = str
            if name in meta:
                kw["metavar"] = meta[name]
            group.add_argument(flag(name), **kw)
    return parser


def _json_object(text: str) -> dict[str, Any]:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as err:
        raise argparse.ArgumentTypeError(f"not valid JSON ({err}): {text!r}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"must be a JSON object, got {text!r}")
    return value


def parse_args_for(cls: type[_D], parser: argparse.ArgumentParser,
                   argv: Sequence[str] | None = None) -> tuple[_D, set[str]]:
    """``cls`` from the command line parsed by ``parser`` (from :func:`build_parser_for`), and
    the names of the fields given explicitly (the parser's other options are left out)."""
    ns = parser.parse_args(argv)
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    given = {k for k, v in vars(ns).items() if v is not None and k in names}
    return cls(**{k: getattr(ns, k) for k in given}), given


def given_fields(args: Any) -> set[str]:
    """The fields of a dataclass instance that differ from the class's defaults (what a caller of a
    trainer's ``run`` gave, as the command line's given options are for :func:`parse_args_for`)."""
    defaults = type(args)()
    return {f.name for f in dataclasses.fields(args)
            if getattr(args, f.name) != getattr(defaults, f.name)}


def to_argv(args: Any) -> list[str]:
    """The command-line options that give ``args`` (its fields that differ from the defaults), so
    that ``parse_args_for(type(args), parser, to_argv(args))[0] == args``."""
    out: list[str] = []
    for name in sorted(given_fields(args), key=[f.name for f in dataclasses.fields(args)].index):
        value = getattr(args, name)
        if isinstance(value, bool):
            out.append(flag(name) if value else "--no-" + name.replace("_", "-"))
        elif isinstance(value, dict):
            out += [flag(name), json.dumps(value)]
        else:
            out += [flag(name), str(value)]
    return out


def from_mapping(cls: type[_D], values: Mapping[str, Any], source: str = "<options>") -> _D:
    """``cls(**values)`` with each value checked against its field's type (ints may be written
    as integral floats, ``3e5``); ValueError naming the key otherwise."""
    hints = get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    bad = sorted(set(values) - names)
    if bad:
        raise ValueError(f"{source}: unknown option(s) {bad}")
    out: dict[str, Any] = {}
    for key, value in values.items():
        kind = hints[key]
        if value is None and type(None) in getattr(kind, "__args__", ()):
            out[key] = None
        elif kind is bool:
            if not isinstance(value, bool):
                raise ValueError(f"{source}: {key} must be true or false, got {value!r}")
            out[key] = value
        elif kind in (int, int | None):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(value):
                raise ValueError(f"{source}: {key} must be an integer, got {value!r}")
            out[key] = int(value)
        elif kind in (float, float | None):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"{source}: {key} must be a number, got {value!r}")
            out[key] = float(value)
        elif kind in (dict[str, Any], dict):
            if not isinstance(value, dict):
                raise ValueError(f"{source}: {key} must be a mapping, got {value!r}")
            out[key] = dict(value)
        else:
            out[key] = str(value)
    return cls(**out)
