"""Every docstring example in the package runs (the modules by their installed names, so that each
is imported once, as a user imports it)."""
from __future__ import annotations

import doctest
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
FOLDERS = {"circuits": "pendulab.circuits", "analysis": "pendulab.analysis", "cosim": "pendulab.cosim",
           "pendulab": "pendulab"}


def _modules_with_examples() -> list[str]:
    names = []
    for folder, pkg in FOLDERS.items():
        for f in sorted((ROOT / folder).rglob("*.py")):
            if ">>>" not in f.read_text(encoding="utf-8"):
                continue
            parts = [p for p in f.relative_to(ROOT / folder).with_suffix("").parts if p != "__init__"]
            names.append(".".join([pkg, *parts]))
    return names


MODULES = _modules_with_examples()


def test_there_are_examples_to_run():
    assert len(MODULES) >= 10


@pytest.mark.parametrize("name", MODULES, ids=str)
def test_the_examples_run(name, mplcleanup):
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    tests = [t for t in finder.find(module, name) if t.examples]
    assert tests, f"{name} mentions >>> but has no example doctest can find"
    for test in tests:
        runner.run(test)
    failed, attempted = runner.summarize(verbose=False)
    assert attempted > 0 and failed == 0, f"{failed} of {attempted} examples failed in {name}"
