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
from .describing import DFPrediction, deadzone_df, predict_for_config, predict_limit_cycle, saturation_df
from .loop import (
    FIDELITIES,
    FIGURE_3_4_REFERENCE,
    INTEGRATORS,
    BatchResult,
    CosimResult,
    LoopConfig,
    SquareWave,
    auto_step,
    etd2_matrices,
    fall_check,
    make_design as make_loop_design,
    make_friction,
    make_plant,
    rk4_step,
    sensor_voltages,
    servo_torque,
    simulate,
    simulate_batch,
)
from .measured import MeasuredChain
from .params import M_PENDULUM_TABLE_4_2, THESIS_RIG, RigParams
from .plant import STATE_NAMES, DerivedPlant, LinearModel, derive, derived_linear_model
from .thesis_model import THESIS_POLES, thesis_linear_model, thesis_matrices
from .calibrate import calibrated_params
from .config import THESIS_CONFIG, ConfigError, RigConfig, Tolerances, read_config
from .lockstep import LockStep, run_lockstep, run_spice
from .montecarlo import MonteCarloResult, run_montecarlo
from .report import build_report

__all__ = [
    "EntryComparison", "ModelComparison", "compare_models",
    "Design", "UncontrollableError", "acker", "check_controllable", "closed_loop_poles",
    "controllability_matrix", "design_controller", "linear_model", "lqr", "size_summer_for",
    "system_gains", "validate_poles",
    "CoulombStiction", "DeadZone", "NoFriction", "ServoMotor", "friction_model",
    "velocity_band_for_step",
    "DFPrediction", "deadzone_df", "predict_for_config", "predict_limit_cycle", "saturation_df",
    "FIDELITIES", "FIGURE_3_4_REFERENCE", "INTEGRATORS", "auto_step", "etd2_matrices", "BatchResult", "CosimResult", "LoopConfig", "SquareWave",
    "fall_check", "make_loop_design", "make_friction", "make_plant", "rk4_step", "sensor_voltages",
    "servo_torque", "simulate", "simulate_batch", "MeasuredChain",
    "M_PENDULUM_TABLE_4_2", "THESIS_RIG", "RigParams",
    "STATE_NAMES", "DerivedPlant", "LinearModel", "derive", "derived_linear_model",
    "THESIS_POLES", "thesis_linear_model", "thesis_matrices",
    "calibrated_params", "THESIS_CONFIG", "ConfigError", "RigConfig", "Tolerances", "read_config",
    "LockStep", "run_lockstep", "run_spice", "MonteCarloResult", "run_montecarlo", "build_report",
]
