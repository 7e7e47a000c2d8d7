"""The plant: parameters, the derived nonlinear model, its linearisation, the thesis's model and
their comparison."""
import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pendulab.cosim.controller.compare import compare_models
from pendulab.cosim.plant.params import (
    I_TABLE_4_2,
    J_TABLE_4_1,
    KP_APPENDIX_A1,
    M_PENDULUM_TABLE_4_2,
    THESIS_RIG,
    RigParams,
)
from pendulab.cosim.plant.derived import DerivedPlant, LinearModel, derive, derived_linear_model
from pendulab.cosim.plant.thesis_model import thesis_linear_model

RIGS = [
    pytest.param(THESIS_RIG, id="thesis"),
    pytest.param(dataclasses.replace(THESIS_RIG, b=0.0), id="b0"),
    pytest.param(dataclasses.replace(THESIS_RIG, m=M_PENDULUM_TABLE_4_2), id="m-table-4.2"),
    pytest.param(dataclasses.replace(THESIS_RIG, c=0.01, b=0.02, M=0.2, L=0.3), id="lab-variant"),
]


def thesis_init_reference(b=0.004, m=0.0636):
    """A and B computed as thesis_init.m does (Appendix B.1), typed in again, independently of
    pendulab.cosim.plant.thesis_model."""
    L = 0.0532
    R = 0.0725
    g = 9.81
    c = 0.0
    M = 0.05338
    R_clamp = 0.0375
    M_clamp = 0.2106
    J = 9.97e-4
    I = J + M_clamp * R_clamp**2
    den = M * R**2 + I
    A = np.array([
        [0, 1, 0, 0],
        [M * g * R / den, -c / den, -m * g * R / den, b * R / (L * den)],
        [0, 0, 0, 1],
        [g * (I - M * R * L) / (L * den), c * (R + L) / (L * den),
         g * ((M + m) * R**2 + I + m * L * R) / (L * den),
         -b * (((M + m) * R**2 + I) / (m * L) + R) / (L * den)],
    ])
    B = np.array([0, 1 / den, 0, -(R + L) / (L * den)])
    return A, B


# ---------------------------------------------------------------------------------------------
# Parameters


def test_thesis_rig_uses_the_codes_pendulum_mass_not_table_4_2s():
    assert THESIS_RIG.m == 0.0636
    assert M_PENDULUM_TABLE_4_2 == 0.00636
    # The numbers thesis_init.m prints need the code's m: A[1][2] = -m g R / den = -28.743;
    # the table's mass would give a tenth of that.
    assert thesis_linear_model(THESIS_RIG).A[1, 2] == pytest.approx(-28.743, abs=5e-4)
    table = thesis_linear_model(dataclasses.replace(THESIS_RIG, m=M_PENDULUM_TABLE_4_2))
    assert table.A[1, 2] == pytest.approx(-2.8743, abs=5e-5)


def test_total_inertia_matches_table_4_2_only_with_the_codes_J():
    assert round(THESIS_RIG.I, 6) == I_TABLE_4_2
    with_table_j = dataclasses.replace(THESIS_RIG, J=J_TABLE_4_1)
    assert round(with_table_j.I, 6) != I_TABLE_4_2
    assert THESIS_RIG.Kp == 0.2504 and KP_APPENDIX_A1 == 0.2584
    assert THESIS_RIG.Kbp == pytest.approx(0.014529 * 180 / math.pi, rel=1e-15)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"m": -0.1}, "m must be a positive finite value in kg, got -0.1"),
        ({"m": 0.0}, "m must be a positive finite value in kg"),
        ({"M": float("nan")}, "M must be a non-negative finite value in kg, got nan"),
        ({"L": float("inf")}, "L must be a positive finite value in m"),
        ({"b": -1e-3}, "b must be a non-negative finite value"),
        ({"J": "1e-3"}, "J must be a positive finite value in kg m^2, got '1e-3'"),
        ({"Ka": True}, "Ka must be a positive finite value in A/V, got True"),
        ({"R_clamp": -0.01}, "R_clamp must be a non-negative"),
    ],
    ids=["negative-m", "zero-m", "nan-M", "inf-L", "negative-b", "string-J", "bool-Ka", "negative-R_clamp"],
)
def test_rig_params_reject_bad_values(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("^", r"\^").replace("(", r"\(")):
        RigParams(**kwargs)


def test_with_overrides_rejects_unknown_names_listing_known():
    with pytest.raises(ValueError, match=r"unknown rig parameter\(s\) mass; known: L, m, I_cm, R"):
        THESIS_RIG.with_overrides(mass=1.0)


# ---------------------------------------------------------------------------------------------
# The thesis's model


def test_thesis_model_reproduces_thesis_init_to_1e9():
    A_ref, B_ref = thesis_init_reference()
    model = thesis_linear_model()
    np.testing.assert_allclose(model.A, A_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(model.B, B_ref, rtol=0, atol=1e-9)


def test_thesis_model_matches_the_printed_reference_numbers():
    model = thesis_linear_model()
    # thesis_init.m's output with b = 0.004, m = 0.0636, to the digits given
    # (each quantity to half a unit of its last printed digit)
    for got, want, tol in (
        (model.A[1], [24.124, 0, -28.743, 3.4638], [5e-4, 0, 5e-4, 5e-5]),
        (model.A[3], [127.398, 0, 252.312, -30.406], [5e-4, 0, 5e-4, 5e-4]),
        (model.B, [0, 635.43, 0, -1501.385], [0, 5e-3, 0, 5e-4]),
    ):
        assert np.all(np.abs(got - np.array(want)) <= np.array(tol)), (got, want)


# ---------------------------------------------------------------------------------------------
# The derived nonlinear model


@pytest.mark.parametrize("params", RIGS)
def test_derived_linearisation_equals_finite_difference_jacobian(params):
    plant = DerivedPlant(params)
    lin = derived_linear_model(params)
    x0 = np.zeros(4)
    h = 1e-6
    J = np.empty((4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = h
        J[:, j] = (plant.rhs(x0 + e, 0.0) - plant.rhs(x0 - e, 0.0)) / (2 * h)
    Bfd = (plant.rhs(x0, h) - plant.rhs(x0, -h)) / (2 * h)
    # central differences: truncation ~h^2 |f'''|, rounding ~eps |f| / h
    np.testing.assert_allclose(lin.A, J, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(lin.B, Bfd, rtol=1e-6, atol=1e-6)


def test_derived_pendulum_equation_is_thesis_eq_2_39():
    # eq. (2.39), the thesis's nonlinear pendulum equation by angular momentum about P:
    # m L R sin(theta-alpha) alpha_dot^2 + m L R cos(theta-alpha) alpha_ddot + m L^2 theta_ddot
    #   = m g L sin(theta) - b (theta_dot - alpha_dot)
    p = dataclasses.replace(THESIS_RIG, c=0.003)
    plant = DerivedPlant(p)
    rng = np.random.default_rng(1)
    x = rng.uniform(-2.0, 2.0, size=(50, 4))
    T = rng.uniform(-0.1, 0.1, size=50)
    add, bdd = plant.accelerations(x, T)
    a, ad, be, bd = x.T
    th, thd, thdd = a + be, ad + bd, add + bdd
    lhs = p.m * p.L * p.R * np.sin(th - a) * ad**2 + p.m * p.L * p.R * np.cos(th - a) * add + p.m * p.L**2 * thdd
    rhs = p.m * p.g * p.L * np.sin(th) - p.b * (thd - ad)
    np.testing.assert_allclose(lhs, rhs, rtol=1e-10, atol=1e-12)


def test_energy_is_conserved_without_losses_over_10s_free_swing():
    p = dataclasses.replace(THESIS_RIG, b=0.0, c=0.0)
    plant = DerivedPlant(p)
    x0 = np.array([0.3, 0.0, 0.5, 0.0])
    sol = solve_ivp(lambda t, x: plant.rhs(x, 0.0), (0.0, 10.0), x0, method="DOP853", rtol=1e-12, atol=1e-12,
                    dense_output=False, t_eval=np.linspace(0, 10, 201))
    assert sol.success
    E = plant.energy(sol.y.T)
    E0 = float(plant.energy(x0))
    assert abs(E0) > 0.05  # a meaningful scale for the relative drift
    # the swing is large: both angles travel far, so this is not a trivial rest state
    assert np.ptp(sol.y[0]) > 1.0 and np.ptp(sol.y[2]) > 1.0
    assert np.max(np.abs(E - E0)) / abs(E0) < 1e-6


def test_energy_rate_is_motor_power_minus_losses():
    # dE/dt = T alpha_dot - b beta_dot^2 - c alpha_dot^2: checks the signs of both dampers
    p = dataclasses.replace(THESIS_RIG, b=0.01, c=0.02)
    plant = DerivedPlant(p)
    rng = np.random.default_rng(7)
    x = rng.uniform(-1.0, 1.0, size=(20, 4))
    T = rng.uniform(-0.05, 0.05, size=20)
    f = plant.rhs(x, T)
    h = 1e-6
    dEdt = (plant.energy(x + h * f) - plant.energy(x - h * f)) / (2 * h)
    power = T * x[:, 1] - p.b * x[:, 3] ** 2 - p.c * x[:, 1] ** 2
    np.testing.assert_allclose(dEdt, power, rtol=1e-5, atol=1e-9)


def test_rhs_broadcasts_over_batch_axes_and_matches_single_states():
    plant = DerivedPlant()
    rng = np.random.default_rng(3)
    x = rng.normal(size=(3, 5, 4))
    T = rng.normal(scale=0.05, size=(3, 5))
    batch = plant.rhs(x, T)
    assert batch.shape == (3, 5, 4)
    single = np.array([[plant.rhs(x[i, j], float(T[i, j])) for j in range(5)] for i in range(3)])
    np.testing.assert_allclose(batch, single, rtol=1e-13, atol=1e-13)
    # a scalar torque broadcasts too
    np.testing.assert_allclose(plant.rhs(x, 0.01)[1, 2], plant.rhs(x[1, 2], 0.01), rtol=1e-13)


def test_rhs_batch_of_parameter_variants():
    variants = [THESIS_RIG, dataclasses.replace(THESIS_RIG, b=0.0), dataclasses.replace(THESIS_RIG, m=0.1)]
    batch = DerivedPlant(variants)
    assert batch.batch_size == 3
    x = np.tile([0.02, 0.0, -0.01, 0.1], (3, 1))
    out = batch.rhs(x, np.array([0.0, 0.01, -0.01]))
    for k, p in enumerate(variants):
        np.testing.assert_allclose(out[k], DerivedPlant(p).rhs(x[k], [0.0, 0.01, -0.01][k]), rtol=1e-13)
    assert not np.allclose(out[0], out[2])


def test_rhs_rejects_a_state_of_the_wrong_length():
    with pytest.raises(ValueError, match="last axis of length 4"):
        DerivedPlant().rhs(np.zeros(3), 0.0)


def test_hold_torque_zeroes_alpha_ddot():
    plant = DerivedPlant()
    x = np.array([[0.1, 0.3, -0.2, 0.5], [0.0, 0.0, 0.05, 0.0]])
    T = plant.hold_torque(x)
    np.testing.assert_allclose(plant.rhs(x, T)[:, 1], 0.0, atol=1e-12)
    assert np.all(T != 0)


def test_derivation_is_cached():
    assert derive() is derive()


# ---------------------------------------------------------------------------------------------
# The two linear models side by side


def test_models_coincide_without_hinge_damping():
    p = dataclasses.replace(THESIS_RIG, b=0.0)
    np.testing.assert_allclose(derived_linear_model(p).A, thesis_linear_model(p).A, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(derived_linear_model(p).B, thesis_linear_model(p).B, rtol=1e-12, atol=1e-12)


def test_dropping_the_hinge_reaction_on_the_base_reproduces_the_thesis():
    for p in (THESIS_RIG, dataclasses.replace(THESIS_RIG, c=0.01, b=0.02, M=0.2)):
        lin = derived_linear_model(p, hinge_reaction_on_base=False)
        np.testing.assert_allclose(lin.A, thesis_linear_model(p).A, rtol=1e-12, atol=1e-12)


def test_comparison_finds_the_two_damping_entries_and_explains_them():
    cmp = compare_models()
    assert [(e.matrix, e.row, e.col) for e in cmp.differing] == [("A", 1, 3), ("A", 3, 3)]
    assert cmp.omission_reproduces_thesis and cmp.delta_is_b_times_B
    a13, a33 = cmp.differing
    b, R, L, I, M = THESIS_RIG.b, THESIS_RIG.R, THESIS_RIG.L, THESIS_RIG.I, THESIS_RIG.M
    den = M * R**2 + I
    assert a13.abs_difference == pytest.approx(b / den, rel=1e-9)
    assert a33.abs_difference == pytest.approx(-b * (R + L) / (L * den), rel=1e-9)
    assert all(e.explanation for e in cmp.differing)
    assert all(not e.explanation for e in cmp.entries if e.same_formula)
    assert "acting back on the base" in a13.explanation and "2.57" in a13.explanation
    # the gains placing the same poles differ by b in the beta_dot entry only
    np.testing.assert_allclose(cmp.K_derived - cmp.K_thesis, [0, 0, 0, b], atol=1e-12)
    text = cmp.text()
    assert "A[alpha_ddot, beta_dot]" in text and "Findings:" in text
    d = cmp.to_dict()
    assert d["differing"] == ["A[alpha_ddot, beta_dot]", "A[beta_ddot, beta_dot]"]
    assert len(d["entries"]) == 20


def test_thesis_gain_on_the_derived_plant_is_unstable_on_the_thesis_rig():
    # The finding that matters: K placed on eq. (2.66) does not stabilise the derived plant at
    # b = 0.004 (the effective beta_dot gain is short by b).
    cmp = compare_models()
    assert np.max(cmp.derived_poles_with_thesis_K.real) > 0
    lin = derived_linear_model()
    K = cmp.K_thesis
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(lin.A - np.outer(lin.B, K))), cmp.derived_poles_with_thesis_K, rtol=1e-9
    )


def test_linear_model_rhs_and_batch():
    m = thesis_linear_model()
    x = np.array([0.01, 0.0, -0.02, 0.1])
    np.testing.assert_allclose(m.rhs(x, 0.003), m.A @ x + 0.003 * m.B, rtol=1e-14)
    stacked = LinearModel.stack([m, derived_linear_model()])
    out = stacked.rhs(np.stack([x, x]), np.array([0.0, 0.0]))
    np.testing.assert_allclose(out[0], m.A @ x, rtol=1e-14)
    assert not np.allclose(out[0], out[1])
    with pytest.raises(ValueError, match=r"A must have shape \(\.\.\., 4, 4\)"):
        LinearModel("bad", np.eye(3), np.zeros(3))
