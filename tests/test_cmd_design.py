"""``pendulab design``, run through the real dispatcher."""
import json

import control
import numpy as np
import pytest

from pendulab.cli.main import main
from pendulab.cli.design import parse_poles


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_design_thesis_json(capsys):
    code, out, err = run(capsys, "design", "--model", "thesis", "--json")
    assert code == 0, err
    data = json.loads(out)
    A, B, K = np.array(data["A"]), np.array(data["B"]), np.array(data["K"])
    assert A.shape == (4, 4) and B.shape == (4,) and K.shape == (4,) and len(data["kz_sys"]) == 4
    # thesis_init.m's numbers (Appendix B.1), to the digits printed
    assert A[3, 2] == pytest.approx(252.312, abs=5e-4) and B[3] == pytest.approx(-1501.385, abs=5e-4)
    K_ref = np.asarray(control.acker(A, B.reshape(4, 1), [-2 + 1.5j, -2 - 1.5j, -10, -10])).reshape(-1)
    np.testing.assert_allclose(K, K_ref, rtol=1e-9)
    poles = np.sort_complex([complex(re, im) for re, im in data["closed_loop_poles"]])
    np.testing.assert_allclose(poles, np.sort_complex([-10, -10, -2 - 1.5j, -2 + 1.5j]), atol=1e-6)
    assert data["summer"]["parts"]["Rf"] == 100e3


def test_design_derived_json_differs_in_the_damping_entries(capsys):
    _, out_t, _ = run(capsys, "design", "--model", "thesis", "--json")
    code, out_d, err = run(capsys, "design", "--model", "derived", "--json")
    assert code == 0, err
    t, d = json.loads(out_t), json.loads(out_d)
    diff = np.abs(np.array(d["A"]) - np.array(t["A"])) > 1e-9
    assert sorted(zip(*np.nonzero(diff))) == [(1, 3), (3, 3)]
    assert d["model"] == "derived"


def test_design_text_shows_every_part(capsys):
    code, out, err = run(capsys, "design")
    assert code == 0, err
    for needle in ("A =", "B =", "K (u = -K x)", "K_sys", "closed-loop poles", "summer parts:", "R1"):
        assert needle in out
    assert err == ""


def test_design_compare_text_and_json(capsys):
    code, out, err = run(capsys, "design", "--compare")
    assert code == 0, err
    assert "A[alpha_ddot, beta_dot]" in out and "Findings:" in out and "UNSTABLE" in out
    code, out, err = run(capsys, "design", "--compare", "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["comparison"]["differing"] == ["A[alpha_ddot, beta_dot]", "A[beta_ddot, beta_dot]"]
    assert data["comparison"]["omission_reproduces_thesis"] is True


def test_design_custom_poles_and_overrides(capsys):
    code, out, err = run(capsys, "design", "--poles=-3,-3,-4+1i,-4-1i", "--set", "b=0", "--json")
    assert code == 0, err
    data = json.loads(out)
    A, B, K = np.array(data["A"]), np.array(data["B"]), np.array(data["K"])
    assert A[1, 3] == 0.0  # b = 0 reached the model
    char = np.poly(A - np.outer(B, K))
    np.testing.assert_allclose(char, np.real(np.poly([-3, -3, -4 + 1j, -4 - 1j])), rtol=1e-8)


def test_design_lqr(capsys):
    code, out, err = run(capsys, "design", "--lqr", "100,1,100,1", "100", "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["method"] == "lqr"
    assert max(re for re, _ in data["closed_loop_poles"]) < 0
    assert data["summer"] is None and "out of reach" in data["summer_error"]


def test_parse_poles_syntax():
    assert parse_poles("-2+1.5j,-2-1.5j,-10,-10") == [-2 + 1.5j, -2 - 1.5j, -10, -10]
    assert parse_poles(" -2+1.5i , -2-1.5i,-10,-10") == [-2 + 1.5j, -2 - 1.5j, -10, -10]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--poles=-2+1.5j,-2,-10,-10"], "closed under complex conjugation"),
        (["--poles=-1,-2,-3"], "poles must be 4 values"),
        (["--poles=-1,-2,x,-4"], "--poles: 'x' is not a number"),
        (["--set", "R=0", "--set", "b=0"], "not controllable"),
        (["--set", "m=-0.0636"], "m must be a positive finite value in kg, got -0.0636"),
        (["--set", "mass=1"], "unknown rig parameter(s) mass"),
        (["--set", "m"], "--set expects NAME=VALUE"),
        (["--set", "m=heavy"], "--set m: expected a number in kg"),
        (["--lqr", "1,1,1", "1"], "--lqr: Q must be 4 comma-separated"),
        (["--lqr", "1,1,1,1", "-1"], "R must be a positive"),
        (["--lqr", "1,1,1,1", "1", "--poles=-1,-2,-3,-4"], "not both"),
        (["--rf", "-100"], "--rf must be a positive"),
        (["--series", "E7"], "--series must be a resistor series"),
    ],
    ids=["not-conjugate", "wrong-count", "bad-token", "uncontrollable", "negative-mass", "unknown-param",
         "set-without-value", "set-not-number", "lqr-q-count", "lqr-negative-r", "both-methods", "negative-rf",
         "bad-series"],
)
def test_bad_input_is_one_line_and_exit_2(capsys, argv, message):
    code, out, err = run(capsys, "design", *argv)
    assert code == 2
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert message in lines[0]
