"""The plant's generated equations kept on disk across processes (cosim/plant/codecache.py)."""
import inspect
import json
import os
import subprocess
import sys

import numpy as np

from pendulab.cosim.plant import codecache
from pendulab.cosim.plant.derived import _MODULE_OF, _cache_key, _compiled, plant_coefficients
from pendulab.cosim.plant.params import THESIS_RIG


def _entry():
    c = _compiled(True)
    return {n: (_MODULE_OF[n], inspect.getsource(getattr(c, n))) for n in c._fields}


def test_a_fresh_process_reads_the_equations_without_sympy(tmp_path, monkeypatch):
    monkeypatch.setenv("PENDULAB_CACHE_DIR", str(tmp_path))
    assert codecache.store_functions("plant", _cache_key(True), _entry())
    env = dict(os.environ)
    x = (0.3, -0.2, 0.1, 0.5, 0.01)
    code = ("import sys, json; from pendulab.cosim.plant.derived import _compiled, plant_coefficients;"
            "from pendulab.cosim.plant.params import THESIS_RIG;"
            f"a = _compiled(True).accel_math(*{x!r}, *plant_coefficients(THESIS_RIG));"
            "print(json.dumps([list(a), 'sympy' in sys.modules]))")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    accel, used_sympy = json.loads(out.stdout)
    assert not used_sympy
    assert accel == list(_compiled(True).accel_math(*x, *plant_coefficients(THESIS_RIG)))


def test_loaded_functions_compute_what_sympy_generated(tmp_path, monkeypatch):
    monkeypatch.setenv("PENDULAB_CACHE_DIR", str(tmp_path))
    assert codecache.store_functions("plant", "k1", _entry())
    fns = codecache.load_functions("plant", "k1")
    c = _compiled(True)
    X = np.random.default_rng(0).normal(size=(5, 50))
    coef = plant_coefficients(THESIS_RIG)
    np.testing.assert_array_equal(fns["accel_np"](*X, *coef), c.accel_np(*X, *coef))
    assert fns["linear_np"](*coef) == c.linear_np(*coef)
    assert inspect.getsource(fns["accel_math"]).startswith("def ")   # the scalar path folds its AST


def test_a_corrupt_or_stale_entry_is_ignored(tmp_path, monkeypatch):
    monkeypatch.setenv("PENDULAB_CACHE_DIR", str(tmp_path))
    assert codecache.load_functions("plant", "absent") is None
    (tmp_path / "plant-bad.json").write_text("{not json")
    assert codecache.load_functions("plant", "bad") is None
    (tmp_path / "plant-other.json").write_text(json.dumps({"schema": 1, "key": "else", "functions": {}}))
    assert codecache.load_functions("plant", "other") is None


def test_an_unwritable_cache_directory_is_not_an_error(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("PENDULAB_CACHE_DIR", str(blocker / "sub"))  # a file where a directory should be
    assert codecache.store_functions("plant", "k", _entry()) is False
    assert codecache.load_functions("plant", "k") is None
