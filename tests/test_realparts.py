"""DC errors in every fidelity, and the bench's trim procedure, on the 741 datasheet model."""
import math

import pytest

from pendulab.cosim.loop import simulate
from pendulab.cosim.loop.measured import MeasuredChain
from pendulab.cosim.studies.realparts import cached_real_parts, rest_alpha_deg, rest_point
from pendulab.cosim.studies.trim import PROCEDURE, handout, trimmed_config

T_END = 8.0


@pytest.fixture(scope="module")
def rp():
    return cached_real_parts("ua741")


def test_the_blocks_offsets_are_measured(rp):
    o = rp.offsets()
    # summer: Ib * Rf (8 mV) plus Vos times its noise gain; differentiator Vos + Ib R2 (1.84 mV)
    assert 5e-3 < o["summer_v"] < 30e-3
    assert o["differentiator_v"] == pytest.approx(1e-3 + 70e-9 * 10.5e3, rel=0.05)
    # the compensator's comparator switches at its Vos + Ib Rc, not at 0 V
    assert o["deadzone_switch_v"] == pytest.approx(1e-3 + 70e-9 * 10e3, abs=0.1e-3)
    ch = MeasuredChain.from_analysis(rp.characteristics)
    assert ch.summer_offset_v == o["summer_v"] and ch.diff_offset_v == o["differentiator_v"]


def test_measured_agrees_with_spice_on_the_untrimmed_rest_point(rp):
    kw = dict(friction="none", t_end_s=T_END)
    rm = simulate(rp.config("measured", **kw))
    rs = simulate(rp.config("spice", **kw))
    am, as_ = rest_alpha_deg(rm), rest_alpha_deg(rs)
    assert not rm.fell and not rs.fell
    assert abs(as_) > 10.0                     # the offsets move the balance point a long way
    assert am == pytest.approx(as_, rel=0.10)  # done-when: within 10 %
    # the pendulum itself stays upright: the base is off-centre (theta = alpha + beta = 0)
    x = rest_point(rs)
    assert abs(math.degrees(x[0] + x[2])) < 0.1


def test_the_trim_procedure_brings_the_spice_loop_to_the_origin(rp):
    cfg, result = trimmed_config(rp.config("spice", friction="none", t_end_s=T_END))
    assert result.ok and [r.step.key for r in result.readings] == ["bridge", "null"]
    assert abs(result.readings[1].before_v) > 5e-3 and abs(result.readings[1].after_v) <= 0.1e-3
    r = simulate(cfg)
    assert not r.fell
    assert abs(rest_alpha_deg(r)) < 1.0        # done-when: within 1 deg of the origin


def test_the_preload_step_meets_appendix_a5_on_a_typical_741(rp):
    from pendulab.analysis.characteristics import measure_deadzone

    cfg, result = trimmed_config(rp.config("spice", friction="none", compensator=True, t_end_s=T_END))
    pre = [r for r in result.readings if r.step.key == "preload"][0]
    assert pre.within
    f = measure_deadzone(result.chain.deadzone).figures
    assert f["offset_pos_v"] == pytest.approx(0.12, abs=1e-3)
    assert f["offset_neg_v"] == pytest.approx(-0.08, abs=1e-3)


def test_measured_compensator_keeps_its_step(rp):
    ch = MeasuredChain.from_analysis(rp.characteristics)
    xs, (lx, ly), (rx, ry) = ch.deadzone_branches()
    assert xs == ch.deadzone_switch_v
    assert lx[-1] == rx[0] == xs
    # just either side of the switching point the map differs by the preload's full jump
    assert ry[0] - ly[-1] == pytest.approx(0.2, abs=0.02)


def test_handout_lists_each_step_with_target_tolerance_and_limits():
    text = handout(part="ua741")
    for i, s in enumerate(PROCEDURE, 1):
        assert f"{i}. {s.title}" in text
        assert s.cannot_fix in text
    assert "+0.0 mV +/- 0.1 mV" in text


def test_trim_command_prints_the_handout_and_rejects_an_unknown_part(capsys):
    from pendulab.cli.main import main

    assert main(["trim"]) == 0
    out = capsys.readouterr().out
    assert "1. Zero the bridge" in out and "cannot fix:" in out
    with pytest.raises(SystemExit) as exc:
        main(["trim", "--part", "lm358"])
    assert exc.value.code == 2


def test_dc_sensitivity_predicts_the_loops_response_to_a_millivolt(rp):
    import copy

    from pendulab.cosim.studies.sensitivity import dc_sensitivity

    s = dc_sensitivity(rp.config("measured", friction="none"))
    assert -12.0 < s.deg_per_mnm < -8.0           # the estimate: about 10.7 deg per mN m
    ch0 = copy.deepcopy(rp.characteristics)
    ch0["summer"]["offset_v"] = 0.0
    ch1 = copy.deepcopy(ch0)
    ch1["summer"]["offset_v"] = 1e-3
    a = [rest_alpha_deg(simulate(rp.config("measured", friction="none", t_end_s=T_END, characteristics=c)))
         for c in (ch0, ch1)]
    # the linearisation uses the bridge's fitted slope; the loop its table: 10 % apart here
    assert a[1] - a[0] == pytest.approx(s.deg_per_mv["summer"], rel=0.15)


def test_trim_json_and_analyze_shows_the_dc_errors(capsys):
    import json

    from pendulab.cli.main import main

    assert main(["trim", "--json"]) == 0
    steps = json.loads(capsys.readouterr().out)["steps"]
    assert [s["key"] for s in steps] == ["bridge", "null", "preload"]
    assert main(["analyze", "differentiator", "--opamp", "ua741"]) == 0
    out = capsys.readouterr().out
    assert "DC errors" in out and "differentiator       output offset at rest" in out
    assert main(["analyze", "summer", "--opamp", "lm358"]) == 2
    assert "opamp must be one of ideal, ua741_ideal, ua741" in capsys.readouterr().err


def test_the_ramp_gain_is_net_of_the_output_offset():
    from pendulab.analysis.characteristics import measure_differentiator
    from pendulab.circuits.catalog import default_design
    from pendulab.circuits.opamps import PARTS

    ch = measure_differentiator(default_design("differentiator").replace(opamp=PARTS["ua741_worst"]))
    f = ch.figures
    assert abs(f["offset_v"]) > 5e-3                       # 5 mV + 0.5 uA * 10.5 kOhm
    assert f["ramp_gain_s"] == pytest.approx(f["kd_s"], rel=0.01)
