"""Datasheet op-amp macro-models: each part simulated in ngspice against its own figures."""
import math

import numpy as np
import pytest

from pendulab.analysis.runner import simulate
from pendulab.circuits import Differentiator
from pendulab.circuits.opamps import (DEFAULT_PART, PARTS, DatasheetOpAmp, OpAmpErrors, datasheet_part,
                             opamp_instances, with_instance_errors)

IDS = list(PARTS)


def _deck(part, body, analysis, supply=15.0):
    return "\n".join([f"* {part.part} bench", f"VCC vcc 0 {supply}", f"VEE vee 0 {-supply}", *body,
                      part.subckt(), analysis, ".end"])


@pytest.mark.parametrize("name", IDS, ids=IDS)
def test_offset_and_bias_currents(name):
    p = PARTS[name]
    # follower, both inputs held by 0 V sources that measure their currents
    d = simulate(_deck(p, ["VIP inp 0 0", "VFB out inn 0", f"X1 inp inn out vcc vee {p.subckt_name}"], ".op"))
    op = d.op
    vos = op.value("out")
    ip = -op.value("vip#branch")           # the source supplies what flows into the + pin
    im = op.value("vfb#branch")            # current from out through VFB into the - pin
    assert vos == pytest.approx(p.vos_v, rel=1e-2, abs=1e-7)
    assert (ip + im) / 2 == pytest.approx(p.ib_a, rel=1e-3)
    assert ip - im == pytest.approx(p.ios_a, rel=1e-3)


@pytest.mark.parametrize("name", IDS, ids=IDS)
def test_open_loop_gain_and_gbw(name):
    p = PARTS[name]
    # DC: a follower through a huge inductor (sets the operating point); AC: inn held at ground
    # by a huge capacitor, so out/(inp - inn) is the open-loop gain
    body = ["VIN inp 0 DC 0 AC 1", "LFB out inn 1e9", "CIN inn 0 1", f"X1 inp inn out vcc vee {p.subckt_name}",
            "RL out 0 10k"]
    d = simulate(_deck(p, body, ".ac dec 20 0.001 100e6"))
    f = d.ac.scale
    a = np.abs(d.ac["out"] / (d.ac["inp"] - d.ac["inn"]))
    assert a[0] == pytest.approx(p.open_loop_gain * 10e3 / (10e3 + p.r_out_ohm), rel=0.01)
    i = np.nonzero(a < 1)[0][0]
    f_unity = f[i - 1] * (f[i] / f[i - 1]) ** (math.log(a[i - 1]) / math.log(a[i - 1] / a[i]))
    assert f_unity == pytest.approx(p.gbw_hz, rel=0.03)


@pytest.mark.parametrize("name", IDS, ids=IDS)
def test_slew_rate(name):
    p = PARTS[name]
    t_ramp = 10.0 / p.slew_v_per_s   # -5 V to +5 V at the slew rate
    body = [f"VIN inp 0 PWL(0 -5 {t_ramp / 20:.4g} -5 {t_ramp / 20 + 1e-9:.4g} 5)", "RFB out inn 1",
            f"X1 inp inn out vcc vee {p.subckt_name}", "RL out 0 10k"]
    d = simulate(_deck(p, body, f".tran {t_ramp / 2000:.4g} {3 * t_ramp:.4g}"))
    t, v = d.tran.scale, d.tran["out"].real
    t1 = np.interp(-3.0, v[t > t_ramp / 20], t[t > t_ramp / 20])
    t2 = np.interp(3.0, v[t > t_ramp / 20], t[t > t_ramp / 20])
    assert 6.0 / (t2 - t1) == pytest.approx(p.slew_v_per_s, rel=0.03)


@pytest.mark.parametrize("name", IDS, ids=IDS)
@pytest.mark.parametrize("supply", [15.0, 12.0], ids=["15V", "12V"])
def test_output_swing_against_rails_and_load(name, supply):
    p = PARTS[name]
    for r_load in (10e3, 2e3):
        for drive in (1.0, -1.0):
            body = [f"VIN inp 0 {drive}", f"X1 inp 0 out vcc vee {p.subckt_name}", f"RL out 0 {r_load}"]
            v = simulate(_deck(p, body, ".op", supply)).op.value("out")
            assert abs(v) == pytest.approx(p.swing_v(supply, r_load), abs=0.05)  # diode drop ~30 mV
            if supply == 15.0 and r_load == 10e3:
                assert abs(v) == pytest.approx(p.swing_10k_v, abs=0.05)  # the datasheet's own figure
            if supply == 15.0 and r_load == 2e3 and name != "op07":
                # op07: its R_sat is held at 0 (DatasheetOpAmp._swing_fit): 2k figure within 0.2 V
                assert abs(v) == pytest.approx(p.swing_2k_v, abs=0.05)
    if name == "op07":
        assert p.swing_v(15.0, 2e3) == pytest.approx(p.swing_2k_v, abs=0.2)


@pytest.mark.parametrize("name", IDS, ids=IDS)
def test_current_limit_and_supply_current(name):
    p = PARTS[name]
    body = ["VIN inp 0 5", "RFB out inn 1", f"X1 inp inn out vcc vee {p.subckt_name}", "RL out 0 10"]
    d = simulate(_deck(p, body, ".op"))
    assert d.op.value("out") / 10 == pytest.approx(p.i_limit_a, rel=0.01)
    # unloaded follower at 0 V: the supply draws the quiescent current
    body = ["VIN inp 0 0", "RFB out inn 1", f"X1 inp inn out vcc vee {p.subckt_name}"]
    d = simulate(_deck(p, body, ".op"))
    assert -d.op.value("vcc#branch") == pytest.approx(p.i_supply_a, rel=0.01)


def test_instance_errors_override_the_defaults():
    p = PARTS["ua741"]
    sub = ".subckt buf in out vcc vee\nXop in out out vcc vee opamp_ds_ua741\n.ends"
    assert opamp_instances(sub) == ["Xop"]
    sub2 = with_instance_errors(sub, {"Xop": OpAmpErrors(-2e-3, 0.0, 0.0)})
    assert "Xop in out out vcc vee opamp_ds_ua741 vos=-0.002 ib=0 ios=0" in sub2
    d = simulate(_deck(p, ["VIN in 0 0", "Xb in out vcc vee buf", sub2], ".op"))
    assert d.op.value("out") == pytest.approx(-2e-3, rel=1e-3)
    with pytest.raises(ValueError, match="no op-amp instance 'Xnone'; known instances: Xop"):
        with_instance_errors(sub, {"Xnone": OpAmpErrors()})
    with pytest.raises(ValueError, match="only datasheet models"):
        with_instance_errors(sub.replace("opamp_ds_ua741", "opamp_ua741"), {"Xop": OpAmpErrors()})


def test_a_design_takes_a_datasheet_part_and_its_bias_current_shows():
    d = Differentiator(opamp=PARTS["ua741"])
    assert "Xop 0 inv out vcc vee opamp_ds_ua741" in d.subckt()
    data = simulate(d.netlist())
    # at DC the capacitor blocks: out = Vos + Ib- * R2 (the summer's copy of the same effect)
    p = PARTS["ua741"]
    out0 = data.tran["out"].real[0]
    assert out0 == pytest.approx(p.vos_v + (p.ib_a - p.ios_a / 2) * d.R2, rel=0.01)


def test_sampled_errors_are_seeded_and_within_the_limits():
    p = PARTS["ua741"]
    a = [p.sample_errors(np.random.default_rng(7)) for _ in range(2)]
    assert a[0] == a[1]
    rng = np.random.default_rng(1)
    s = [p.sample_errors(rng) for _ in range(400)]
    vos = np.array([e.vos_v for e in s])
    ib = np.array([e.ib_a for e in s])
    assert np.all(np.abs(vos) <= p.vos_max_v) and np.all((ib >= 0) & (ib <= p.ib_max_a))
    assert np.mean(np.abs(vos)) == pytest.approx(p.vos_v, rel=0.15)
    assert np.mean(ib) == pytest.approx(p.ib_a, rel=0.15)
    assert np.mean(vos) == pytest.approx(0.0, abs=0.2e-3)


def test_datasheet_validation_and_lookup():
    assert DEFAULT_PART == "ua741" and datasheet_part("op07").part == "op07"
    with pytest.raises(ValueError, match="datasheet op-amp part must be one of"):
        datasheet_part("lm358")
    with pytest.raises(ValueError, match="within their maxima"):
        PARTS["ua741"].replace(vos_v=6e-3)
    with pytest.raises(ValueError, match="swing_2k_v < swing_10k_v"):
        PARTS["ua741"].replace(swing_2k_v=14.5)
    assert isinstance(PARTS["tl081"], DatasheetOpAmp)


def test_a_configuration_selects_a_datasheet_part():
    from pendulab.cosim.config import THESIS_CONFIG, ConfigError, config_from_toml

    text = THESIS_CONFIG.to_toml().replace("[circuits.summer]\n", '[circuits.summer]\nopamp = "ds_op07"\n')
    cfg = config_from_toml(text)
    summer = cfg.circuit_designs()["summer"]
    assert summer.opamp is PARTS["op07"] and "opamp_ds_op07" in summer.subckt()
    with pytest.raises(ConfigError, match="opamp must be one of ideal, ua741_ideal, ua741, ua741_worst"):
        config_from_toml(text.replace('"ds_op07"', '"ds_lm358"'))
