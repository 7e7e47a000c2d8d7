"""Controller design: controllability, Ackermann, LQR, system gains, the summer, the result."""
import dataclasses
import json

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pendulab.cosim.controller.design import (
    UncontrollableError,
    acker,
    check_controllable,
    closed_loop_poles,
    design_controller,
    lqr,
    system_gains,
    validate_poles,
)
from pendulab.cosim.plant.params import THESIS_RIG
from pendulab.cosim.plant.derived import derived_linear_model
from pendulab.cosim.plant.thesis_model import THESIS_POLES, thesis_linear_model

THESIS = thesis_linear_model()
DERIVED = derived_linear_model()


def _acker_control(A, B, poles):
    return np.asarray(control.acker(A, B.reshape(-1, 1), poles), dtype=float).reshape(-1)


# ---------------------------------------------------------------------------------------------
# Ackermann


def test_thesis_gain_places_the_thesis_poles_and_equals_python_control():
    K = acker(THESIS.A, THESIS.B, THESIS_POLES)
    got = closed_loop_poles(THESIS.A, THESIS.B, K)
    want = np.sort_complex(np.array(THESIS_POLES))
    # a double pole at -10 moves by ~sqrt(eps |A|) under rounding: 1e-6 is ample
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-6)
    np.testing.assert_allclose(K, _acker_control(THESIS.A, THESIS.B, list(THESIS_POLES)), rtol=1e-9)


@pytest.mark.parametrize(
    "poles",
    [
        [-2 + 1.5j, -2 - 1.5j, -10, -10],
        [-3, -3, -3, -3],
        [-1, -2, -3, -4],
        [-5 + 2j, -5 - 2j, -5 + 2j, -5 - 2j],
        [-20, -1 + 1j, -1 - 1j, -0.5],
    ],
    ids=["thesis", "quadruple-real", "distinct-real", "repeated-pair", "mixed"],
)
@pytest.mark.parametrize("model", [THESIS, DERIVED], ids=["thesis-model", "derived-model"])
def test_acker_any_poles_including_repeated(model, poles):
    K = acker(model.A, model.B, poles)
    # compare characteristic polynomials: eigenvalues of a repeated pole are ill-conditioned
    char = np.poly(model.A - np.outer(model.B, K))
    np.testing.assert_allclose(char, np.real(np.poly(poles)), rtol=1e-8, atol=1e-8 * np.abs(np.poly(poles)).max())
    np.testing.assert_allclose(K, _acker_control(model.A, model.B, poles), rtol=1e-8)


@given(
    re=st.lists(st.floats(-30, -0.1), min_size=2, max_size=2),
    im=st.floats(0.1, 10.0),
    re_pair=st.floats(-30, -0.1),
)
@settings(max_examples=40, deadline=None)
def test_acker_property_random_conjugate_closed_sets(re, im, re_pair):
    poles = [re[0], re[1], complex(re_pair, im), complex(re_pair, -im)]
    K = acker(THESIS.A, THESIS.B, poles)
    char = np.poly(THESIS.A - np.outer(THESIS.B, K))
    want = np.real(np.poly(poles))
    np.testing.assert_allclose(char, want, rtol=1e-7, atol=1e-7 * np.abs(want).max())


def test_thesis_gains_are_all_negative_without_damping():
    # Section 3.2.2: "with damping equal to zero ... the values of K are all negative"
    p = dataclasses.replace(THESIS_RIG, b=0.0)
    K = acker(thesis_linear_model(p).A, thesis_linear_model(p).B, THESIS_POLES)
    assert np.all(K < 0)
    # and with the estimated damping b = 0.004 they are all positive
    assert np.all(acker(THESIS.A, THESIS.B, THESIS_POLES) > 0)


@pytest.mark.parametrize(
    "poles, message",
    [
        ([-2 + 1.5j, -2, -10, -10], r"closed under complex conjugation: \(-2\+1\.5j\) has no conjugate"),
        ([-2 + 1.5j, -2 - 1.4j, -10, -10], r"closed under complex conjugation"),
        ([-2 - 1.5j, -1, -10, -10], r"\(-2-1\.5j\) has no conjugate partner \(-2\+1\.5j\)"),
        ([-1, -2, -3], r"poles must be 4 values, one per state, got 3"),
        ([-1, -2, -3, -4, -5], r"got 5"),
        ([-1, -2, float("nan"), -4], r"poles must be finite"),
        (["a", -2, -3, -4], r"poles must be a sequence of 4 numbers"),
    ],
    ids=["missing-conjugate", "wrong-conjugate", "lower-only", "too-few", "too-many", "nan", "not-a-number"],
)
def test_bad_poles_are_rejected(poles, message):
    with pytest.raises(ValueError, match=message):
        acker(THESIS.A, THESIS.B, poles)


def test_validate_poles_accepts_repeats_and_rounds_tiny_imaginary_parts():
    p = validate_poles([-10 + 1e-14j, -10, -2 + 1.5j, -2 - 1.5j])
    assert p.tolist() == [-10, -10, -2 - 1.5j, -2 + 1.5j]


# ---------------------------------------------------------------------------------------------
# Controllability


def test_thesis_pair_is_controllable():
    W = check_controllable(THESIS.A, THESIS.B)
    assert np.linalg.matrix_rank(W) == 4


@pytest.mark.parametrize(
    "A, B",
    [
        (np.diag([1.0, 2.0, 3.0, 4.0]), np.array([1.0, 1.0, 0.0, 1.0])),
        (np.eye(4), np.ones(4)),
        (np.zeros((4, 4)), np.zeros(4)),
    ],
    ids=["decoupled-mode", "repeated-eigenvalue", "zero"],
)
def test_uncontrollable_pairs_raise(A, B):
    with pytest.raises(UncontrollableError, match=r"not controllable: the controllability matrix has rank [0-3] of 4"):
        acker(A, B, THESIS_POLES)


def test_pivot_on_the_motor_axis_without_damping_is_uncontrollable():
    # R = 0: the motor cannot move the pivot; with b = 0 nothing couples it to the pendulum
    p = THESIS_RIG.with_overrides(R=0.0, b=0.0)
    for model in ("thesis", "derived"):
        with pytest.raises(ValueError, match="not controllable"):
            design_controller(model, params=p, summer=False)
    # hinge damping alone couples them again
    assert design_controller("thesis", params=THESIS_RIG.with_overrides(R=0.0), summer=False).stable


# ---------------------------------------------------------------------------------------------
# LQR


def test_lqr_matches_python_control_and_stabilises():
    Q, R = np.diag([100.0, 1.0, 100.0, 1.0]), 100.0
    K = lqr(THESIS.A, THESIS.B, np.diag(Q), R)
    K_ref, _, _ = control.lqr(THESIS.A, THESIS.B.reshape(4, 1), Q, np.array([[R]]))
    np.testing.assert_allclose(K, np.asarray(K_ref).reshape(-1), rtol=1e-7)
    assert np.max(closed_loop_poles(THESIS.A, THESIS.B, K).real) < 0


@pytest.mark.parametrize(
    "Q, R, message",
    [
        ([1, 1, 1, 1], 0.0, "R must be a positive finite scalar weight"),
        ([1, 1, 1, 1], -1.0, "R must be a positive"),
        ([1, 1, 1], 1.0, r"Q must be 4 finite diagonal weights or a 4x4 matrix"),
        ([1, -1, 1, 1], 1.0, "Q must be positive semi-definite"),
        (np.array([[1, 2, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]), 1.0, "Q must be symmetric"),
    ],
    ids=["zero-R", "negative-R", "short-Q", "indefinite-Q", "asymmetric-Q"],
)
def test_lqr_rejects_bad_weights(Q, R, message):
    with pytest.raises(ValueError, match=message):
        lqr(THESIS.A, THESIS.B, Q, R)


def test_lqr_with_zero_state_weight_mirrors_the_unstable_poles():
    # minimum-energy stabilisation: unstable open-loop poles reflected into the left half-plane
    K = lqr(THESIS.A, THESIS.B, [0, 0, 0, 0], 1.0)
    ol = np.linalg.eigvals(THESIS.A)
    want = np.sort_complex(-np.abs(ol.real) + 1j * ol.imag)
    np.testing.assert_allclose(closed_loop_poles(THESIS.A, THESIS.B, K), want, atol=1e-6)


def test_lqr_without_a_stabilising_solution_raises():
    # two undamped oscillators, unweighted: the Hamiltonian has imaginary-axis eigenvalues
    A = np.array([[0, 1, 0, 0], [-1, 0, 0, 0], [0, 0, 0, 1], [0, 0, -4, 0.0]])
    with pytest.raises(ValueError, match="no stabilising solution"):
        lqr(A, np.array([0, 1.0, 0, 1.0]), [0, 0, 0, 0], 1.0)


# ---------------------------------------------------------------------------------------------
# System gains (Appendix B.3) and the summer


def test_system_gains_as_kz_system_m():
    K = acker(THESIS.A, THESIS.B, THESIS_POLES)
    p = THESIS_RIG
    # Kz_system.m, typed again: Kz_sys = K/Km/Ka, then per signal
    ref = K / 0.1697 / 1.9368
    ref = ref / np.array([0.2504, 0.0286, (0.014529 * 180 / np.pi) * 9.8147,
                          (0.014529 * 180 / np.pi) * 9.8147 * 0.0105])
    np.testing.assert_allclose(system_gains(K, p), ref, rtol=1e-12)


def test_system_gains_agree_with_the_summer_targets_of_circuits():
    from pendulab.circuits.sizing import THESIS_TARGETS

    kz = design_controller("thesis", summer=False).kz_sys
    # the circuits' summer targets are -K_sys (u = -K x through an inverting summer)
    np.testing.assert_allclose(-kz, THESIS_TARGETS["summer"]["gains"], rtol=1e-6)


def test_design_result_sizes_the_summer_and_serialises():
    d = design_controller("thesis")
    assert d.summer is not None, d.summer_error
    achieved = np.array([d.summer.achieved[f"gain{i}_v_per_v"] for i in range(1, 5)])
    # E96 resistors: each gain within about half a series step (~1.2 %)
    np.testing.assert_allclose(achieved, -d.kz_sys, rtol=0.013)
    data = json.loads(d.to_json())
    assert {"A", "B", "K", "kz_sys", "closed_loop_poles", "schema_version"} <= set(data)
    assert np.array(data["A"]).shape == (4, 4) and len(data["B"]) == 4 and len(data["kz_sys"]) == 4
    poles = np.sort_complex([complex(re, im) for re, im in data["closed_loop_poles"]])
    np.testing.assert_allclose(poles, np.sort_complex(THESIS_POLES), atol=1e-6)
    assert "R1" in data["summer"]["parts"]
    text = d.text()
    assert "K_sys" in text and "summer parts:" in text


def test_design_reports_a_summer_it_cannot_build_without_failing():
    d = design_controller("thesis", lqr_weights=([100, 1, 100, 1], 100))
    assert d.method == "lqr" and d.stable
    assert d.summer is None and "out of reach" in d.summer_error


def test_derived_gain_differs_from_thesis_gain_by_b_in_beta_dot():
    Kt = design_controller("thesis", summer=False).K
    Kd = design_controller("derived", summer=False).K
    np.testing.assert_allclose(Kd - Kt, [0, 0, 0, THESIS_RIG.b], atol=1e-12)


def test_design_rejects_both_methods_and_unknown_models():
    with pytest.raises(ValueError, match="not both"):
        design_controller(poles=THESIS_POLES, lqr_weights=([1, 1, 1, 1], 1.0), summer=False)
    with pytest.raises(ValueError, match="model must be one of thesis, derived"):
        design_controller("cart", summer=False)


def _peak_torque_from_alpha0(params, alpha0=0.02, t_end=5.0):
    from scipy.integrate import solve_ivp

    model = thesis_linear_model(params)
    K = acker(model.A, model.B, THESIS_POLES)
    Acl = model.A - np.outer(model.B, K)
    t = np.linspace(0.0, t_end, 20001)
    sol = solve_ivp(lambda _t, x: Acl @ x, (0.0, t_end), [alpha0, 0, 0, 0], t_eval=t, rtol=1e-11, atol=1e-14)
    return float(np.max(np.abs(K @ sol.y)))


def test_thesis_peak_torque_supports_the_codes_pendulum_mass():
    # Section 5.2: "the peak torque of 0.0154 Nm required for the stabilization of the pendulum".
    # The linear loop from the initial condition of Figures 6-1/6-2 (alpha = 0.02 rad) needs
    # 0.0153 N m with thesis_init.m's m = 0.0636 kg; Table 4.2's 0.00636 kg would need a
    # tenth of that. (The thesis attributes the figure to Figure 3-4's run; 1 % tolerance.)
    from pendulab.cosim.plant.params import M_PENDULUM_TABLE_4_2

    assert _peak_torque_from_alpha0(THESIS_RIG) == pytest.approx(0.0154, rel=0.01)
    table = _peak_torque_from_alpha0(dataclasses.replace(THESIS_RIG, m=M_PENDULUM_TABLE_4_2))
    assert table < 0.2 * 0.0154
