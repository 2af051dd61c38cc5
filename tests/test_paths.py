"""A moved or renamed file fails here, not in a user's hands (issue 29, item 7): every shipped sweep
file loads with its hyperparameter file, every Makefile target's commands name scripts, modules
and paths that exist, and every path that the pages (README.md, docs/*.md, the model cards) and
the command lines' ``--help`` texts name exists in the checkout, but for a short list of outputs.

tests/test_docs.py checks the pages' shell blocks (programs, modules, options) and links; this
file checks the paths named anywhere in their text, and what ``make`` runs.
"""

from __future__ import annotations

import importlib.util
import os
import re
import shlex
import shutil
import subprocess
import sys
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md")),
         *sorted((ROOT / "kkgym" / "pretrained").glob("*.md"))]
SWEEPS = sorted((ROOT / "kkgym" / "training" / "sweeps").glob("*.yml"))

#: Suffixes that make a slashed token a file path (``m/s`` is a unit, ``a/b.py`` a file).
SUFFIXES = ("py", "yml", "yaml", "json", "md", "zip", "pkl", "png", "gif", "npz", "toml", "csv",
            "mp4", "txt", "cff", "cfg")
#: ``dir/…`` or ``dir/…/name.ext``, not inside a longer word, URL, ``$VAR/`` or placeholder.
TOKEN = re.compile(r"(?<![\w./$<{:-])((?:\.?[A-Za-z_][\w.-]*/)+(?:[\w.-]+)?)(?![\w/(<{*])")
#: Paths the pages and help texts name that are outputs (written by the commands they describe)
#: or stand for the reader's own files, not files of the checkout.
OUTPUTS = (
    "runs/",              # train.py's, the sweeps' and make bench's run folders
    "results/",           # python -m kkgym.control.evaluate --out results/
    "figures/",           # scripts/paper_figures.py's default --out
    "init/",              # docs/baselines.md: a fine-tune's starting model, never committed
    "path/",              # docs/baselines.md: "path/model.zip", the reader's model
    "FallingTorus-v0/",   # the RL Zoo's experiment layout ({env_id}/vecnormalize.pkl)
    "rl-trained-agents/",  # kkgym zoo-export's example folder
)
#: Tokens that are placeholders: NAME, ID, DIR, ALGO ... (upper-case words) or a glob.
PLACEHOLDER = re.compile(r"(?:^|/)[A-Z][A-Z_]*(?:\.|/|$)|\*")


def _top_level() -> set[str]:
    return {p.name for p in ROOT.iterdir()} | {"agents"}  # agents/: a folder that was moved away


def named_paths(text: str) -> list[tuple[int, str]]:
    """(line, path) for each path-like token of ``text``: a slashed token that starts with a
    top-level name of the checkout or ends in a file suffix."""
    top = _top_level()
    out = []
    for m in TOKEN.finditer(text):
        tok = m.group(1).rstrip(".")
        first = tok.split("/")[0]
        if not (first in top or re.search(rf"\.(?:{'|'.join(SUFFIXES)})$", tok)):
            continue
        out.append((text.count("\n", 0, m.start()) + 1, tok))
    return out


def missing_paths(text: str, source: Path) -> list[str]:
    bad = []
    for line, tok in named_paths(text):
        if tok.startswith(OUTPUTS) or PLACEHOLDER.search(tok):
            continue
        # relative to the checkout, to the page, or inside the package (``envs/tasks/base.py``)
        if not any((base / tok).exists() for base in (ROOT, source.parent, ROOT / "kkgym")):
            bad.append(f"{source.relative_to(ROOT) if source.is_relative_to(ROOT) else source}:"
                       f"{line}: {tok}")
    return bad


def test_the_path_finder_reads_what_it_should(tmp_path: Path) -> None:
    text = ("see `kkgym/training/sweeps/ppo-land-flat.yml` and docs/physics.md, at 5 m/s (1/s);\n"
            "`kkgym/pretrained/{algo}-{env_id}.md`, runs/x/model.zip, https://x.org/a/b.py, "
            "docs/img/NAME.gif, $HP/ppo.yml, agents/gone.py, benchmarks/nosuch.py.\n")
    assert [t for _, t in named_paths(text)] == [
        "kkgym/training/sweeps/ppo-land-flat.yml", "docs/physics.md", "runs/x/model.zip",
        "docs/img/NAME.gif", "agents/gone.py", "benchmarks/nosuch.py"]
    assert missing_paths(text, tmp_path / "page.md") == [f"{tmp_path / 'page.md'}:2: agents/gone.py",
                                                         f"{tmp_path / 'page.md'}:2: benchmarks/nosuch.py"]


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(ROOT)) for p in PAGES])
def test_every_path_a_page_names_exists(page: Path) -> None:
    bad = missing_paths(page.read_text(), page)
    assert not bad, "paths named but not in the checkout (moved? renamed?):\n" + "\n".join(bad)


# ----- help texts ------------------------------------------------------------------------------------
def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


@cache
def help_of(*argv: str) -> str:
    r = subprocess.run([sys.executable, *argv, "--help"], cwd=ROOT, env=_env(), capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, f"{' '.join(argv)} --help: {r.stderr[-2000:]}"
    return r.stdout


def kkgym_subcommands() -> list[str]:
    import argparse

    from kkgym import cli

    (sub,) = [a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    return list(sub.choices)


HELPS = [("-m", "kkgym"), ("-m", "kkgym.control.evaluate")]


def test_every_path_a_help_text_names_exists() -> None:
    subs = kkgym_subcommands()
    assert {"list", "watch", "evaluate"} <= set(subs)
    bad = []
    for argv in [*HELPS, *(("-m", "kkgym", s) for s in subs)]:
        text = help_of(*argv)
        assert text.startswith("usage: ") and "--help" in text
        bad += missing_paths(text, ROOT / f"[{' '.join(argv[1:])} --help]")
    assert not bad, "\n".join(bad)


def test_evaluate_help_names_its_own_module() -> None:
    text = help_of("-m", "kkgym.control.evaluate")
    assert text.startswith("usage: python -m kkgym.control.evaluate ")
    assert "agents" not in text


# ----- sweeps ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("path", SWEEPS, ids=[p.name for p in SWEEPS])
def test_every_shipped_sweep_file_loads_with_its_hyperparameters(path: Path) -> None:
    from kkgym.training import sweep

    spec = sweep.load_sweep(path)
    assert spec.env and spec.algo
    # the hyperparameter file it names, and its entry for the sweep's env
    hp = (path.parent / spec.hyperparams).resolve() if not Path(spec.hyperparams).is_absolute() \
        else Path(spec.hyperparams)
    assert hp.is_file(), hp
    from kkgym.control.models import parse_algo
    from kkgym.training.zoo_format import load_hyperparams

    load_hyperparams(hp, spec.env, parse_algo(spec.algo))


def test_there_are_sweep_files() -> None:
    assert len(SWEEPS) >= 2


# ----- Makefile -------------------------------------------------------------------------------------
STAMP = ".venv/.kkgym-installed"


def make_targets() -> list[str]:
    text = (ROOT / "Makefile").read_text()
    phony = re.search(r"^\.PHONY:(.*)$", text, flags=re.M)
    assert phony, "the Makefile declares its targets .PHONY"
    return phony.group(1).split()


@cache
def recipe(target: str) -> list[list[str]]:
    """The commands ``make -n TARGET`` prints, with the install step taken as done (``-o``)."""
    if shutil.which("make") is None:
        pytest.skip("no make")
    # Not the environment of a make that runs this suite (`make test`): its MAKEFLAGS and MAKELEVEL
    # would make this one a sub-make, which prints "Entering directory" lines among the commands.
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}
    r = subprocess.run(["make", "-n", "--no-print-directory", "-o", STAMP, target], cwd=ROOT,
                       env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, f"make -n {target}: {r.stderr}"
    return [shlex.split(line) for line in r.stdout.splitlines() if line.strip()]


#: Tools whose positional arguments are paths of the checkout.
PATH_ARGS = {"ruff": 2, "mypy": 1, "pytest": 1}  # tool -> arguments to skip (``check``) + 1


def check_make_command(cmd: list[str], where: str) -> None:
    """A command of a recipe: a script that exists, a module that imports (its spec), and, for
    the tools that take paths, paths that exist; every other path-like argument exists too,
    unless it is an output."""
    prog, *args = cmd
    if Path(prog).name.startswith("python"):
        if args[:1] == ["-m"]:
            module = args[1]
            sys.path.insert(0, str(ROOT))
            try:
                found = importlib.util.find_spec(module)
            except ModuleNotFoundError:  # a parent package is missing
                found = None
            finally:
                sys.path.remove(str(ROOT))
            assert found is not None, f"{where}: `{' '.join(cmd)}`: no module {module}"
            tool = module.split(".")[0]
            if tool in PATH_ARGS:
                tail = args[1 + PATH_ARGS[tool]:]
                for before, a in zip(["", *tail], tail, strict=False):
                    if not a.startswith("-") and not before.startswith("-"):  # not an option's value
                        assert (ROOT / a).exists(), f"{where}: `{' '.join(cmd)}`: no {a}"
            rest = args[2:]
        else:
            assert args and (ROOT / args[0]).is_file(), f"{where}: `{' '.join(cmd)}`: no script {args[:1]}"
            rest = args[1:]
        bad = missing_paths(" ".join(rest), ROOT / where)
        assert not bad, f"{where}: `{' '.join(cmd)}`: {bad}"
    elif prog in ("rm", "touch", "@touch"):
        pass  # clean: removes what may not be there
    else:
        pytest.fail(f"{where}: `{' '.join(cmd)}`: this test does not know the program {prog!r}")


@pytest.mark.parametrize("target", make_targets())
def test_every_make_target_runs_what_exists(target: str) -> None:
    cmds = recipe(target)
    if target == "install":
        assert cmds == [] or all(c[0] in ("make:",) for c in cmds)
        return
    assert cmds, f"make -n {target} prints no command"
    for cmd in cmds:
        check_make_command(cmd, f"Makefile:{target}")


@pytest.mark.parametrize("target", ["bench", "train", "docs"])
def test_a_make_targets_first_command_starts(target: str) -> None:
    """Runs the target's first command as far as its option parser (``--help``): a script that
    moved, or that imports a module that moved, fails here."""
    prog, *args = recipe(target)[0]
    assert Path(prog).name.startswith("python")
    head = args[:2] if args[0] == "-m" and args[1] != "kkgym" else args[:3] if args[0] == "-m" \
        else args[:1]
    r = subprocess.run([sys.executable, *head, "--help"], cwd=ROOT, env=_env(), capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, f"{' '.join(head)} --help: {r.stderr[-2000:]}"


def test_the_make_checker_catches_a_missing_script() -> None:
    with pytest.raises(AssertionError, match="no script"):
        check_make_command([".venv/bin/python", "benchmarks/run_all.py"], "Makefile:bench")
    with pytest.raises(AssertionError, match="no nosuchfolder"):
        check_make_command([".venv/bin/python", "-m", "ruff", "check", "kkgym", "nosuchfolder"],
                           "Makefile:lint")
    with pytest.raises(AssertionError, match="no module"):
        check_make_command([".venv/bin/python", "-m", "kkgym.agents.evaluate"], "Makefile:x")
    with pytest.raises(AssertionError, match="nosuch"):
        check_make_command([".venv/bin/python", "scripts/plot_fall.py", "--out",
                            "scripts/nosuch/fall.png"], "Makefile:x")
