"""Identification from bench recordings (issue 14): synthetic recordings with known parameters,
a recording of another model structure, bad files, and the command end to end."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pendulab.cli import main
from pendulab.cosim.config import THESIS_CONFIG
from pendulab.cosim.identify import (Estimate, FitRefused, Recording, RecordingError, fit_ramp, fit_step,
                                     fit_swing, identification_study, read_recording, simulate_ramp,
                                     simulate_step, simulate_swing)
from pendulab.cosim.plant.params import THESIS_RIG


@pytest.fixture
def mplcleanup():
    import matplotlib.pyplot as plt

    yield
    plt.close("all")


# -- the swing: b within 5 %, the model's structure confirmed --------------------------------------

SWING_CASES = [
    ({"rate_hz": 100.0}, 0.004),
    ({"rate_hz": 1000.0, "offset_v": 3.7, "noise_v": 2e-3}, 0.004),
    ({"rate_hz": 10000.0, "t0_s": 812.25, "drop": 0.02, "repeat": 0.02}, 0.004),
    ({"rate_hz": 500.0, "b": 0.0008, "t_end_s": 10.0, "hold_s": 0.0}, 0.0008),   # a long ring-down
]


@pytest.mark.parametrize("kwargs, b_true", SWING_CASES, ids=["100Hz", "1kHz-offset-noise", "10kHz-dropped-t0",
                                                             "light-damping"])
def test_swing_identifies_b(kwargs, b_true):
    r = fit_swing(simulate_swing(seed=7, **kwargs))
    assert abs(r.b.value / b_true - 1) < 0.05
    assert r.b.ci_low < r.b.value < r.b.ci_high
    assert abs(r.inertia.value / THESIS_RIG.pivot_inertia - 1) < 0.02
    assert r.joint_model == "viscous" and r.structure_ok and not r.flags


@pytest.mark.parametrize("b_true, tau_true", [(0.004, 0.001), (0.001, 0.0005)], ids=["thesis-b", "light-b"])
def test_swing_with_joint_coulomb_friction_is_flagged(b_true, tau_true):
    rec = simulate_swing(seed=2, b=b_true, tau_c_nm=tau_true, t_end_s=8.0)  # not the thesis's viscous hinge
    wrong = fit_swing(rec, joint="viscous")
    assert not wrong.structure_ok
    assert any("not white" in f for f in wrong.flags)
    auto = fit_swing(rec)  # auto: the nested comparison picks the Coulomb term
    assert auto.joint_model == "coulomb" and auto.coulomb_f_p < 1e-3
    assert auto.tau_c is not None and auto.tau_c.value > 0
    assert any("Coulomb friction in the joint" in f for f in auto.flags)
    if b_true == 0.001:
        # with a few swings the two friction terms separate (at the thesis's zeta = 0.8 they barely do:
        # one decay, and the interval on tau_c says so)
        assert abs(auto.b.value / b_true - 1) < 0.05 and abs(auto.tau_c.value / tau_true - 1) < 0.05
        assert auto.structure_ok


def test_swing_result_forms(mplcleanup):
    r = fit_swing(simulate_swing(seed=1))
    d = r.to_dict()
    assert d["estimates"]["b"]["ci95"][0] < d["estimates"]["b"]["value"] < d["estimates"]["b"]["ci95"][1]
    assert "[friction]" in r.toml() and f"b = {r.b.value:.4g}" in r.toml()
    assert "swing experiment" in r.text()
    fig = r.plot()
    top, bottom = fig.axes
    assert [ln.get_label() for ln in top.lines] == ["recording", "model"]
    np.testing.assert_allclose(bottom.lines[0].get_ydata(), r.y_v - r.fit_v)


# -- the ramp and the step: the dead zone within 5 mV ------------------------------------------------

RAMP_CASES = [
    ({"rate_hz": 100.0}, (0.12, -0.08)),
    ({"rate_hz": 10000.0, "t0_s": 41.0, "drop": 0.02, "repeat": 0.02, "tach_offset_v": -0.03}, (0.12, -0.08)),
    ({"rate_hz": 500.0, "threshold_pos_v": 0.10, "threshold_neg_v": -0.06, "alpha_offset_v": 2.0}, (0.10, -0.06)),
]


@pytest.mark.parametrize("kwargs, thresholds", RAMP_CASES, ids=["100Hz", "10kHz-dropped-t0-offset", "other-rig"])
def test_ramp_identifies_the_dead_zone(kwargs, thresholds):
    r = fit_ramp(simulate_ramp(seed=5, **kwargs))
    assert abs(r["threshold_pos_v"].value - thresholds[0]) < 0.005
    assert abs(r["threshold_neg_v"].value - thresholds[1]) < 0.005
    k = THESIS_RIG.Ka * THESIS_RIG.Km
    assert abs(r["Tf"].value - k * (thresholds[0] - thresholds[1]) / 2) < 0.005 * k
    assert r.fit.asymmetry_p < 1e-6  # asymmetric, and the fit says so
    # without stiction the base breaks away at the sliding levels
    assert abs(r["breakaway_pos_v"].value - thresholds[0]) < 0.005
    assert abs(r["breakaway_neg_v"].value - thresholds[1]) < 0.005
    assert not any("breaks away" in f for f in r.flags)
    assert r.structure_ok
    assert "[motor]" in r.toml()


def test_ramp_thresholds_are_the_kinetic_levels_when_breakaway_is_higher():
    # stiction above the sliding level: the dead zone the loop's model uses is the sliding level
    r = fit_ramp(simulate_ramp(seed=2, static_pos_v=0.15, static_neg_v=-0.10))
    assert abs(r["threshold_pos_v"].value - 0.12) < 0.005
    assert abs(r["threshold_neg_v"].value + 0.08) < 0.005
    # and the break-away levels from the starts out of rest
    assert abs(r["breakaway_pos_v"].value - 0.15) < 0.005
    assert abs(r["breakaway_neg_v"].value + 0.10) < 0.005
    assert sum("breaks away" in f for f in r.flags) == 2


def test_ramp_a5_thresholds_give_the_asymmetric_switch():
    r = fit_ramp(simulate_ramp(seed=9, rate_hz=1000.0))
    assert "asymmetric = true" in r.toml()


def test_step_checks_torque_per_volt_over_inertia():
    inertia = THESIS_RIG.I + THESIS_RIG.M * THESIS_RIG.R**2
    want = THESIS_RIG.Ka * THESIS_RIG.Km / inertia
    r = fit_step(simulate_step(seed=4))
    assert abs(r["ka_km_over_inertia"].value / want - 1) < 0.01 and not r.flags
    off = fit_step(simulate_step(seed=4, ka_km_scale=1.1))   # the amplifier gives 10 % more than the config says
    assert abs(off["ka_km_over_inertia"].value / want - 1.1) < 0.01
    assert any("K_a K_m / (I + M R^2)" in f for f in off.flags)


# -- refusals ----------------------------------------------------------------------------------------

def test_refusals_name_what_is_wrong():
    t = np.arange(0, 0.2, 1e-3)
    with pytest.raises(FitRefused, match="too short for the swing"):
        fit_swing(Recording.from_arrays(t, beta_pot_v=np.sin(t), source="short.csv"))
    t = np.arange(0, 5, 1e-3)
    with pytest.raises(FitRefused, match="no swing in column beta_pot_v"):
        fit_swing(Recording.from_arrays(t, beta_pot_v=2.5 + 1e-3 * np.random.default_rng(0).normal(size=t.size)))
    rec = simulate_swing(seed=0, angle0_deg=40.0)
    y = np.minimum(rec.column("beta_pot_v"), 2.5 + 0.2)  # an input clipped at 2.7 V
    with pytest.raises(FitRefused, match="column beta_pot_v is saturated"):
        fit_swing(Recording.from_arrays(rec.t_s, beta_pot_v=y, source="clip.csv"))
    with pytest.raises(RecordingError, match="missing column.*tach_v"):
        fit_ramp(rec)
    still = simulate_ramp(seed=0, amplitude_v=0.05)   # never past the break-away
    with pytest.raises(FitRefused, match="no motion"):
        fit_ramp(still)


BAD_FILES = [
    ("noheader", "0.0,1.0\n0.1,1.1\n", "no header row"),
    ("unknown", "t_s,tach\n0,1\n0.1,2\n", "unknown column 'tach'; known columns: t_s"),
    ("notime", "alpha_v,tach_v\n0,1\n0.1,2\n", "no time column t_s"),
    ("nan", "t_s,beta_pot_v\n0,1\n0.001,nan\n0.002,1\n", "row 3, column beta_pot_v: 'nan' is not a finite number"),
    ("blank", "t_s,beta_pot_v\n0,1\n0.001,\n", "row 3, column beta_pot_v: '' is not a finite number"),
    ("onesample", "t_s,beta_pot_v\n0,1\n", "1 sample"),
    ("backwards", "t_s,beta_pot_v\n0,1\n0.002,1\n0.001,1\n", "t_s must increase, but row 4 has 0.001 s"),
    ("ragged", "t_s,beta_pot_v\n0,1\n0.001\n", "row 3 has 1 field"),
    ("empty", "", "empty"),
    ("wrongcolumns", "t_s,alpha_v\n" + "".join(f"{i / 1000},{i}\n" for i in range(300)),
     "missing column(s) beta_pot_v"),
]


@pytest.mark.parametrize("name, text, message", BAD_FILES, ids=[c[0] for c in BAD_FILES])
def test_bad_files_are_one_line_and_status_2(tmp_path, capsys, name, text, message):
    path = tmp_path / f"{name}.csv"
    path.write_text(text)
    assert main(["identify", "swing", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert str(path) in err and message in err


def test_missing_file_is_one_line(tmp_path, capsys):
    assert main(["identify", "ramp", str(tmp_path / "nope.csv")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot read" in err


# -- the command, end to end ---------------------------------------------------------------------------

def test_identify_swing_end_to_end(tmp_path, capsys):
    csv = tmp_path / "swing.csv"
    assert main(["identify", "simulate", "swing", "--out", str(csv), "--seed", "3", "--b", "0.003",
                 "--t0", "17.5", "--rate", "2000"]) == 0
    rec = read_recording(csv)
    assert rec.t0_s == pytest.approx(17.5) and rec.rate_hz == pytest.approx(2000, rel=1e-3)
    capsys.readouterr()
    out = tmp_path / "out"
    assert main(["identify", "swing", str(csv), "--json", "--out", str(out)]) == 0
    d = json.loads(capsys.readouterr().out)
    assert abs(d["estimates"]["b"]["value"] / 0.003 - 1) < 0.05
    for suffix in ("json", "toml", "png", "svg"):
        assert (out / f"identify_swing.{suffix}").stat().st_size > 0
    assert main(["identify", "swing", str(csv)]) == 0
    text = capsys.readouterr().out
    assert "config section to paste" in text and "[friction]" in text


def test_repeats_are_combined_and_their_disagreement_flagged(tmp_path, capsys):
    from pendulab.cosim.identify import combine

    same = combine([fit_swing(simulate_swing(seed=s)) for s in (1, 2)])
    assert abs(same.estimates["b"].value / 0.004 - 1) < 0.05 and not same.flags
    apart = combine([fit_swing(simulate_swing(seed=1)), fit_swing(simulate_swing(seed=2, b=0.0045))])
    assert apart.agree_p["b"] < 0.01 and any("disagree on b" in f for f in apart.flags)
    assert apart.estimates["b"].ci_low < 0.004 and apart.estimates["b"].ci_high > 0.0045  # widened
    paths = []
    for s in (3, 4):
        paths.append(str(tmp_path / f"r{s}.csv"))
        simulate_swing(seed=s).to_csv(paths[-1])
    assert main(["identify", "swing", *paths, "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert len(d["repeats"]) == 2 and "(combined)" in d["toml"]


def test_identify_help_has_the_bench_procedure(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["identify", "--help"])
    assert exc.value.code == 0
    out = " ".join(capsys.readouterr().out.split())  # as read, whatever the line wrapping
    for what in ("Hold the base still", "hanging down", "Record t_s", "100 Hz", "0.05 V/s", "pulses"):
        assert what in out


def test_simulate_bad_option_is_one_line(capsys):
    assert main(["identify", "simulate", "ramp", "--drop", "0.9"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "drop" in err


# -- why it matters ----------------------------------------------------------------------------------

def test_study_holds_the_design_and_finds_its_b_margin(mplcleanup):
    b = Estimate.from_std("b", 0.004, 0.0001, "N m s/rad")
    tf = Estimate.from_std("Tf", 0.0329, 0.0005, "N m")
    st = identification_study(b, tf, THESIS_CONFIG, n_b=3, t_end_s=8.0)
    lo, hi = st.stable_b_range
    # the thesis's K (placed at b = 0.004) needs the plant's b above about 0.0034: b known to -14 %
    assert 0.003 < lo < 0.004 and hi > 0.01
    by_b = {r["b"]: r for r in st.rows if r["tf_index"] == 1}
    assert by_b[0.0]["fell"] and by_b[0.004]["balances"]
    assert st.balances_across_ci
    assert "(inside)" in st.verdict()
    d = st.to_dict()
    assert d["balances_across_ci"] is True and len(d["rows"]) == len(st.b_values) * 3
    fig = st.plot()
    assert len([ln for ln in fig.axes[0].lines if ln.get_label().startswith("T_f")]) == 3


def test_study_runs_the_configs_loop_and_holds_a_summer_given_as_parts(capsys):
    # the loop is the config's own (RigConfig.loop_config): a summer given as parts is the K held
    from pendulab.cli.main import main
    from pendulab.cosim.config import config_from_toml

    assert main(["size", "summer", "--pot", "10e3", "10e3", "100e3", "10e3", "--toml"]) == 0
    cfg = config_from_toml(capsys.readouterr().out + "\n[friction]\ndeadzone_fraction = 0.05\n")
    assert cfg.controller_source == "parts"
    b = Estimate.from_std("b", 0.003, 0.0001, "N m s/rad")
    tf = Estimate.from_std("Tf", 0.0306, 0.0005, "N m")
    st = identification_study(b, tf, cfg, n_b=2, t_end_s=2.0)
    assert st.design_K == pytest.approx(cfg.controller_gains, rel=1e-12)
    placed = identification_study(b, tf, THESIS_CONFIG, n_b=2, t_end_s=2.0)
    assert placed.design_K != pytest.approx(st.design_K, rel=1e-3)     # placed at b = 0.003, not the parts'
    assert st.verdict().startswith("The summer's K (its parts)") and placed.verdict().startswith("K placed at b")
    assert st.deadzone_fraction == 0.05 and st.to_dict()["controller"] == "parts"


def test_report_section_renders(tmp_path, mplcleanup):
    from pendulab.analysis.jsonio import dumps, to_jsonable
    from pendulab.report.identify import identify_section, render_identify

    figs = tmp_path / "figures"
    figs.mkdir()
    d = to_jsonable(identify_section(THESIS_CONFIG, figs, quick=True))
    dumps(d)
    page = render_identify(d)
    for tag in ('id="identify"', 'id="identify-estimates"', 'id="identify-study"', 'id="identify-verdict"'):
        assert tag in page
    for f in list(d["fits"].values()) + [d["study"]]:
        assert (tmp_path / f["figure"]).exists()
    assert math.isfinite(d["study"]["stable_b_range"][0])


def test_the_swing_models_rows_are_independent_of_their_batch():
    """simulate_pendulum's rows (the fit's finite-difference Jacobian runs them together) are each what
    the row alone gives, a Coulomb row beside viscous ones or not."""
    from pendulab.cosim.identify.swing import simulate_pendulum

    t = np.linspace(0.0, 3.0, 700)
    rows = np.array([[1.8e-4, 0.004, 0.5, 0.0, 0.0], [2.4e-4, 0.001, -0.7, 0.3, 0.0]])
    alone = simulate_pendulum(rows, t, 0.0332, 2e-3)
    mixed = simulate_pendulum(np.vstack([rows, [[2.4e-4, 0.004, 0.5, 0.0, 5e-4]]]), t, 0.0332, 2e-3)
    assert np.array_equal(alone, mixed[:2])
    assert np.array_equal(mixed[2], simulate_pendulum([[2.4e-4, 0.004, 0.5, 0.0, 5e-4]], t, 0.0332, 2e-3)[0])
