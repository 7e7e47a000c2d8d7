"""An on-disk cache of generated Python source (the plant's lambdified equations), across processes.

Deriving the plant with sympy and lambdifying it takes about 1.2 s on a quiet machine (several
seconds on a busy one), once per process; every ngspice worker and every fresh ``pendulab``
process paid it again. The generated functions are plain Python arithmetic over ``sin`` and
``cos`` of the state and the rig's parameters (which are arguments, so one entry serves every
rig), so their source is kept in the user's cache directory and executed instead:
``$XDG_CACHE_HOME/pendulab`` (``~/.cache/pendulab`` by default; ``PENDULAB_CACHE_DIR``
overrides). An entry is keyed by a hash of the code that derives the equations and of the
Python version; a missing, stale, unreadable or corrupt entry is rebuilt, and a directory that
cannot be written is simply not used (nothing fails for want of a cache).
"""
from __future__ import annotations

import hashlib
import json
import linecache
import math
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["cache_dir", "source_key", "load_functions", "store_functions", "load_data", "store_data"]

CACHE_SCHEMA = 1
_MODULES = {"numpy": np, "math": math}


def cache_dir() -> Path:
    """The directory of pendulab's cache (it may not exist)."""
    env = os.environ.get("PENDULAB_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "pendulab"


def source_key(*texts: str) -> str:
    """A key for generated code: a hash of the texts that generate it and of the Python version."""
    h = hashlib.sha256(f"{CACHE_SCHEMA} {sys.version_info[:2]}".encode())
    for t in texts:
        h.update(b"\0" + t.encode("utf-8"))
    return h.hexdigest()[:32]


def _path(name: str, key: str) -> Path:
    return cache_dir() / f"{name}-{key}.json"


def load_functions(name: str, key: str) -> dict | None:
    """``{function name: function}`` from the entry ``name``/``key``, or None when absent or bad."""
    try:
        entry = json.loads(_path(name, key).read_text(encoding="utf-8"))
        if entry.get("schema") != CACHE_SCHEMA or entry.get("key") != key:
            return None
        out = {}
        for fname, (module, source) in entry["functions"].items():
            # the entry's key in the name: linecache holds one text per name, and
            # inspect.getsource (the scalar path and the compiled kernel read it) must find this
            # entry's, not another variant's loaded after it
            out[fname] = _build(f"<pendulab cache {name}-{key} {fname}>", module, source)
        return out
    except (OSError, ValueError, KeyError, TypeError, SyntaxError, NameError):
        return None


def _build(filename: str, module: str, source: str):
    env = dict(vars(_MODULES[module]))
    code = compile(source, filename, "exec")
    # inspect.getsource (the scalar path's constant folding reads it) finds the text here
    linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)
    ns: dict = {}
    exec(code, env, ns)  # noqa: S102 - pendulab's own generated arithmetic, from the user's own cache
    (fn,) = [v for v in ns.values() if callable(v)]
    return fn


def store_functions(name: str, key: str, functions: dict) -> bool:
    """Keep ``{function name: (module, source)}`` as the entry ``name``/``key`` (atomically);
    False when the cache directory cannot be written."""
    return _store(name, key, {"functions": functions})


def load_data(name: str, key: str):
    """The JSON data kept as the entry ``name``/``key``, or None when absent or bad (a result
    derived from code, kept like the code: :func:`pendulab.cosim.plant.compare.compare_models`'s
    symbolic part)."""
    try:
        entry = json.loads(_path(name, key).read_text(encoding="utf-8"))
        if entry.get("schema") != CACHE_SCHEMA or entry.get("key") != key or "data" not in entry:
            return None
        return entry["data"]
    except (OSError, ValueError, AttributeError):
        return None


def store_data(name: str, key: str, data) -> bool:
    """Keep JSON-ready ``data`` as the entry ``name``/``key`` (atomically); False when the cache
    directory cannot be written."""
    return _store(name, key, {"data": data})


def _store(name: str, key: str, payload: dict) -> bool:
    d = cache_dir()
    text = json.dumps({"schema": CACHE_SCHEMA, "key": key, **payload})
    try:
        d.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{name}-", suffix=".tmp", dir=d)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
            os.replace(tmp, _path(name, key))
        except BaseException:
            try:
                os.unlink(tmp)
            except OSError:
                pass
            raise
    except OSError:
        return False
    return True
