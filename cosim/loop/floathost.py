"""The lock-step host's arithmetic on plain floats: the plant's RK4 step, the sensors, the fall check.

At each exchange of a lock step (:mod:`pendulab.cosim.loop.lockstep`) the host advances the
pendulum one exchange period with the servo torque held, and sets the three sensor voltages the
deck's external sources hold until the next exchange. These are the fixed-step loop's own blocks
(:mod:`pendulab.cosim.loop.blocks`) written for one state of four floats, so that an exchange
builds no small arrays: the same arithmetic in the same order (``tests/test_lockstep.py``).

The compiled exchange (:mod:`pendulab.cosim.loop.exchange`) is these steps in the same order,
compiled by numba on the kernel's own plant: the same numbers (``tests/test_exchange.py``).
"""
from __future__ import annotations

import functools
import math

import numpy as np

from pendulab.cosim.loop.loopconfig import DIVERGED_ANGLE_RAD, DIVERGED_RATE_RAD_S, HALF_PI
from pendulab.cosim.plant.params import RigParams

__all__ = ["scalar_accel", "float_step", "float_accel", "rk4_float", "sensor_gains", "float_sensors",
           "float_fall", "array_step"]


@functools.lru_cache(maxsize=256)
def scalar_accel(params: RigParams):
    """The derived plant's accelerations for plain floats, specialised to one rig:
    ``accel(a, ad, b, bd, T) -> (alpha'', beta'')``.

    The generated code's own specialisation (:func:`pendulab.cosim.plant.equations.accel_math_for`,
    committed): every subexpression of the rig's parameters alone is computed once here, the
    same arithmetic in the same order as the unspecialised code, so the same numbers. The
    lock-step loop's float host (:mod:`pendulab.cosim.loop.lockstep`) steps its plant with it;
    the fixed-step loop uses the compiled kernel.
    """
    from pendulab.cosim.plant.derived import _compiled, plant_coefficients

    return _compiled(True).accel_math_for(*plant_coefficients(params))


def float_step(config, friction, dt):
    """(step(x, T_net) -> x after one RK4 step of ``dt``, net(T) -> T_net) on plain floats, or
    None where the friction needs the plant (Coulomb's stick phase: the array path).

    The same classical RK4 as :func:`pendulab.cosim.loop.blocks.rk4_step` with the torque held
    over the step, on the plant's accelerations for floats (the derived plant's generated code
    specialised to the rig, as the fixed-step loop's single run uses; the thesis's eq. (2.66)
    written out), so a lock-step run no longer builds small arrays four times per exchange.
    ``step`` takes and returns the state as four numbers (a tuple).
    """
    from pendulab.cosim.plant.motor import DeadZone, NoFriction

    if isinstance(friction, DeadZone):
        thp, thn = float(friction.threshold_pos), float(friction.threshold_neg)

        def net(T):
            return T - thp if T > thp else (T + thn if T < -thn else 0.0)
    elif isinstance(friction, NoFriction):
        def net(T):
            return T
    else:
        return None
    return rk4_float(float_accel(config), dt), net


def float_accel(config):
    """``accel(a, ad, b, bd, T) -> (alpha'', beta'')`` on plain floats: the derived plant's
    generated code specialised to the rig, or the thesis's eq. (2.66) written out."""
    from pendulab.cosim.plant.thesis_model import thesis_linear_model

    if config.model == "derived":
        return scalar_accel(config.params)
    m = thesis_linear_model(config.params)
    A1, A3 = [float(v) for v in m.A[1]], [float(v) for v in m.A[3]]
    B1, B3 = float(m.B[1]), float(m.B[3])

    def accel(a, ad, b, bd, T):
        return (A1[0] * a + A1[1] * ad + A1[2] * b + A1[3] * bd + B1 * T,
                A3[0] * a + A3[1] * ad + A3[2] * b + A3[3] * bd + B3 * T)

    return accel


def rk4_float(accel, dt):
    """``step(x, T) -> x`` after one classical RK4 step of ``dt`` with ``T`` held, on ``accel``:
    four numbers in, four out."""
    h, h2, h6 = dt, 0.5 * dt, dt / 6.0

    def step(x, T):
        a, ad, b, bd = x
        k1a, k1b = accel(a, ad, b, bd, T)
        a2, ad2, b2, bd2 = a + h2 * ad, ad + h2 * k1a, b + h2 * bd, bd + h2 * k1b
        k2a, k2b = accel(a2, ad2, b2, bd2, T)
        a3, ad3, b3, bd3 = a + h2 * ad2, ad + h2 * k2a, b + h2 * bd2, bd + h2 * k2b
        k3a, k3b = accel(a3, ad3, b3, bd3, T)
        a4, ad4, b4, bd4 = a + h * ad3, ad + h * k3a, b + h * bd3, bd + h * k3b
        k4a, k4b = accel(a4, ad4, b4, bd4, T)
        return (a + h6 * (ad + 2 * ad2 + 2 * ad3 + ad4), ad + h6 * (k1a + 2 * k2a + 2 * k3a + k4a),
                b + h6 * (bd + 2 * bd2 + 2 * bd3 + bd4), bd + h6 * (k1b + 2 * k2b + 2 * k3b + k4b))

    return step


def sensor_gains(config) -> tuple:
    """(k_alpha, k_pot, k_tach, e_beta): the alpha pot's gain with its error, its nominal gain
    (the reference's), the tachometer's with its error [V/rad, V s/rad] and the beta pot's gain
    factor, as :func:`float_sensors` (and the compiled exchange) use them."""
    p = config.params
    return (p.Kp * (1 + config.pot_gain_error), p.Kp, p.Kt * (1 + config.tach_gain_error),
            1 + config.beta_pot_gain_error)


def float_sensors(config):
    """``sources(x, t, noise) -> {source: V}``: :func:`pendulab.cosim.loop.blocks.sensor_voltages`
    for one state of four floats, written out (the same arithmetic in the same order, so the
    same numbers), as the deck's three external sources want them. ``noise``: three floats or None."""
    ka, kp, kt, eb = sensor_gains(config)
    deg = 180.0 / math.pi  # numpy.degrees' factor
    ref = config.alpha_ref

    def sources(x, t, noise=None):
        a, ad, b, _ = x
        r = 0.0 if ref is None else float(ref(t))
        n0, n1, n2 = (0.0, 0.0, 0.0) if noise is None else noise
        return {"valpha": ka * a - kp * r + n0, "vtach": kt * ad + n1, "vbeta": (eb * b) * deg + n2}

    return sources


def float_fall(x):
    """:func:`pendulab.cosim.loop.blocks.fall_check` for one state of four floats."""
    a, ad, b, bd = x
    if not (math.isfinite(a) and math.isfinite(ad) and math.isfinite(b) and math.isfinite(bd)) or \
            abs(a) > DIVERGED_ANGLE_RAD or abs(b) > DIVERGED_ANGLE_RAD or \
            abs(ad) > DIVERGED_RATE_RAD_S or abs(bd) > DIVERGED_RATE_RAD_S:
        return "diverged"
    if abs(a + b) > HALF_PI:
        return "theta"
    return None


def array_step(config, plant, friction, dt):
    """(step(x, T) -> x, net(T, x) -> T_net) on arrays: the path for frictions that need the plant
    (Coulomb's stick phase). ``step`` takes the servo torque, not the net one: the friction is
    applied at each RK4 stage, on that stage's state."""
    from pendulab.cosim.loop.blocks import rk4_step

    def rhs(x, T):
        return plant.rhs(x, friction.net_torque(T, x, plant))

    def step(x, T):
        return tuple(float(v) for v in rk4_step(rhs, np.array(x, float), T, dt))

    def net(T, x):
        return float(friction.net_torque(T, np.array(x, float), plant))

    return step, net
