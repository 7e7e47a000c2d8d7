"""Measured characteristics: each figure from ngspice, within its thesis target."""
import json

import numpy as np
import pytest

from pendulab.analysis.characteristics import fit_differentiator, measure, measure_all
from pendulab.cli.main import main


@pytest.fixture(scope="module")
def results(runner):
    return measure_all(runner=runner)


def test_json_keys_and_thesis_targets(capsys):
    assert main(["analyze", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["schema_version"] == 1
    assert d["differentiator"]["kd_s"] == pytest.approx(0.0105, rel=0.02)
    assert d["differentiator"]["w1_rad_s"] == pytest.approx(95.9, rel=0.02)
    assert d["differentiator"]["w2_rad_s"] == pytest.approx(352, rel=0.02)
    assert d["bridge"]["diffamp_gain"] == pytest.approx(9.81, rel=0.005)
    assert isinstance(d["bridge"]["gain_v_per_deg"], float)
    assert d["deadzone"]["offset_pos_v"] == pytest.approx(0.12, abs=0.010)
    assert d["deadzone"]["offset_neg_v"] == pytest.approx(-0.08, abs=0.010)
    assert d["range_limit"]["trip_pos_deg"] == pytest.approx(45, abs=2)
    assert d["range_limit"]["trip_neg_deg"] == pytest.approx(-45, abs=2)
    from pendulab.circuits import default_design

    sized = default_design("summer").gains
    assert len(d["summer"]["gains"]) == 4
    np.testing.assert_allclose(d["summer"]["gains"], sized, rtol=0.02)


def test_differentiator_fit_recovers_a_known_response():
    f = np.logspace(-1, 4, 200)
    s = 2j * np.pi * f
    h = -0.02 * s / ((s / 50 + 1) * (s / 700 + 1))
    k, w1, w2 = fit_differentiator(f, h)
    assert (k, w1, w2) == pytest.approx((0.02, 50, 700), rel=1e-6)


def test_differentiator_fit_is_measured_not_read_from_parts(runner):
    from pendulab.circuits import Differentiator

    d = Differentiator(R1=20e3, C1=1e-6, R2=10e3, C2=100e-9)
    ch = measure("differentiator", d, runner)
    assert ch["kd_s"] == pytest.approx(0.01, rel=0.01)
    assert ch["w1_rad_s"] == pytest.approx(50, rel=0.01)
    assert ch["w2_rad_s"] == pytest.approx(1000, rel=0.01)
    assert ch["ramp_gain_s"] == pytest.approx(0.01, rel=0.01)


def test_ua741_gbw_shows_in_the_summer_bandwidth(results):
    # noise gain 1 + Rf/(R1||R2||R3||R4) with GBW 1 MHz: tens of kHz, not infinite
    bw = results["summer"]["bandwidth_hz"]
    assert 1e4 < bw < 1e6


def test_bridge_figures(results):
    b = results["bridge"]
    # R8 zeroes the bridge itself; the datasheet 741 (the default) adds its own: 1 mV of V_os times
    # the noise gain 1 + R11/R10 = 10.8, less its bias currents' share (trim step 2 takes it out)
    assert 3e-3 < abs(b["offset_v"]) < 12e-3
    # the datasheet 741 swings to within its headroom (0.72 V) of the +/-12 V rails, lightly loaded
    from pendulab.circuits.opamps import PARTS

    assert b["saturation_pos_v"] == pytest.approx(PARTS["ua741"].swing_v(12.0, 98.1e3), abs=0.1)
    assert b["linearity_error_pct"] < 1.0
    # the wiper resistance loads the diff amp: the overall slope is a few percent under K_bp*K_b
    assert 0.90 < b["gain_v_per_deg"] / (0.014529 * 9.81) < 0.97


def test_deadzone_saturation_near_one_volt(results):
    dz = results["deadzone"]
    assert 0.85 < dz["saturation_pos_v_in"] < 1.05
    assert dz["slope_pos"] == pytest.approx(1.0, rel=0.01)


def test_range_limit_hysteresis_and_switching(results):
    r = results["range_limit"]
    assert r["release_pos_deg"] < r["trip_pos_deg"]
    assert r["release_neg_deg"] > r["trip_neg_deg"]
    assert 0 < r["switching_time_s"] < 5e-3


def test_comparison_rows_are_honest(results):
    for ch in results.values():
        for c in ch.comparisons:
            limit = c.tolerance * abs(c.target) if c.tolerance_kind == "rel" else c.tolerance
            assert c.ok == (abs(c.measured - c.target) <= limit)


def test_analyze_table_and_out_dir(tmp_path, capsys):
    assert main(["analyze", "deadzone", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "offset_pos_v" in out and "target" in out
    d = json.loads((tmp_path / "deadzone.json").read_text())
    assert d["schema_version"] == 1 and len(d["table"]["x"]) == len(d["table"]["y"]) > 100
    assert (tmp_path / "deadzone_characteristic.png").stat().st_size > 1000


@pytest.mark.parametrize("argv, message", [
    (["analyze", "nosuch"], "unknown circuit 'nosuch'"),
    (["bode", "bridge"], "has no AC analysis"),
    (["bode", "nosuch"], "unknown circuit 'nosuch'"),
], ids=["unknown-analyze", "bode-no-ac", "bode-unknown"])
def test_bad_circuit_names(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_bode_figure_data_matches_ideal_transfer_function(tmp_path, mplcleanup, capsys):
    from pendulab.analysis.bode import bode
    from pendulab.circuits import default_design

    assert main(["bode", "differentiator", "--out", str(tmp_path / "fig")]) == 0
    assert (tmp_path / "fig.png").exists() and (tmp_path / "fig.svg").exists()
    data = bode("differentiator")
    fig = data.plot()
    ax_m, ax_p = fig.axes[0], fig.axes[1]
    sim, ideal = ax_m.get_lines()[0], ax_m.get_lines()[1]
    f = sim.get_xdata()
    d = default_design("differentiator")
    s = 2j * np.pi * f
    h = -d.kd_s * s / ((d.R1 * d.C1 * s + 1) * (d.R2 * d.C2 * s + 1))
    np.testing.assert_allclose(ideal.get_ydata(), 20 * np.log10(np.abs(h)), atol=1e-9)
    # the ngspice curve follows eq. (A.3) to 0.05 dB up to 1 kHz; above, the 741's 1 MHz GBW shows
    low = f <= 1e3
    np.testing.assert_allclose(sim.get_ydata()[low], 20 * np.log10(np.abs(h[low])), atol=0.05)
    assert abs(sim.get_ydata()[-1] - 20 * np.log10(np.abs(h[-1]))) > 0.05
    assert ax_m.get_ylabel() == "Magnitude (dB)" and ax_p.get_xlabel() == "Frequency (Hz)"
    breaks = sorted({ln.get_xdata()[0] for ln in ax_m.get_lines()[2:]})
    assert breaks == pytest.approx([d.w1_rad_s / (2 * np.pi), d.w2_rad_s / (2 * np.pi)])


def test_verbose_shows_ngspice_console_output(capsys):
    from pendulab.analysis.runner import set_verbose

    try:
        assert main(["--verbose", "analyze", "differentiator", "--json"]) == 0
        err = capsys.readouterr().err
        assert "--- ngspice: * differentiator" in err and "Doing analysis" in err
    finally:
        set_verbose(False)
    assert main(["analyze", "differentiator", "--json"]) == 0
    assert "Doing analysis" not in capsys.readouterr().err
