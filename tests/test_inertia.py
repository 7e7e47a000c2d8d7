"""The pendulum's own inertia I_cm: the derived plant against an independent Lagrangian, b*, every
loop's plant code, the design, and the config."""
from __future__ import annotations

import numpy as np
import pytest

from pendulab.cosim.balance.structures import uncontrollable_damping
from pendulab.cosim.plant.derived import DerivedPlant, derived_linear_model
from pendulab.cosim.plant.params import THESIS_RIG

#: a uniform rod of length 2 L hinged at one end: I_cm = m L^2 / 3
ROD = THESIS_RIG.with_overrides(I_cm=THESIS_RIG.m * THESIS_RIG.L**2 / 3, c=0.002)


# -- an independent Lagrangian, numerically: energies written out, every derivative by finite differences
def _energies(p, q, qd):
    """Kinetic and potential energy of the rig at q = (alpha, theta), qd = their rates."""
    def cm(q):  # the pivot at R from Q, the pendulum's centre of mass at L from the pivot
        a, th = q
        return np.array([p.R * np.sin(a) + p.L * np.sin(th), p.R * np.cos(a) + p.L * np.cos(th)])

    def pivot(q):
        return np.array([p.R * np.sin(q[0]), p.R * np.cos(q[0])])

    def velocity(pos):  # d pos / dt = (d pos / d q) qd, the Jacobian by central differences
        h = 1e-6
        return sum((pos(q + h * e) - pos(q - h * e)) / (2 * h) * qd[i] for i, e in enumerate(np.eye(2)))

    kinetic = (0.5 * p.I * qd[0] ** 2 + 0.5 * p.M * velocity(pivot) @ velocity(pivot)
               + 0.5 * p.m * velocity(cm) @ velocity(cm) + 0.5 * p.I_cm * qd[1] ** 2)
    potential = p.g * (p.M * pivot(q)[1] + p.m * cm(q)[1])
    return kinetic, potential


def _accelerations(p, q, qd, torque):
    """(alpha_ddot, theta_ddot) from Lagrange's equations of :func:`_energies`, all numerically."""
    lag = lambda q, qd: np.subtract(*_energies(p, q, qd))  # noqa: E731
    h = 1e-4

    def dl_dqd(q, qd):
        return np.array([(lag(q, qd + h * e) - lag(q, qd - h * e)) / (2 * h) for e in np.eye(2)])

    mass = np.column_stack([(dl_dqd(q, h * e) - dl_dqd(q, -h * e)) / (2 * h) for e in np.eye(2)])
    cross = np.column_stack([(dl_dqd(q + h * e, qd) - dl_dqd(q - h * e, qd)) / (2 * h) for e in np.eye(2)])
    dl_dq = np.array([(lag(q + h * e, qd) - lag(q - h * e, qd)) / (2 * h) for e in np.eye(2)])
    beta_dot = qd[1] - qd[0]
    force = np.array([torque - p.c * qd[0] + p.b * beta_dot, -p.b * beta_dot])   # Rayleigh: b on beta, c on alpha
    return np.linalg.solve(mass, force + dl_dq - cross @ qd)


def _xdot(p, x, torque):
    a, ad, be, bd = x
    add, tdd = _accelerations(p, np.array([a, a + be]), np.array([ad, ad + bd]), torque)
    return np.array([ad, add, bd, tdd - add])


@pytest.mark.parametrize("rig", [ROD, THESIS_RIG.with_overrides(I_cm=2e-4)], ids=["rod", "heavy-bob"])
def test_the_linear_plant_with_inertia_is_an_independent_lagrangians(rig):
    lin = derived_linear_model(rig)
    h = 1e-5
    A = np.column_stack([(_xdot(rig, h * e, 0.0) - _xdot(rig, -h * e, 0.0)) / (2 * h) for e in np.eye(4)])
    B = (_xdot(rig, np.zeros(4), h) - _xdot(rig, np.zeros(4), -h)) / (2 * h)
    np.testing.assert_allclose(lin.A, A, rtol=2e-5, atol=1e-6 * np.abs(A).max())
    np.testing.assert_allclose(lin.B, B, rtol=2e-5)
    # and the inertia matters: the point mass's plant is a different one
    point = derived_linear_model(rig.with_overrides(I_cm=0.0))
    assert abs(point.A[3, 2] / lin.A[3, 2] - 1) > 0.05


def test_the_nonlinear_plant_with_inertia_is_an_independent_lagrangians():
    plant = DerivedPlant(ROD)
    rng = np.random.default_rng(3)
    for x in rng.normal(scale=[0.5, 2.0, 0.8, 3.0], size=(6, 4)):
        T = float(rng.normal(scale=0.05))
        np.testing.assert_allclose(plant.rhs(x, T), _xdot(ROD, x, T), rtol=1e-5, atol=1e-5)


def test_the_energy_of_the_plant_counts_the_pendulums_spin():
    plant = DerivedPlant(ROD)
    x = np.array([0.1, 0.0, 0.2, 3.0])   # theta_dot = 3 rad/s
    spin = 0.5 * ROD.I_cm * 3.0**2
    without = DerivedPlant(ROD.with_overrides(I_cm=0.0)).energy(x)
    assert float(plant.energy(x) - without) == pytest.approx(spin, rel=1e-12)


@pytest.mark.parametrize("rig", [THESIS_RIG, ROD], ids=["point-mass", "rod"])
def test_b_star_is_where_the_plant_with_inertia_loses_controllability(rig):
    def smallest_singular(b):
        lin = derived_linear_model(rig.with_overrides(b=b))
        C = np.column_stack([np.linalg.matrix_power(lin.A, k) @ lin.B for k in range(4)])
        return np.linalg.svd(C / np.abs(C).max(axis=0), compute_uv=False)[-1]

    bstar = uncontrollable_damping(rig)
    assert smallest_singular(bstar) < 1e-12
    assert smallest_singular(1.1 * bstar) > 1e-5 and smallest_singular(0.9 * bstar) > 1e-5
    if rig is THESIS_RIG:   # the point-mass form, m R L sqrt(g / (L + R))
        p = rig
        assert bstar == pytest.approx(p.m * p.R * p.L * np.sqrt(p.g / (p.L + p.R)), rel=1e-12)
    else:
        assert bstar < uncontrollable_damping(rig.with_overrides(I_cm=0.0))


def test_the_compiled_loop_kernel_steps_the_plant_with_inertia():
    from pendulab.cosim.loop import LoopConfig, kernels, make_design

    c = LoopConfig(model="derived", friction="none", params=ROD)
    f, _ = kernels.loop_derivative(c)
    K = make_design(c).K
    plant = DerivedPlant(ROD)
    for x in np.random.default_rng(1).normal(scale=[0.3, 2.0, 0.3, 2.0], size=(10, 4)):
        np.testing.assert_allclose(f(0.0, x), plant.rhs(x, -float(K @ x)), rtol=1e-12, atol=1e-12)


def test_the_lock_step_float_host_steps_the_plant_with_inertia():
    from pendulab.cosim.loop import LoopConfig, make_friction, make_plant, rk4_step
    from pendulab.cosim.loop.floathost import float_step

    config = LoopConfig(model="derived", friction="deadzone", deadzone_fraction=0.05, params=ROD)
    plant, friction = make_plant(config), make_friction(config)
    step, net = float_step(config, friction, 1e-3)
    for x in np.random.default_rng(2).normal(scale=0.3, size=(10, 4)):
        ref = rk4_step(lambda x, T: plant.rhs(x, friction.net_torque(T, x, plant)), x, 0.0, 1e-3)
        np.testing.assert_allclose(step(x, net(0.0)), ref, rtol=1e-12, atol=1e-15)
        # and not the point mass's step
        point = DerivedPlant(ROD.with_overrides(I_cm=0.0))
        assert not np.allclose(ref, rk4_step(lambda x, T: point.rhs(x, T), x, 0.0, 1e-3), rtol=1e-9, atol=0)


def test_the_derived_design_places_its_poles_on_the_plant_with_inertia():
    from pendulab.cosim.controller.design import design_controller

    d = design_controller(model="derived", params=ROD)
    assert np.allclose(np.sort_complex(np.linalg.eigvals(derived_linear_model(ROD).A - np.outer(d.B, d.K))),
                       np.sort_complex(np.asarray(d.desired_poles)), atol=1e-6)
    thesis = design_controller(model="thesis", params=ROD)
    assert "point-mass" in thesis.text() and "I_cm" in thesis.text()
    assert "point-mass" not in design_controller(model="thesis").text()


def test_the_config_takes_the_inertia_and_writes_it_back(tmp_path):
    from pendulab.cosim.config import ConfigError, config_from_toml

    cfg = config_from_toml("[pendulum]\nI_cm = 6e-5\n", source="rod.toml")
    assert cfg.rig.I_cm == 6e-5 and cfg.source_of("pendulum.I_cm") == "config"
    assert config_from_toml(cfg.to_toml()) == cfg
    assert config_from_toml("").rig.I_cm == 0.0   # the thesis's point mass
    with pytest.raises(ConfigError, match="I_cm"):
        config_from_toml("[pendulum]\nI_cm = -1e-5\n", source="rod.toml")
