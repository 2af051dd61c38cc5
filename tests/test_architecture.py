"""The layer contracts of docs/architecture.md, read from the source: every import of a kkgym module
by another (at the top of a file or inside a function alike) goes down the layers or stays inside
its own package, and no two modules import each other, directly or round a circle.

The rules are data (:data:`LAYERS`), so a new module that fits no layer fails here until the map
names it, and a moved import that runs against the layers fails with the file and line.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "kkgym"

#: Lowest first. A module may import from its own layer's packages and from any layer below; the
#: packages of one layer must not import each other in a circle (checked with all other circles).
LAYERS: tuple[tuple[str, ...], ...] = (
    ("kkgym._jit", "kkgym._optional", "kkgym._files", "kkgym._cli_help"),
    ("kkgym.physics",),
    ("kkgym.regimes",),
    ("kkgym.envs",),
    ("kkgym.registration",),
    ("kkgym",),  # the package's __init__: registers the ids
    ("kkgym.sb3", "kkgym.plotting"),
    ("kkgym.control",),
    ("kkgym.pretrained", "kkgym.zoo"),
    ("kkgym.training",),
    ("kkgym.cli", "kkgym.__main__"),
)


def module_files() -> dict[str, Path]:
    out = {}
    for f in sorted(PACKAGE.rglob("*.py")):
        parts = f.relative_to(ROOT).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = f
    return out


MODULES = module_files()


def _resolve(name: str) -> str | None:
    """The kkgym module an imported name lives in (``kkgym.envs.tasks.Task`` -> the package)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def imports_of(module: str) -> list[tuple[str, int]]:
    """(imported kkgym module, line) for every import statement in ``module``'s file."""
    f = MODULES[module]
    package = module if f.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(f.read_text(), str(f))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            targets = [f"{source}.{a.name}" if f"{source}.{a.name}" in MODULES else source
                       for a in node.names]
        else:
            continue
        for t in targets:
            r = _resolve(t) if t.split(".")[0] == "kkgym" else None
            if r is not None and r != module:
                found.append((r, node.lineno))
    return found


def layer_of(module: str) -> int:
    """The index in :data:`LAYERS` of the longest package prefix of ``module`` that it names."""
    best, index = -1, None
    for i, layer in enumerate(LAYERS):
        for pkg in layer:
            if (module == pkg or module.startswith(pkg + ".")) and len(pkg) > best:
                best, index = len(pkg), i
    if index is None:
        raise LookupError(module)
    return index


def test_every_module_has_a_layer() -> None:
    missing = [m for m in MODULES if _safe_layer(m) is None]
    assert not missing, f"modules in no layer of LAYERS (add them to docs/architecture.md): {missing}"


def _safe_layer(m: str) -> int | None:
    try:
        return layer_of(m)
    except LookupError:
        return None


def test_imports_go_down_the_layers() -> None:
    bad = []
    for m in MODULES:
        for target, line in imports_of(m):
            if layer_of(target) > layer_of(m):
                bad.append(f"{MODULES[m].relative_to(ROOT)}:{line} imports {target} "
                           f"(layer {layer_of(target)} above its own {layer_of(m)})")
    assert not bad, "imports against the layers:\n" + "\n".join(bad)


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one node (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out = []
    counter = 0
    for root in edges:
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(edges.get(w, ())))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def _is_package_of(a: str, b: str) -> bool:
    """Whether ``b`` is a submodule of the package ``a``: a package's ``__init__`` importing its own
    submodules (to re-export them) is how a package is made, not a circle; a submodule importing
    its package's ``__init__`` back is one."""
    return b.startswith(a + ".")


def test_no_import_circles() -> None:
    edges = {m: {t for t, _ in imports_of(m) if not _is_package_of(m, t)} for m in MODULES}
    found = _cycles(edges)
    assert not found, f"import circles: {found}"


def test_the_checks_catch_what_they_claim() -> None:
    """The cycle finder and the layer rule on made-up graphs, so a passing suite means something."""
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []
    assert layer_of("kkgym.physics.kernel") < layer_of("kkgym.envs.vector") < layer_of("kkgym.cli")
    assert layer_of("kkgym.control.evaluate") < layer_of("kkgym.training.sweep")
    with pytest.raises(LookupError):
        layer_of("numpy")


def test_the_map_names_every_layer() -> None:
    text = (ROOT / "docs" / "architecture.md").read_text()
    for layer in LAYERS:
        for pkg in layer:
            if pkg != "kkgym":
                assert f"`{pkg.replace('.', '/')}" in text or f"`{pkg}`" in text, pkg
