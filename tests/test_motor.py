"""Servo amplifier, motor, and the friction models of the closed loop."""
import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pendulab.cosim.plant.motor import (
    CoulombStiction,
    DeadZone,
    NoFriction,
    ServoMotor,
    friction_model,
    velocity_band_for_step,
)
from pendulab.cosim.plant.params import THESIS_RIG
from pendulab.cosim.plant.derived import DerivedPlant
from pendulab.cosim.plant.thesis_model import thesis_linear_model

PLANT = DerivedPlant()


def rk4(f, x0, h, n):
    x = np.array(x0, dtype=float)
    out = [x]
    for _ in range(n):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x)
    return np.array(out)


# ---------------------------------------------------------------------------------------------
# Servo amplifier and motor


def test_servo_motor_gains_of_table_4_1():
    motor = ServoMotor.from_params()
    assert motor.current(1.0) == pytest.approx(1.9368)
    assert motor.torque(1.0) == pytest.approx(1.9368 * 0.1697)
    assert motor.voltage_for(motor.torque(0.37)) == pytest.approx(0.37)


def test_appendix_a5_thresholds_in_torque():
    # Appendix A.5: +0.12 V / -0.08 V "correspond to torques of -0.027 Nm and 0.040 Nm"
    dz = DeadZone.appendix_a5()
    assert dz.threshold_pos == pytest.approx(0.040, abs=1e-3)
    assert dz.threshold_neg == pytest.approx(0.027, abs=1e-3)
    assert dz.threshold_pos == pytest.approx(0.12 * 1.9368 * 0.1697, rel=1e-12)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"Ka": -1.0}, "Ka must be a positive finite value in A/V"),
        ({"Km": 0.0}, "Km must be a positive finite value in N m/A"),
    ],
    ids=["negative-Ka", "zero-Km"],
)
def test_servo_motor_rejects_bad_gains(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ServoMotor(**kwargs)


# ---------------------------------------------------------------------------------------------
# The thesis's dead zone


@pytest.mark.parametrize(
    "torque, expected",
    [
        (0.0, 0.0),
        (0.03, 0.0),
        (-0.03, 0.0),
        (0.0306, 0.0),
        (0.05, 0.05 - 0.0306),
        (-0.05, -0.05 + 0.0306),
    ],
    ids=["zero", "inside-pos", "inside-neg", "at-threshold", "above", "below"],
)
def test_dead_zone_loses_small_torque_and_reduces_large(torque, expected):
    assert DeadZone.from_fraction(1.0).net_torque(torque) == pytest.approx(expected, abs=1e-15)


def test_dead_zone_fractions_of_figure_6_2():
    # Section 6.1: 1 % -> T_f = 3.06e-4, 10 % -> 3.06e-3
    assert DeadZone.from_fraction(0.01).threshold_pos == pytest.approx(3.06e-4, rel=1e-12)
    assert friction_model("deadzone", 0.1).threshold_pos == pytest.approx(3.06e-3, rel=1e-12)
    assert DeadZone.from_fraction(0.0).net_torque(1e-9) == pytest.approx(1e-9)


def test_dead_zone_is_continuous_and_odd_when_symmetric():
    dz = DeadZone.from_fraction(0.5)
    T = np.linspace(-0.1, 0.1, 2001)
    out = dz.net_torque(T)
    assert np.max(np.abs(np.diff(out))) <= np.max(np.diff(T)) + 1e-15
    np.testing.assert_allclose(out, -dz.net_torque(-T), atol=1e-15)


def test_asymmetric_dead_zone():
    dz = DeadZone(0.04, 0.027)
    np.testing.assert_allclose(dz.net_torque([0.035, -0.035, 0.05, -0.05]), [0.0, -0.008, 0.01, -0.023], atol=1e-15)


def test_dead_zone_batch_of_fractions_broadcasts():
    dz = DeadZone.from_fraction(np.array([0.0, 0.01, 0.1]))
    out = dz.net_torque(np.full(3, 0.002))
    np.testing.assert_allclose(out, [0.002, 0.002 - 3.06e-4, 0.0], atol=1e-15)


@pytest.mark.parametrize(
    "build, message",
    [
        (lambda: DeadZone(-0.01), "threshold_pos must be a non-negative finite torque in N m, got -0.01"),
        (lambda: DeadZone(0.01, float("nan")), "threshold_neg must be a non-negative finite torque"),
        (lambda: DeadZone.from_fraction(-0.1), "fraction must be a non-negative finite number"),
        (lambda: friction_model("viscous"), "friction kind must be one of deadzone, coulomb, none"),
        (lambda: friction_model("coulomb", 1.0, stiction=2), "unknown coulomb option"),
        (lambda: CoulombStiction(0.03, static_pos=0.01), "static levels must be at least the kinetic ones"),
        (lambda: CoulombStiction(0.03, velocity_band=0.0), "velocity_band must be a positive finite value in rad/s"),
    ],
    ids=["negative-threshold", "nan-threshold", "negative-fraction", "unknown-kind", "unknown-option",
         "static-below-kinetic", "zero-band"],
)
def test_friction_models_reject_bad_values(build, message):
    with pytest.raises(ValueError, match=message):
        build()


def test_no_friction_passes_torque():
    assert NoFriction().net_torque(0.0123) == 0.0123
    assert friction_model("none").name == "none"


# ---------------------------------------------------------------------------------------------
# Coulomb friction with stiction


def test_coulomb_opposes_motion_when_sliding():
    fr = CoulombStiction.from_fraction(1.0)
    x = np.array([[0.0, 0.5, 0.0, 0.0], [0.0, -0.5, 0.0, 0.0]])
    np.testing.assert_allclose(fr.net_torque([0.01, 0.01], x, PLANT), [0.01 - 0.0306, 0.01 + 0.0306])


def test_coulomb_asymmetric_levels_of_appendix_a5():
    fr = CoulombStiction.appendix_a5()
    x = np.array([[0.0, 0.5, 0.0, 0.0], [0.0, -0.5, 0.0, 0.0]])
    out = fr.net_torque([0.0, 0.0], x, PLANT)
    np.testing.assert_allclose(out, [-0.12 * 1.9368 * 0.1697, 0.08 * 1.9368 * 0.1697], rtol=1e-12)


def test_stiction_holds_the_base_against_the_leaning_pendulum():
    # at rest, pendulum leaning: its reaction and a small motor torque are held by stiction
    fr = CoulombStiction.from_fraction(1.0)
    x0 = np.array([0.0, 0.0, 0.05, 0.0])
    T = 0.01  # below T_f = 0.0306
    sol = solve_ivp(lambda t, x: PLANT.rhs(x, fr.net_torque(T, x, PLANT)), (0, 0.2), x0,
                    method="RK45", rtol=1e-9, atol=1e-12, max_step=1e-3)
    assert sol.success
    assert np.max(np.abs(sol.y[0])) < 1e-9 and np.max(np.abs(sol.y[1])) < 1e-9
    assert sol.y[2, -1] > 0.1  # the pendulum itself kept falling


def test_stiction_breaks_away_above_the_static_level():
    fr = CoulombStiction.from_fraction(1.0)
    x0 = np.array([0.0, 0.0, 0.0, 0.0])
    sol = solve_ivp(lambda t, x: PLANT.rhs(x, fr.net_torque(0.05, x, PLANT)), (0, 0.1), x0,
                    method="RK45", rtol=1e-9, atol=1e-12, max_step=1e-3)
    # net torque 0.05 - 0.0306 once sliding: about 635 * 0.0194 = 12 rad/s^2 on the base
    assert sol.y[1, -1] > 0.5


@pytest.mark.parametrize("plant", [PLANT, thesis_linear_model()], ids=["derived", "thesis-linear"])
def test_stick_slip_does_not_chatter_in_a_fixed_step_integrator(plant):
    h = 1e-3
    band = velocity_band_for_step(h, THESIS_RIG)
    fr = CoulombStiction.from_fraction(1.0, velocity_band=band, settle_time=5 * h)
    xs = rk4(lambda x: plant.rhs(x, fr.net_torque(0.0, x, plant)), [0.0, 0.5, 0.01, 0.0], h, 300)
    ad = xs[:, 1]
    stop = int(np.argmax(np.abs(ad) < band))
    assert 0 < stop < 60  # 0.5 rad/s against 0.0306 N m stops in ~26 ms
    after = ad[stop:]
    assert np.all(np.abs(after) < band)
    assert np.count_nonzero(np.diff(np.sign(after[np.abs(after) > 1e-12])) != 0) == 0
    assert np.ptp(xs[stop + 50:, 0]) < 1e-6  # and alpha stays put


def test_without_a_wide_enough_band_a_fixed_step_integrator_chatters():
    # the band choice matters: a band far narrower than one step's velocity change lets
    # alpha_dot jump across zero and flip sign step after step
    h = 1e-3
    fr = CoulombStiction.from_fraction(1.0, velocity_band=1e-3 * velocity_band_for_step(h, THESIS_RIG))
    xs = rk4(lambda x: PLANT.rhs(x, fr.net_torque(0.0, x, PLANT)), [0.0, 0.5, 0.01, 0.0], h, 300)
    flips = np.count_nonzero(np.diff(np.sign(xs[100:, 1])) != 0)
    assert flips > 20


def test_coulomb_batch_with_per_variant_levels():
    fr = CoulombStiction(np.array([0.0306, 0.001]))
    x = np.array([[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]])
    out = fr.net_torque(np.array([0.01, 0.01]), x, PLANT)
    # first variant held (net torque = holding torque, 0 at upright rest); second breaks away
    np.testing.assert_allclose(out, [0.0, 0.01 - 0.001], atol=1e-12)


def test_coulomb_needs_the_plant():
    with pytest.raises(ValueError, match="needs the plant"):
        CoulombStiction(0.03).net_torque(0.0, np.zeros(4), None)


def test_friction_model_factory_threads_the_rig():
    p = dataclasses.replace(THESIS_RIG, Tf=0.05)
    assert friction_model("deadzone", 0.5, p).threshold_pos == pytest.approx(0.025)
    assert friction_model("coulomb", 1.0, p).kinetic_pos == pytest.approx(0.05)
    fr = friction_model("deadzone", 1.0, asymmetric=True)
    assert fr.threshold_pos > fr.threshold_neg
