"""Identification of the rig from bench recordings: hinge damping, motor friction, torque per volt.

Three experiments, each a recording (:mod:`pendulab.cosim.identify.recording`) fitted to the rig's own
model with confidence intervals and a check of the model's structure:

* ``swing`` (:func:`fit_swing`) - base held, pendulum swinging hanging down: b and L;
* ``ramp`` (:func:`fit_ramp`) - pendulum off, servo input ramped: the dead zone each way, T_f, c;
* ``step`` (:func:`fit_step`) - pendulum off, servo-input pulses: K_a K_m / (I + M R^2).

:mod:`pendulab.cosim.identify.simulate` writes synthetic recordings of the same experiments, and
:func:`identification_study` shows what the identified intervals mean for the closed loop.
"""
from .basefit import BaseResult
from .fitting import Estimate
from .procedure import PROCEDURES
from .ramp import fit_ramp
from .repeats import CombinedResult, combine
from .recording import COLUMNS, FitRefused, Recording, RecordingError, read_recording
from .simulate import SIMULATORS, simulate_ramp, simulate_step, simulate_swing
from .step import fit_step
from .study import IdentificationStudy, identification_study
from .swing import SwingResult, fit_swing

EXPERIMENTS = {"swing": fit_swing, "ramp": fit_ramp, "step": fit_step}

__all__ = ["CombinedResult", "combine", "BaseResult", "Estimate", "PROCEDURES", "fit_ramp", "COLUMNS", "FitRefused", "Recording",
           "RecordingError", "read_recording", "SIMULATORS", "simulate_ramp", "simulate_step", "simulate_swing",
           "fit_step", "IdentificationStudy", "identification_study", "SwingResult", "fit_swing", "EXPERIMENTS"]
