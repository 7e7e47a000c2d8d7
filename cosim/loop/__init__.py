"""The closed loop: pendulum, analog controller and motor, in three fidelities.

Fidelities (``LoopConfig.fidelity``)
------------------------------------
``"ideal"``
    The thesis's Simulink model (Figures 3-2, 3-4, 6-1, 6-2): the motor torque is u = -K x̂
    directly, x̂ the state as the sensors report it (pot and tachometer gain errors and noise;
    beta_dot exact, as full state feedback assumes), then the friction model.
``"measured"``
    The analog chain as ngspice measured it (:class:`pendulab.cosim.loop.measured.MeasuredChain`): the alpha
    pot and tachometer voltages (Table 4.1), the bridge's measured static map of beta, the
    differentiator's fitted dynamics as a two-state filter on the bridge's output, the summer's
    measured gains (the design's -K_sys times the measured over sized-for ratios), the optional
    dead-zone compensator's measured map (Appendix A.5), the range limit as a relay at the
    measured trip angles with its divider gain, then the servo amplifier and motor (K_a K_m).
    For the thesis design it reproduces -K x up to the circuits' real deviations: the bridge
    slope is about 6 % low, which unsettles the thesis's design unless K_sys is calibrated to it
    (``params=pendulab.cosim.controller.calibrate.calibrated_params(THESIS_RIG, characteristics)``), and the range
    limit's divider.
``"spice"``
    The chain as one ngspice deck in lock step with the plant: :func:`pendulab.cosim.loop.lockstep.run_spice`
    (written separately; it reuses the helpers of this module).

Plants (``LoopConfig.model``): ``"thesis"`` is the linear model of eq. (2.66) as simulated in the
thesis; ``"derived"`` the nonlinear Lagrange plant of :mod:`pendulab.cosim.plant.derived`. K is placed on the
chosen model's linearisation at ``poles`` (the thesis's K does not stabilise the derived plant).

Integration
-----------
Fixed steps, in one of two schemes (``LoopConfig.integrator``); the reference, the friction and
the chain are evaluated at every stage, and in ``measured`` the differentiator's two filter states
are integrated with the plant's four, as six states. The stage, both schemes and the fall check are written
once and compiled (numba, :mod:`pendulab.cosim.loop.kernels`): a single run is the batch kernel
with one variant.

``"etd2"`` (the default)
    Exponential time differencing (Cox and Matthews's ETD2RK) on the loop linearised at its
    equilibrium, in one of two regimes: closed (the torque reaching the plant follows the
    controller) and open (no torque gets through: the demand inside the dead zone, or the summer
    at its rail). Each step takes the regime of its start; the linearised loop is integrated
    exactly, whatever its stiffness, and the remainder f(x) - J x (the dead zone's offset, the
    plant's and the bridge's nonlinearity, the reference, noise) to second order. J comes from
    central differences of the loop's own stage function, so gain errors and measured slopes are
    in it. The fast modes of the differentiator closed through the plant (about -333 and
    -163 rad/s, in which the plant's velocities take part) then cost nothing, and the step is set
    by the loop's slow motion (:func:`auto_step`): 20 ms for the thesis's rig and poles. There the
    limit cycle of the benchmark's measured case agrees with a 0.1 ms RK4 run to 2e-4 in amplitude
    and 1e-3 in frequency (tests/test_measured_step.py), and a linear loop is exact
    (tests/test_etd2.py). Coulomb friction is not taken: its stick phase is a third regime whose
    torque depends on the state through the plant, and it runs by ``"rk4"``.
``"rk4"``
    Classical RK4 on all states. The default step is the largest of 10, 5, 2, 1, 0.5, 0.2,
    0.1 ms with rho h <= 0.5, rho the largest |eigenvalue| of the linearised plant open and
    closed loop (10 ms for the thesis's rig; the limit-cycle amplitude of Figure 6-2 then differs
    from a 1 ms run by 0.004 %); ``measured`` adds the chain's modes (:func:`auto_step`), 5 ms.
    RK4 is unstable for the -333 rad/s mode beyond about 8 ms.

(An integrating-factor (Lawson) RK4 on the filter alone was tried and is much worse: closed
through the plant, the filter's modes are no longer its own, and at 2 ms its error in the limit
cycle is 30 %.) Sensor noise is one process whatever the step (:class:`SensorNoise`): a
zero-mean Gaussian sample per sensor every 1 ms, held; each step sees its mean over the step, and
the ngspice lock-step loop the same samples at its 1 ms exchange. (It used to be one sample per
step, so a noisy run's noise, and its outcome, changed with the step.)

A fall is a result: the run ends at the first step where |theta| passes 90 deg
(``fell_reason="theta"``), the range-limit relay trips in ``measured``/``spice``
(``"range_limit"``), or the integration blows up (non-finite, |angle| > 10 rad or
|rate| > 1e3 rad/s, which no step of a real fall reaches: ``"diverged"``).

Examples
--------
>>> r = simulate(LoopConfig(deadzone_fraction=0.0, t_end_s=10.0))   # Figure 6-1
>>> r.fell, abs(r.summary()["alpha_amplitude_deg"]) < 0.01
(False, True)
"""
from __future__ import annotations


__all__ = [
    "FIDELITIES",
    "INTEGRATORS",
    "LOOP_MODELS",
    "COSIM_SCHEMA_VERSION",
    "SquareWave",
    "FIGURE_3_4_REFERENCE",
    "LoopConfig",
    "CosimResult",
    "BatchResult",
    "simulate",
    "simulate_batch",
    "make_plant",
    "make_friction",
    "make_design",
    "make_chain",
    "sensor_voltages",
    "servo_torque",
    "fall_check",
    "rk4_step",
    "auto_step",
    "etd2_matrices",
    "SensorNoise",
    "NOISE_SAMPLE_S",
    "DIVERGED_ANGLE_RAD",
    "DIVERGED_RATE_RAD_S",
    "CSV_COLUMNS",
    "LOOP_MODELS",
]


from pendulab.cosim.loop.loopconfig import (COSIM_SCHEMA_VERSION, DIVERGED_ANGLE_RAD, DIVERGED_RATE_RAD_S,
                                            FIDELITIES, FIGURE_3_4_REFERENCE, INTEGRATORS, LOOP_MODELS,
                                            NOISE_SAMPLE_S, LoopConfig, SquareWave)
from pendulab.cosim.loop.blocks import (auto_step, fall_check, make_chain, make_design, make_friction, make_plant,
                                        rk4_step, sensor_voltages, servo_torque)
from pendulab.cosim.loop.results import CSV_COLUMNS, BatchResult, CosimResult
from pendulab.cosim.loop.noise import SensorNoise
from pendulab.cosim.loop.simulate import simulate, simulate_batch


def __getattr__(name):
    # the compiled modules (numba, 0.35 s to import) load when first used, not with the package:
    # an ngspice worker running a lock step (the plant on plain floats) never needs them
    if name == "etd2_matrices":
        from pendulab.cosim.loop.integrators import etd2_matrices

        return etd2_matrices
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
