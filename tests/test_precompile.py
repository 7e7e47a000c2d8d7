"""No compiler in a user's path: ``pendulab precompile`` makes what the default commands run, and a
first use that must compile says so (one message, a progress line) on standard error."""
from __future__ import annotations

import io
import os
import subprocess
import sys
import textwrap

from pendulab.cosim.loop.compilenotice import compile_notice

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_a_compile_writes_one_message_and_a_progress_line():
    from numba import njit

    @njit  # a function no cache holds: numba compiles it here
    def twice(x):
        return 2.0 * x + 1.0

    out = io.StringIO()
    with compile_notice("the test's function", stream=out):
        with compile_notice("an inner use", stream=out):  # nested: one notice, the outer's
            assert twice(2.0) == 5.0
    lines = out.getvalue().splitlines()
    assert lines[0] == ("pendulab: compiling the test's function for this machine "
                        "(once; `pendulab precompile` does it ahead)")
    assert len(lines) == 2 and lines[1].startswith("  compiled ") and lines[1].endswith(" s")
    # compiled now: the same call writes nothing
    out = io.StringIO()
    with compile_notice("the test's function", stream=out):
        twice(3.0)
    assert out.getvalue() == ""


_CHILD = textwrap.dedent("""
    import sys
    from numba.core import event
    from pendulab.cli import main
    compiles = []

    class Count(event.Listener):
        def on_start(self, ev):
            compiles.append(ev.data["dispatcher"].py_func.__qualname__)
        def on_end(self, ev):
            pass

    event.register("numba:compile", Count())
    code = main(sys.argv[1:])
    print("COMPILES", len(compiles), sorted(set(compiles))[:5])
    sys.exit(code)
""")


def _compiles(argv, tmp_path):
    r = subprocess.run([sys.executable, "-c", _CHILD, *argv], capture_output=True, text=True, timeout=600,
                       cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("COMPILES")][-1]
    return int(line.split()[1]), line, r.stderr


def test_after_precompile_the_default_commands_compile_nothing(tmp_path):
    # precompile is warm here (make install ran it; a first run in this checkout compiles it
    # once); then a cosim of each fidelity the kernel and exchange serve finds everything cached
    r = subprocess.run([sys.executable, "-m", "pendulab", "precompile", "-q"], capture_output=True, text=True,
                       timeout=900, cwd=tmp_path)
    assert r.returncode == 0 and "precompile: 5 steps ready" in r.stdout, r.stderr[-2000:]
    for argv in (["cosim", "--no-animation", "--out", str(tmp_path / "a")],
                 ["cosim", "--no-animation", "--noise", "0.001", "--integrator", "rk4", "--out", str(tmp_path / "b")]):
        n, line, err = _compiles(argv, tmp_path)
        assert n == 0, line
        assert "pendulab: compiling" not in err
