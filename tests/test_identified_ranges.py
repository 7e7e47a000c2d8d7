"""Identified values with their intervals into the config and the design (issue 26 item 5): the
``[identified.<key>]`` tables, what the identify commands print to paste, and ``balance`` drawing
within them."""
from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from pendulab.cli import main
from pendulab.cosim.balance.uncertainty import Uncertainty, b_range_from_identify, draw_samples, uncertainty_for
from pendulab.cosim.config import ConfigError, config_from_toml
from pendulab.cosim.identify import fit_ramp, fit_step, simulate_ramp, simulate_step
from pendulab.cosim.plant.motor import DEADZONE_V_NEG, DEADZONE_V_POS
from pendulab.cosim.plant.params import THESIS_RIG

ROD_I_CM = THESIS_RIG.m * THESIS_RIG.L**2 / 3
_B = '[identified.b]\nvalue = 0.005\nci95 = [0.0048, 0.0052]\nsource = "pendulab identify swing swing.csv"\n'


def test_an_identified_interval_reads_round_trips_and_is_checked():
    cfg = config_from_toml("[friction]\nb = 0.005\n" + _B, source="lab.toml")
    i = cfg.identified["b"]
    assert (i.value, i.interval, i.source) == (0.005, (0.0048, 0.0052), "pendulab identify swing swing.csv")
    assert not cfg.notes                                   # the nominal lies in its interval
    again = config_from_toml(cfg.to_toml(), source="again.toml")
    assert again == cfg and again.identified["b"] == i
    # a nominal outside what was measured reads, with a note naming both
    off = config_from_toml(_B, source="lab.toml")          # [friction] b stays the thesis's 0.004
    assert any("does not hold [friction] b = 0.004" in n for n in off.notes)
    bad = [(_B.replace("0.0048, 0.0052", "0.0052, 0.0048"), "low <= value <= high"),
           (_B.replace("0.0048, 0.0052", "-0.001, 0.0052"), "must lie above 0"),
           (_B.replace('source = "pendulab identify swing swing.csv"\n', ""), "needs source"),
           (_B.replace("[identified.b]", "[identified.mass]"), "unknown key [identified] mass"),
           (_B + "unit = 1\n", "unknown key [identified.b] unit"),
           (_B.replace("[0.0048, 0.0052]", '"wide"'), "ci95 two numbers"),
           ("identified = 3\n", "must hold one table per identified value")]
    for text, match in bad:
        with pytest.raises(ConfigError, match=re.escape(match)):
            config_from_toml(text, source="lab.toml")


def test_a_swing_recording_reaches_balance_as_its_interval(tmp_path, capsys):
    """The path a lab runs: simulate a recording, fit it with --json, then balance --b-from it, and
    the pasted section as a config: both design for the swing's interval."""
    csv, js = tmp_path / "swing.csv", tmp_path / "swing.json"
    assert main(["identify", "simulate", "swing", "--b", "0.005", "--i-cm", repr(ROD_I_CM), "--seed", "3",
                 "--out", str(csv)]) == 0
    capsys.readouterr()
    assert main(["identify", "swing", str(csv), "--json"]) == 0
    out = capsys.readouterr().out
    js.write_text(out)
    d = json.loads(out)
    lo, hi = b_range_from_identify(d)
    assert lo < 0.005 < hi
    # the section to paste holds the intervals and the source, and reads as a config
    cfg = config_from_toml(d["toml"], source="rig.toml")
    assert cfg.identified["b"].interval == pytest.approx((lo, hi), rel=1e-5)
    assert str(csv) in cfg.identified["b"].source and cfg.identified["I_cm"].contains(ROD_I_CM)
    assert cfg.rig.I_cm == pytest.approx(ROD_I_CM, rel=0.05)
    # --b-from on the command line and [identified.b] in the config give the same interval
    from_file = uncertainty_for(cfg, (lo, hi), f"--b-from {js}")
    from_config = uncertainty_for(cfg)
    assert from_file.b_range == (lo, hi) and from_config.b_range == pytest.approx((lo, hi), rel=1e-5)
    assert "--b-from" in from_file.ranges_text(cfg.rig) and "[identified.b] of rig.toml" in from_config.ranges_text(cfg.rig)
    bs = [s.b for s in draw_samples(from_config, 50, seed=1, params=cfg.rig)]
    assert min(bs) >= from_config.b_range[0] and max(bs) <= from_config.b_range[1]
    # the candidates are designed for that interval (design_candidates' b_range)
    from pendulab.cosim.balance.search import design_candidates

    cands = design_candidates(cfg.rig, None, from_config.b_range)
    assert cands and all(c.b_range[1] == from_config.b_range[1] and c.b_range[0] >= from_config.b_range[0]
                         for c in cands)


def test_balance_search_on_an_identified_config_says_what_it_designed_for(characteristics, tmp_path):
    """A small search (2 samples of 1 s) on a config holding identified b and T_f: its text and JSON
    show each identified value with its interval and source."""
    from pendulab.cosim.balance.search import search_balance

    tf = ('[identified.Tf]\nvalue = 0.0329\nci95 = [0.0320, 0.0338]\nsource = "pendulab identify ramp ramp.csv"\n')
    cfg = config_from_toml("[friction]\nb = 0.005\n[motor]\nTf = 0.0329\n" + _B + tf, source="lab.toml")
    u = uncertainty_for(cfg, t_end_s=1.0, opamp=None)
    # without the co-design's options (each its chain measured and its gains designed): what is
    # asserted is the identified values' text and JSON (tests/test_codesign.py runs the co-design)
    res = search_balance(cfg, samples=2, seed=0, characteristics=characteristics, uncertainty=u, verify=False,
                         rig_change=False, with_ceiling=False, codesign=False)
    text = res.text()
    assert "b drawn log-uniform in [0.0048, 0.0052] N m s/rad ([identified.b] of lab.toml" in text
    assert "T_f drawn in [0.032, 0.0338] N m" in text
    assert "Tf = 0.0329 N m (95 % CI 0.032 .. 0.0338) from [identified.Tf] of lab.toml: pendulab identify ramp" in text
    d = res.to_dict()["uncertainty"]
    assert d["b_range"] == [0.0048, 0.0052] or tuple(d["b_range"]) == (0.0048, 0.0052)
    assert [r[0] for r in d["sources"]] == ["b", "Tf"]


@pytest.mark.parametrize("experiment", ["ramp", "step"])
def test_ramp_and_step_reach_the_config_as_ranges_and_the_dead_zone_is_drawn_in_them(experiment):
    rec = (simulate_ramp if experiment == "ramp" else simulate_step)(seed=2, noise_v=1e-3)
    r = (fit_ramp if experiment == "ramp" else fit_step)(rec)
    cfg = config_from_toml(r.toml(), source="rig.toml")
    ident = cfg.identified
    assert set(ident) == {"Tf", "threshold_pos_v", "threshold_neg_v"}
    k = THESIS_RIG.Ka * THESIS_RIG.Km
    assert ident["Tf"].value == pytest.approx(r["Tf"].value, rel=1e-5)
    assert ident["threshold_pos_v"].high > 0 and ident["threshold_neg_v"].high < 0
    assert f"pendulab identify {experiment}" in ident["Tf"].source
    assert abs(ident["Tf"].value / (k * (DEADZONE_V_POS - DEADZONE_V_NEG) / 2) - 1) < 0.02
    u = uncertainty_for(cfg)
    assert u.tf_range == ident["Tf"].interval
    lo, hi = u.tf_range
    full_asym = k * (DEADZONE_V_POS - DEADZONE_V_NEG) / 2
    for s in draw_samples(u, 40, seed=0, params=cfg.rig):
        torque = s.friction_level * (full_asym if s.asymmetric else cfg.rig.Tf)   # the same T_f either shape
        assert lo - 1e-12 <= torque <= hi + 1e-12


def test_the_default_dead_zone_draws_are_unchanged():
    """Without an identified T_f the level is the draw it was: uniform(0.9, 1.1) of one SeedSequence."""
    u = Uncertainty()
    for s in draw_samples(u, 10, seed=7):
        rng = np.random.default_rng(np.random.SeedSequence(7, spawn_key=(s.index,)))
        rng.uniform(math.log(0.002), math.log(0.008))
        assert s.friction_level == rng.uniform(0.9, 1.1)


def test_combined_repeats_paste_their_combined_intervals():
    from pendulab.cosim.identify.repeats import combine

    fits = [fit_ramp(simulate_ramp(seed=s, noise_v=1e-3, source=f"ramp{s}.csv")) for s in (1, 2)]
    c = combine(fits)
    cfg = config_from_toml(c.toml(), source="rig.toml")
    tf = cfg.identified["Tf"]
    assert tf.value == pytest.approx(c.estimates["Tf"].value, rel=1e-5)
    assert "2 recordings combined: ramp1.csv, ramp2.csv" in tf.source
    assert c.toml().count("[identified.Tf]") == 1


def test_the_reports_rig_table_and_config_check_list_each_identified_value():
    from pendulab.cosim.config_check import check_config
    from pendulab.cosim.provenance import rig_table

    cfg = config_from_toml("[friction]\nb = 0.005\n" + _B, source="lab.toml")
    row = next(r for r in rig_table(cfg) if r["section"] == "identified")
    assert (row["key"], row["value"], row["source"]) == ("b", 0.005, "pendulab identify swing swing.csv")
    assert row["note"] == "95 % CI 0.0048 .. 0.0052"
    text = check_config(cfg).text()
    assert "identified.b" in text and "95 % CI 0.0048 .. 0.0052, measured by pendulab identify swing" in text
