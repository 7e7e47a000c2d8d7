"""Plant, controller design and closed loop of the arcing-base inverted pendulum.

Subpackages: :mod:`pendulab.cosim.plant` (rig parameters, the derived and the thesis's models,
motor and friction), :mod:`pendulab.cosim.controller` (design, calibration),
:mod:`pendulab.cosim.loop` (the closed loop: configuration, integrators, kernels, results, noise,
the measured chain, lock step) and :mod:`pendulab.cosim.studies` (describing functions, sweeps,
Monte Carlo); :mod:`pendulab.cosim.config` reads a lab's rig. The report is
:func:`pendulab.report.build_report` (the face; the core does not import it).
"""
import importlib

#: public name -> (module, attribute): imported on first use (PEP 562), so that importing
#: one subpackage (the loop, in a fresh worker) does not import scipy.optimize, sympy and the
#: Monte Carlo with it
_LAZY = {
    "EntryComparison": ("pendulab.cosim.plant.compare", "EntryComparison"),
    "ModelComparison": ("pendulab.cosim.controller.compare", "ModelComparison"),
    "compare_models": ("pendulab.cosim.controller.compare", "compare_models"),
    "Design": ("pendulab.cosim.controller.design", "Design"),
    "UncontrollableError": ("pendulab.cosim.controller.design", "UncontrollableError"),
    "acker": ("pendulab.cosim.controller.design", "acker"),
    "check_controllable": ("pendulab.cosim.controller.design", "check_controllable"),
    "closed_loop_poles": ("pendulab.cosim.controller.design", "closed_loop_poles"),
    "controllability_matrix": ("pendulab.cosim.controller.design", "controllability_matrix"),
    "design_controller": ("pendulab.cosim.controller.design", "design_controller"),
    "linear_model": ("pendulab.cosim.controller.design", "linear_model"),
    "lqr": ("pendulab.cosim.controller.design", "lqr"),
    "size_summer_for": ("pendulab.cosim.controller.design", "size_summer_for"),
    "system_gains": ("pendulab.cosim.controller.design", "system_gains"),
    "validate_poles": ("pendulab.cosim.controller.design", "validate_poles"),
    "CoulombStiction": ("pendulab.cosim.plant.motor", "CoulombStiction"),
    "DeadZone": ("pendulab.cosim.plant.motor", "DeadZone"),
    "NoFriction": ("pendulab.cosim.plant.motor", "NoFriction"),
    "ServoMotor": ("pendulab.cosim.plant.motor", "ServoMotor"),
    "friction_model": ("pendulab.cosim.plant.motor", "friction_model"),
    "velocity_band_for_step": ("pendulab.cosim.plant.motor", "velocity_band_for_step"),
    "DFPrediction": ("pendulab.cosim.studies.describing", "DFPrediction"),
    "deadzone_df": ("pendulab.cosim.studies.describing", "deadzone_df"),
    "predict_for_config": ("pendulab.cosim.studies.describing", "predict_for_config"),
    "predict_limit_cycle": ("pendulab.cosim.studies.describing", "predict_limit_cycle"),
    "saturation_df": ("pendulab.cosim.studies.describing", "saturation_df"),
    "FIDELITIES": ("pendulab.cosim.loop", "FIDELITIES"),
    "FIGURE_3_4_REFERENCE": ("pendulab.cosim.loop", "FIGURE_3_4_REFERENCE"),
    "INTEGRATORS": ("pendulab.cosim.loop", "INTEGRATORS"),
    "BatchResult": ("pendulab.cosim.loop", "BatchResult"),
    "CosimResult": ("pendulab.cosim.loop", "CosimResult"),
    "LoopConfig": ("pendulab.cosim.loop", "LoopConfig"),
    "SquareWave": ("pendulab.cosim.loop", "SquareWave"),
    "auto_step": ("pendulab.cosim.loop", "auto_step"),
    "etd2_matrices": ("pendulab.cosim.loop", "etd2_matrices"),
    "fall_check": ("pendulab.cosim.loop", "fall_check"),
    "make_loop_design": ("pendulab.cosim.loop", "make_design"),
    "make_friction": ("pendulab.cosim.loop", "make_friction"),
    "make_plant": ("pendulab.cosim.loop", "make_plant"),
    "rk4_step": ("pendulab.cosim.loop", "rk4_step"),
    "sensor_voltages": ("pendulab.cosim.loop", "sensor_voltages"),
    "servo_torque": ("pendulab.cosim.loop", "servo_torque"),
    "simulate": ("pendulab.cosim.loop", "simulate"),
    "simulate_batch": ("pendulab.cosim.loop", "simulate_batch"),
    "MeasuredChain": ("pendulab.cosim.loop.measured", "MeasuredChain"),
    "M_PENDULUM_TABLE_4_2": ("pendulab.cosim.plant.params", "M_PENDULUM_TABLE_4_2"),
    "THESIS_RIG": ("pendulab.cosim.plant.params", "THESIS_RIG"),
    "RigParams": ("pendulab.cosim.plant.params", "RigParams"),
    "STATE_NAMES": ("pendulab.cosim.plant.derived", "STATE_NAMES"),
    "DerivedPlant": ("pendulab.cosim.plant.derived", "DerivedPlant"),
    "LinearModel": ("pendulab.cosim.plant.derived", "LinearModel"),
    "derive": ("pendulab.cosim.plant.derived", "derive"),
    "derived_linear_model": ("pendulab.cosim.plant.derived", "derived_linear_model"),
    "THESIS_POLES": ("pendulab.cosim.plant.thesis_model", "THESIS_POLES"),
    "thesis_linear_model": ("pendulab.cosim.plant.thesis_model", "thesis_linear_model"),
    "thesis_matrices": ("pendulab.cosim.plant.thesis_model", "thesis_matrices"),
    "calibrated_params": ("pendulab.cosim.controller.calibrate", "calibrated_params"),
    "THESIS_CONFIG": ("pendulab.cosim.config", "THESIS_CONFIG"),
    "ConfigError": ("pendulab.cosim.config", "ConfigError"),
    "RigConfig": ("pendulab.cosim.config", "RigConfig"),
    "Tolerances": ("pendulab.cosim.config", "Tolerances"),
    "read_config": ("pendulab.cosim.config", "read_config"),
    "LockStep": ("pendulab.cosim.loop.lockstep", "LockStep"),
    "run_lockstep": ("pendulab.cosim.loop.lockstep", "run_lockstep"),
    "run_spice": ("pendulab.cosim.loop.lockstep", "run_spice"),
    "MonteCarloResult": ("pendulab.cosim.studies.montecarlo", "MonteCarloResult"),
    "run_montecarlo": ("pendulab.cosim.studies.montecarlo", "run_montecarlo"),
}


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


def __getattr__(name):
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'pendulab.cosim' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
