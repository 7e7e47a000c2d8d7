"""Plant, controller design and closed loop of the arcing-base inverted pendulum."""
from .compare import EntryComparison, ModelComparison, compare_models
from .design import (
    Design,
    UncontrollableError,
    acker,
    check_controllable,
    closed_loop_poles,
    controllability_matrix,
    design_controller,
    linear_model,
    lqr,
    size_summer_for,
    system_gains,
    validate_poles,
)
from .motor import (
    CoulombStiction,
    DeadZone,
    NoFriction,
    ServoMotor,
    friction_model,
    velocity_band_for_step,
)
from .params import M_PENDULUM_TABLE_4_2, THESIS_RIG, RigParams
from .plant import STATE_NAMES, DerivedPlant, LinearModel, derive, derived_linear_model
from .thesis_model import THESIS_POLES, thesis_linear_model, thesis_matrices

__all__ = [
    "EntryComparison", "ModelComparison", "compare_models",
    "Design", "UncontrollableError", "acker", "check_controllable", "closed_loop_poles",
    "controllability_matrix", "design_controller", "linear_model", "lqr", "size_summer_for",
    "system_gains", "validate_poles",
    "CoulombStiction", "DeadZone", "NoFriction", "ServoMotor", "friction_model",
    "velocity_band_for_step",
    "M_PENDULUM_TABLE_4_2", "THESIS_RIG", "RigParams",
    "STATE_NAMES", "DerivedPlant", "LinearModel", "derive", "derived_linear_model",
    "THESIS_POLES", "thesis_linear_model", "thesis_matrices",
]
