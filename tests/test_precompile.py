"""No compiler in a user's path: ``pendulab precompile`` makes what the default commands run, and a
first use that must compile says so (one message, a progress line) on standard error."""
from __future__ import annotations

import io
import subprocess
import sys
import textwrap

import pytest

from pendulab.cosim.loop.compilenotice import compile_notice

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
    from pendulab.cosim.loop import LoopConfig, simulate, simulate_batch
    from pendulab.cosim.loop.exchange import exchange_function
    compiles = []

    class Count(event.Listener):
        def on_start(self, ev):
            compiles.append(ev.data["dispatcher"].py_func.__qualname__)
        def on_end(self, ev):
            pass

    event.register("numba:compile", Count())
    # what cosim (ideal, measured, noisy, rk4), montecarlo's gains and balance's scoring call
    simulate(LoopConfig(t_end_s=0.2))
    simulate(LoopConfig(t_end_s=0.2, model="derived", integrator="rk4", noise_std=(1e-3, 1e-3, 0.01)))
    simulate_batch(LoopConfig(t_end_s=0.2), traces=False, deadzone_fraction=[0.0, 0.01])
    exchange_function()
    print("COMPILES", len(compiles), sorted(set(compiles))[:5])
""")


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_after_precompile_a_fresh_process_compiles_nothing(tmp_path):
    # make install has run precompile, so it loads in a second or two; where an edit of the
    # kernel's sources has made its cache stale, this compiles everything (minutes under load:
    # hence the timeout), as the first use after an upgrade would
    r = subprocess.run([sys.executable, "-m", "pendulab", "precompile", "-q"], capture_output=True, text=True,
                       timeout=3000, cwd=tmp_path)
    assert r.returncode == 0 and "precompile: 5 steps ready" in r.stdout, r.stderr[-2000:]
    r = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("COMPILES")][-1]
    assert line.startswith("COMPILES 0 "), line
    assert "pendulab: compiling" not in r.stderr
