"""Sizing calculators: the thesis's circuits, resolution, properties and bad input."""
import dataclasses
import json
import math
import pickle
import subprocess
import sys

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from pendulab.circuits import sizing
from pendulab.circuits.eseries import CAPACITOR_SERIES, RESISTOR_SERIES, is_member, series_step
from pendulab.circuits.sizing import (
    SUMMER_GAINS_B0,
    THESIS_TARGETS,
    Sizing,
    bridge_balance_range,
    deadzone_offsets,
    size_bridge_balance,
    size_deadzone_divider,
    size_diffamp,
    size_differentiator,
    size_range_reference,
    size_summer,
    thesis_sizing,
)

PROPS = settings(max_examples=25, deadline=None)
log_uniform = lambda lo, hi: st.floats(math.log(lo), math.log(hi)).map(math.exp)  # noqa: E731


def check_parts(s: Sizing, r_series, r_range=(1e3, 1e6), c_series=None, c_range=(1e-9, 10e-6)):
    """Every resistor and capacitor is a value of its series, inside its range."""
    for name, value in s.parts.items():
        if name[0] == "R" and name != "Rf":
            assert is_member(value, r_series), (name, value)
            assert r_range[0] <= value <= r_range[1], (name, value)
        elif name[0] == "C":
            assert is_member(value, c_series), (name, value)
            assert c_range[0] <= value <= c_range[1], (name, value)
        elif name[0] == "w":
            assert 0.0 <= value <= 1.0, (name, value)


# --------------------------------------------------------------------------------------------
# The thesis's circuits from their defaults
# --------------------------------------------------------------------------------------------


def test_every_calculator_has_thesis_targets_matching_its_defaults():
    assert set(THESIS_TARGETS) == set(sizing.CALCULATORS)
    # the functions' own defaults are the thesis's targets
    assert size_diffamp().targets == thesis_sizing("diffamp").targets
    assert size_differentiator().parts == thesis_sizing("differentiator").parts
    assert size_deadzone_divider().parts == thesis_sizing("deadzone").parts
    assert size_range_reference().parts == thesis_sizing("range_reference").parts
    assert size_bridge_balance().parts == thesis_sizing("bridge_balance").parts
    assert size_summer().parts == thesis_sizing("summer").parts


def test_thesis_sizing_is_cached_and_immutable():
    a, b = thesis_sizing("differentiator"), thesis_sizing("differentiator")
    assert a is b
    with pytest.raises(TypeError):
        a.parts["R1"] = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.kind = "x"


def test_diffamp_thesis():
    # Appendix A.3: gain 9.81 (98.1k/10.0k; 98.1k is not an E96 value). Done-when: within 0.5 %.
    s = thesis_sizing("diffamp")
    assert s.achieved["gain_v_per_v"] == pytest.approx(9.81, rel=0.005)
    assert s.parts["R9"] == s.parts["R10"] and s.parts["R11"] == s.parts["R12"]
    assert (s.parts["R10"], s.parts["R11"]) == (10.7e3, 105e3)
    check_parts(s, "E96")


def test_diffamp_prefers_10k_between_equal_ratios():
    # 10.0k/100k, 1.00k/10.0k, 100k/1.00M all give exactly 10
    s = size_diffamp(10.0)
    assert (s.parts["R10"], s.parts["R11"]) == (10e3, 100e3)
    assert s.errors["gain_v_per_v"] == 0


def test_bridge_balance_thesis():
    s = thesis_sizing("bridge_balance")
    w = s.parts["R8_wiper"]
    # the defaults are the bridge as built (470 / 1k pot / 470, the diff amp of A.3): the
    # reference leg's source resistance (~240 ohm) is below the beta pot's (2.5k at mid-travel),
    # so the loaded pot reads low and the wiper sits a little below centre
    assert 0.47 < w < 0.5
    from pendulab.circuits.bridge import Bridge

    assert w == pytest.approx(Bridge.balanced().R8_wiper, abs=1e-12)
    assert abs(s.achieved["beta0_deg"]) < 1e-9
    lo, hi = bridge_balance_range()
    assert -90 < lo < -80 and 90 < hi < 95


def test_bridge_balance_actually_balances():
    s = size_bridge_balance(30.0, R6=4.7e3, R7=4.7e3, R8=10e3, R9=10e3, R10=10e3, R11=98.1e3, R12=98.1e3)
    vreg, f, w = 4.94, 0.5 + 30 / 340, s.parts["R8_wiper"]
    va = vreg * f * 108.1e3 / (108.1e3 + 10e3 * f * (1 - f))
    lo_leg = 4.7e3 + w * 10e3
    hi_leg = 19.4e3 - lo_leg
    vb_open = vreg * lo_leg / 19.4e3
    vb = vb_open * 108.1e3 / (108.1e3 + lo_leg * hi_leg / 19.4e3)
    assert va == pytest.approx(vb, abs=1e-12)


def test_differentiator_thesis():
    # Appendix A.4: Kd = 0.0105 s, 95.9 and 352 rad/s. Done-when: within 2 %.
    s = thesis_sizing("differentiator")
    assert [s.parts[k] for k in ("R1", "C1", "R2", "C2")] == [10.5e3, 1e-6, 10.5e3, 0.27e-6]
    assert s.worst_error < 0.01
    assert s.achieved["kd_s"] == pytest.approx(0.0105, rel=1e-12)
    check_parts(s, "E96", c_series="E12")


def test_summer_thesis_gains_b0004_fixed_resistors():
    # -K_sys of Appendix B.3 with b = 0.004: all negative, so no input is inverted. The beta
    # gain needs 1.289 MOhm (THESIS_TARGETS widens the range). The alpha_dot gain 4.472 falls
    # between E96's 22.1k and 22.6k: 1.06 %, the best E96 gives; within half a step.
    s = thesis_sizing("summer")
    assert [s.parts[f"invert{i}"] for i in range(1, 5)] == [0, 0, 0, 0]
    assert [s.parts[f"R{i}"] for i in range(1, 5)] == [28.7e3, 22.6e3, 1.3e6, 127e3]
    assert s.worst_error <= series_step("E96") / 2
    # (achieved - target)/|target|: -3.484 against -3.477
    assert s.errors["gain1_v_per_v"] == pytest.approx(-0.0021, abs=5e-4)
    check_parts(s, "E96", r_range=(1e3, 10e6))


def test_summer_thesis_gains_b0004_within_1pct_with_pots_or_e192():
    opts = dict(THESIS_TARGETS["summer"])
    pots = size_summer(**{**opts, "pot": (10e3, 10e3, 50e3, 10e3)})
    assert pots.worst_error < 1e-12
    assert all(0.3 < pots.parts[f"w{i}"] < 0.7 for i in range(1, 5))
    fine = size_summer(**{**opts, "series": "E192"})
    assert fine.worst_error < 0.01


def test_summer_thesis_gains_b0_within_1pct():
    # b = 0: -K_sys all positive, every input through an inverter
    s = size_summer(SUMMER_GAINS_B0, rf=100e3, series="E96")
    assert [s.parts[f"invert{i}"] for i in range(1, 5)] == [1, 1, 1, 1]
    assert all(s.achieved[k] > 0 for k in s.achieved)
    assert s.worst_error < 0.01
    check_parts(s, "E96")


def test_summer_open_input():
    s = size_summer((-1.0, 0.0, 2.0, -0.5))
    assert "R2" not in s.parts and s.parts["invert2"] == 0
    assert s.achieved["gain2_v_per_v"] == 0.0 and s.errors["gain2_v_per_v"] == 0.0
    assert s.parts["invert3"] == 1 and s.achieved["gain3_v_per_v"] > 0


def test_deadzone_thesis():
    # Appendix A.5: 1.20 V / -0.80 V. Done-when: within 10 mV at the output (/10), so 0.1 V here.
    s = thesis_sizing("deadzone")
    hi, lo = deadzone_offsets(s.parts["R3"], s.parts["R4"], s.parts["R5"])
    assert (hi, lo) == pytest.approx((s.achieved["v_off_pos_v"], s.achieved["v_off_neg_v"]))
    assert hi == pytest.approx(1.20, abs=0.005) and lo == pytest.approx(-0.80, abs=0.005)
    check_parts(s, "E96")


def test_deadzone_thesis_calibration_misses_both_targets():
    # The docstring's claim: setting V_off = 0.2 V without V_s, then R3 for the difference,
    # gives +1.181 / -0.819 V. Model the pots as continuous: R4 = R5-ish with the 0.2 V midpoint.
    r_load, r45 = 100e3, 10e3
    # midpoint 0.2 V with V_s open: solve the R4 share x of a 10k pot (R4 = x r45, R5 = (1-x) r45)
    from scipy.optimize import brentq

    def mid(x):
        g4, g5 = 1 / (x * r45), 1 / ((1 - x) * r45)
        return (12 * g4 - 12 * g5) / (g4 + g5 + 1 / r_load) - 0.2

    x = brentq(mid, 0.3, 0.7)
    g4, g5 = 1 / (x * r45), 1 / ((1 - x) * r45)
    s_rest = g4 + g5 + 1 / r_load
    g3 = (2.0 / 21) * s_rest / (1 - 2.0 / 21)  # difference 2.0 V from a 21 V swing
    hi = (10.5 * g3 + 12 * g4 - 12 * g5) / (g3 + s_rest)
    lo = (-10.5 * g3 + 12 * g4 - 12 * g5) / (g3 + s_rest)
    assert hi - lo == pytest.approx(2.0)
    assert hi == pytest.approx(1.181, abs=1e-3) and lo == pytest.approx(-0.819, abs=1e-3)


def test_range_reference_thesis():
    # Appendix A.1: about 2 V for 45 deg. Done-when: trip within 2 deg.
    s = thesis_sizing("range_reference")
    assert s.targets["v_ref_pos_v"] == pytest.approx(0.2584 * 10 * math.pi / 4)
    assert abs(s.achieved["trip_pos_deg"] - 45) < 0.5
    assert s.achieved["v_ref_neg_v"] == -s.achieved["v_ref_pos_v"]
    top, bot = s.parts["Rtop"], s.parts["Rbot"]
    assert 12 * bot / (top + bot) == pytest.approx(s.achieved["v_ref_pos_v"])
    check_parts(s, "E96")


# --------------------------------------------------------------------------------------------
# E96 beats (or ties) E24 on the thesis's targets
# --------------------------------------------------------------------------------------------

SERIES_ARG = {
    "diffamp": "series", "differentiator": "r_series", "summer": "series",
    "deadzone": "series", "range_reference": "series",
}


@pytest.mark.parametrize("kind", list(SERIES_ARG), ids=list(SERIES_ARG))
def test_e96_beats_e24(kind):
    calc, args = sizing.CALCULATORS[kind], dict(THESIS_TARGETS[kind])
    e96 = calc(**{**args, SERIES_ARG[kind]: "E96"})
    e24 = calc(**{**args, SERIES_ARG[kind]: "E24"})
    assert e96.worst_error <= e24.worst_error
    check_parts(e96, "E96", r_range=args.get("r_range", (1e3, 1e6)), c_series=args.get("c_series"))
    check_parts(e24, "E24", r_range=args.get("r_range", (1e3, 1e6)), c_series=args.get("c_series"))


@pytest.mark.parametrize("kind", list(SERIES_ARG), ids=list(SERIES_ARG))
def test_each_meets_its_target_within_the_series_resolution(kind):
    s = thesis_sizing(kind)
    assert s.worst_error <= series_step(s.series["R"]) / 2


# --------------------------------------------------------------------------------------------
# Result type
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", list(sizing.CALCULATORS), ids=list(sizing.CALCULATORS))
def test_result_forms(kind):
    s = thesis_sizing(kind)
    d = json.loads(json.dumps(s.to_dict(), allow_nan=False))
    assert d["schema_version"] == sizing.SCHEMA_VERSION
    assert d["kind"] == s.kind and d["parts"] == dict(s.parts)
    assert set(d["achieved"]) == set(d["targets"]) == set(d["errors"])
    assert len(d["alternatives"]) == len(s.alternatives) <= sizing.N_ALTERNATIVES
    text = s.text()
    for name in s.parts:
        assert name in text
    for name in s.targets:
        assert name in text
    assert pickle.loads(pickle.dumps(s)) == s


@pytest.mark.parametrize("kind", ["diffamp", "differentiator", "deadzone", "range_reference"])
def test_alternatives_ranked_and_distinct(kind):
    s = thesis_sizing(kind)
    assert len(s.alternatives) == sizing.N_ALTERNATIVES
    worst = [s.worst_error] + [a.worst_error for a in s.alternatives]
    assert worst == sorted(worst)
    achieved = {tuple(f"{v:.6g}" for v in a.achieved.values()) for a in (s, *s.alternatives)}
    assert len(achieved) == 1 + len(s.alternatives)
    assert all(a.alternatives == () for a in s.alternatives)


def test_achieved_keys_must_match_targets():
    with pytest.raises(ValueError, match="achieved must have the keys of targets"):
        Sizing("x", {"a": 1.0}, {}, {"b": 1.0}, {})


def test_circuits_does_not_import_analysis_cosim_or_matplotlib():
    code = (
        "import sys, pendulab.circuits.sizing, pendulab.circuits.eseries; "
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('analysis', 'cosim', 'matplotlib')); "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr


# --------------------------------------------------------------------------------------------
# Bad input: (calculator, kwargs, exception, message)
# --------------------------------------------------------------------------------------------

BAD = [
    (size_diffamp, dict(gain=-1.0), ValueError, "gain must be a positive finite value in V/V"),
    (size_diffamp, dict(gain=math.nan), ValueError, "gain must be a positive"),
    (size_diffamp, dict(gain="9.81"), ValueError, "gain must be a positive"),
    (size_diffamp, dict(gain=5000.0), ValueError, "out of reach: .* R11/R10 spans 0.001 to 1000"),
    (size_diffamp, dict(series="E7"), ValueError, "series must be a resistor series, one of E12"),
    (size_diffamp, dict(series="E6"), ValueError, "series must be a resistor series"),
    (size_diffamp, dict(r_range=(1e6, 1e3)), ValueError, "r_range must have lo <= hi"),
    (size_bridge_balance, dict(beta0_deg=120.0), ValueError, r"range -86\.5 to 91\.0 deg, got 120"),
    (size_bridge_balance, dict(beta0_deg=math.inf), ValueError, "beta0_deg must be a finite"),
    (size_bridge_balance, dict(R6=-4.7e3), ValueError, "R6 must be a positive finite value in ohm"),
    (size_differentiator, dict(w1_rad_s=400.0), ValueError, "w2_rad_s must exceed w1_rad_s"),
    (size_differentiator, dict(w1_rad_s=352.0), ValueError, "w2_rad_s must exceed w1_rad_s"),
    (size_differentiator, dict(w1_rad_s=0.0), ValueError, "w1_rad_s must be a positive"),
    (size_differentiator, dict(kd_s=-0.01), ValueError, "kd_s must be a positive finite value in s"),
    (size_differentiator, dict(c_series="E96"), ValueError, "c_series must be a capacitor series, one of E6, E12"),
    (size_differentiator, dict(r_series="E6"), ValueError, "r_series must be a resistor series"),
    (size_differentiator, dict(kd_s=100.0), ValueError, "no resistors in .* can give"),
    (size_summer, dict(gains=(1.0, 2.0, 3.0)), ValueError, "gains must hold 4 gains"),
    (size_summer, dict(gains=(0.0, 0.0, 0.0, 0.0)), ValueError, "at least one nonzero gain"),
    (size_summer, dict(gains=(1.0, math.nan, 0.0, 1.0)), ValueError, r"gains\[1\] must be a finite"),
    (size_summer, dict(gains=5.0), ValueError, "gains must be a sequence of 4"),
    (size_summer, dict(gains=(-1000.0, 1.0, 1.0, 1.0)), ValueError, "gain -1000 .* out of reach"),
    (size_summer, dict(gains=(-0.001, 1.0, 1.0, 1.0)), ValueError, "gain -0.001 .* out of reach"),
    (size_summer, dict(gains=(-1.0, 1.0, 1.0, 1.0), pot=-5.0), ValueError, "pot must be a positive"),
    (size_summer, dict(gains=(-1.0, 1.0, 1.0, 1.0), pot=(1e3, 1e3)), ValueError, "one pot resistance in ohm or 4"),
    (size_summer, dict(gains=(-0.07, 1.0, 1.0, 1.0), pot=10e3, r_range=(1e3, 1e7)), ValueError,
     "short, more than the 10000 ohm pot"),
    (size_summer, dict(gains=(-0.07, 1.0, 1.0, 1.0), pot=1e3, r_range=(1e3, 1e6)), ValueError,
     "span only 1000 to"),
    (size_summer, dict(rf=0.0), ValueError, "rf must be a positive"),
    (size_deadzone_divider, dict(v_off_pos=-0.1), ValueError, "v_off_pos must be a positive offset"),
    (size_deadzone_divider, dict(v_off_neg=0.1), ValueError, "v_off_neg must be a negative offset"),
    (size_deadzone_divider, dict(vs_high=13.0), ValueError, r"vs_high must lie within the rails \[-12, 12\] V"),
    (size_deadzone_divider, dict(v_off_pos=12.5), ValueError, "v_off_pos must lie within the rails"),
    (size_deadzone_divider, dict(v_off_pos=11.0, v_off_neg=-11.0), ValueError, "V_s swings only 21 V"),
    (size_deadzone_divider, dict(v_off_pos=11.5, v_off_neg=-0.5), ValueError, "cannot be reached: the rails"),
    (size_deadzone_divider, dict(v_pos_rail=-1.0), ValueError, "rails must straddle 0 V"),
    (size_deadzone_divider, dict(vs_high=-10.5, vs_low=10.5), ValueError, "vs_high must exceed vs_low"),
    (size_deadzone_divider, dict(v_off_pos=0.1, v_off_neg=-0.2, series="E12"), ValueError,
     r"within the E12 resolution \(21.2 %\)"),
    (size_range_reference, dict(angle_limit_deg=200.0), ValueError, "angle_limit_deg must be below 180"),
    (size_range_reference, dict(angle_limit_deg=0.0), ValueError, "angle_limit_deg must be a positive"),
    (size_range_reference, dict(amp_gain=60.0), ValueError, "would reach the 12 V supply"),
    (size_range_reference, dict(amp_gain=55.0), ValueError, r"exceeds the op-amp output swing of \+/-10.5 V"),
    (size_range_reference, dict(series="E97"), ValueError, "series must be a resistor series"),
    (sizing.thesis_sizing, dict(kind="bridge"), ValueError, "kind must be one of diffamp, bridge_balance"),
    (size_diffamp, dict(gian=9.81), TypeError, "unexpected keyword argument 'gian'"),
]


@pytest.mark.parametrize(
    "calc, kwargs, exc, message", BAD,
    ids=[
        "diffamp-negative", "diffamp-nan", "diffamp-str", "diffamp-unreachable", "diffamp-E7",
        "diffamp-E6", "diffamp-range", "bridge-outside", "bridge-inf", "bridge-R6",
        "diff-w1>w2", "diff-w1=w2", "diff-w1-zero", "diff-kd-negative", "diff-c-E96",
        "diff-r-E6", "diff-kd-huge", "summer-3", "summer-zeros", "summer-nan", "summer-scalar",
        "summer-gain-high", "summer-gain-low", "summer-pot-negative", "summer-pot-2",
        "summer-pot-gap", "summer-pot-span", "summer-rf", "dz-pos-negative", "dz-neg-positive",
        "dz-vs-rail", "dz-off-rail", "dz-swing", "dz-rails-cannot", "dz-rails-order",
        "dz-vs-order", "dz-E12-resolution", "rr-angle-high", "rr-angle-zero", "rr-supply",
        "rr-swing", "rr-series", "thesis-kind", "unknown-kwarg",
    ],
)
def test_bad_input(calc, kwargs, exc, message):
    with pytest.raises(exc, match=message):
        calc(**kwargs)


# --------------------------------------------------------------------------------------------
# Properties over random feasible targets
# --------------------------------------------------------------------------------------------


@PROPS
@given(gain=log_uniform(0.01, 100.0), series=st.sampled_from(RESISTOR_SERIES))
def test_diffamp_property(gain, series):
    s = size_diffamp(gain, series=series)
    check_parts(s, series)
    assert s.worst_error <= series_step(series)
    for alt in s.alternatives:
        check_parts(alt, series)
        assert alt.worst_error >= s.worst_error


@PROPS
@given(gain=log_uniform(0.01, 100.0))
def test_finer_series_never_worse(gain):
    # E48 < E96 < E192 are nested, so the finer search can only do as well or better
    e48, e96, e192 = (size_diffamp(gain, series=x).worst_error for x in ("E48", "E96", "E192"))
    assert e192 <= e96 <= e48


@PROPS
@given(
    c1=log_uniform(10e-9, 1e-6), r1=log_uniform(3e3, 300e3), r2=log_uniform(3e3, 300e3),
    c2=log_uniform(10e-9, 1e-6),
    r_series=st.sampled_from(RESISTOR_SERIES), c_series=st.sampled_from(CAPACITOR_SERIES),
)
def test_differentiator_property(c1, r1, r2, c2, r_series, c_series):
    # targets made from in-range (not preferred) parts are feasible by construction
    kd, w1, w2 = r2 * c1, 1 / (r1 * c1), 1 / (r2 * c2)
    assume(w2 > 1.01 * w1)
    s = size_differentiator(kd, w1, w2, r_series=r_series, c_series=c_series)
    check_parts(s, r_series, c_series=c_series)
    assert s.worst_error <= max(series_step(r_series), series_step(c_series))
    for alt in s.alternatives:
        check_parts(alt, r_series, c_series=c_series)


@PROPS
@given(
    mags=st.lists(log_uniform(0.1, 100.0), min_size=4, max_size=4),
    signs=st.lists(st.sampled_from([-1.0, 0.0, 1.0]), min_size=4, max_size=4),
    series=st.sampled_from(RESISTOR_SERIES),
)
def test_summer_property(mags, signs, series):
    assume(any(signs))
    gains = [m * s for m, s in zip(mags, signs)]
    s = size_summer(gains, series=series)
    check_parts(s, series)
    assert s.worst_error <= series_step(series)
    for i, g in enumerate(gains, 1):
        assert s.parts[f"invert{i}"] == (1 if g > 0 else 0)
        assert (f"R{i}" in s.parts) == (g != 0)
        assert math.copysign(1, s.achieved[f"gain{i}_v_per_v"]) == math.copysign(1, g) or g == 0


@PROPS
@given(
    mags=st.lists(log_uniform(0.1, 100.0), min_size=4, max_size=4),
    pot=log_uniform(1e3, 1e6),
    series=st.sampled_from(RESISTOR_SERIES),
)
def test_summer_pot_property(mags, pot, series):
    gains = [-m for m in mags]
    try:
        s = size_summer(gains, series=series, pot=pot)
    except ValueError as exc:
        assert "out of reach" in str(exc)
        return
    check_parts(s, series)
    for i, g in enumerate(gains, 1):
        total = s.parts[f"R{i}"] + s.parts[f"w{i}"] * s.parts[f"P{i}"]
        assert s.parts[f"R{i}"] <= 100e3 / abs(g) * (1 + 1e-12)
        assert 100e3 / total == pytest.approx(abs(g), rel=1e-9)


@PROPS
@given(
    hi=st.floats(0.8, 3.0), lo=st.floats(-3.0, -0.8), series=st.sampled_from(("E96", "E192"))
)
def test_deadzone_property(hi, lo, series):
    # Offsets from 0.8 V up are within reach of E96 with R3 <= 1 MOhm. Smaller, nearly
    # symmetric ones (0.67 V / -0.71 V) need a midpoint that R4 and R5 must resolve to better
    # than the series' step, and are refused: see the next test.
    s = size_deadzone_divider(hi, lo, series=series)
    check_parts(s, series)
    assert s.worst_error <= series_step(series)
    v = deadzone_offsets(s.parts["R3"], s.parts["R4"], s.parts["R5"])
    assert v == pytest.approx((s.achieved["v_off_pos_v"], s.achieved["v_off_neg_v"]))


@PROPS
@given(hi=st.floats(0.02, 5.0), lo=st.floats(-5.0, -0.02), series=st.sampled_from(RESISTOR_SERIES))
def test_deadzone_never_returns_beyond_resolution(hi, lo, series):
    # small offsets may be out of a coarse series' reach: then a ValueError says so
    try:
        s = size_deadzone_divider(hi, lo, series=series)
    except ValueError as exc:
        assert "resolution" in str(exc) or "cannot be reached" in str(exc)
        return
    check_parts(s, series)
    assert s.worst_error <= series_step(series)


@PROPS
@given(angle=st.floats(1.0, 150.0), series=st.sampled_from(RESISTOR_SERIES))
def test_range_reference_property(angle, series):
    s = size_range_reference(angle, series=series)
    check_parts(s, series)
    assert s.worst_error <= series_step(series)


@PROPS
@given(frac=st.floats(0.0, 1.0))
def test_bridge_property(frac):
    lo, hi = bridge_balance_range()
    beta0 = lo + frac * (hi - lo)
    s = size_bridge_balance(beta0)
    assert 0.0 <= s.parts["R8_wiper"] <= 1.0
    assert s.achieved["beta0_deg"] == pytest.approx(beta0, abs=1e-6)


# -- the bridge's balance in closed form (each loaded divider is a quadratic) -------------------------

@pytest.mark.parametrize("r_pot", [1e3, 5e3, 20e3], ids=lambda r: f"pot{r:g}")
def test_the_bridge_balance_in_closed_form_agrees_with_brent(r_pot):
    from scipy.optimize import brentq

    from pendulab.circuits.sizing.bridge import _bridge

    s = size_bridge_balance(0.0, r_pot=r_pot)
    b = _bridge(4.94, r_pot, 340.0, 470.0, 470.0, 1e3, None, None, None, None)
    for w in (0.0, 0.1, 0.5, 0.9, 1.0):
        v = b.v_b(w)
        assert b.w_for_b(v) == pytest.approx(w, abs=1e-12)
        beta = b.beta_for(w)
        ref = brentq(lambda x: b.v_a(x) - v, -170.0, 170.0, xtol=1e-13, rtol=1e-15)
        assert beta == pytest.approx(ref, abs=1e-9)
    assert s.achieved["beta0_deg"] == pytest.approx(0.0, abs=1e-9)


# -- a fresh worker's imports -----------------------------------------------------------------------

def test_a_fresh_process_sizes_the_default_chain_without_scipy_optimize_or_numba():
    # a fresh ngspice worker sizes the default chain before its first lock-step run; importing
    # scipy.optimize or numba (the closed loop's compiled kernel, which the lock step does not use)
    # there would cost a good part of its start (docs/performance.md)
    import subprocess
    import sys

    code = ("import sys\n"
            "from pendulab.cosim.loop.lockstep import spice_chain\n"
            "from pendulab.cosim.loop import LoopConfig\n"
            "spice_chain(LoopConfig(fidelity='spice'))\n"
            "print('scipy.optimize' in sys.modules, 'numba' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]
