"""The ramp experiment: the motor's dead zone (break-away thresholds each way), T_f and c.

The pendulum is removed; the bracket stays on, hanging down (so the unpowered base rests). The
servo input is ramped slowly up and down (a triangle), past the break-away each way, while the
servo input, the base pot and the tachometer are logged. Appendix A.5 measured the thresholds by
eye this way (+0.12 V, -0.08 V); here they are fitted from the base's equation
(:mod:`pendulab.cosim.identify.basefit`, ``lhs="servo"``), with the bracket's M g R sin(alpha) included.

Two levels each way come out: the sliding (kinetic) level, which is the dead zone of the
thesis's model (``threshold_pos_v``/``threshold_neg_v``, in the loop as ``DeadZone``), and the
break-away (static) level from each start out of rest (``breakaway_pos_v``/``breakaway_neg_v``),
which is what Appendix A.5 observed. The thesis's model has one level; a recording with
stiction shows two, and the result flags it.
"""
from __future__ import annotations

from pendulab.cosim.plant.params import THESIS_RIG, RigParams
from .basefit import BaseResult, run_base_experiment
from .recording import Recording

__all__ = ["fit_ramp"]


def fit_ramp(rec: Recording, rig: RigParams = THESIS_RIG) -> BaseResult:
    """Fit a ramp recording (columns t_s, servo_v, alpha_v, tach_v).

    Returns
    -------
    BaseResult
        ``threshold_pos_v``, ``threshold_neg_v`` [V], ``Tf`` [N m], ``c`` [N m s/rad], ...

    Raises
    ------
    RecordingError
        A missing column.
    FitRefused
        Too short, saturated, no motion, or motion in one direction only.

    Examples
    --------
    >>> from pendulab.cosim.identify.simulate import simulate_ramp
    >>> r = fit_ramp(simulate_ramp(seed=1))
    >>> abs(r["threshold_pos_v"].value - 0.12) < 0.005, abs(r["threshold_neg_v"].value + 0.08) < 0.005
    (True, True)
    """
    return run_base_experiment(rec, rig, "ramp", "servo")
