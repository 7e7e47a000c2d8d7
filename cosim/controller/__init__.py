"""The controller: state feedback designed on either plant model (Ackermann, LQR, Appendix B.3's
system gains) and its calibration to the measured circuits."""
from pendulab.cosim.controller.design import (Design, UncontrollableError, acker, check_controllable,
                                              closed_loop_poles, controllability_matrix, design_controller,
                                              linear_model, lqr, size_summer_for, system_gains, validate_poles)
from pendulab.cosim.controller.calibrate import calibrated_params

__all__ = ["Design", "UncontrollableError", "acker", "check_controllable", "closed_loop_poles",
           "controllability_matrix", "design_controller", "linear_model", "lqr", "size_summer_for",
           "system_gains", "validate_poles", "calibrated_params"]
