"""The closed loop: Figures 6-1 and 6-2, falls, divergence, batches, noise, the measured chain."""
from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from pendulab.cosim.loop import (
    CSV_COLUMNS,
    FIGURE_3_4_REFERENCE,
    CosimResult,
    NOISE_SAMPLE_S,
    LoopConfig,
    SensorNoise,
    SquareWave,
    auto_step,
    fall_check,
    make_design,
    make_friction,
    make_plant,
    rk4_step,
    sensor_voltages,
    servo_torque,
    simulate,
    simulate_batch,
)
from pendulab.cosim.plant.params import THESIS_RIG

SUMMARY_KEYS = {"alpha_amplitude_deg", "alpha_peak_deg", "catch_time_s", "theta_amplitude_deg", "peak_torque_nm",
                "fell", "settling_time_s"}


@pytest.fixture(scope="module")
def characteristics_file(tmp_path_factory):
    """The chain's characteristics measured in ngspice now, saved as `pendulab analyze --json` does
    (the error-free 741, ``ua741_ideal``: these loops must stay up without a trim)."""
    from pendulab.analysis.jsonio import write_json
    from pendulab.circuits.catalog import designs_with_opamp
    from pendulab.cosim.loop.measured import measured_characteristics

    path = tmp_path_factory.mktemp("chars") / "analysis.json"
    write_json(path, measured_characteristics(designs_with_opamp("ua741_ideal")))
    return path


# -- Figure 6-1 and 6-2: the thesis's Simulink runs -----------------------------------------------

def test_figure_6_1_settles_without_dead_zone():
    r = simulate(LoopConfig(deadzone_fraction=0.0, t_end_s=10.0))   # b = 0.004, alpha0 = 0.02 rad
    late = np.abs(np.degrees(r.x[r.t >= 5.0, 0]))
    assert not r.fell
    assert late.max() < 0.01                       # Figure 6-1: settled after 5 s
    s = r.summary()
    assert s["settling_time_s"] is not None and s["settling_time_s"] < 5.0
    # Section 5.2: "peak torque of 0.0154 Nm"; the model gives 0.01528 (within 1 %)
    assert s["peak_torque_nm"] == pytest.approx(0.0154, rel=0.01)


def test_peak_catch_and_late_cycle_are_reported_apart():
    # Figure 6-2(b)'s dead zone from a 3 deg release: the release's catch peaks far above the
    # late cycle, which the summary used to show alone
    cfgs = [LoopConfig(deadzone_fraction=0.1, t_end_s=10.0, x0=(math.radians(a), 0.0, 0.0, 0.0)) for a in (3.0, -1.0)]
    batch = simulate_batch(cfgs)
    for i, cfg in enumerate(cfgs):
        r = simulate(cfg)
        s = r.summary()
        a = np.abs(np.degrees(r.x[:, 0]))
        assert s["alpha_peak_deg"] == pytest.approx(a.max(), rel=1e-12)
        assert s["alpha_peak_deg"] >= abs(math.degrees(cfg.x0[0])) - 1e-9
        assert s["alpha_peak_deg"] >= s["alpha_amplitude_deg"]
        assert r.t[int(np.argmax(a))] == s["alpha_peak_time_s"]
        # caught: from catch_time_s on |alpha| stays within the late cycle, and not just before it
        c = s["catch_time_s"]
        assert c is not None and 0 < c <= 0.5 * r.t[-1]
        assert a[r.t >= c].max() <= s["alpha_amplitude_deg"] + 1e-12
        assert a[r.t < c].max() > s["alpha_amplitude_deg"]
        assert batch.peaks_deg()[i] == pytest.approx(s["alpha_peak_deg"], rel=1e-9)
        assert batch.summaries()[i]["alpha_peak_deg"] == pytest.approx(s["alpha_peak_deg"], rel=1e-9)
        assert "alpha peak" in repr(r)
    # the 3 deg release peaks above the 1 deg one's, and both above their late cycles
    assert batch.peaks_deg()[0] > batch.peaks_deg()[1]


def test_a_fall_has_a_peak_and_no_catch():
    r = simulate(LoopConfig(deadzone_fraction=0.0, t_end_s=5.0, gains=(0.0, 0.0, 0.0, 0.0),
                            x0=(math.radians(3.0), 0.0, 0.0, 0.0)))
    s = r.summary()
    assert s["fell"] and s["catch_time_s"] is None and s["alpha_peak_deg"] > 10.0  # theta passed 90 deg first


# The thesis reads the amplitudes off Figure 6-2 as "about +/-2" and "about +/-20" deg; the
# toolkit gets 1.835 and 18.35 deg (8 % below), so the thesis's figures are checked to 15 %
# (reading a plot) and the toolkit's own to 1 % (a regression check of this integration).
@pytest.mark.parametrize("fraction, thesis_deg, toolkit_deg", [(0.01, 2.0, 1.835), (0.1, 20.0, 18.35)],
                         ids=["fig6-2a-1pct", "fig6-2b-10pct"])
def test_figure_6_2_sustained_oscillation(fraction, thesis_deg, toolkit_deg):
    r = simulate(LoopConfig(deadzone_fraction=fraction, t_end_s=20.0))
    s = r.summary()
    assert not s["fell"] and s["settling_time_s"] is None
    assert s["alpha_amplitude_deg"] == pytest.approx(thesis_deg, rel=0.15)
    assert s["alpha_amplitude_deg"] == pytest.approx(toolkit_deg, rel=0.01)
    # sustained: the last quarter swings as far as the third
    a = np.abs(np.degrees(r.x[:, 0]))
    q3, q4 = a[(r.t >= 10) & (r.t < 15)].max(), a[r.t >= 15].max()
    assert q4 == pytest.approx(q3, rel=0.01)


def test_amplitude_proportional_to_dead_zone_on_linear_model():
    b = simulate_batch(LoopConfig(t_end_s=20.0), deadzone_fraction=[0.01, 0.1])
    amp = b.amplitudes_deg()
    assert amp[1] / amp[0] == pytest.approx(10.0, rel=1e-3)   # homogeneous loop: exact up to sampling


# default steps for the thesis's rig and poles: rk4 rho h <= 0.5 (10 ms), etd2 |pole| h <= 0.2 (20 ms)
@pytest.mark.parametrize("integrator, step", [("rk4", 0.01), ("etd2", 0.02), ("auto", 0.02)])
def test_step_default_and_convergence(integrator, step):
    c = LoopConfig(deadzone_fraction=0.01, t_end_s=20.0, integrator=integrator)
    assert auto_step([c]) == step
    coarse = simulate(c)
    assert coarse.dt_s == step and coarse.summary()["integrator"] == ("etd2" if integrator == "auto" else integrator)
    fine = simulate(c.replace(dt_s=0.002, integrator="rk4")).summary()["alpha_amplitude_deg"]
    assert coarse.summary()["alpha_amplitude_deg"] == pytest.approx(fine, rel=1e-3)


def test_reference_square_wave_holds_offset_equilibrium():
    # Figure 3-4 (b = 0): alpha_ref subtracted from alpha; the pendulum stands at theta = 0 with alpha
    # about 75 times the reference's 0.0022 rad (the base needs a steady torque against gravity)
    params = dataclasses.replace(THESIS_RIG, b=0.0)
    r = simulate(LoopConfig(deadzone_fraction=0.0, x0=(0, 0, 0, 0), alpha_ref=FIGURE_3_4_REFERENCE,
                            t_end_s=10.0, params=params))
    late = r.t > 8.0
    assert np.abs(np.degrees(r.theta[late])).max() < 0.01
    assert np.degrees(r.x[late, 0]).mean() == pytest.approx(9.436, rel=0.01)
    assert np.degrees(r.x[late, 2]).mean() == pytest.approx(-9.436, rel=0.01)


# -- falls and divergence --------------------------------------------------------------------------

def test_fall_is_a_result():
    r = simulate(LoopConfig(x0=(0.0, 0.0, 1.0, 0.0), t_end_s=5.0))
    assert r.fell and r.fell_reason == "theta"
    assert abs(r.theta[-1]) > math.pi / 2 and abs(r.theta[-2]) <= math.pi / 2
    assert r.t[-1] < 5.0
    assert r.summary()["fell"] is True and r.summary()["fall_time_s"] == pytest.approx(r.t[-1])


def test_thesis_K_on_derived_plant_falls():
    # the thesis's K leaves the derived plant unstable (0.114 +/- 1.81j): from 0.2 rad it falls
    r = simulate(LoopConfig(model="derived", design_model="thesis", friction="none", x0=(0.2, 0, 0, 0),
                            t_end_s=20.0))
    assert r.fell_reason == "theta"
    d = make_design(LoopConfig(model="derived", design_model="thesis"))
    from pendulab.cosim.plant.derived import derived_linear_model
    lin = derived_linear_model(THESIS_RIG)
    assert np.max(np.linalg.eigvals(lin.A - np.outer(lin.B, d.K)).real) == pytest.approx(0.114, abs=0.005)


def test_divergence_caught():
    r = simulate(LoopConfig(dt_s=1.0, t_end_s=5.0, integrator="rk4"))   # RK4 far beyond its stability limit
    assert r.fell_reason == "diverged" and r.t[-1] == 1.0
    # etd2 is exact on the linearised loop, but its explicit remainder (a 50 % dead zone) is not at 1 s
    r = simulate(LoopConfig(dt_s=1.0, t_end_s=5.0, deadzone_fraction=0.5, integrator="etd2"))
    assert r.fell_reason == "diverged" and r.t[-1] == 1.0


@pytest.mark.parametrize("x, expected", [
    ([0.1, 0.0, 0.1, 0.0], None),
    ([1.0, 0.0, 0.6, 0.0], "theta"),
    ([np.nan, 0.0, 0.0, 0.0], "diverged"),
    ([0.0, 2e3, 0.0, 0.0], "diverged"),
    ([50.0, 0.0, -50.0, 0.0], "diverged"),
], ids=["upright", "past-90", "nan", "rate", "angle"])
def test_fall_check(x, expected):
    assert fall_check(x) == expected


# -- batches and noise -----------------------------------------------------------------------------

def test_batch_equals_individual_runs():
    base = LoopConfig(t_end_s=4.0, noise_std=(1e-3, 1e-3, 0.02))
    b = simulate_batch(base, deadzone_fraction=[0.0, 0.01, 0.1], seed=[1, 2, 3],
                       x0=[(0.02, 0, 0, 0), (0.0, 0, 0.01, 0), (0.0, 0.0, 1.0, 0.0)])
    assert b.fell_reason == [None, None, "theta"]
    for i, c in enumerate(b.configs):
        one = simulate(c)
        part = b.result(i)
        assert part.t.shape == one.t.shape
        # the batch's matrix products (numpy) and a single run's written-out sums round differently
        np.testing.assert_allclose(part.x, one.x, rtol=1e-9, atol=1e-13)
        np.testing.assert_allclose(part.torque_nm, one.torque_nm, rtol=1e-9, atol=1e-13)
        assert part.fell_reason == one.fell_reason


def test_batch_derived_plant_matches_scalar():
    # the batch shares one step (the smallest any variant needs): fix it for the comparison
    b = simulate_batch(LoopConfig(model="derived", t_end_s=3.0, dt_s=0.005), deadzone_fraction=[0.01, 0.05],
                       params=[THESIS_RIG, dataclasses.replace(THESIS_RIG, b=0.006)])
    for i, c in enumerate(b.configs):
        # numpy and math versions of the same compiled expressions: equal to rounding
        np.testing.assert_allclose(b.result(i).x, simulate(c).x, rtol=1e-9, atol=1e-12)


def test_seeded_noise_reproducible():
    c = LoopConfig(t_end_s=3.0, noise_std=(2e-3, 2e-3, 0.05), seed=7)
    r1, r2 = simulate(c), simulate(c)
    np.testing.assert_array_equal(r1.x, r2.x)
    r3 = simulate(c.replace(seed=8))
    assert np.abs(r3.x - r1.x).max() > 1e-6
    quiet = simulate(c.replace(noise_std=(0.0, 0.0, 0.0), dt_s=r1.dt_s))
    assert np.abs(quiet.x - r1.x).max() > 1e-6


def test_sensor_voltages_draw_the_loops_noise():
    c = LoopConfig(noise_std=(1e-3, 2e-3, 0.1), seed=3, pot_gain_error=0.05, alpha_ref=SquareWave(0.01, 2.0))
    rng = np.random.default_rng(3)
    x = np.array([0.1, 0.2, 0.03, 0.0])
    v = sensor_voltages(c, x, 0.5, rng)
    n = np.random.default_rng(3).standard_normal(3) * np.array(c.noise_std)
    p = THESIS_RIG
    assert v["alpha_v"] == pytest.approx(p.Kp * 1.05 * 0.1 - p.Kp * 0.01 + n[0])
    assert v["tach_v"] == pytest.approx(p.Kt * 0.2 + n[1])
    assert v["beta_deg"] == pytest.approx(math.degrees(0.03) + n[2])
    # the engine's chunked draws give the same sequence as one draw of 3 per step
    g1, g2 = np.random.default_rng(5), np.random.default_rng(5)
    chunk = g1.standard_normal((4, 3))
    np.testing.assert_array_equal(chunk, np.array([g2.standard_normal(3) for _ in range(4)]))
    # explicit noise values override the generator
    v = sensor_voltages(c, x, 0.5, rng, noise=(0.1, 0.2, 0.3))
    assert v["tach_v"] == pytest.approx(p.Kt * 0.2 + 0.2)


STD = np.array([1e-3, 2e-3, 0.1])


def _draws(seed, n):
    g = np.random.default_rng(seed)
    return np.array([g.standard_normal(3) for _ in range(n)]) * STD   # as sensor_voltages draws them


@pytest.mark.parametrize("h, chunk", [(1e-3, 7), (2e-2, 3), (2.5e-4, 5), (1.5e-3, 4)],
                         ids=["1ms", "20ms", "0.25ms", "1.5ms"])
def test_sensor_noise_is_one_process_whatever_the_step(h, chunk):
    noise = SensorNoise([5], [STD], h, chunk_steps=chunk)
    d = _draws(5, 1000)

    def integral(t):            # of the 1 ms sample-and-hold process
        j = int(math.floor(t / NOISE_SAMPLE_S + 1e-9))
        return d[:j].sum(axis=0) * NOISE_SAMPLE_S + (t - j * NOISE_SAMPLE_S) * d[j]

    for i in range(40):
        want = (integral((i + 1) * h) - integral(i * h)) / h
        np.testing.assert_allclose(next(noise), want, rtol=1e-9, atol=1e-15)


def test_sensor_noise_batch_rows_are_the_single_runs():
    both = SensorNoise([5, 6], [STD, 2 * STD], 2e-2, chunk_steps=3)
    one = SensorNoise([6], [2 * STD], 2e-2, chunk_steps=5)
    for _ in range(10):
        na, nt, nb = next(both)
        np.testing.assert_allclose([na[1], nt[1], nb[1]], next(one), rtol=1e-12)


def test_sensor_noise_drawn_ahead_is_the_noise_drawn_as_needed(monkeypatch):
    # the generators are called for many chunks at once; a generator's normals are one sequence
    # however many are drawn a call, so every mean is the same, bit for bit
    from pendulab.cosim.loop import noise as noise_mod

    def means(ahead):
        monkeypatch.setattr(noise_mod, "AHEAD_FLOATS", ahead)
        n = SensorNoise([5, 6, 7], [STD, 2 * STD, STD], 5e-4, chunk_steps=9)
        return np.concatenate([n.take(50), n.take(333), n.take(1)], axis=1)

    as_needed = means(3)
    np.testing.assert_array_equal(means(1 << 18), as_needed)
    np.testing.assert_array_equal(means(100), as_needed)


@pytest.mark.parametrize("integrator", ["etd2", "rk4"])
def test_noisy_runs_step_at_the_noise_sample_period(integrator):
    c = LoopConfig(t_end_s=6.0, noise_std=(5e-3, 5e-3, 0.05), seed=4, integrator=integrator)
    assert auto_step([c]) == NOISE_SAMPLE_S and auto_step([c.replace(noise_std=(0, 0, 0))]) > NOISE_SAMPLE_S
    r = simulate(c)
    fine = simulate(c.replace(dt_s=1e-4, integrator="rk4"))
    # the same noise at both steps: the trajectories agree (seen: 1e-4 deg rk4, 8e-4 deg etd2)
    np.testing.assert_allclose(np.degrees(r.x[:, [0, 2]]), np.degrees(fine.x[::10, [0, 2]]), rtol=0, atol=5e-3)


def test_helpers_for_the_lockstep_loop():
    c = LoopConfig(model="derived", friction="deadzone", deadzone_fraction=0.01)
    plant = make_plant(c)
    fr = make_friction(c)
    assert fr.threshold_pos == pytest.approx(0.01 * 0.0306)
    assert servo_torque(c, 1.0) == pytest.approx(THESIS_RIG.Ka * THESIS_RIG.Km)
    x = np.array([0.02, 0.0, 0.0, 0.0])
    x1 = rk4_step(plant.rhs, x, 0.0, 1e-3)
    assert x1.shape == (4,) and x1[1] > 0        # gravity on the base: alpha accelerates away
    # rk4 on x' = -x over 1 s in 10 steps: exp(-1) to 4th order
    y = np.array([1.0, 0, 0, 0])
    for _ in range(10):
        y = rk4_step(lambda s, T: -s, y, 0.0, 0.1)
    assert y[0] == pytest.approx(math.exp(-1), rel=1e-5)


def test_from_arrays_and_files(tmp_path):
    r = simulate(LoopConfig(t_end_s=1.0))
    again = CosimResult.from_arrays(r.config, r.t, r.x, r.torque_nm, r.torque_net_nm, r.servo_v, False, None,
                                    dt_s=r.dt_s)
    assert again.summary() == r.summary()
    s = r.summary()
    assert SUMMARY_KEYS <= set(s)
    r.to_csv(tmp_path / "c.csv")
    data = np.genfromtxt(tmp_path / "c.csv", delimiter=",", names=True)
    assert data.dtype.names == CSV_COLUMNS
    np.testing.assert_allclose(data["alpha_rad"], r.x[:, 0], rtol=1e-8)
    r.to_json(tmp_path / "c.json")
    d = json.loads((tmp_path / "c.json").read_text())
    assert d["schema_version"] == 1 and SUMMARY_KEYS <= set(d)
    with pytest.raises(ValueError, match="x must have shape"):
        CosimResult.from_arrays(r.config, r.t, r.x[:-1], r.torque_nm, r.torque_net_nm, r.servo_v, False, None)
    with pytest.raises(ValueError, match="disagree"):
        CosimResult.from_arrays(r.config, r.t, r.x, r.torque_nm, r.torque_net_nm, r.servo_v, True, None)


# -- measured ----------------------------------------------------------------------------------------

def test_measured_from_saved_json(characteristics_file):
    from pendulab.analysis.jsonio import read_json
    from pendulab.cosim.controller.calibrate import calibrated_params
    from pendulab.cosim.loop import make_chain

    # K_sys calibrated to the measured bridge and differentiator (pendulab.cosim.controller.calibrate), as the chain is built
    params = calibrated_params(THESIS_RIG, read_json(characteristics_file))
    c = LoopConfig(fidelity="measured", characteristics=str(characteristics_file), deadzone_fraction=0.0,
                   t_end_s=6.0, params=params)
    r = simulate(c)
    # auto_step: etd2 at 20 ms (it integrates the coupled filter modes, -333 and -163 1/s, exactly);
    # rk4 at 5 ms (they are well damped and inside its stability region). tests/test_measured_step.py
    # shows neither result depends on the step
    assert not r.fell and r.dt_s == 0.02
    assert simulate(c.replace(integrator="rk4")).dt_s == 5e-3
    assert r.summary()["settling_time_s"] is not None
    chain = make_chain(c)
    d = make_design(c)
    # calibrated: the chain implements K up to the range limit's divider and the summer's trim
    np.testing.assert_allclose(chain.effective_K(d.kz_sys, params) / d.K,
                               chain.enabled_gain * np.array(chain.summer_ratios), rtol=1e-9)
    # uncalibrated, the bridge's ~6 % low slope leaves K_beta short: the slow mode drifts away
    plain = c.replace(params=THESIS_RIG)
    ratio = make_chain(plain).effective_K(make_design(plain).kz_sys) / make_design(plain).K
    assert ratio[2] / ratio[0] == pytest.approx(chain.bridge_gain_v_per_deg / (0.014529 * 9.8147), rel=1e-6)
    assert simulate(plain.replace(t_end_s=10.0)).fell
    # without the inverter on the summer's beta_dot input the design falls at once
    wired = simulate(c.replace(beta_dot_as_wired=True, t_end_s=3.0))
    assert wired.fell and wired.t[-1] < 1.5


def test_measured_range_limit_trips(characteristics_file):
    c = LoopConfig(fidelity="measured", characteristics=str(characteristics_file), x0=(0.9, 0, -0.9, 0),
                   t_end_s=1.0)
    r = simulate(c)
    assert r.fell_reason == "range_limit" and r.t[-1] == 0.0


def test_measured_batch_equals_individual(characteristics_file):
    c = LoopConfig(fidelity="measured", characteristics=str(characteristics_file), t_end_s=1.0)
    b = simulate_batch(c, deadzone_fraction=[0.0, 0.01])
    for i, ci in enumerate(b.configs):
        np.testing.assert_allclose(b.result(i).x, simulate(ci).x, rtol=1e-10, atol=1e-14)


# -- bad input ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, message", [
    ({"fidelity": "exact"}, "fidelity must be one of ideal, measured, spice"),
    ({"model": "cart"}, "model must be one of thesis, derived"),
    ({"friction": "viscous"}, "friction must be one of"),
    ({"deadzone_fraction": -0.01}, "deadzone_fraction must be a non-negative"),
    ({"x0": (0.0, 0.0, 0.0)}, "x0 must be 4 finite numbers"),
    ({"x0": (math.nan, 0, 0, 0)}, "x0 must be 4 finite numbers"),
    ({"t_end_s": 0.0}, "t_end_s must be a positive"),
    ({"dt_s": -1e-3}, "dt_s must be a positive"),
    ({"dt_s": 20.0}, "dt_s must not exceed t_end_s"),
    ({"noise_std": (0.0, -1.0, 0.0)}, "noise_std must be 3 non-negative"),
    ({"seed": -1}, "seed must be a non-negative integer"),
    ({"pot_gain_error": -1.0}, "pot_gain_error must be a fraction above -1"),
    ({"params": {"b": 0}}, "params must be a RigParams"),
    ({"poles": (-2 + 1j, -2, -10, -10)}, "closed under complex conjugation"),
    ({"compensator": "yes"}, "compensator must be True or False"),
    ({"characteristics": 5}, "characteristics must be a path"),
    ({"alpha_ref": 0.01}, "alpha_ref must be a SquareWave"),
    ({"design_model": "cart"}, "design_model must be one of"),
], ids=["fidelity", "model", "friction", "fraction", "x0-len", "x0-nan", "t_end", "dt-neg", "dt-big",
        "noise", "seed", "gain-error", "params", "poles", "compensator", "characteristics", "ref", "design-model"])
def test_bad_config(kwargs, message):
    with pytest.raises(ValueError, match=message):
        LoopConfig(**kwargs)


@pytest.mark.parametrize("call, message", [
    (lambda: simulate_batch([]), "at least one run"),
    (lambda: simulate_batch(LoopConfig(), deadzone_fraction=[0.1], seed=[1, 2]), "one length"),
    (lambda: simulate_batch([LoopConfig(), LoopConfig(model="derived")]), "must share model"),
    (lambda: simulate_batch(LoopConfig(), bogus=[1]), "unknown LoopConfig field"),
    (lambda: simulate("config"), "config must be a LoopConfig"),
    (lambda: SquareWave(0.01, 0.0), "period_s must be a positive"),
], ids=["empty", "lengths", "shared", "unknown-field", "not-config", "square-period"])
def test_bad_calls(call, message):
    with pytest.raises(ValueError, match=message):
        call()


# -- one configuration: the groups and the variants (issue 23 item 5) -------------------------------

def test_every_field_is_in_one_group():
    import dataclasses

    from pendulab.cosim.loop.loopconfig import FIELD_GROUPS

    names = [n for g in FIELD_GROUPS.values() for n in g]
    assert sorted(names) == sorted(f.name for f in dataclasses.fields(LoopConfig))
    assert len(names) == len(set(names)) and list(FIELD_GROUPS) == ["rig", "controller", "disturbances", "solver"]


@pytest.mark.parametrize("column, message", [
    ({"deadzone_fraction": [0.01, -0.5]}, "deadzone_fraction must be a non-negative"),
    ({"x0": [(0.0, 0, 0, 0), (0.0, 0.0)]}, "x0 must be 4 finite numbers"),
    ({"seed": [1, -2]}, "seed must be a non-negative integer"),
    ({"dt_s": [0.001, 20.0]}, "dt_s must not exceed t_end_s"),            # checked against base's t_end_s
    ({"t_end_s": [10.0, 1e-4], "dt_s": [1e-3, 1e-3]}, "dt_s must not exceed t_end_s"),  # and together
    ({"integrator": ["rk4", "etd2"]}, "does not take friction 'coulomb'"),
    ({"gains": [None, (1.0, 2.0)]}, "gains must be None or 4 finite gains"),
], ids=["fraction", "x0", "seed", "dt", "dt-with-t_end", "etd2-coulomb", "gains"])
def test_batch_variants_are_validated_as_replace_validates(column, message):
    base = LoopConfig(friction="coulomb") if "integrator" in column else LoopConfig()
    n = len(next(iter(column.values())))
    with pytest.raises(ValueError, match=message):
        LoopConfig.variants(base, column, n)
    with pytest.raises(ValueError, match=message):   # the same as building the bad one alone
        base.replace(**{k: v[-1] for k, v in column.items()})


def test_batch_variants_equal_replace():
    base = LoopConfig(t_end_s=2.0)
    columns = {"deadzone_fraction": np.array([0.0, 0.02]), "x0": np.array([[0.01, 0, 0, 0], [0.02, 0, 0.1, 0]]),
               "seed": [3, np.int64(4)], "noise_std": [[0.0, 0.0, 0.0], (1e-3, 0, 0)]}
    got = LoopConfig.variants(base, columns, 2)
    for i, c in enumerate(got):
        want = base.replace(**{k: (v[i].tolist() if isinstance(v[i], np.ndarray) else v[i])
                               for k, v in columns.items()})
        assert c == want and type(c.seed) is int and type(c.deadzone_fraction) is float
