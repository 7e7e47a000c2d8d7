"""The compiled lock-step callbacks (pendulab.analysis.ccallbacks) against the Python ones.

The C pair answers the external sources and cuts the steps from the host's own buffer; nothing a
run computes may change with it. Each comparison runs both pairs for real in this process's
ngspice, one after the other (the session swaps them through ngSpice_Init_Sync).
"""
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from pendulab.analysis.ngspice import session
from pendulab.cosim.loop.lockstep import LockStep, run_lockstep, run_spice_here

RC = """lock-step rc
VIN in 0 external
R1 in out 1k
C1 out 0 1u
.tran 1m 0.05 0 1m
.end
"""

# two sources, a clipping op-amp-like stage: several Newton iterations a point
TWO = """lock-step two sources
VIN in 0 external
VREF ref 0 external
R1 in out 1k
R2 ref out 2k
C1 out 0 1u
D1 out clip dmod
VCL clip 0 0.6
.model dmod d(is=1e-14 n=1.5)
.tran 1m 0.05 0 1m
.end
"""


def _feedback(k, t, out):
    return {"vin": 1.0 - 0.5 * out["out"] + 0.01 * np.sin(3 * t)}


def _two(k, t, out):
    return {"vin": 2.0 * np.cos(40 * t), "vref": -0.3 + 0.2 * out["out"]}


@pytest.fixture
def callbacks():
    """Set the session's pair for one run, and put it back to 'auto' afterwards."""
    s = session()

    def use(kind):
        s.callbacks = kind
        return s

    yield use
    s.callbacks = "auto"


def _both(callbacks, run):
    out = {}
    for kind in ("python", "c"):
        s = callbacks(kind)
        out[kind] = run()
        assert s._registered == kind   # the pair asked for is the one that ran (llvmlite present)
    return out["python"], out["c"]


@pytest.mark.parametrize("deck, inputs, step", [(RC, {"vin": 1.0}, _feedback),
                                                (TWO, {"vin": 0.5, "vref": -0.1}, _two)], ids=["rc", "two-sources"])
def test_c_and_python_callbacks_give_the_same_run_bit_for_bit(callbacks, deck, inputs, step):
    py, c = _both(callbacks, lambda: run_lockstep(deck, inputs, ["out"], step, 1e-3, 0.05))
    assert py.exchanges == c.exchanges == 50
    assert np.array_equal(py.t, c.t) and np.array_equal(py.outputs, c.outputs)
    # ngspice asked for the same sources as often: the C pair answered them, and counted them
    assert py.vsrc_calls == c.vsrc_calls > 2 * py.accepted_points
    assert py.accepted_points == c.accepted_points


def test_c_and_python_callbacks_give_the_same_closed_loop(callbacks):
    from pendulab.cosim.loop import LoopConfig

    cfg = LoopConfig(fidelity="spice", model="derived", friction="deadzone", deadzone_fraction=0.01,
                     x0=(0.02, 0, 0, 0), t_end_s=0.5, noise_std=(0.005, 0.005, 0.02), seed=3)
    py, c = _both(callbacks, lambda: run_spice_here(cfg))
    assert len(py.t) == len(c.t) == 500
    assert np.array_equal(py.x, c.x) and np.array_equal(py.t, c.t)
    assert np.abs(py.x[:, 0]).max() > 1e-3      # it moved: the comparison says something


def test_c_callbacks_raise_an_unknown_source_after_the_run(callbacks):
    # a name outside the table goes to the Python GetVSRCData: the host's KeyError, raised after
    callbacks("c")
    with pytest.raises(KeyError, match="vref"):
        run_lockstep(TWO, {"vin": 1.0}, ["out"], lambda k, t, out: {"vin": 1.0}, 1e-3, 0.05)
    tr = run_lockstep(RC, {"vin": 1.0}, ["out"], _feedback, 1e-3, 0.05)   # and the next run is fine
    assert tr.exchanges == 50


def test_c_callbacks_stop_the_run_at_a_host_error(callbacks):
    def step(k, t, out):
        if k == 7:
            raise ZeroDivisionError("host failed at exchange 7")
        return {"vin": 1.0}

    callbacks("c")
    with pytest.raises(ZeroDivisionError, match="exchange 7"):
        run_lockstep(RC, {"vin": 1.0}, ["out"], step, 1e-3, 0.05)


def test_a_step_returning_an_unknown_source_is_an_error(callbacks):
    callbacks("c")
    with pytest.raises(KeyError, match="'vx', not one of the sources vin"):
        run_lockstep(RC, {"vin": 1.0}, ["out"], lambda k, t, out: {"vx": 1.0}, 1e-3, 0.05)


def test_the_decision_is_the_hosts_and_the_runs_length():
    s = session()
    assert s.callbacks == "auto"
    hook = LockStep({"vin": 1.0}, ["out"], _feedback, 1e-3, reject=lambda t: False, exchanges=10**6)

    class Overrides(LockStep):
        def vsrc(self, name, t):
            return super().vsrc(name, t)

    assert not hook.c_callbacks and not Overrides({"vin": 1.0}, ["out"], _feedback, 1e-3).c_callbacks
    assert not s._use_c(hook)
    long_run = LockStep({"vin": 1.0}, ["out"], _feedback, 1e-3, exchanges=10**6)
    assert long_run.c_callbacks and s._use_c(long_run)
    s.callbacks = "bogus"
    try:
        with pytest.raises(ValueError, match="'auto', 'c' or 'python'"):
            s._use_c(long_run)
    finally:
        s.callbacks = "auto"


def _plain_after_lock_step(kind):
    code = textwrap.dedent("""
        import hashlib, sys
        import numpy as np
        from pendulab.analysis.ngspice import session
        from pendulab.cosim.loop.lockstep import run_lockstep
        s = session()
        plain = '''rc\\nV1 in 0 pulse(0 1 0 1m 1m 5m 10m)\\nR1 in out 1k\\nC1 out 0 1u\\n.tran 0.1m 20m\\n.end\\n'''
        ext = '''ext\\nVIN in 0 external\\nR1 in out 1k\\nR2 out 0 1k\\nV2 b 0 1\\nR3 b out 1k\\n.tran 1m 5m\\n.end\\n'''
        before = s.simulate(plain).tran
        s.callbacks = sys.argv[1]
        tr = run_lockstep('''rc\\nVIN in 0 external\\nR1 in out 1k\\nC1 out 0 1u\\n.tran 1m 0.02 0 1m\\n.end\\n''',
                          {"vin": 1.0}, ["out"], lambda k, t, out: {"vin": 1.0}, 1e-3, 0.02)
        after = s.simulate(plain).tran
        loose = s.simulate(ext).tran
        drift = np.abs(np.interp(before.scale, after.scale, after["out"]) - before["out"]).max()
        digest = hashlib.sha256(after.scale.tobytes() + after["out"].tobytes()).hexdigest()
        print(s._registered, tr.exchanges, digest, f"{drift:.1e}", f"{np.abs(loose['out'] - 1 / 3).max():.1e}",
              np.abs(loose["in"]).max())
    """)
    r = subprocess.run([sys.executable, "-c", code, kind], capture_output=True, text=True, timeout=120,
                       env={**os.environ})
    assert r.returncode == 0, r.stderr
    return r.stdout.split()


def test_plain_runs_after_a_c_lock_step_in_a_fresh_process():
    # the C pair stays registered (GetSyncData cannot be unregistered): with no host attached it
    # must answer 0 V and leave the steps alone, as the Python pair does. A registered sync of
    # either pair moves ngspice's own steps by rounding (seen: 3.4e-14 V on this RC), so the C
    # pair's plain run is compared with the Python pair's, bit for bit, and with the run before
    c = _plain_after_lock_step("c")
    py = _plain_after_lock_step("python")
    assert c[:2] == ["c", "20"] and py[:2] == ["python", "20"]
    assert c[2] == py[2]                             # the same plain run after either pair
    assert float(c[3]) < 1e-9                        # and the one before, to rounding
    assert float(c[4]) < 1e-9 and float(c[5]) == 0.0  # an external source with no host: 0 V
