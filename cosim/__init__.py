"""Plant, controller design and closed loop of the arcing-base inverted pendulum.

Subpackages: :mod:`pendulab.cosim.plant` (rig parameters, the derived and the thesis's models,
motor and friction), :mod:`pendulab.cosim.controller` (design, calibration),
:mod:`pendulab.cosim.loop` (the closed loop: configuration, integrators, kernels, results, noise,
the measured chain, lock step) and :mod:`pendulab.cosim.studies` (describing functions, sweeps,
Monte Carlo); :mod:`pendulab.cosim.config` reads a lab's rig. The report is
:func:`pendulab.report.build_report` (the face; the core does not import it).
"""
from pendulab.cosim.plant.compare import EntryComparison, ModelComparison, compare_models
from pendulab.cosim.controller.design import (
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
from pendulab.cosim.plant.motor import (
    CoulombStiction,
    DeadZone,
    NoFriction,
    ServoMotor,
    friction_model,
    velocity_band_for_step,
)
from pendulab.cosim.studies.describing import DFPrediction, deadzone_df, predict_for_config, predict_limit_cycle, saturation_df
from pendulab.cosim.loop import (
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
from pendulab.cosim.loop.measured import MeasuredChain
from pendulab.cosim.plant.params import M_PENDULUM_TABLE_4_2, THESIS_RIG, RigParams
from pendulab.cosim.plant.derived import STATE_NAMES, DerivedPlant, LinearModel, derive, derived_linear_model
from pendulab.cosim.plant.thesis_model import THESIS_POLES, thesis_linear_model, thesis_matrices
from pendulab.cosim.controller.calibrate import calibrated_params
from pendulab.cosim.config import THESIS_CONFIG, ConfigError, RigConfig, Tolerances, read_config
from pendulab.cosim.loop.lockstep import LockStep, run_lockstep, run_spice
from pendulab.cosim.studies.montecarlo import MonteCarloResult, run_montecarlo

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
    "LockStep", "run_lockstep", "run_spice", "MonteCarloResult", "run_montecarlo",
]
