"""The dead-zone and damping studies and the describing-function prediction beside the simulation."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pendulab.cosim.studies.describing import deadzone_df, loop_response, predict_for_config, predict_limit_cycle, saturation_df
from pendulab.cosim.loop import LoopConfig, make_design
from pendulab.cosim.studies.sweeps import damping_study, deadzone_study
from pendulab.cosim.plant.thesis_model import thesis_linear_model


@pytest.fixture(scope="module")
def dz_study():
    return deadzone_study(fractions=(0.0, 0.005, 0.01, 0.05, 0.1), t_end_s=20.0)


def test_dead_zone_df_is_one_minus_saturation():
    a = np.array([0.5, 1.0, 1.5, 3.0, 100.0])
    np.testing.assert_allclose(deadzone_df(a, 1.0) + saturation_df(a, 1.0), 1.0)
    assert float(deadzone_df(0.5, 1.0)) == 0.0
    assert float(deadzone_df(2.0, 1.0)) == pytest.approx(1 - (2 / math.pi) * (math.asin(0.5) + 0.5 * math.sqrt(0.75)))
    assert np.all(np.diff(deadzone_df(np.linspace(1, 50, 100), 1.0)) > 0)   # monotone: one amplitude per N


def test_harmonic_balance_holds():
    c = LoopConfig(deadzone_fraction=0.01)
    p = predict_for_config(c)
    lin = thesis_linear_model(c.params)
    G = loop_response(lin.A, lin.B, make_design(c).K, p.omega_rad_s)[0]
    assert abs(G.imag) < 1e-9 and G.real <= -1
    assert float(deadzone_df(p.torque_amplitude_nm, p.threshold_nm)) * G.real == pytest.approx(-1.0, rel=1e-9)
    # amplitude proportional to T_f, frequency independent of it
    p10 = predict_for_config(c.replace(deadzone_fraction=0.1))
    assert p10.alpha_amplitude_deg / p.alpha_amplitude_deg == pytest.approx(10.0, rel=1e-9)
    assert p10.omega_rad_s == pytest.approx(p.omega_rad_s, rel=1e-12)


def test_no_limit_cycle_without_crossing():
    # a stable first-order loop never reaches -1 on the negative real axis
    p = predict_limit_cycle(np.array([[-1.0]]), np.array([1.0]), np.array([0.5]), 0.01)
    assert not p.exists and math.isnan(p.alpha_amplitude_deg)


# The DF assumes a sinusoid at the dead zone's input; the torque's waveform is flattened by the
# dead zone, and the DF underestimates the amplitude: 11.5 % on the thesis's loop, 10-19 % over
# the damping sweep. Tolerances: amplitude 15 % (dead zone), 20 % (damping), frequency 10 %.
def test_deadzone_study_df_beside_simulation(dz_study):
    rows = [r for r in dz_study.rows if r["deadzone_fraction"] > 0]
    for r in rows:
        assert not r["fell"]
        assert r["df_alpha_amplitude_deg"] == pytest.approx(r["sim_alpha_amplitude_deg"], rel=0.15)
        assert r["df_over_sim"] == pytest.approx(0.885, abs=0.01)
        assert r["df_frequency_hz"] == pytest.approx(r["sim_frequency_hz"], rel=0.10)
    sim = dz_study.column("sim_alpha_amplitude_deg")
    fr = dz_study.column("deadzone_fraction")
    np.testing.assert_allclose(sim[1:] / fr[1:], sim[2] / fr[2], rtol=2e-3)   # proportional to T_f
    assert sim[0] < 1e-6                                                        # no dead zone: settles
    marked = {r["deadzone_fraction"]: r["thesis_alpha_deg"] for r in dz_study.rows if r["thesis_alpha_deg"]}
    assert marked == {0.01: 2.0, 0.1: 20.0}


def test_damping_study_grows_with_b():
    s = damping_study(dampings=(0.0, 0.002, 0.004, 0.008), t_end_s=20.0)
    sim = s.column("sim_alpha_amplitude_deg")
    assert np.all(np.diff(sim) > 0)                 # Section 6.1: increases (moderately) with b
    assert sim[2] == pytest.approx(1.835, rel=0.01)  # b = 0.004 is Figure 6-2a
    np.testing.assert_allclose(s.column("df_alpha_amplitude_deg"), sim, rtol=0.20)


def test_study_files_and_plot(dz_study, tmp_path, mplcleanup):
    dz_study.to_json(tmp_path / "s.json")
    d = json.loads((tmp_path / "s.json").read_text())
    assert d["schema_version"] == 1 and d["study"] == "deadzone" and len(d["rows"]) == 5
    text = dz_study.to_csv(tmp_path / "s.csv")
    assert text.splitlines()[0].startswith("deadzone_fraction,threshold_nm,sim_alpha_amplitude_deg")
    fig = dz_study.plot()
    ax = fig.axes[0]
    labels = [ln.get_label() for ln in ax.get_lines()]
    assert {"simulated", "describing function", "thesis (Figure 6-2)"} <= set(labels)
    sim_line = ax.get_lines()[labels.index("simulated")]
    np.testing.assert_allclose(sim_line.get_xdata(), 100 * dz_study.column("deadzone_fraction"))
    np.testing.assert_allclose(sim_line.get_ydata(), dz_study.column("sim_alpha_amplitude_deg"))
    assert "Dead zone" in ax.get_xlabel()


@pytest.mark.parametrize("call, message", [
    (lambda: deadzone_study(fractions=(-0.01,)), "fractions must be"),
    (lambda: deadzone_study(fractions=()), "fractions must be"),
    (lambda: damping_study(dampings=("x",)), "dampings must be a sequence of numbers"),
    (lambda: predict_limit_cycle(np.eye(1), [1.0], [1.0], -1.0), "threshold must be"),
], ids=["negative-fraction", "empty", "not-numbers", "negative-threshold"])
def test_bad_study_input(call, message):
    with pytest.raises(ValueError, match=message):
        call()
