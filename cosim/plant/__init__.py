"""The plant: the rig's parameters, the derived (Lagrange) and the thesis's (eq. 2.66) models,
their entries compared symbolically, and the motor with its friction (the comparison under the
thesis's pole placement is :func:`pendulab.cosim.controller.compare.compare_models`)."""
from pendulab.cosim.plant.params import M_PENDULUM_TABLE_4_2, THESIS_RIG, RigParams
from pendulab.cosim.plant.derived import STATE_NAMES, DerivedPlant, LinearModel, derive, derived_linear_model
from pendulab.cosim.plant.thesis_model import THESIS_POLES, thesis_linear_model, thesis_matrices
from pendulab.cosim.plant.compare import EntryComparison
from pendulab.cosim.plant.motor import (CoulombStiction, DeadZone, NoFriction, ServoMotor, friction_model,
                                        velocity_band_for_step)

__all__ = ["M_PENDULUM_TABLE_4_2", "THESIS_RIG", "RigParams", "STATE_NAMES", "DerivedPlant", "LinearModel",
           "derive", "derived_linear_model", "THESIS_POLES", "thesis_linear_model", "thesis_matrices",
           "EntryComparison", "CoulombStiction", "DeadZone", "NoFriction",
           "ServoMotor", "friction_model", "velocity_band_for_step"]
