"""ngspice in lock step with the Python plant: the callback facts, and the spice fidelity."""
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from pendulab.analysis.ngspice import SimulationError
from pendulab.cosim.loop.lockstep import LockStep, run_lockstep, run_spice_here

RC = """lock-step rc
VIN in 0 external
R1 in out 1k
C1 out 0 1u
.tran 1m 0.05 0 1m
.end
"""


def _feedback(k, t, out):
    return {"vin": 1.0 - out["out"]}


class Recording(LockStep):
    """LockStep that also records every external-source request."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.requests = []

    def vsrc(self, name, t):
        self.requests.append((name, t))
        return super().vsrc(name, t)


def _run_host(host, deck=RC):
    from pendulab.analysis.ngspice import session

    s = session()
    s.attach(host)
    try:
        s.load(deck)
        s.command("run")
        err = s.host_error
    finally:
        s.attach(None)
        s.reset()
    return err


def test_external_source_is_asked_by_lower_case_name_many_times_per_point():
    host = Recording({"vin": 1.0}, ["out"], _feedback, 1e-3)
    assert _run_host(host) is None
    names = {n for n, _ in host.requests}
    assert names == {"vin"}                       # VIN in the deck, "vin" in the callback
    assert any(t == 0.0 for _, t in host.requests)  # the operating point asks too
    assert len(host.requests) > 1.5 * host.accepted_points


def test_each_exchange_time_is_landed_exactly():
    tr = run_lockstep(RC, {"vin": 1.0}, ["out"], _feedback, 1e-3, 0.05)
    assert tr.exchanges == 50
    np.testing.assert_allclose(tr.t[1:], np.arange(1, len(tr.t)) * 1e-3, rtol=0, atol=1e-12)
    assert tr.accepted_points > tr.exchanges  # ngspice's own points in between are not exchanges


def test_rejected_step_is_redone_asks_earlier_times_and_is_not_seen_by_the_host():
    host = Recording({"vin": 1.0}, ["out"], _feedback, 1e-3, reject=lambda t: abs(t - 0.02) < 1e-9)
    assert _run_host(host) is None
    assert host.rejected_by_host == 1
    times = [t for _, t in host.requests]
    assert any(b < a for a, b in zip(times, times[1:]))  # a time earlier than one already asked
    plain = run_lockstep(RC, {"vin": 1.0}, ["out"], _feedback, 1e-3, 0.05)
    np.testing.assert_allclose(np.array(host.values)[:, 0], plain.outputs[:, 0], atol=1e-5)
    np.testing.assert_allclose(host.times, plain.t, atol=1e-15)


def test_exception_in_a_callback_halts_the_run_and_is_raised_afterwards():
    def step(k, t, out):
        if k == 7:
            raise ZeroDivisionError("host failed at exchange 7")
        return {"vin": 1.0}

    host = LockStep({"vin": 1.0}, ["out"], step, 1e-3)
    with pytest.raises(ZeroDivisionError, match="exchange 7"):
        run_lockstep(RC, {"vin": 1.0}, ["out"], step, 1e-3, 0.05)
    err = _run_host(host)
    assert isinstance(err, ZeroDivisionError)
    assert host.k_next == 7 and host.times[-1] < 0.0075  # stopped there, not carried on to 50 ms


def test_unknown_output_vector_is_a_clear_error():
    with pytest.raises(KeyError, match="no vector nosuch"):
        run_lockstep(RC, {"vin": 1.0}, ["nosuch"], _feedback, 1e-3, 0.05)


def test_aborted_lock_step_run_reports_ngspice():
    deck = RC.replace(".tran 1m 0.05 0 1m", ".tran 1m 0.05 0 1m\n.options itl4=1 reltol=1e-14 abstol=1e-30 "
                      "vntol=1e-30 chgtol=1e-30 trtol=1e-6")
    deck = deck.replace("C1 out 0 1u", "C1 out 0 1u\nS1 out 0 out 0 sw1\n.model sw1 sw(vt=0.3 vh=0 ron=1e-6 roff=1e12)")
    with pytest.raises(SimulationError, match="(?i)timestep too small|aborted"):
        run_lockstep(deck, {"vin": 1.0}, ["out"], _feedback, 1e-3, 0.05)


def test_dc_valued_external_source_crashes_ngspice_39():
    code = textwrap.dedent("""
        from pendulab.analysis.ngspice import session
        s = session()
        s.load('''crash\\nVIN in 0 dc 0 external\\nR1 in 0 1k\\n.tran 1m 10m\\n.end\\n''')
        s.command("run")
        print("SURVIVED")
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                       env={**os.environ})
    assert r.returncode != 0 and "SURVIVED" not in r.stdout


# -- the spice fidelity ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def calibrated(error_free):
    from pendulab.analysis.characteristics import measure_all
    from pendulab.cosim.controller.calibrate import calibrated_params
    from pendulab.cosim.plant.params import THESIS_RIG

    ch = measure_all(["bridge", "differentiator"], designs=error_free)
    return calibrated_params(THESIS_RIG, ch)


def test_spice_and_measured_agree_on_a_case_that_settles(calibrated, error_free):
    from pendulab.cosim.loop import LoopConfig, simulate

    cfg = LoopConfig(fidelity="measured", model="thesis", friction="none", t_end_s=6.0, params=calibrated,
                     circuits=error_free)
    meas = simulate(cfg)
    spice = run_spice_here(cfg.replace(fidelity="spice"))
    assert not meas.fell and not spice.fell
    assert meas.summary()["settling_time_s"] is not None and spice.summary()["settling_time_s"] is not None
    a_m = meas.x[:, 0]
    a_s = np.interp(meas.t, spice.t, spice.x[:, 0])
    assert np.abs(a_s - a_m).max() <= 0.05 * np.abs(a_m).max()
    assert spice.summary()["peak_torque_nm"] == pytest.approx(meas.summary()["peak_torque_nm"], rel=0.05)


def test_spice_applies_coulomb_friction_once(calibrated, characteristics, error_free):
    # the Coulomb friction's array path advanced the plant on the net torque and netted it again
    # inside its RK4 stages: the friction counted twice (alpha's limit cycle 6.5 deg in the lock
    # step against 3.2 deg in the measured loop on this case)
    from pendulab.cosim.loop import LoopConfig, simulate

    cfg = LoopConfig(model="derived", friction="coulomb", x0=(0.02, 0, 0, 0), t_end_s=3.0,
                     characteristics=characteristics, params=calibrated, circuits=error_free)
    spice = run_spice_here(cfg.replace(fidelity="spice"))
    meas = simulate(cfg.replace(fidelity="measured", integrator="rk4", dt_s=1e-3))
    assert not spice.fell and not meas.fell
    assert spice.summary()["alpha_amplitude_deg"] == pytest.approx(meas.summary()["alpha_amplitude_deg"], rel=0.02)


def test_spice_and_measured_see_the_same_noise(calibrated, error_free):
    # one noise process (pendulab.cosim.loop.SensorNoise): a sample per sensor every 1 ms, which is the
    # lock-step exchange and the measured loop's step when noisy; with a dead zone the noise dithers
    from pendulab.cosim.loop import LoopConfig, simulate

    cfg = LoopConfig(fidelity="measured", model="thesis", friction="deadzone", deadzone_fraction=0.01,
                     t_end_s=6.0, params=calibrated, noise_std=(0.01, 0.01, 0.05), seed=4, circuits=error_free)
    meas = simulate(cfg)
    spice = run_spice_here(cfg.replace(fidelity="spice"))
    assert meas.dt_s == spice.dt_s == 1e-3
    assert not meas.fell and not spice.fell
    quiet = simulate(cfg.replace(noise_std=(0.0, 0.0, 0.0)))
    a_m, a_s, a_q = (r.summary()["alpha_amplitude_deg"] for r in (meas, spice, quiet))
    # seen: 17.128 and 17.124 deg; 2.27 deg without noise; the largest alpha difference 0.65 deg,
    # against 15 deg between two seeds
    assert a_s == pytest.approx(a_m, rel=0.02)
    assert a_m > 2 * a_q                        # the noise matters, so the agreement says something
    peak = np.abs(meas.x[:, 0]).max()
    assert np.abs(spice.x[:, 0] - meas.x[: len(spice.x), 0]).max() < 0.1 * peak
    other = simulate(cfg.replace(seed=5))
    assert np.abs(other.x[:, 0] - meas.x[:, 0]).max() > 0.5 * peak


def test_plant_is_not_advanced_on_a_rejected_step(calibrated):
    from pendulab.cosim.loop import LoopConfig

    cfg = LoopConfig(fidelity="spice", model="thesis", friction="none", t_end_s=0.5, params=calibrated)
    advances, advances_rej = [], []
    plain = run_spice_here(cfg, trace=advances)
    rej = run_spice_here(cfg, reject=lambda t: 0.1 < t < 0.2, trace=advances_rej)
    ks = [k for k, _ in advances_rej]
    assert ks == sorted(set(ks)) == [k for k, _ in advances]   # each exchange advanced once, in order
    # the redone steps change ngspice's own integration path a little, not the exchange schedule
    scale = np.abs(plain.x).max(axis=0)
    assert (np.abs(rej.x - plain.x) <= 0.02 * scale).all()


def test_uncalibrated_thesis_chain_falls_because_the_bridge_reads_low():
    from pendulab.cosim.loop import LoopConfig

    r = run_spice_here(LoopConfig(fidelity="spice", model="thesis", friction="none", t_end_s=4.0))
    assert r.fell and r.summary()["fell_reason"] in ("range_limit", "theta")


def test_buffered_bridge_balances_with_the_thesis_gains(error_free):
    from pendulab.circuits import Bridge
    from pendulab.circuits.models import OpAmp
    from pendulab.cosim.loop import LoopConfig

    circuits = {**error_free, "bridge": Bridge(buffered=True, opamp=OpAmp("ua741_ideal")).balanced()}
    r = run_spice_here(LoopConfig(fidelity="spice", model="thesis", friction="none", t_end_s=6.0,
                                  circuits=circuits))
    assert not r.fell and r.summary()["settling_time_s"] is not None


@pytest.mark.parametrize("model", ["derived", "thesis"])
def test_the_float_plant_step_is_the_array_rk4_step(model):
    from pendulab.cosim.loop import LoopConfig, make_friction, make_plant, rk4_step
    from pendulab.cosim.loop.floathost import float_step

    config = LoopConfig(model=model, friction="deadzone", deadzone_fraction=0.05)
    plant, friction = make_plant(config), make_friction(config)
    step, net = float_step(config, friction, 1e-3)
    rng = np.random.default_rng(2)
    for _ in range(20):
        x, T = rng.normal(scale=0.3, size=4), float(rng.normal(scale=0.01))
        ref = rk4_step(lambda x, T: plant.rhs(x, friction.net_torque(T, x, plant)), x, T, 1e-3)
        assert net(T) == float(friction.net_torque(T, x, plant))
        np.testing.assert_allclose(step(x, net(T)), ref, rtol=1e-12, atol=1e-15)


def test_the_float_sensors_and_fall_check_are_the_loops_own():
    # the lock-step host's per-exchange work on floats gives the array functions' numbers exactly
    from pendulab.cosim.loop import LoopConfig
    from pendulab.cosim.loop.blocks import fall_check, sensor_voltages
    from pendulab.cosim.loop.loopconfig import SquareWave
    from pendulab.cosim.loop.floathost import float_fall, float_sensors

    config = LoopConfig(pot_gain_error=0.03, tach_gain_error=-0.02, beta_pot_gain_error=0.01,
                        alpha_ref=SquareWave(0.05, 2.0))
    sources = float_sensors(config)
    rng = np.random.default_rng(3)
    for _ in range(50):
        x, t, n = rng.normal(scale=0.5, size=4), float(rng.uniform(0, 5)), rng.normal(scale=0.01, size=3)
        ref = sensor_voltages(config, x, t, noise=n)
        got = sources(tuple(float(v) for v in x), t, tuple(float(v) for v in n))
        assert (got["valpha"], got["vtach"], got["vbeta"]) == \
            (float(ref["alpha_v"]), float(ref["tach_v"]), float(ref["beta_deg"]))
    states = [rng.normal(scale=s, size=4) for s in (0.1, 1.0, 3.0, 30.0, 300.0) for _ in range(40)]
    states += [np.array([np.nan, 0, 0, 0]), np.array([0, np.inf, 0, 0]), np.array([1.0, 0, 0.6, 0])]
    for x in states:
        assert float_fall(tuple(float(v) for v in x)) == fall_check(x)


def test_sync_callback_is_registered_only_for_a_lock_step_host():
    # a session that never runs a lock step (a Monte Carlo worker) must not pay ngspice's two
    # GetSyncData callbacks a time step (the range limit's bench: 17 % of its CPU); a short lock
    # step gets the Python pair (compiling the C pair, pendulab.analysis.ccallbacks, would not repay)
    code = textwrap.dedent("""
        from pendulab.analysis.ngspice import session
        from pendulab.cosim.loop.lockstep import run_lockstep
        s = session()
        deck = '''rc\\nV1 in 0 pulse(0 1 0 1m 1m 5m 10m)\\nR1 in out 1k\\nC1 out 0 1u\\n.tran 0.1m 20m\\n.end\\n'''
        s.simulate(deck)
        print(s._registered)
        tr = run_lockstep('''rc\\nVIN in 0 external\\nR1 in out 1k\\nC1 out 0 1u\\n.tran 1m 0.02 0 1m\\n.end\\n''',
                          {"vin": 1.0}, ["out"], lambda k, t, out: {"vin": 1.0}, 1e-3, 0.02)
        print(s._registered, tr.exchanges)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["None", "python", "20"]
