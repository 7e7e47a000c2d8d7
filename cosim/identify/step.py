"""The step experiment: K_a K_m / I from the bare base's response to servo-input pulses.

What the ramp cannot separate: during a slow ramp the base moves nearly statically, so the
torque per volt and the inertia appear only as their ratio to the friction. Pulses of a few
tenths of a volt accelerate the base hard, and the base's equation fitted with the acceleration
on the left (:mod:`pendulab.cosim.identify.basefit`, ``lhs="accel"``) gives K_a K_m / (I + M R^2) without
bias, beside the thresholds again (a cross-check of the ramp).
"""
from __future__ import annotations

from pendulab.cosim.plant.params import THESIS_RIG, RigParams
from .basefit import BaseResult, run_base_experiment
from .recording import Recording

__all__ = ["fit_step"]


def fit_step(rec: Recording, rig: RigParams = THESIS_RIG) -> BaseResult:
    """Fit a step recording (columns t_s, servo_v, alpha_v, tach_v); see :func:`pendulab.cosim.identify.fit_ramp`.

    The result also holds ``ka_km_over_inertia`` [N m/(V kg m^2)], flagged when it differs from the
    rig config's K_a K_m / (I + M R^2).
    """
    return run_base_experiment(rec, rig, "step", "accel")
