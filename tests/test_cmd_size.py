"""``pendulab size``: tables, JSON, and one-line errors with exit status 2."""
import json

import pytest

from pendulab.circuits.sizing import thesis_sizing
from pendulab.cli.main import main

KINDS = {
    "diffamp": "diffamp",
    "bridge-balance": "bridge_balance",
    "differentiator": "differentiator",
    "summer": "summer",
    "deadzone": "deadzone",
    "range-reference": "range_reference",
}


@pytest.mark.parametrize("kind", list(KINDS), ids=list(KINDS))
def test_defaults_print_the_thesis_table(kind, capsys):
    assert main(["size", kind]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    s = thesis_sizing(KINDS[kind])
    assert out.startswith(f"{s.kind} sizing")
    for header in ("part", "target", "wanted", "achieved", "error", "worst error"):
        assert header in out
    for name in s.parts:
        assert name in out
    if s.alternatives:
        assert "alternatives (best first):" in out
        assert f"{len(s.alternatives)}. worst" in out


@pytest.mark.parametrize("kind", list(KINDS), ids=list(KINDS))
def test_json_matches_the_library(kind, capsys):
    assert main(["size", kind, "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d == json.loads(json.dumps(thesis_sizing(KINDS[kind]).to_dict()))


def test_targets_and_series_options(capsys):
    assert main(["size", "differentiator", "--kd", "0.02", "--w1", "50", "--w2", "500",
                 "--series", "E24", "--c-series", "E6", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["targets"] == {"kd_s": 0.02, "w1_rad_s": 50.0, "w2_rad_s": 500.0}
    assert d["series"] == {"R": "E24", "C": "E6"}


def test_summer_gains_and_pots(capsys):
    assert main(["size", "summer", "--gains", "-3.4", "-4.4", "0", "0.78", "--pot", "10e3", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["targets"]["gain1_v_per_v"] == -3.4
    assert "R3" not in d["parts"] and d["parts"]["invert4"] == 1
    assert d["parts"]["P1"] == 10e3 and 0 <= d["parts"]["w1"] <= 1
    assert d["worst_error"] < 1e-12


def test_diffamp_gain_e24(capsys):
    assert main(["size", "diffamp", "--gain", "10", "--series", "e24"]) == 0
    out = capsys.readouterr().out
    assert "diffamp sizing (R: E24)" in out and "10k ohm" in out


BAD = [
    (["size", "bogus"], "unknown sizing kind 'bogus'; known: diffamp, bridge-balance, differentiator"),
    (["size", "diffamp", "--series", "E7"], "series must be a resistor series, one of E12, E24, E48, E96, E192; got 'E7'"),
    (["size", "differentiator", "--c-series", "E96"], "c_series must be a capacitor series, one of E6, E12"),
    (["size", "differentiator", "--w1", "400"], "w2_rad_s must exceed w1_rad_s"),
    (["size", "diffamp", "--gain", "-2"], "gain must be a positive finite value"),
    (["size", "diffamp", "--gain", "5000"], "out of reach"),
    (["size", "summer", "--gains", "-1000", "1", "1", "1"], "gain -1000 (input 1) is out of reach"),
    (["size", "summer", "--pot", "1e3", "2e3"], "--pot takes one pot resistance or four, got 2"),
    (["size", "deadzone", "--v-off-pos", "-0.1"], "v_off_pos must be a positive offset"),
    (["size", "bridge-balance", "--beta0-deg", "120"], "beta0_deg must lie in the balancing pot's range"),
    (["size", "range-reference", "--amp-gain", "55"], "exceeds the op-amp output swing"),
    (["size", "diffamp", "--bogus", "3"], "size diffamp: unrecognized arguments: --bogus 3"),
    (["size", "diffamp", "--gain", "abc"], "size diffamp: argument --gain: invalid float value: 'abc'"),
]


@pytest.mark.parametrize(
    "argv, message", BAD,
    ids=["unknown-kind", "unknown-series", "capacitor-series", "w1-above-w2", "negative-gain",
         "gain-unreachable", "summer-unreachable", "pot-count", "deadzone-sign", "bridge-range",
         "range-swing", "unknown-option", "bad-number"],
)
def test_bad_input_is_one_line_and_exit_2(argv, message, capsys):
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.count("\n") == 1, err
    assert err.startswith("pendulab: error: ")
    assert message in err
    assert "Traceback" not in err


def test_help_lists_kinds(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["size", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for kind in KINDS:
        assert kind in out


def test_kind_help(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["size", "differentiator", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for option in ("--kd", "--w1", "--w2", "--series", "--c-series", "--json"):
        assert option in out
