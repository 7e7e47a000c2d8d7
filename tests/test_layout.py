"""The house: one import name, modules of one concept, no import cycles, the core below the face."""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: folder in the repository -> its package name once installed (pyproject's package-dir)
FOLDERS = {"circuits": "pendulab.circuits", "analysis": "pendulab.analysis", "cosim": "pendulab.cosim",
           "pendulab": "pendulab"}
CORE = ("pendulab.circuits", "pendulab.analysis", "pendulab.cosim")
FACE = ("pendulab.cli", "pendulab.report")
MAX_LINES = 650  # "about 600"


def _modules() -> dict[str, Path]:
    mods = {}
    for folder, pkg in FOLDERS.items():
        for f in sorted((ROOT / folder).rglob("*.py")):
            parts = [p for p in f.relative_to(ROOT / folder).with_suffix("").parts if p != "__init__"]
            mods[".".join([pkg, *parts])] = f
    return mods


MODULES = _modules()


def _imports(path: Path, top_level_only: bool = False) -> set[str]:
    """The pendulab modules ``path`` imports (``from pkg import submodule`` counts the submodule)."""
    tree = ast.parse(path.read_text())
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    out = set()
    for node in nodes:
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for alias in node.names:
                full = f"{node.module}.{alias.name}"
                out.add(full if full in MODULES else node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
    return {m for m in out if m in MODULES}


def test_every_module_is_under_the_one_import_name():
    import pendulab

    assert pendulab.__version__
    assert all(name == "pendulab" or name.startswith("pendulab.") for name in MODULES)
    text = (ROOT / "pyproject.toml").read_text()
    packages = re.search(r"packages = \[(.*?)\]", text, re.S).group(1)
    assert {p for p in re.findall(r'"([\w.]+)"', packages) if "." not in p} == {"pendulab"}


def test_no_relative_or_bare_imports_of_the_old_top_level_names():
    bad = []
    for name, path in MODULES.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0 and \
                    node.module.split(".")[0] in ("circuits", "analysis", "cosim"):
                bad.append(f"{name}: from {node.module}")
            if isinstance(node, ast.Import):
                bad += [f"{name}: import {a.name}" for a in node.names
                        if a.name.split(".")[0] in ("circuits", "analysis", "cosim")]
    assert bad == []


@pytest.mark.parametrize("name", sorted(MODULES), ids=str)
def test_module_is_one_concept_in_size(name):
    lines = MODULES[name].read_text().count("\n")
    assert lines <= MAX_LINES, f"{MODULES[name]} has {lines} lines"


def test_no_import_cycles():
    """Tarjan's strongly connected components over every import, function-level ones included.

    A package's ``__init__`` imports its modules to name its API, so a module that imports its own
    package back (rather than the sibling module itself) closes a cycle and fails here."""
    graph = {name: _imports(path) - {name} for name, path in MODULES.items()}
    index, low, stack, on, sccs, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                sccs.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert sccs == []


def test_the_core_never_imports_the_face():
    bad = []
    for name, path in MODULES.items():
        if not name.startswith(CORE):
            continue
        bad += [f"{name} -> {d}" for d in _imports(path) if d.startswith(FACE)]
        # plots only from inside a result's .plot() (lazily), never at module level
        bad += [f"{name} -> {d} (module level)" for d in _imports(path, top_level_only=True)
                if d.startswith("pendulab.plots")]
    assert bad == []


def test_the_readme_folder_table_matches_the_tree():
    readme = (ROOT / "README.md").read_text()
    table = readme.split("## The pipeline, folder by folder", 1)[1].split("\n## ", 1)[0]
    rows = [r for r in table.splitlines() if r.startswith("| `")]
    assert len(rows) >= 6
    named = set()
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        folder = cells[0].strip("`")
        assert (ROOT / folder).is_dir(), folder
        named.add(folder.rstrip("/"))
        for start in re.findall(r"`([\w/.]+\.(?:py|cir))`", cells[-1]):
            assert (ROOT / start).is_file(), start
    top = {p.name for p in ROOT.iterdir() if p.is_dir() and not p.name.startswith(".")} - {
        "out", "build", "dist", "docs", "__pycache__"}
    top = {t for t in top if not t.endswith(".egg-info")}
    assert top <= named, f"folders missing from the README's table: {sorted(top - named)}"
