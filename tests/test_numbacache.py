"""numba's cache of compiled code kept only where this user alone can write, and a bad entry
compiled anew instead of failing the run (cosim/loop/numbacache.py, issue 28 item 1)."""
import os
import pickle
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from pendulab.cosim.loop import numbacache

NOBODY = 65534


def test_a_private_directory_is_trusted_and_a_shared_one_is_not(tmp_path):
    d = tmp_path / "mine"
    d.mkdir(mode=0o700)
    assert numbacache.trusted_dir(d)
    os.chmod(d, 0o777)
    assert not numbacache.trusted_dir(d)                 # anyone may write a pickle there
    os.chmod(d, 0o700)
    if os.geteuid() == 0:
        os.chown(d, NOBODY, NOBODY)
        assert not numbacache.trusted_dir(d)             # another user's
        os.chown(d, 0, 0)
    shared = tmp_path / "shared"
    shared.mkdir()
    os.chmod(shared, 0o777)                              # a parent others may write (not sticky)
    (shared / "inner").mkdir(mode=0o700)
    assert not numbacache.trusted_dir(shared / "inner")
    os.chmod(shared, 0o1777)                             # sticky, as /tmp: others cannot replace it
    assert numbacache.trusted_dir(shared / "inner")
    assert not numbacache.trusted_dir(tmp_path / "absent")


_MODULE = """
from numba import njit
from pendulab.cosim.loop.numbacache import cached

@cached
@njit
def f(x):
    return x + {n}
"""

_RUN = """
import importlib, json, sys, warnings
sys.path.insert(0, sys.argv[1])
out = {{}}
with warnings.catch_warnings(record=True) as w:
    warnings.simplefilter("always")
    for name in {names!r}:
        out[name] = importlib.import_module(name).f(1)
print(json.dumps([out, [str(x.message) for x in w]]))
"""

SHAPES = ["truncated-index", "truncated-data", "fifo-index", "dev-zero-index", "hostile-pickle-other-user",
          "garbage-index"]


def _run(src, cache, names):
    import json

    env = {**os.environ, "PENDULAB_CACHE_DIR": str(cache)}
    p = subprocess.run([sys.executable, "-c", _RUN.format(names=names), str(src)], env=env,
                       capture_output=True, text=True, timeout=240)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


class _Hostile:
    def __reduce__(self):
        return (open, (os.environ["HOSTILE_MARK"], "w"))


def test_every_bad_cache_entry_is_compiled_anew_never_a_failure(tmp_path, monkeypatch):
    src, cache = tmp_path / "src", tmp_path / "cache"
    src.mkdir()
    cache.mkdir(mode=0o700)
    names = [f"m_{s.replace('-', '_')}" for s in SHAPES]
    for i, name in enumerate(names):
        (src / f"{name}.py").write_text(textwrap.dedent(_MODULE.format(n=i + 1)))
    got, _ = _run(src, cache, names)                    # compiled and cached
    assert got == {n: 2 + i for i, n in enumerate(names)}
    entries = {n: sorted((cache / "numba").rglob(f"{n}.f-*")) for n in names}
    assert all(len(v) == 2 for v in entries.values())   # an index and a data file each
    mark = tmp_path / "ran"
    monkeypatch.setenv("HOSTILE_MARK", str(mark))
    for shape, name in zip(SHAPES, names):
        index = next(p for p in entries[name] if p.suffix == ".nbi")
        data = next(p for p in entries[name] if p.suffix == ".nbc")
        if shape == "truncated-index":
            index.write_bytes(index.read_bytes()[:20])
        elif shape == "truncated-data":
            data.write_bytes(data.read_bytes()[:50])
        elif shape == "fifo-index":
            index.unlink()
            os.mkfifo(index)
        elif shape == "dev-zero-index":
            index.unlink()
            index.symlink_to("/dev/zero")
        elif shape == "hostile-pickle-other-user":
            index.write_bytes(pickle.dumps(_Hostile()))
            if os.geteuid() == 0:
                os.chown(index, NOBODY, NOBODY)
            else:   # pragma: no cover - writable by others instead
                os.chmod(index, 0o666)
        else:
            index.write_bytes(b"\x80\x04not a pickle at all")
    got, warned = _run(src, cache, names)
    assert got == {n: 2 + i for i, n in enumerate(names)}
    assert not mark.exists()                              # the other user's pickle was never loaded
    assert len(warned) == 1 and "compiling anew" in warned[0]
    got, warned = _run(src, cache, names)                 # and rebuilt: the next run is clean
    assert got == {n: 2 + i for i, n in enumerate(names)} and warned == []


def test_an_untrusted_cache_directory_is_not_used_and_said_once(tmp_path):
    src, cache = tmp_path / "src", tmp_path / "shared"
    src.mkdir()
    cache.mkdir()
    os.chmod(cache, 0o777)
    (src / "m_one.py").write_text(textwrap.dedent(_MODULE.format(n=1)))
    got, warned = _run(src, cache, ["m_one"])
    assert got == {"m_one": 2}
    assert len(warned) == 1 and "PENDULAB_CACHE_DIR" in warned[0]
    assert not (cache / "numba").exists() or not any((cache / "numba").rglob("*.nbi"))


def test_with_no_trusted_directory_a_private_one_with_one_warning(tmp_path, monkeypatch):
    shared = tmp_path / "shared"
    shared.mkdir()
    os.chmod(shared, 0o777)
    monkeypatch.setattr(numbacache, "_candidates", lambda: [shared / "a", shared / "b"])
    monkeypatch.setattr(numbacache, "_CHOSEN", [])
    monkeypatch.setattr(numbacache, "_WARNED", set())
    with pytest.warns(numbacache.CacheWarning, match="private") as w:
        d = numbacache.cache_dir()
        assert numbacache.cache_dir() == d
    assert len(w) == 1
    assert numbacache.trusted_dir(d) and (os.stat(d).st_mode & 0o777) == 0o700
    os.rmdir(d)
