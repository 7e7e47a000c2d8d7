"""The lock-step host's exchange as machine code (pendulab.cosim.loop.exchange) against the Python host.

The compiled exchange is numba compiling the kernel's plant and the float host's steps in the same
order; nothing a run computes may change with it. Each comparison runs the same case twice for
real in this process's ngspice: with
the session's Python callbacks (the whole exchange in Python) and with the compiled ones (the
exchange compiled too), and checks that the compiled exchange is the one that ran.
"""
import math
from array import array

import numpy as np
import pytest

from pendulab.analysis.ngspice import session
from pendulab.cosim.loop import LoopConfig, SquareWave
from pendulab.cosim.loop import exchange as ex
from pendulab.cosim.loop.lockstep import CompiledHost, run_spice_here
from pendulab.cosim.plant.params import THESIS_RIG


@pytest.fixture
def both(monkeypatch):
    """Run a config with the Python host and with the compiled exchange; return both results and
    how many points the compiled exchange took."""
    s = session()
    calls = []
    finish = CompiledHost.finish

    def counted(self):
        # the points the machine code took (its own count, kept in its buffers)
        calls.extend([1] * (self.run.accepted_points if self.run is not None else 0))
        return finish(self)

    monkeypatch.setattr(CompiledHost, "finish", counted)

    def run(cfg, **kw):
        out = {}
        try:
            for kind in ("python", "c"):
                s.callbacks = kind
                n0 = len(calls)
                out[kind] = run_spice_here(cfg, **kw)
                out[kind + "_calls"] = len(calls) - n0
        finally:
            s.callbacks = "auto"
        return out["python"], out["c"], out["c_calls"], out["python_calls"]

    return run


_RESULT_ARRAYS = ("t", "x", "torque_nm", "torque_net_nm", "servo_v")


def _same(py, c):
    for name in _RESULT_ARRAYS:
        a, b = getattr(py, name), getattr(c, name)
        assert a.shape == b.shape, name
        assert np.array_equal(a, b), f"{name} differs by {np.abs(a - b).max()}"
    assert (py.fell, py.fell_reason) == (c.fell, c.fell_reason)


CASES = {
    # the benchmark's case: the derived plant, a 1 % dead zone, released at 0.02 rad
    "derived-deadzone": LoopConfig(fidelity="spice", model="derived", friction="deadzone", deadzone_fraction=0.01,
                                   x0=(0.02, 0, 0, 0), t_end_s=1.0),
    # the uncalibrated thesis chain falls (the range limit or theta): a stop inside the exchange
    "thesis-falls": LoopConfig(fidelity="spice", model="thesis", friction="none", t_end_s=4.0),
    # sensor noise (drawn ahead, row by row), dither and integral action (vint read as a third output)
    "noise-dither-integral": LoopConfig(fidelity="spice", model="derived", friction="deadzone",
                                        noise_std=(2e-3, 2e-3, 0.02), seed=3, dither=(0.05, 20.0),
                                        integral_gain=-0.003, x0=(0.02, 0, 0, 0), t_end_s=0.6),
    # released far out: the range limit trips within a quarter second (theta and divergence:
    # the by-hand tests below)
    "released-far-out": LoopConfig(fidelity="spice", model="derived", friction="none", x0=(0.6, 0, 0, 0),
                                t_end_s=0.5),
    # a rod, not a point mass (I_cm = m L^2 / 3): the plant's every coefficient reaches the machine code
    "derived-rod": LoopConfig(fidelity="spice", model="derived", friction="deadzone", deadzone_fraction=0.01,
                              x0=(0.02, 0, 0, 0), t_end_s=0.5,
                              params=THESIS_RIG.with_overrides(I_cm=THESIS_RIG.m * THESIS_RIG.L ** 2 / 3)),
    # the servo amplifier's current limit binds (0.1 A: 0.017 N m, [motor] I_max): the clip in the machine code
    "current-limited": LoopConfig(fidelity="spice", model="derived", friction="deadzone", deadzone_fraction=0.01,
                                  x0=(0.05, 0, 0, 0), t_end_s=0.5, params=THESIS_RIG.with_overrides(I_max=0.1)),
}


@pytest.mark.parametrize("name", list(CASES))
def test_the_compiled_exchange_is_the_python_host_bit_for_bit(both, name):
    # short cases too: the compiled pair (and so the compiled exchange) is forced by "c"
    py, c, c_calls, py_calls = both(CASES[name])
    assert py_calls == 0 and c_calls > 0         # each host ran as asked
    _same(py, c)
    assert c_calls >= len(c.t)                   # every exchange went through the machine code
    if name == "thesis-falls":
        assert c.fell
    if name == "current-limited":
        assert np.abs(c.torque_nm).max() == pytest.approx(0.1 * THESIS_RIG.Km, rel=1e-12)
        assert c.summary()["current_limited"]
    if name == "derived-deadzone":
        assert np.abs(c.x[:, 0]).max() > 1e-3   # it moved
        assert (c.torque_net_nm == 0).any() and (c.torque_net_nm != 0).any()   # both sides of the dead zone


def test_the_compiled_exchange_reports_progress_as_the_python_host_does(monkeypatch):
    import pendulab.analysis.runner as runner

    cfg = CASES["derived-deadzone"].replace(t_end_s=0.5)
    got = []
    monkeypatch.setattr(runner, "report_progress", lambda done, total: got.append((done, total)))
    seen = {}
    s = session()
    try:
        for kind in ("python", "c"):
            s.callbacks = kind
            got.clear()
            run_spice_here(cfg)
            seen[kind] = list(got)
    finally:
        s.callbacks = "auto"
    assert seen["c"] == seen["python"]
    assert len(seen["c"]) >= 40 and seen["c"][-1] == (500, 500)


@pytest.mark.parametrize("kw, why", [
    (dict(alpha_ref=SquareWave(0.02, 2.0)), "a reference signal"),
    (dict(friction="coulomb"), "Coulomb friction (the array path)"),
], ids=["reference", "coulomb"])
def test_a_host_the_tracer_does_not_follow_stays_in_python(both, kw, why):
    cfg = LoopConfig(fidelity="spice", model="derived", x0=(0.02, 0, 0, 0), t_end_s=0.3, **kw)
    py, c, c_calls, _ = both(cfg)
    assert c_calls == 0, why
    _same(py, c)


def test_a_failed_compile_falls_back_to_python(both, monkeypatch):
    import pendulab.cosim.loop.lockstep as lockstep

    errors = []

    def failing(spec):
        raise RuntimeError("numba could not compile it")

    finish = CompiledHost.finish

    def record(self):
        errors.append(self.compile_error)
        return finish(self)

    monkeypatch.setattr(ex, "compile_exchange", failing)
    monkeypatch.setattr(CompiledHost, "finish", record)
    py, c, c_calls, _ = both(CASES["derived-deadzone"].replace(t_end_s=0.3))
    assert c_calls == 0 and errors[-1] == "RuntimeError: numba could not compile it"
    _same(py, c)
    assert lockstep  # the host imports the exchange module at the run, so the patch reaches it


def test_a_test_hook_keeps_the_python_host(both):
    trace = []
    _, c, c_calls, _ = both(CASES["derived-deadzone"].replace(t_end_s=0.2), trace=trace)
    assert c_calls == 0 and len(trace) == 2 * 200


def _spec(**kw):
    """A small exchange to drive the machine code by hand: the thesis's plant form with a made-up
    linear 'plant' (alpha'' = T, beta'' = 0), unit sensors on alpha only."""
    from pendulab.cosim.loop import stage as st

    plant = [0.0] * len(st.PARAMS)
    plant[st.I_B1] = 1.0
    plant[st.I_TMAX], plant[st.I_TVC] = 1e9, 1e9    # the servo amplifier's limits out of reach
    base = dict(plant=tuple(plant), derived=False, sensors=(3.0, 0.0, 0.0, 0.0), n_outputs=2, dt=1e-3,
                torque_per_v=2.0, int_gain=0.0, dither=None, deadzone=(0.5, 0.25), pull_in=1.0, noise=False,
                diverged=(10.0, 1e3), half_pi=0.5 * math.pi)
    base.update(kw)
    return ex.ExchangeSpec(**base)


def _drive(spec, points, x0=(0.0, 0.0, 0.0, 0.0), n=5, every=2):
    """Run the compiled exchange on ``points`` [(t, out, ctl)]; return the run, the held buffer, the flags."""
    dt = spec.dt
    shared = array("d", [dt, 1e-9 * dt, 0.0, 0.0, 0.0])
    run = ex.ExchangeRun(ex.compile_exchange(spec), x0, shared, n, every)
    vals = np.zeros(3)
    run.bind([vals.ctypes.data + 8 * i for i in range(3)])
    flags = []
    for p in points:
        vals[:] = p
        flags.append(run())
    return run, shared, flags


def test_the_branches_of_the_machine_code_by_hand():
    spec = _spec()
    dt = spec.dt
    # t = 0 (recorded), a point between exchanges (skipped), then exchanges 1..5
    pts = [(0.0, 0.1, 0.0), (0.4 * dt, 9.0, 0.0), (dt, 0.4, 0.0), (2 * dt, -0.3, 0.0), (3 * dt, 0.1, 0.0),
           (4 * dt, 1.0, 0.0), (5 * dt, 0.0, 0.0), (6 * dt, 0.0, 0.0)]
    run, shared, flags = _drive(spec, pts)
    rows = run.rows()
    assert run.first_row == 1 and run.accepted_points == len(pts)
    assert np.array_equal(rows[:, 0], [0.0, dt, 2 * dt, 3 * dt, 4 * dt, 5 * dt])   # 0.4 dt and 6 dt not
    T = rows[1:, 3]
    assert np.array_equal(T, 2.0 * np.array([0.4, -0.3, 0.1, 1.0, 0.0]))
    # the dead zone: T - 0.5 above 0.5, T + 0.25 below -0.25, else 0 (floathost.float_step's net)
    assert np.array_equal(rows[1:, 4], [0.8 - 0.5, -0.6 + 0.25, 0.0, 2.0 - 0.5, 0.0])
    assert flags[:2] == [0, 0] and flags[3] == ex.PROGRESS and flags[6] == ex.STOP   # k = 2; k = n = 5
    assert flags[7] == 0 and run.stopped and run.fell is None and run.k_next == 6
    assert shared[0] == 6 * dt
    assert shared[2] == 3.0 * rows[4, 6] - 0.0 * 0.0 + 0.0        # the held valpha after exchange 4
    # the plant's step is the float host's RK4 on the same rows of eq. (2.66)'s form
    from pendulab.cosim.loop.floathost import rk4_float

    def accel(a, ad, b, bd, T):  # floathost.float_accel's thesis form, A = 0, B1 = 1, B3 = 0
        return (0.0 * a + 0.0 * ad + 0.0 * b + 0.0 * bd + 1.0 * T, 0.0 * a + 0.0 * ad + 0.0 * b + 0.0 * bd + 0.0 * T)

    x = (0.0, 0.0, 0.0, 0.0)
    for i in range(1, 6):
        x = rk4_float(accel, dt)(x, rows[i, 4])
        assert rows[i, 6:10].tolist() == list(x)
    assert rows[5, 6] > 0


def test_the_machine_code_trips_the_range_limit_and_checks_falls():
    spec = _spec()
    dt = spec.dt
    run, shared, flags = _drive(spec, [(0.0, 0.0, 0.0), (dt, 0.1, 0.0), (2 * dt, 0.1, 1.5)])
    assert flags[-1] == ex.STOP and run.fell == "range_limit"
    assert run.rows().shape[0] == 3 and np.isnan(run.rows()[2, 6])   # torque recorded, not advanced
    # theta: |alpha + beta| past 90 degrees after the step
    run, _, flags = _drive(spec, [(dt, 0.0, 0.0)], x0=(1.0, 0.0, 0.6, 0.0))
    assert flags == [ex.STOP] and run.fell == "theta"
    for x0 in ((11.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, -2e3), (0.0, 0.0, math.inf, 0.0), (math.nan, 0.0, 0.0, 0.0)):
        run, _, flags = _drive(spec, [(dt, 0.0, 0.0)], x0=x0)
        assert run.fell == "diverged", x0


def test_the_machine_code_stops_when_its_rows_run_out():
    spec = _spec()
    dt = spec.dt
    shared = array("d", [dt, 1e-9 * dt, 0.0, 0.0, 0.0])
    run = ex.ExchangeRun(ex.compile_exchange(spec), (0.0,) * 4, shared, 50, 100)
    run.I[6] = 2                                                    # room for two rows
    vals = np.zeros(3)
    run.bind([vals.ctypes.data + 8 * i for i in range(3)])
    got = []
    for k in range(1, 4):
        vals[:] = (k * dt, 0.0, 0.0)
        got.append(run())
    assert got[2] == ex.OVERFLOW | ex.STOP and run.rows().shape[0] == 2


def test_an_unbound_run_is_an_error():
    run = ex.ExchangeRun(ex.compile_exchange(_spec()), (0.0,) * 4, array("d", [1e-3, 1e-12, 0.0, 0.0, 0.0]), 5, 1)
    with pytest.raises(RuntimeError, match="not bound"):
        run()
    with pytest.raises(ValueError, match="want 3 vector addresses"):
        run.bind([1, 2])
    with pytest.raises(ValueError, match="at least 1"):
        ex.ExchangeRun(run.compiled, (0.0,) * 4, array("d", [1e-3, 1e-12, 0.0, 0.0, 0.0]), 0, 1)


def test_a_process_loads_the_compiled_exchange_where_it_pays(monkeypatch):
    # loading numba and the exchange costs a fresh worker about what 25,000 exchanges save: a
    # single 10 s run stays in Python, a second one (or a 20 s one) loads it; loaded, it is used
    import sys

    import pendulab.cosim.loop.lockstep as lockstep

    monkeypatch.delitem(sys.modules, "pendulab.cosim.loop.exchange")
    monkeypatch.setattr(lockstep, "_PYTHON_EXCHANGES", [0])
    assert not lockstep._exchange_pays(10_000)
    assert lockstep._exchange_pays(10_000)                     # this process's 20,000th exchange
    monkeypatch.setattr(lockstep, "_PYTHON_EXCHANGES", [0])
    assert lockstep._exchange_pays(lockstep.EXCHANGE_LOAD_FROM)
    monkeypatch.setitem(sys.modules, "pendulab.cosim.loop.exchange", ex)
    monkeypatch.setattr(lockstep, "_PYTHON_EXCHANGES", [0])
    assert lockstep._exchange_pays(1)
