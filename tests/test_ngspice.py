"""The facts of this stack (PySpice 1.5 + Debian's ngspice 39) that the runner is built on.

Each runs ngspice for real; the in-process ones run in a fresh interpreter so that a poisoned
or leaking library never touches the rest of the suite.
"""
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from pendulab.analysis.ngspice import ConvergenceError, NetlistError, SimulationError, classify

RC = """rc test
VIN in 0 DC 1 AC 1
R1 in out 1k
C1 out 0 1u
.op
.ac dec 10 1 1k
.end
"""


def run_py(code: str, timeout=120, deck: str = RC) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh interpreter; the deck text is in its variable ``DECK``."""
    code = "import os\nDECK = os.environ['TEST_DECK']\n" + textwrap.dedent(code)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, "TEST_DECK": deck, "PYTHONUNBUFFERED": "1"})


def test_pyspice_shared_mode_works_with_ngspice_39_and_warns_harmlessly():
    r = run_py("""
        import logging, io
        buf = io.StringIO(); logging.basicConfig(stream=buf, level=logging.WARNING)
        from PySpice.Spice.NgSpice.Shared import NgSpiceShared
        ng = NgSpiceShared.new_instance()
        ng.load_circuit(DECK)
        ng.run()
        import numpy as np
        print("VERSION", ng.ngspice_version)
        print("OUT", np.asarray(ng.plot(None, "op1")["out"]._data).real[0])
        print("LOG", buf.getvalue().replace(chr(10), " | "))
    """)
    assert r.returncode == 0, r.stderr
    assert "VERSION 39" in r.stdout
    assert "OUT 1.0" in r.stdout
    assert "Unsupported Ngspice version 39" in r.stdout


def test_pyspice_subprocess_mode_fails_on_ngspice_39_raw_output():
    r = run_py("""
        from PySpice.Spice.Netlist import Circuit
        c = Circuit("rc")
        c.V("in", "in", c.gnd, 1)
        c.R(1, "in", "out", 1000)
        c.R(2, "out", c.gnd, 1000)
        try:
            c.simulator(simulator="ngspice-subprocess").operating_point()
        except Exception as exc:
            print("FAILED", exc)
    """)
    assert "Expected label Circuit instead of Note" in r.stdout + r.stderr


def test_float_of_one_element_waveform_fails_under_numpy2_but_asarray_works():
    r = run_py("""
        from PySpice.Spice.NgSpice.Shared import NgSpiceShared
        import numpy as np
        ng = NgSpiceShared.new_instance()
        ng.load_circuit(DECK)
        ng.run()
        wave = ng.plot(None, "op1")["out"].to_waveform()
        try:
            float(wave); print("FLOAT OK")
        except TypeError as exc:
            print("FLOAT FAILS", exc)
        print("ASARRAY", np.asarray(wave).reshape(-1)[0].item())
    """)
    assert r.returncode == 0, r.stderr
    assert int(np.__version__.split(".")[0]) < 2 or "FLOAT FAILS" in r.stdout
    assert "ASARRAY 1.0" in r.stdout


def test_pyspice_treats_stderr_notes_as_errors_so_we_classify_by_content():
    # The bridge's operating point needs gmin stepping, and ngspice says so on stderr ("Note:
    # Starting dynamic gmin stepping"): PySpice's exec_command then raises, though the run succeeded.
    from pendulab.circuits import default_design

    deck = default_design("bridge").netlist()
    r = run_py("""
        from PySpice.Spice.NgSpice.Shared import NgSpiceShared
        ng = NgSpiceShared.new_instance()
        ng.load_circuit(DECK)
        try:
            ng.run(); print("PYSPICE OK")
        except Exception as exc:
            print("PYSPICE RAISED", type(exc).__name__)
        print("STDERR", ng.stderr.replace(chr(10), " | "))
    """, deck=deck)
    assert r.returncode == 0, r.stderr
    assert "PYSPICE RAISED" in r.stdout and "Note:" in r.stdout
    notes, conv, errors = classify(["stderr Note: Starting dynamic gmin stepping",
                                    "stderr Warning: Further gmin increment",
                                    "stdout Circuit: gmin note"])
    assert conv == [] and errors == [] and len(notes) == 3


def test_netlist_parse_error_is_reported_on_ngspice_output_not_as_stderr_error():
    notes, conv, errors = classify(["stdout Error on line 3 : r1 in 0 {1k*}"])
    assert errors and not conv


def test_lc_numeric_is_forced_to_c_before_loading():
    r = run_py("""
        import os
        os.environ["LC_NUMERIC"] = "de_DE.UTF-8"
        from pendulab.analysis.ngspice import session
        s = session()
        import locale
        print("ENV", os.environ["LC_NUMERIC"], "LOCALE", locale.setlocale(locale.LC_NUMERIC))
        d = s.simulate(DECK)
        print("OUT", d.op.value("out"))
    """)
    assert r.returncode == 0, r.stderr
    assert "ENV C LOCALE C" in r.stdout and "OUT 1.0" in r.stdout


LEAK_DECK = """leak
VIN in 0 PULSE(0 1 0 1u 1u 1m 2m)
R1 in out 1k
C1 out 0 1u
.tran 10u 10m
.end
"""


def _rss_growth(cleanup: str, n: int = 150) -> float:
    r = run_py(f"""
from pendulab.analysis.ngspice import session
s = session()
def rss():
    for line in open("/proc/self/status"):
        if line.startswith("VmRSS"):
            return int(line.split()[1]) / 1024
for i in range(20):
    s.load(DECK); s.command("run"); {cleanup}
before = rss()
for i in range({n}):
    s.load(DECK); s.command("run"); {cleanup}
print("GROWTH", rss() - before)
""", timeout=300, deck=LEAK_DECK)
    assert r.returncode == 0, r.stderr
    return float(r.stdout.split("GROWTH")[1])


@pytest.mark.slow
def test_reloading_leaks_unless_destroy_all_and_remcirc():
    leaky = _rss_growth("pass")
    clean = _rss_growth('s.command("destroy all"); s.command("remcirc")')
    assert leaky > 4.0, leaky           # MB over 150 reloads
    assert clean < leaky / 4, (clean, leaky)


def test_netlist_error_poisons_the_library_for_the_process():
    r = run_py("""
        from pendulab.analysis.ngspice import session, NetlistError
        s = session()
        try:
            s.load('''bad\\nR1 in 0 {1k*}\\n.op\\n.end\\n''')
        except NetlistError as exc:
            print("REJECTED", exc.line)
        print("POISONED", s.poisoned)
        # ngspice's own words, printed before the later load: that load may abort the process
        print("LINES", " | ".join(s.lines), flush=True)
        s.poisoned = False  # pretend not to know, and load a good deck
        try:
            s.simulate(DECK)
            print("LATER RUN OK")
        except Exception as exc:
            print("LATER RUN FAILS", type(exc).__name__, exc)
    """)
    # The later load either fails, or corrupts the heap and aborts the process
    # ("corrupted size vs. prev_size"): either way the library is gone for this process.
    assert "REJECTED R1 in 0 {1k*}" in r.stdout
    assert "POISONED True" in r.stdout
    assert "LATER RUN OK" not in r.stdout
    assert r.returncode != 0 or "LATER RUN FAILS" in r.stdout
    assert "cannot recover" in r.stdout


# -- the runner's typed errors -------------------------------------------------------------------

def test_runner_returns_named_arrays_with_units(runner):
    d = runner.simulate(RC)
    assert d.op.value("out") == pytest.approx(1.0)
    ac = d.ac
    assert ac.units["frequency"] == "Hz" and ac.units["out"] == "V"
    assert ac.scale[0] == pytest.approx(1.0) and ac.scale[-1] == pytest.approx(1e3)
    h = ac["out"]
    w = 2 * np.pi * ac.scale
    np.testing.assert_allclose(h, 1 / (1 + 1j * w * 1e-3), rtol=1e-6)


def test_runner_rejected_netlist_quotes_message_and_line_then_recovers(runner):
    with pytest.raises(NetlistError) as info:
        runner.simulate("bad\nVIN in 0 DC 1\nR1 in 0 {1k*}\n.op\n.end\n")
    assert info.value.line == "R1 in 0 {1k*}"
    assert "Expression err" in info.value.message or "substitute" in info.value.message
    # the poisoned worker was replaced: the next run works
    assert runner.simulate(RC).op.value("out") == pytest.approx(1.0)


def test_runner_unknown_model_names_the_line(runner):
    with pytest.raises(NetlistError) as info:
        runner.simulate("bad\nV1 b 0 1\nQ1 c b 0 nosuchmodel\nR1 c 0 1k\n.op\n.end\n")
    assert "nosuchmodel" in str(info.value)
    assert runner.simulate(RC).op.value("out") == pytest.approx(1.0)


def test_runner_convergence_failure_names_the_analysis(runner):
    deck = """nonconv
VIN in 0 PULSE(0 1 1m 1n 1n 1 2)
R1 in n1 1
C1 n1 0 1p
S1 n1 out n1 0 sw1
.model sw1 sw(vt=0.5 vh=0 ron=1e-6 roff=1e12)
C2 out 0 1e-15
L1 out 0 1e-12
.options itl4=3 reltol=1e-9
.tran 1u 3m
.end
"""
    with pytest.raises(ConvergenceError) as info:
        runner.simulate(deck)
    assert info.value.analysis == "transient"
    assert "Timestep too small" in info.value.message


def test_runner_missing_sweep_source_is_an_error_not_an_empty_result(runner):
    with pytest.raises(SimulationError, match="vnope"):
        runner.simulate("x\nVIN in 0 DC 1\nR1 in 0 1k\n.dc VNOPE 0 1 0.1\n.end\n")


def test_runner_deck_without_analyses_is_an_error(runner):
    with pytest.raises(SimulationError, match="no analysis results"):
        runner.simulate("x\nVIN in 0 DC 1\nR1 in 0 1k\n.end\n")


def test_runner_timeout_stops_a_run_that_takes_too_long():
    from pendulab.analysis.runner import Runner, SimulationTimeout

    deck = "slow\nVIN in 0 SIN(0 1 1meg)\nR1 in out 1k\nC1 out 0 1n\n.tran 1n 1 0 1n\n.end\n"
    with Runner(timeout_s=2) as r:
        with pytest.raises(SimulationTimeout):
            r.simulate(deck)
        assert r.simulate(RC).op.value("out") == pytest.approx(1.0)


def test_runner_recycles_its_worker():
    from pendulab.analysis.runner import Runner

    with Runner(recycle_after=2) as r:
        pids = set()
        for _ in range(5):
            r.simulate(RC)
            pids.add(r.pid)
        assert len(pids) == 3


def test_library_not_found_says_how_to_install():
    r = run_py("""
        import os
        os.environ["NGSPICE_LIBRARY_PATH"] = "/nonexistent/libngspice.so"
        from pendulab.analysis.ngspice import session, NgspiceNotFoundError
        try:
            session()
        except NgspiceNotFoundError as exc:
            print("NOTFOUND", exc)
    """)
    assert "NOTFOUND" in r.stdout and "apt-get install ngspice libngspice0-dev" in r.stdout
