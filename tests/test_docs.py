"""The documents are checked, not trusted: every Python block of README.md and docs/*.md runs, every
shell command they show names a program, module, make target, subcommand and options that exist,
every figure under docs/img is drawn by ``make docs``, and every section reference (``§``) and
relative Markdown link points at a section, anchor or file that exists.

Conventions of the Markdown (what this test reads):

- Every fenced block names its language: ``python``, ``bash`` (commands), or ``text`` (output).
- A ``python`` block runs on its own, in a fresh interpreter, with the checkout on ``sys.path``.
  ``python no-run`` marks one that is too expensive for the suite (it is still compiled, and its
  skip is reported, with its place, by ``pytest -ra``). ``python file=NAME.py`` is a module the
  page tells the reader to save: it is written as NAME.py next to the page's other blocks, which
  import it, and is not run on its own.
- A reference is ``FILE.md §N`` or ``FILE.md §N.M`` (``§§ N–M`` for a range); a bare ``§N`` means
  the FILE.md named just before it in the same list (``PHYSICS.md §1, §2``), else, in a Markdown
  file, that file itself and, in a Python file, the last FILE.md that file named before it. §N is
  a heading numbered N; §N.M a heading numbered N.M or item M of the numbered list under heading
  N (PHYSICS.md numbers its oracles so). References to Lamb's *Hydrodynamics* are not kkgym's.
"""

from __future__ import annotations

import ast
import importlib.util
import os
import re
import shlex
import subprocess
import sys
import textwrap
import tomllib
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
#: The project brief kkgym's sources cite as PHYSICS.md; it lives beside the checkout, not in it.
PHYSICS_MD = Path(os.environ.get("KKGYM_PHYSICS_MD", "/work/shared/PHYSICS.md"))
#: Where references are looked for (this file is left out: its docstring shows the forms).
SOURCES = [*PAGES, *sorted((ROOT / "kkgym").rglob("*.py")), *sorted((ROOT / "scripts").glob("*.py")),
           *sorted((ROOT / "benchmarks").glob("*.py")), *sorted((ROOT / "agents").glob("*.py")),
           ROOT / "train.py", *(p for p in sorted((ROOT / "tests").rglob("*.py"))
                                if p != Path(__file__).resolve())]
LANGUAGES = {"python", "bash", "text"}
#: Per-block limit; the blocks together take well under a minute on a warm compile cache.
TIMEOUT_S = 300


@dataclass(frozen=True)
class Block:
    page: Path
    line: int
    lang: str
    flags: tuple[str, ...]
    code: str

    @property
    def where(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"

    def flag(self, name: str) -> str | None:
        for f in self.flags:
            if f == name or f.startswith(name + "="):
                return f.partition("=")[2] or f
        return None


FENCE = re.compile(r"^(?P<indent> *)```(?P<info>[^\n`]*)\n(?P<code>.*?)^(?P=indent)```[ \t]*$", re.M | re.S)


@cache
def blocks(page: Path) -> list[Block]:
    text = page.read_text()
    out = []
    for m in FENCE.finditer(text):
        lang, *flags = m.group("info").split() or [""]
        code = textwrap.dedent(m.group("code"))
        out.append(Block(page, text.count("\n", 0, m.start()) + 1, lang, tuple(flags), code))
    return out


ALL_BLOCKS = [b for p in PAGES for b in blocks(p)]
PYTHON = [b for b in ALL_BLOCKS if b.lang == "python" and b.flag("file") is None]
SHELL = [b for b in ALL_BLOCKS if b.lang == "bash"]


def test_every_block_names_its_language() -> None:
    bad = [f"{b.where}: {b.lang or '(none)'}" for b in ALL_BLOCKS if b.lang not in LANGUAGES]
    assert not bad, f"fenced blocks must say python, bash or text: {bad}"
    assert len(PYTHON) >= 4 and len(SHELL) >= 8  # the parser found the pages' blocks


def test_a_fragment_fails() -> None:
    """The runner does fail a block that uses a name it never defines (the old docs/regimes.md
    snippet's NameError)."""
    r = _run("import math\ntraj = dict(t=t)\n", ROOT)
    assert r.returncode != 0 and "NameError: name 't' is not defined" in r.stderr


def _run(code: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "MPLBACKEND": "Agg",
           "PYTHONPATH": os.pathsep.join([str(cwd), str(ROOT), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=TIMEOUT_S)


@pytest.mark.parametrize("block", PYTHON, ids=[b.where for b in PYTHON])
def test_python_block_runs(block: Block, tmp_path: Path) -> None:
    compile(block.code, block.where, "exec")
    if block.flag("no-run"):
        pytest.skip(f"{block.where} is marked `python no-run` in the page")
    for other in blocks(block.page):
        if other.lang == "python" and (name := other.flag("file")):
            (tmp_path / name).write_text(other.code)
    r = _run(block.code, tmp_path)
    assert r.returncode == 0, f"{block.where} failed:\n{block.code}\n{r.stderr[-3000:]}"


# ----- shell blocks --------------------------------------------------------------------------------
#: A command substitution ``$(...)`` (one level of parentheses inside, as in ``print(x)``).
SUBSTITUTION = re.compile(r"\$\(((?:[^()]|\([^()]*\))*)\)")


def commands(block: Block) -> list[list[str]]:
    """The commands of a bash block: continuation lines joined, comments dropped, split at
    ``&&``, ``||``, ``;`` and ``|``, leading ``VAR=value`` and ``timeout N`` removed; the command
    of a ``$(...)`` substitution is one more command, before the one it is in."""
    out = []
    lines = []
    for line in block.code.replace("\\\n", " ").splitlines():
        inner = SUBSTITUTION.findall(line)
        lines += [*inner, SUBSTITUTION.sub("SUBSTITUTED", line)]
    for line in lines:
        lex = shlex.shlex(line, posix=True, punctuation_chars=";&|")
        lex.whitespace_split = True
        lex.commenters = "#"
        cmd: list[str] = []
        for tok in [*lex, ";"]:
            if tok in (";", "&&", "||", "|", "&"):
                while cmd and re.fullmatch(r"[A-Z_]+=.*", cmd[0]):
                    cmd.pop(0)
                if cmd[:1] == ["timeout"]:
                    cmd = cmd[2:]
                if cmd:
                    out.append(cmd)
                cmd = []
            else:
                cmd.append(tok)
    return out


def make_targets() -> set[str]:
    return set(re.findall(r"^([a-z][\w-]*):", (ROOT / "Makefile").read_text(), flags=re.M))


@cache
def help_text(*program: str) -> str:
    """``PROGRAM --help``, run from the checkout (the options a command may use)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run([*program, "--help"], cwd=ROOT, env=env, capture_output=True, text=True,
                       timeout=TIMEOUT_S)
    assert r.returncode == 0, f"{' '.join(program)} --help failed:\n{r.stderr[-2000:]}"
    return r.stdout


def _options_exist(cmd: list[str], program: tuple[str, ...], where: str) -> None:
    text = help_text(*program)
    for tok in cmd:
        if tok.startswith("--") and len(tok) > 2:
            opt = tok.split("=", 1)[0]
            assert re.search(rf"(?<![\w-]){re.escape(opt)}(?![\w-])", text), \
                f"{where}: `{' '.join(cmd)}`: {' '.join(program)} has no option {opt}"


def _mode(cmd: list[str]) -> list[str]:
    """The training command's modes have their own options (``train.py --sweep F --help``,
    ``train.py --backend rllib --help``, ``kkgym train --backend rllib --help``)."""
    if Path(cmd[1]).name != "train.py" and cmd[:2] != ["kkgym", "train"]:
        return []
    if "--sweep" in cmd:
        return ["--sweep", "FILE"]
    if "--backend" in cmd:
        return cmd[cmd.index("--backend"):cmd.index("--backend") + 2]
    return []


#: Third-party programs the pages may name: checked to exist, their options not read.
EXTERNAL_MODULES = ("rl_zoo3.",)


def check_command(cmd: list[str], where: str) -> None:
    head, *rest = cmd
    if head == "make":
        targets = [a for a in rest if "=" not in a and not a.startswith("-")] or ["install"]
        missing = set(targets) - make_targets()
        assert not missing, f"{where}: `{' '.join(cmd)}`: no make target {sorted(missing)}"
    elif head == "pip":
        assert rest[:1] == ["install"], f"{where}: `{' '.join(cmd)}`"
        extras = {e for a in rest for m in re.finditer(r"\[([\w,]+)\]", a) for e in m.group(1).split(",")}
        declared = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
        assert extras <= set(declared), f"{where}: no extra {sorted(extras - set(declared))}"
    elif head == "kkgym":
        sub = rest[0]
        assert not sub.startswith("-"), f"{where}: `{' '.join(cmd)}` names no subcommand"
        mode = _mode(cmd)  # its own flag is kkgym train's, not in the mode's help
        _options_exist([a for a in cmd if not mode or a != "--backend"],
                       (sys.executable, "-m", "kkgym", sub, *mode), where)
    elif head in ("python", "python3"):
        if rest[0] == "-c":  # runs as a user's would, outside the checkout
            r = subprocess.run([sys.executable, "-c", rest[1]], cwd=Path.home(), capture_output=True,
                               text=True, timeout=TIMEOUT_S,
                               env={**os.environ, "PYTHONPATH": str(ROOT)})
            assert r.returncode == 0, f"{where}: `{' '.join(cmd)}` failed:\n{r.stderr[-2000:]}"
        elif rest[0] == "-m":
            module = rest[1]
            if module == "kkgym":
                return check_command(["kkgym", *rest[2:]], where)
            sys.path.insert(0, str(ROOT))
            try:
                found = importlib.util.find_spec(module)
            finally:
                sys.path.remove(str(ROOT))
            assert found is not None, f"{where}: `{' '.join(cmd)}`: no module {module}"
            if not module.startswith(EXTERNAL_MODULES):
                _options_exist(cmd[3:], (sys.executable, "-m", module), where)
        else:
            script = ROOT / rest[0]
            assert script.is_file(), f"{where}: `{' '.join(cmd)}`: no file {rest[0]}"
            mode = _mode(cmd)  # its own flag is train.py's, not in the mode's help
            _options_exist([a for a in cmd[2:] if a != "--backend"], (sys.executable, rest[0], *mode), where)
    else:
        pytest.fail(f"{where}: `{' '.join(cmd)}`: this test does not know the program {head!r}")


@pytest.mark.parametrize("block", SHELL, ids=[b.where for b in SHELL])
def test_shell_block_names_what_exists(block: Block) -> None:
    cmds = commands(block)
    assert cmds, f"{block.where}: an empty bash block"
    for cmd in cmds:
        check_command(cmd, block.where)


def test_shell_checker_catches_what_does_not_exist() -> None:
    where = "(this test)"
    for cmd, why in ((["make", "nosuch"], "no make target"), (["python", "-m", "agents.nosuch"], "no module"),
                     (["python", "scripts/nosuch.py"], "no file"),
                     (["python", "scripts/regime_map.py", "--nosuch"], "has no option --nosuch"),
                     (["kkgym", "watch", "FallingTorus-v0", "--gifs", "x"], "has no option --gifs"),
                     (["pip", "install", "-e", ".[nosuch]"], "no extra")):
        with pytest.raises(AssertionError, match=re.escape(why)):
            check_command(cmd, where)
    assert commands(Block(ROOT, 1, "bash", (), "A=1 timeout 9 make test && kkgym list  # c\n"
                                                "python x.py \\\n  --a 1 | tee y\n")) == \
        [["make", "test"], ["kkgym", "list"], ["python", "x.py", "--a", "1"], ["tee", "y"]]
    assert commands(Block(ROOT, 1, "bash", (), 'D=$(python -c "print(1)")\nls "$D/x"\n')) == \
        [["python", "-c", "print(1)"], ["ls", "$D/x"]]
    with pytest.raises(AssertionError, match="failed"):
        check_command(["python", "-c", "import kkgym.nosuch"], where)


# ----- figures -------------------------------------------------------------------------------------
def test_every_figure_is_drawn_by_make_docs() -> None:
    """Each file under docs/img is named by ``make docs``, so none is hand-made: in its recipe, or,
    for the files a script writes into the folder it is given, in the comment right above the
    target that lists what each command writes."""
    makefile = (ROOT / "Makefile").read_text()
    target = re.search(r"((?:^#.*\n)+)(?:^\w+ :?=.*\n)*^docs:.*\n((?:\t.*\n)+)", makefile, flags=re.M)
    assert target, "the Makefile has no docs target with a comment above it"
    named = target.group(1) + target.group(2)
    files = sorted(p.name for p in (ROOT / "docs" / "img").iterdir())
    assert files
    missing = [f for f in files if not re.search(rf"(?<![\w.-]){re.escape(f)}(?![\w.-])", named)]
    assert not missing, f"docs/img files that `make docs` does not write: {missing}"
    pages = "".join(p.read_text() for p in PAGES)
    unshown = [f for f in files if f not in pages]
    assert not unshown, f"docs/img files that no page shows or names: {unshown}"


# ----- references ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Section:
    headings: frozenset[str]  # "2", "10.6": numbered headings
    items: frozenset[str]  # "4.2": item 2 of the numbered list under heading 4
    anchors: frozenset[str]  # GitHub's anchors of every heading


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[`*_]|\[([^]]*)\]\([^)]*\)", r"\1", heading.strip()).lower()
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


@cache
def sections(path: Path) -> Section:
    heads, items, anchors = set(), set(), set()
    current = None
    fenced = False
    for line in path.read_text().splitlines():
        if line.lstrip().startswith("```"):
            fenced = not fenced
        if fenced:
            continue
        if m := re.match(r"#{1,6} (.*)", line):
            anchors.add(slug(m.group(1)))
            n = re.match(r"(\d+(?:\.\d+)*)\.? ", m.group(1))
            current = n.group(1) if n else None
            if current:
                heads.add(current)
        elif current and (m := re.match(r"(\d+)\. ", line)):
            items.add(f"{current}.{m.group(1)}")
    return Section(frozenset(heads), frozenset(items), frozenset(anchors))


NUM = r"\d+(?:\.\d+)*"
REF = re.compile(rf"(?:(?P<doc>[\w./-]*\.md),? )?(?P<list>§§? ?{NUM}(?:(?:,| and| or|–|-) ?§?§? ?{NUM})*)")
NAMED = re.compile(r"[\w./-]*\.md\b")


def resolve(name: str, source: Path) -> Path | None:
    """The document a reference names: PHYSICS.md is the brief beside the checkout."""
    if Path(name).name == "PHYSICS.md":
        return PHYSICS_MD
    for base in (source.parent, ROOT, ROOT / "docs"):
        if (base / name).is_file():
            return (base / name).resolve()
    return None


def references(source: Path) -> list[tuple[int, str, Path | None, str]]:
    """(line, the reference as written, the document, one section number) of a source file."""
    text = source.read_text()
    out = []
    for m in REF.finditer(text):
        sentence = re.split(r"[.!?][\"\s]|\n\s*\n", text[max(0, m.start() - 200):m.start()])[-1]
        if re.search(r"\bLamb\b", sentence):
            continue  # Lamb's Hydrodynamics has sections of its own
        name = m.group("doc")
        if name is None and source.suffix == ".py":
            before = NAMED.findall(text, 0, m.start())
            name = before[-1] if before else None
        doc = resolve(name, source) if name else (source if source.suffix == ".md" else None)
        line = text.count("\n", 0, m.start()) + 1
        for num in re.findall(NUM, m.group("list")):
            out.append((line, m.group(0), doc, num))
    return out


def test_section_references_exist() -> None:
    bad, skipped, checked = [], set(), 0
    for src in SOURCES:
        for line, ref, doc, num in references(src):
            where = f"{src.relative_to(ROOT)}:{line}: {ref!r}"
            if doc is None:
                bad.append(f"{where}: names no document")
            elif doc == PHYSICS_MD and not doc.is_file():
                skipped.add(where)
            else:
                s = sections(doc)
                checked += 1
                if num not in s.headings and num not in s.items:
                    bad.append(f"{where}: {doc.name} has no §{num}")
    assert checked > 50  # the pattern found the sources' references
    assert not bad, "\n".join(bad)
    if skipped:
        pytest.skip(f"{len(skipped)} references to PHYSICS.md not checked: {PHYSICS_MD} is not here "
                    "(the project brief, outside the repository; set KKGYM_PHYSICS_MD)")


def test_pages_and_scripts_cite_the_repository() -> None:
    """What a user reads (the pages, the scripts and their figures' legends) cites docs/physics.md:
    PHYSICS.md is the project's brief, outside the repository, and numbered otherwise
    (docs/physics.md §4 is the extensions, PHYSICS.md §4 the closed forms)."""
    user_facing = [*PAGES, *sorted((ROOT / "scripts").glob("*.py"))]
    bad = [f"{p.relative_to(ROOT)}:{n}" for p in user_facing
           for n, line in enumerate(p.read_text().splitlines(), 1) if "PHYSICS.md" in line]
    assert not bad, f"cite docs/physics.md instead of PHYSICS.md: {bad}"


def test_reference_checker_catches_a_renumbered_section(tmp_path: Path) -> None:
    doc = tmp_path / "doc.md"
    doc.write_text("# T\n\n## 1. One\n\n1. an item\n\n### 1.5 Sub\n\n## 2. Two\n")
    src = tmp_path / "x.py"
    src.write_text('"""See doc.md §1.5, §2 and §1.1; doc.md §3.\n\nLamb, Hydrodynamics, § 115."""\n'
                   "# later: (§1.7)\n")
    refs = [(n, d) for _, _, d, n in references(src)]
    assert refs == [("1.5", doc), ("2", doc), ("1.1", doc), ("3", doc), ("1.7", doc)]
    s = sections(doc)
    assert {n for n, _ in refs if n not in s.headings | s.items} == {"3", "1.7"}
    assert references(tmp_path / "x.py")[0][1] == "doc.md §1.5, §2 and §1.1"


LINK = re.compile(r"!?\[[^]\n]*\]\((?P<target>[^)\s]+)\)")


def test_relative_links_and_anchors_exist() -> None:
    bad, checked = [], 0
    for page in PAGES:
        text = FENCE.sub("", page.read_text())
        for m in LINK.finditer(text):
            target = m.group("target")
            if re.match(r"[a-z]+:", target):
                continue  # https:, mailto:
            file, _, anchor = target.partition("#")
            path = (page.parent / file).resolve() if file else page
            checked += 1
            if not path.exists():
                bad.append(f"{page.relative_to(ROOT)}: ({target}): no file {file}")
            elif anchor and (path.suffix != ".md" or anchor not in sections(path).anchors):
                bad.append(f"{page.relative_to(ROOT)}: ({target}): no heading with anchor #{anchor}")
    assert checked > 10
    assert not bad, "\n".join(bad)


def test_slug_is_githubs() -> None:
    assert slug("10.6 Regime map of uncontrolled falls") == "106-regime-map-of-uncontrolled-falls"
    assert slug("Heuristics (`agents/heuristics.py`)") == "heuristics-agentsheuristicspy"
    assert slug("The 0-1 test") == "the-0-1-test"


def test_python_block_ast_is_code() -> None:
    """A block marked python parses as Python (the runner would otherwise report a SyntaxError)."""
    for b in ALL_BLOCKS:
        if b.lang == "python":
            ast.parse(b.code, b.where)


def test_block_flags_are_read() -> None:
    """The info-string words the runner honours: ``no-run`` (skipped, reported) and ``file=NAME``."""
    text = "```python no-run\nx = 1\n```\n\n```python file=m.py\ny = 2\n```\n\n```text\nout\n```\n"
    page = ROOT / "docs" / "_flags_example.md"
    found = [(b.lang, b.flag("no-run"), b.flag("file"), b.code)
             for b in (Block(page, 1, m.group("info").split()[0], tuple(m.group("info").split()[1:]),
                             m.group("code")) for m in FENCE.finditer(text))]
    assert found == [("python", "no-run", None, "x = 1\n"), ("python", None, "m.py", "y = 2\n"),
                     ("text", None, None, "out\n")]


def test_environment_page_lists_every_id() -> None:
    """docs/environment.md's table of ids (written by hand) names exactly the ids kkgym registers."""
    from kkgym.registration import ENV_IDS

    text = (ROOT / "docs" / "environment.md").read_text()
    table = text[text.index("| id | task | episode |"):].split("\n\n", 1)[0]
    assert set(re.findall(r"^\| `([\w-]+)` \|", table, flags=re.M)) == set(ENV_IDS)
