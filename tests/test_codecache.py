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


def test_each_entrys_source_stays_its_own_when_another_variant_is_loaded(tmp_path, monkeypatch):
    # both variants of the plant (with and without the hinge reaction) were once registered in
    # linecache under one name: the one loaded last was what inspect.getsource returned for both,
    # so the compiled kernel (and the lock step's folded scalar plant) could be built from the
    # other variant's equations
    from pendulab.cosim.plant.derived import _lambdified

    monkeypatch.setenv("PENDULAB_CACHE_DIR", str(tmp_path))
    for variant, key in ((True, "kt"), (False, "kf")):
        c = _lambdified(variant)
        assert codecache.store_functions("plant", key, {n: (_MODULE_OF[n], inspect.getsource(getattr(c, n)))
                                                        for n in c._fields})
    with_reaction = codecache.load_functions("plant", "kt")
    without = codecache.load_functions("plant", "kf")
    x = (0.3, -0.2, 0.1, 0.5, 0.01)
    coef = plant_coefficients(THESIS_RIG)
    for fns in (with_reaction, without):
        ns: dict = {}
        exec(inspect.getsource(fns["accel_math"]), dict(vars(__import__("math"))), ns)  # noqa: S102
        (fn,) = ns.values()
        assert fn(*x, *coef) == fns["accel_math"](*x, *coef)
    assert with_reaction["accel_math"](*x, *coef) != without["accel_math"](*x, *coef)


def test_the_model_comparison_reads_its_symbolic_part_from_the_cache(tmp_path, monkeypatch):
    # the formula-against-formula comparison (two sympy derivations and 40 simplifications, about
    # 2.5 s) depends on the code alone: kept on disk, it is the same comparison without sympy
    from pendulab.cosim.plant import compare

    monkeypatch.setenv("PENDULAB_CACHE_DIR", str(tmp_path))
    assert codecache.store_functions("plant", _cache_key(True), _entry())   # the plant's own entry
    fresh = compare.compare_models().to_dict()
    assert list(tmp_path.glob("compare-*.json"))
    code = ("import sys, json; from pendulab.cosim.plant.compare import compare_models;"
            "print(json.dumps([compare_models().to_dict(), 'sympy' in sys.modules]))")
    out = subprocess.run([sys.executable, "-c", code], env=dict(os.environ), capture_output=True, text=True,
                         check=True)
    cached, used_sympy = json.loads(out.stdout)
    assert not used_sympy
    assert cached == json.loads(json.dumps(fresh))
    assert compare.compare_models().to_dict() == fresh


def test_a_bad_model_comparison_entry_is_recomputed(tmp_path, monkeypatch):
    from pendulab.cosim.plant import compare

    monkeypatch.setenv("PENDULAB_CACHE_DIR", str(tmp_path))
    key = compare._symbolic_key()
    good = compare._symbolic_now()
    bad = json.loads(json.dumps(good))
    bad["entries"] = bad["entries"][:-1]                     # one entry short
    assert codecache.store_data("compare", key, bad)
    assert compare._symbolic() == good
    assert codecache.load_data("compare", key) == good       # and the entry is mended
    (tmp_path / f"compare-{key}.json").write_text("{not json")
    assert compare._symbolic() == good
