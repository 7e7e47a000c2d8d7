"""The plant's generated code is a committed module (cosim/plant/equations.py), checked for
staleness, and nothing in the package executes text read from disk (issue 27 item 3, issue 28 item 1)."""
import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pendulab.cosim.plant import codegen, equations
from pendulab.cosim.plant.derived import plant_coefficients
from pendulab.cosim.plant.params import THESIS_RIG

ROOT = Path(__file__).resolve().parent.parent


def _package_sources():
    for folder in ("circuits", "analysis", "cosim", "pendulab"):
        yield from sorted((ROOT / folder).rglob("*.py"))


def test_no_exec_linecache_or_eval_in_the_package():
    bad = []
    for path in _package_sources():
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in ("exec", "eval"):
                bad.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.func.id}")
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [a.name for a in node.names] + [getattr(node, "module", None) or ""]
                if "linecache" in names:
                    bad.append(f"{path.relative_to(ROOT)}:{node.lineno} linecache")
    assert bad == []


def test_the_committed_module_is_the_derivation_and_a_changed_one_is_stale(tmp_path):
    text = codegen.MODULE_PATH.read_text()
    assert codegen.check_equations()                       # what `make test` runs as `pendulab equations --check`
    stale = tmp_path / "equations.py"
    stale.write_text(text.replace("x0 = L ** 2", "x0 = L ** 2.0", 1))
    assert not codegen.check_equations(stale)
    assert not codegen.check_equations(tmp_path / "absent.py")
    out = codegen.write_equations(tmp_path / "fresh.py")
    assert out.read_text() == text


def test_a_fresh_process_computes_the_plant_without_sympy_or_a_cache(tmp_path):
    # every old cache shape that once gave exit 70 or a hang sits where the old code cache was: the
    # package no longer reads any of them
    cache = tmp_path / "cache"
    (cache / "pendulab").mkdir(parents=True)
    for i, body in enumerate(["null", "[]", json.dumps({"schema": 1, "key": "k", "functions": 3}), "{not json"]):
        (cache / "pendulab" / f"plant-{i}.json").write_text(body)
    os.mkfifo(cache / "pendulab" / "plant-fifo.json")
    (cache / "pendulab" / "plant-zero.json").symlink_to("/dev/zero")
    env = {**os.environ, "XDG_CACHE_HOME": str(cache), "PENDULAB_CACHE_DIR": str(cache / "pendulab")}
    code = ("import sys, json; from pendulab.cosim.plant.derived import DerivedPlant;"
            "from pendulab.cosim.controller.compare import compare_models;"
            "x = DerivedPlant().rhs([0.3, -0.2, 0.1, 0.5], 0.01).tolist();"
            "c = compare_models();"
            "print(json.dumps([x, 'sympy' in sys.modules, c.omission_reproduces_thesis]))")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    x, used_sympy, reproduces = json.loads(out.stdout)
    assert not used_sympy and reproduces is True
    coef = plant_coefficients(THESIS_RIG)
    assert x[1::2] == list(equations.accel_math(0.3, -0.2, 0.1, 0.5, 0.01, *coef))


def test_the_rig_specialised_float_code_is_the_generated_code_bit_for_bit():
    coef = plant_coefficients(THESIS_RIG)
    rng = np.random.default_rng(1)
    for variant in ("", "_without_reaction"):
        full = getattr(equations, "accel_math" + variant)
        special = getattr(equations, "accel_math_for" + variant)(*coef)
        for x in rng.normal(size=(200, 5)).tolist():
            assert special(*x) == full(*x, *coef)
        X = rng.normal(size=(5, 50))
        np.testing.assert_array_equal(getattr(equations, "accel_np" + variant)(*X, *coef),
                                      np.array([full(*x, *coef) for x in X.T]).T)


@pytest.mark.parametrize("variant", [True, False], ids=["with-reaction", "without"])
def test_the_two_variants_are_their_own_equations(variant):
    from pendulab.cosim.plant.derived import _compiled

    x = (0.3, -0.2, 0.1, 0.5, 0.01)
    coef = plant_coefficients(THESIS_RIG)
    a = _compiled(variant).accel_math(*x, *coef)
    b = _compiled(not variant).accel_math(*x, *coef)
    assert a != b   # the hinge's reaction on the base changes alpha''
