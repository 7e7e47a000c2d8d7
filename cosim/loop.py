"""The closed loop: pendulum, analog controller and motor, in three fidelities.

Fidelities (``LoopConfig.fidelity``)
------------------------------------
``"ideal"``
    The thesis's Simulink model (Figures 3-2, 3-4, 6-1, 6-2): the motor torque is u = -K x̂
    directly, x̂ the state as the sensors report it (pot and tachometer gain errors and noise;
    beta_dot exact, as full state feedback assumes), then the friction model.
``"measured"``
    The analog chain as ngspice measured it (:class:`cosim.measured.MeasuredChain`): the alpha
    pot and tachometer voltages (Table 4.1), the bridge's measured static map of beta, the
    differentiator's fitted dynamics as a two-state filter on the bridge's output, the summer's
    measured gains (the design's -K_sys times the measured over sized-for ratios), the optional
    dead-zone compensator's measured map (Appendix A.5), the range limit as a relay at the
    measured trip angles with its divider gain, then the servo amplifier and motor (K_a K_m).
    For the thesis design it reproduces -K x up to the circuits' real deviations: the bridge
    slope is about 6 % low, which unsettles the thesis's design unless K_sys is calibrated to it
    (``params=cosim.calibrate.calibrated_params(THESIS_RIG, characteristics)``), and the range
    limit's divider.
``"spice"``
    The chain as one ngspice deck in lock step with the plant: :func:`cosim.lockstep.run_spice`
    (written separately; it reuses the helpers of this module).

Plants (``LoopConfig.model``): ``"thesis"`` is the linear model of eq. (2.66) as simulated in the
thesis; ``"derived"`` the nonlinear Lagrange plant of :mod:`cosim.plant`. K is placed on the
chosen model's linearisation at ``poles`` (the thesis's K does not stabilise the derived plant).

Integration
-----------
Fixed steps, in one of two schemes (``LoopConfig.integrator``); the reference, the friction and
the chain are evaluated at every stage, and in ``measured`` the differentiator's two filter states
are integrated with the plant's four, as six states.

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

import bisect
import csv
import dataclasses
import functools
import io
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .design import Design, design_controller, validate_poles
from .motor import DEADZONE_V_NEG, DEADZONE_V_POS, FRICTION_KINDS, friction_model, velocity_band_for_step
from .params import THESIS_RIG, RigParams
from .plant import DerivedPlant, plant_coefficients, _compiled
from .thesis_model import THESIS_POLES, thesis_linear_model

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
]

FIDELITIES = ("ideal", "measured", "spice")
INTEGRATORS = ("auto", "etd2", "rk4")
LOOP_MODELS = ("thesis", "derived")
COSIM_SCHEMA_VERSION = 1
DIVERGED_ANGLE_RAD = 10.0
DIVERGED_RATE_RAD_S = 1e3
_STEPS = (0.01, 0.005, 0.002, 0.001, 5e-4, 2e-4, 1e-4)
_ETD_STEPS = (0.02,) + _STEPS
_ETD_RHO_H = 0.2       # etd2's default step: rho h <= this, rho the loop's slow rate (auto_step)
NOISE_SAMPLE_S = 1e-3   # the sensor noise's sample-and-hold period (SensorNoise)
_DAMPED = 0.7          # damping ratio from which a mode of the measured chain counts as well damped
_DAMPED_LIMIT = 2.0    # |lambda| h for those: inside RK4's stability region (radius 2.6 in the left half-plane)
HALF_PI = 0.5 * math.pi


def _finite(name, value, unit, *, positive=False, nonnegative=False):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a finite number in {unit}, got {value!r}")
    v = float(value)
    if not math.isfinite(v) or (positive and v <= 0) or (nonnegative and v < 0):
        kind = "positive " if positive else "non-negative " if nonnegative else ""
        raise ValueError(f"{name} must be a {kind}finite number in {unit}, got {value!r}")
    return v


@dataclass(frozen=True)
class SquareWave:
    """The reference alpha_ref of Figure 3-2/3-4: a square wave subtracted from alpha.

    ``+amplitude_rad`` for the first half of each period, ``-amplitude_rad`` for the second.

    Parameters
    ----------
    amplitude_rad : float
        Amplitude [rad] (``thesis_init.m``'s ``step = 0.0022``).
    period_s : float
        Period [s]. The thesis does not give it (Figure 3-4 is a picture); 20 s is a guess that
        leaves each step time to settle.
    """

    amplitude_rad: float
    period_s: float = 20.0

    def __post_init__(self):
        object.__setattr__(self, "amplitude_rad", _finite("amplitude_rad", self.amplitude_rad, "rad"))
        object.__setattr__(self, "period_s", _finite("period_s", self.period_s, "s", positive=True))

    def __call__(self, t):
        """alpha_ref(t) [rad] (t [s], float or array)."""
        t = np.asarray(t, dtype=float)
        return np.where(np.mod(t, self.period_s) < 0.5 * self.period_s, self.amplitude_rad, -self.amplitude_rad)


FIGURE_3_4_REFERENCE = SquareWave(0.0022, 20.0)
"""The reference of Figure 3-4: ``thesis_init.m``'s step magnitude 0.0022 rad (period a guess)."""


@dataclass(frozen=True)
class LoopConfig:
    """One closed-loop run, validated when built (ValueError naming the field).

    Parameters
    ----------
    fidelity : {"ideal", "measured", "spice"}
        How the controller is modelled (see the module docstring).
    model : {"thesis", "derived"}
        The plant: eq. (2.66) linear, or the derived nonlinear one. K is designed on it.
    friction : {"deadzone", "coulomb", "none"}
        Motor friction model (:func:`cosim.motor.friction_model`).
    deadzone_fraction : float
        Friction level as a fraction of T_f = 0.0306 N m (Table 4.1); 0.01 and 0.1 are
        Figure 6-2 (a) and (b).
    x0 : 4 floats
        Initial state (alpha [rad], alpha_dot [rad/s], beta [rad], beta_dot [rad/s]);
        Figure 6-1's alpha = 0.02 rad by default.
    t_end_s : float
        Run length [s].
    dt_s : float or None
        Fixed integration step [s]; None picks one (module docstring).
    alpha_ref : SquareWave or None
        Square-wave reference subtracted from alpha (Figure 3-2); None for none.
    noise_std : 3 floats
        Sensor noise standard deviations: alpha pot [V], tachometer [V], beta [deg], of samples
        every 1 ms (:class:`SensorNoise`).
    seed : int
        Seed of the noise generator (``numpy.random.default_rng``).
    pot_gain_error, tach_gain_error, beta_pot_gain_error : float
        Fractional gain errors of the alpha pot, the tachometer and the beta pot (0.05 = +5 %).
    params : RigParams
        The rig.
    poles : 4 complex
        Closed-loop poles K is placed at [1/s]; the thesis's by default.
    compensator : bool
        Include the dead-zone compensator of Appendix A.5 (measured: its measured map; ideal:
        its ideal map, +0.12 V / -0.08 V preload).
    characteristics : path, dict or None
        The analyze JSON for ``measured`` (None: measure now in ngspice, once per process).
    beta_dot_as_wired : bool
        ``measured``: feed the differentiator's inverted output to the summer without the
        inverter ``circuits.chain.Chain`` puts on input 4 (see :mod:`cosim.measured`); False
        (default) is the chain as built.
    design_model : {"thesis", "derived"} or None
        The model K is placed on; None (default) the plant's own ``model``. ``"thesis"`` with
        ``model="derived"`` is the thesis's K on the derived plant (unstable: 0.114 +/- 1.81j).
    circuits : mapping or None
        ``spice``: circuit name -> design for the chain's blocks (a rig configuration's
        ``circuit_designs()``); None, the thesis's. The summer is always sized for K_sys.
    asymmetric_deadzone : bool
        Friction thresholds of Appendix A.5 (+0.12 V / -0.08 V at the servo input times K_a K_m:
        0.0394 / 0.0263 N m) scaled by ``deadzone_fraction``, instead of +/- T_f times it.
    integrator : {"auto", "etd2", "rk4"}
        ``ideal``/``measured``: the fixed-step scheme (module docstring, Integration). "auto"
        (default) is "etd2", or "rk4" with Coulomb friction, which "etd2" does not take.
        ``spice`` advances the plant by RK4 between ngspice's points ("etd2" is refused).
    opamp_errors : tuple
        ``spice``: each op-amp's own DC errors, ``((block, instance, OpAmpErrors), ...)``
        (:class:`circuits.chain.Chain`; sampled or trimmed, :mod:`cosim.trim`); () for the
        models' own figures.
    """

    fidelity: str = "ideal"
    model: str = "thesis"
    friction: str = "deadzone"
    deadzone_fraction: float = 0.01
    x0: tuple = (0.02, 0.0, 0.0, 0.0)
    t_end_s: float = 10.0
    dt_s: float | None = None
    alpha_ref: SquareWave | None = None
    noise_std: tuple = (0.0, 0.0, 0.0)
    seed: int = 0
    pot_gain_error: float = 0.0
    tach_gain_error: float = 0.0
    beta_pot_gain_error: float = 0.0
    params: RigParams = THESIS_RIG
    poles: tuple = THESIS_POLES
    compensator: bool = False
    characteristics: Any = None
    beta_dot_as_wired: bool = False
    design_model: str | None = None
    circuits: Any = None
    asymmetric_deadzone: bool = False
    integrator: str = "auto"
    opamp_errors: tuple = ()

    def __post_init__(self):
        for name, choices in (("fidelity", FIDELITIES), ("model", LOOP_MODELS), ("friction", FRICTION_KINDS),
                              ("integrator", INTEGRATORS)):
            v = getattr(self, name)
            if v not in choices:
                raise ValueError(f"{name} must be one of {', '.join(choices)}, got {v!r}")
        if self.integrator == "etd2" and self.friction == "coulomb":
            raise ValueError("integrator 'etd2' does not take friction 'coulomb' (its stick phase is not one of the "
                             "linearised loop's regimes); use 'rk4' or 'auto'")
        if self.integrator == "etd2" and self.fidelity == "spice":
            raise ValueError("integrator 'etd2' is for the ideal and measured fidelities; spice advances the plant "
                             "by RK4 between ngspice's points (use 'auto' or 'rk4')")
        fr = _finite("deadzone_fraction", self.deadzone_fraction, "(fraction of T_f)", nonnegative=True)
        object.__setattr__(self, "deadzone_fraction", fr)
        try:
            x0 = tuple(float(v) for v in self.x0)
        except (TypeError, ValueError):
            raise ValueError(f"x0 must be 4 numbers (alpha rad, alpha_dot rad/s, beta rad, beta_dot rad/s), "
                             f"got {self.x0!r}") from None
        if len(x0) != 4 or not all(math.isfinite(v) for v in x0):
            raise ValueError(f"x0 must be 4 finite numbers (alpha rad, alpha_dot rad/s, beta rad, beta_dot rad/s), "
                             f"got {self.x0!r}")
        object.__setattr__(self, "x0", x0)
        object.__setattr__(self, "t_end_s", _finite("t_end_s", self.t_end_s, "s", positive=True))
        if self.dt_s is not None:
            dt = _finite("dt_s", self.dt_s, "s", positive=True)
            if dt > self.t_end_s:
                raise ValueError(f"dt_s must not exceed t_end_s ({self.t_end_s} s), got {dt}")
            object.__setattr__(self, "dt_s", dt)
        if self.design_model is not None and self.design_model not in LOOP_MODELS:
            raise ValueError(f"design_model must be one of {', '.join(LOOP_MODELS)} or None, got {self.design_model!r}")
        if self.alpha_ref is not None and not isinstance(self.alpha_ref, SquareWave):
            raise ValueError(f"alpha_ref must be a SquareWave or None, got {self.alpha_ref!r}")
        try:
            ns = tuple(float(v) for v in self.noise_std)
        except (TypeError, ValueError):
            raise ValueError(f"noise_std must be 3 numbers (alpha pot V, tachometer V, beta deg), "
                             f"got {self.noise_std!r}") from None
        if len(ns) != 3 or not all(math.isfinite(v) and v >= 0 for v in ns):
            raise ValueError(f"noise_std must be 3 non-negative finite numbers (alpha pot V, tachometer V, "
                             f"beta deg), got {self.noise_std!r}")
        object.__setattr__(self, "noise_std", ns)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))
        for name in ("pot_gain_error", "tach_gain_error", "beta_pot_gain_error"):
            v = _finite(name, getattr(self, name), "(fraction)")
            if v <= -1:
                raise ValueError(f"{name} must be a fraction above -1 (0.05 = +5 %), got {v}")
            object.__setattr__(self, name, v)
        if not isinstance(self.params, RigParams):
            raise ValueError(f"params must be a RigParams, got {self.params!r}")
        p = validate_poles(self.poles)
        object.__setattr__(self, "poles", tuple(complex(z) for z in p))
        for name in ("compensator", "beta_dot_as_wired", "asymmetric_deadzone"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")
        if self.circuits is not None and not (isinstance(self.circuits, Mapping) and all(
                hasattr(d, "subckt") for d in self.circuits.values())):
            raise ValueError(f"circuits must map circuit names to designs (circuits.catalog), got {self.circuits!r}")
        ch = self.characteristics
        if ch is not None and not isinstance(ch, (str, Path, Mapping)):
            raise ValueError(f"characteristics must be a path, a dict of the analyze JSON or None, got {ch!r}")

    def replace(self, **changes) -> "LoopConfig":
        """A copy with fields changed (validated); unknown names rejected, listing the known."""
        known = {f.name for f in dataclasses.fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise ValueError(f"unknown LoopConfig field(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """JSON-ready form (the characteristics as their path, or ``"dict"``/``null``)."""
        ch = self.characteristics
        return {
            "fidelity": self.fidelity, "model": self.model, "friction": self.friction,
            "deadzone_fraction": self.deadzone_fraction, "x0": list(self.x0), "t_end_s": self.t_end_s,
            "dt_s": self.dt_s,
            "alpha_ref": None if self.alpha_ref is None else
            {"amplitude_rad": self.alpha_ref.amplitude_rad, "period_s": self.alpha_ref.period_s},
            "noise_std": list(self.noise_std), "seed": self.seed,
            "pot_gain_error": self.pot_gain_error, "tach_gain_error": self.tach_gain_error,
            "beta_pot_gain_error": self.beta_pot_gain_error,
            "params": dataclasses.asdict(self.params),
            "poles": [[z.real, z.imag] for z in self.poles],
            "compensator": self.compensator,
            "characteristics": None if ch is None else (str(ch) if isinstance(ch, (str, Path)) else "dict"),
            "beta_dot_as_wired": self.beta_dot_as_wired,
            "design_model": self.design_model,
            "circuits": None if self.circuits is None else {k: d.parts() for k, d in self.circuits.items()},
            "asymmetric_deadzone": self.asymmetric_deadzone,
            "integrator": self.integrator,
            "opamp_errors": [[b, i, e.to_dict()] for b, i, e in self.opamp_errors],
        }

    @property
    def scheme(self) -> str:
        """The integrator ``"auto"`` resolves to: "etd2", or "rk4" with Coulomb friction or ``spice``."""
        if self.integrator != "auto":
            return self.integrator
        return "rk4" if self.friction == "coulomb" or self.fidelity == "spice" else "etd2"


# -- helpers shared with the lock-step loop -----------------------------------------------------

@functools.lru_cache(maxsize=4096)
def _design(model: str, params: RigParams, poles: tuple) -> Design:
    return design_controller(model, poles=list(poles), params=params, summer=False)


def make_design(config: LoopConfig) -> Design:
    """The state feedback for ``config``: K placed on its model's linearisation at its poles."""
    return _design(config.design_model or config.model, config.params, tuple(config.poles))


def make_plant(config: LoopConfig):
    """The plant of ``config``: an object with ``rhs(x, T)`` (x shape (..., 4), T [N m])."""
    if config.model == "thesis":
        return thesis_linear_model(config.params)
    return DerivedPlant(config.params)


def _coulomb_options(config: LoopConfig) -> dict:
    h = config.dt_s if config.dt_s is not None else auto_step([config])
    tf = config.deadzone_fraction * config.params.Tf
    band = max(1e-3, velocity_band_for_step(h, config.params, torque_max=max(tf, 0.05), static=max(tf, 1e-12)))
    return {"velocity_band": band, "settle_time": max(0.01, 4 * h)}


def make_friction(config: LoopConfig):
    """The friction model of ``config`` (:func:`cosim.motor.friction_model`).

    For ``"coulomb"`` the stick band is widened to what the fixed step needs
    (:func:`cosim.motor.velocity_band_for_step`) and the settle time is at least 4 steps.
    """
    asym = config.asymmetric_deadzone
    if config.friction == "coulomb":
        return friction_model("coulomb", config.deadzone_fraction, config.params, asymmetric=asym,
                              **_coulomb_options(config))
    return friction_model(config.friction, config.deadzone_fraction, config.params, asymmetric=asym)


_CHAINS: dict = {}


def make_chain(config: LoopConfig):
    """The :class:`cosim.measured.MeasuredChain` of ``config.characteristics`` (cached per source)."""
    from .measured import MeasuredChain

    src = config.characteristics
    if isinstance(src, (str, Path)):
        p = Path(src)
        try:
            key = ("path", str(p.resolve()), p.stat().st_mtime_ns)
        except OSError as exc:
            raise OSError(f"characteristics: cannot read {src}: {exc.strerror or exc}") from None
    else:
        key = ("obj", id(src))
    chain = _CHAINS.get(key)
    if chain is None or (key[0] == "obj" and chain[0] is not src):
        _CHAINS[key] = (src, MeasuredChain.load(src))
        if len(_CHAINS) > 32:
            _CHAINS.pop(next(iter(_CHAINS)))
    return _CHAINS[key][1]


def sensor_voltages(config: LoopConfig, x, t, rng=None, noise=None) -> dict:
    """What the sensors put out at state ``x`` and time ``t`` [s].

    Parameters
    ----------
    config : LoopConfig
    x : array_like, shape (..., 4)
        State [alpha, alpha_dot, beta, beta_dot] [rad, rad/s].
    t : float
        Time [s], for the reference.
    rng : numpy.random.Generator, optional
        Draws the noise: three standard normals (alpha pot, tachometer, beta) per call when any
        ``noise_std`` is non-zero, in that order, as :class:`SensorNoise` draws its samples.
    noise : 3 floats, optional
        The noise itself (alpha pot V, tachometer V, beta deg), e.g. a :class:`SensorNoise` mean;
        overrides ``rng``.

    Returns
    -------
    dict
        ``alpha_v``: K_p (1 + e_p) alpha - K_p alpha_ref(t) + noise [V] (the reference enters as
        an offset voltage on the alpha pot signal, Figure 3-2); ``tach_v``: K_t (1 + e_t)
        alpha_dot + noise [V]; ``beta_deg``: beta (1 + e_b) in degrees + noise, the bridge's input.
    """
    x = np.asarray(x, dtype=float)
    p = config.params
    n = np.zeros(3)
    if noise is not None:
        n = np.asarray(noise, dtype=float).reshape(3)
    elif rng is not None and any(config.noise_std):
        n = np.asarray(config.noise_std) * rng.standard_normal(3)
    ref = 0.0 if config.alpha_ref is None else float(config.alpha_ref(t))
    return {
        "alpha_v": p.Kp * (1 + config.pot_gain_error) * x[..., 0] - p.Kp * ref + n[0],
        "tach_v": p.Kt * (1 + config.tach_gain_error) * x[..., 1] + n[1],
        "beta_deg": np.degrees((1 + config.beta_pot_gain_error) * x[..., 2]) + n[2],
    }


def servo_torque(config: LoopConfig, v_servo):
    """Motor torque demanded [N m] for servo-amplifier input ``v_servo`` [V]: K_a K_m v (Table 4.1)."""
    return config.params.Ka * config.params.Km * np.asarray(v_servo, dtype=float)


def fall_check(x) -> str | None:
    """``"diverged"`` (non-finite or absurd state), ``"theta"`` (|alpha + beta| > 90 deg) or None."""
    x = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(x)) or np.any(np.abs(x[..., [0, 2]]) > DIVERGED_ANGLE_RAD) or \
            np.any(np.abs(x[..., [1, 3]]) > DIVERGED_RATE_RAD_S):
        return "diverged"
    if np.any(np.abs(x[..., 0] + x[..., 2]) > HALF_PI):
        return "theta"
    return None


def rk4_step(f, x, T, h):
    """One classical RK4 step of x_dot = f(x, T) with the torque ``T`` held over the step [s]."""
    x = np.asarray(x, dtype=float)
    k1 = f(x, T)
    k2 = f(x + 0.5 * h * k1, T)
    k3 = f(x + 0.5 * h * k2, T)
    k4 = f(x + h * k3, T)
    return x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)


def _linear_AB(config: LoopConfig):
    if config.model == "thesis":
        m = thesis_linear_model(config.params)
    else:
        m = make_design(config)
    return np.asarray(m.A), np.asarray(m.B)


def auto_step(configs: Sequence[LoopConfig]) -> float:
    """The default step [s] for a set of runs (module docstring): the smallest over them.

    ``rk4``, ``ideal``: rho h <= 0.5, rho the largest |eigenvalue| of the plant's linearisation
    open and closed loop. ``rk4``, ``measured`` adds the eigenvalues of the six-state linearised
    chain and plant (:meth:`cosim.measured.MeasuredChain.closed_loop_matrix`), all integrated by
    the same RK4: each must have |lambda| h <= 0.5, except a well-damped one (damping ratio
    >= 0.7), which needs only |lambda| h <= 2. The differentiator closed through the plant has
    such modes near -333 and -163 rad/s, in which the plant's velocities take part (so they
    cannot be split off and integrated exactly with the filter alone); RK4's left half-disc of
    radius 2 lies inside its stability region, with a factor per step of at most 1/3 on the
    negative real axis, so they decay within a few steps while the loop's slow modes are
    resolved (5 ms for the thesis's rig).

    ``etd2`` integrates every mode of the linearised loop exactly, so only the loop's slow
    motion, which the nonlinear remainder follows, sets the step: the largest of 20, 10, 5, 2,
    1 ms ... with rho h <= 0.2, rho the largest |pole| K is placed at and the largest
    |eigenvalue| of the open-loop plant in the right half-plane (which the loop follows while
    the torque sits in the dead zone). For the thesis's rig and poles that is 20 ms.

    With sensor noise, either scheme steps at most ``NOISE_SAMPLE_S`` (1 ms), so that each of the
    noise's samples is held over whole steps: the dead zone sees the noise as it comes (it dithers
    it). A longer step sees the noise's mean over the step, and the limit cycle changes: in the
    benchmark's case with noise, 8 % at 5 ms and 16 % at 20 ms.
    """
    steps = []
    for c in configs:
        d = make_design(c)
        A, B = np.asarray(d.A), np.asarray(d.B)
        noisy = any(c.noise_std)
        if c.scheme == "etd2":
            lam = np.linalg.eigvals(A)
            rho = max([abs(complex(p)) for p in c.poles] + [abs(v) for v in lam if v.real >= 0])
            h = next((h for h in _ETD_STEPS if rho * h <= _ETD_RHO_H), _ETD_STEPS[-1])
            steps.append(min(h, NOISE_SAMPLE_S) if noisy else h)
            continue
        rho = max(float(np.max(np.abs(np.linalg.eigvals(A)))),
                  float(np.max(np.abs(np.linalg.eigvals(A - np.outer(B, d.K))))))
        limits = [(rho, 0.5)]
        if c.fidelity == "measured":
            M = make_chain(c).closed_loop_matrix(A, B, d.kz_sys, c.params, c.beta_dot_as_wired)
            for lam in np.linalg.eigvals(M):
                mag = float(abs(lam))
                damped = mag > 0 and -lam.real >= _DAMPED * mag
                limits.append((mag, _DAMPED_LIMIT if damped else 0.5))
        h = next((h for h in _STEPS if all(r * h <= lim for r, lim in limits)), _STEPS[-1])
        steps.append(min(h, NOISE_SAMPLE_S) if noisy else h)
    return min(steps)


# -- results ---------------------------------------------------------------------------------------

def _second_half(t):
    return t >= 0.5 * t[-1] if t.size else np.zeros(0, bool)


def _summary(t, x, torque, fell, fell_reason, dt, config) -> dict:
    alpha = np.degrees(x[:, 0])
    theta = np.degrees(x[:, 0] + x[:, 2])
    half = _second_half(t)
    a_amp = float(np.max(np.abs(alpha[half]))) if half.any() else float("nan")
    th_amp = float(np.max(np.abs(theta[half]))) if half.any() else float("nan")
    peak = float(np.max(np.abs(torque))) if torque.size else 0.0
    ref = 0.0 if config.alpha_ref is None else abs(config.alpha_ref.amplitude_rad)
    size = max(abs(alpha[0]), abs(theta[0]), math.degrees(ref)) if alpha.size else 0.0
    band = float(max(0.02 * size, 0.01))
    outside = np.nonzero((np.abs(alpha) > band) | (np.abs(theta) > band))[0]
    settling = None
    if not fell:
        if outside.size == 0:
            settling = 0.0
        elif outside[-1] + 1 < t.size and t[outside[-1] + 1] <= 0.9 * t[-1]:
            settling = float(t[outside[-1] + 1])
    freq = None
    a2 = x[half, 0]
    if a2.size > 2:
        up = np.nonzero((a2[:-1] < 0) & (a2[1:] >= 0))[0]
        if up.size >= 2 and settling is None:
            th = t[half]
            tc = th[up] - a2[up] * (th[up + 1] - th[up]) / (a2[up + 1] - a2[up])
            freq = float((up.size - 1) / (tc[-1] - tc[0]))
    return {
        "alpha_amplitude_deg": a_amp,
        "theta_amplitude_deg": th_amp,
        "beta_amplitude_deg": float(np.max(np.abs(np.degrees(x[half, 2])))) if half.any() else float("nan"),
        "peak_torque_nm": peak,
        "fell": bool(fell),
        "fell_reason": fell_reason,
        "fall_time_s": float(t[-1]) if fell else None,
        "settling_time_s": settling,
        "settling_band_deg": band,
        "alpha_frequency_hz": freq,
        "t_end_s": float(t[-1]) if t.size else 0.0,
        "dt_s": dt,
        "integrator": config.scheme,
    }


def _atomic_write_text(path, text: str):
    from analysis.jsonio import atomic_write_bytes

    atomic_write_bytes(path, text.encode("utf-8"))


def _jsonable(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.generic):
        return _jsonable(v.item())
    return v


CSV_COLUMNS = ("t_s", "alpha_rad", "alpha_dot_rad_s", "beta_rad", "beta_dot_rad_s", "theta_rad",
               "torque_nm", "torque_net_nm", "servo_v")


@dataclass(frozen=True, eq=False)
class CosimResult:
    """One closed-loop run.

    Attributes
    ----------
    t : numpy.ndarray, shape (N,)
        Sample times [s] (every integration step; the run ends at a fall).
    x : numpy.ndarray, shape (N, 4)
        State [alpha, alpha_dot, beta, beta_dot] [rad, rad/s].
    torque_nm : numpy.ndarray, shape (N,)
        Motor torque demanded (before friction) [N m].
    torque_net_nm : numpy.ndarray, shape (N,)
        Torque on the base after friction [N m].
    servo_v : numpy.ndarray, shape (N,)
        Servo-amplifier input [V] (``ideal``: the equivalent u / (K_a K_m)).
    fell : bool
    fell_reason : {"theta", "range_limit", "diverged", None}
    config : LoopConfig
    dt_s : float
        The step used [s].
    """

    t: np.ndarray
    x: np.ndarray
    torque_nm: np.ndarray
    torque_net_nm: np.ndarray
    servo_v: np.ndarray
    fell: bool
    fell_reason: str | None
    config: LoopConfig
    dt_s: float = float("nan")
    schema_version: int = field(default=COSIM_SCHEMA_VERSION, init=False)

    @classmethod
    def from_arrays(cls, config, t, x, torque_nm, torque_net_nm, servo_v, fell, fell_reason, dt_s=None):
        """Build from arrays (as the lock-step loop does), checking shapes and the fall fields."""
        if not isinstance(config, LoopConfig):
            raise ValueError(f"config must be a LoopConfig, got {config!r}")
        t = np.asarray(t, dtype=float).reshape(-1)
        x = np.asarray(x, dtype=float)
        if x.shape != (t.size, 4):
            raise ValueError(f"x must have shape ({t.size}, 4) to match t, got {x.shape}")
        arrs = []
        for name, v in (("torque_nm", torque_nm), ("torque_net_nm", torque_net_nm), ("servo_v", servo_v)):
            a = np.asarray(v, dtype=float).reshape(-1)
            if a.shape != t.shape:
                raise ValueError(f"{name} must have {t.size} samples to match t, got {a.size}")
            arrs.append(a)
        if fell_reason not in (None, "theta", "range_limit", "diverged"):
            raise ValueError(f"fell_reason must be 'theta', 'range_limit', 'diverged' or None, got {fell_reason!r}")
        if bool(fell) != (fell_reason is not None):
            raise ValueError(f"fell ({fell!r}) and fell_reason ({fell_reason!r}) disagree")
        if dt_s is None:
            dt_s = float(np.median(np.diff(t))) if t.size > 1 else float("nan")
        for a in (t, x, *arrs):
            a.setflags(write=False)
        return cls(t, x, arrs[0], arrs[1], arrs[2], bool(fell), fell_reason, config, float(dt_s))

    @property
    def theta(self) -> np.ndarray:
        """Pendulum angle from vertical, alpha + beta [rad]."""
        return self.x[:, 0] + self.x[:, 2]

    def summary(self) -> dict:
        """Figures of the run.

        Keys: ``alpha_amplitude_deg`` and ``theta_amplitude_deg`` (largest |value| over the
        second half of the run), ``beta_amplitude_deg``, ``peak_torque_nm`` (largest |torque
        demanded|), ``fell``, ``fell_reason``, ``fall_time_s``, ``settling_time_s``,
        ``settling_band_deg``, ``alpha_frequency_hz`` (from alpha's upward zero crossings over
        the second half; None with fewer than two), ``t_end_s``, ``dt_s``.

        Settling: the band is 2 % of the disturbance (the largest of |alpha0|, |theta0| and the
        reference's amplitude), at least 0.01 deg, on both |alpha| and |theta| (degrees), about
        zero; ``settling_time_s`` is the time after which both stay in
        it to the end, or None when the run fell or last left the band in its final 10 %
        (a sustained oscillation never settles).
        """
        return _summary(self.t, self.x, self.torque_nm, self.fell, self.fell_reason, self.dt_s, self.config)

    def to_dict(self, series: bool = False) -> dict:
        """JSON-ready: schema version, summary, config (and the time series with ``series``)."""
        d = {"schema_version": self.schema_version, **self.summary(), "config": self.config.to_dict()}
        if series:
            d["series"] = {"t_s": self.t.tolist(), "x": self.x.tolist(), "torque_nm": self.torque_nm.tolist(),
                           "torque_net_nm": self.torque_net_nm.tolist(), "servo_v": self.servo_v.tolist()}
        return _jsonable(d)

    def to_json(self, path=None, series: bool = False) -> str:
        """The JSON text; written atomically to ``path`` if given."""
        text = json.dumps(self.to_dict(series), indent=2) + "\n"
        if path is not None:
            _atomic_write_text(path, text)
        return text

    def to_csv(self, path=None) -> str:
        """The time series as CSV (:data:`CSV_COLUMNS`), written atomically to ``path`` if given."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(CSV_COLUMNS)
        cols = np.column_stack([self.t, self.x, self.theta, self.torque_nm, self.torque_net_nm, self.servo_v])
        for row in cols:
            w.writerow([f"{v:.9g}" for v in row])
        text = buf.getvalue()
        if path is not None:
            _atomic_write_text(path, text)
        return text

    def plot(self, **kwargs):
        """Figure 6-1 style plot; see :func:`cosim.cosim_plots.plot_cosim`."""
        from .cosim_plots import plot_cosim

        return plot_cosim(self, **kwargs)

    def animate(self, path, **kwargs):
        """Animation on the arcing base; see :func:`cosim.cosim_plots.animate_cosim`."""
        from .cosim_plots import animate_cosim

        return animate_cosim(self, path, **kwargs)


@dataclass(frozen=True, eq=False)
class BatchResult:
    """Many runs integrated together (variants on a leading axis).

    Attributes
    ----------
    t : numpy.ndarray, shape (N,)
    x : numpy.ndarray, shape (n, N, 4)
        States; a fallen variant is frozen at its fall (samples after ``end_index`` repeat it).
    torque_nm, torque_net_nm, servo_v : numpy.ndarray, shape (n, N)
    end_index : numpy.ndarray of int, shape (n,)
        Index of each variant's last sample.
    fell_reason : list of (str or None)
    configs : tuple of LoopConfig
    """

    t: np.ndarray
    x: np.ndarray
    torque_nm: np.ndarray
    torque_net_nm: np.ndarray
    servo_v: np.ndarray
    end_index: np.ndarray
    fell_reason: list
    configs: tuple
    dt_s: float

    def __len__(self):
        return len(self.configs)

    @property
    def fell(self) -> np.ndarray:
        return np.array([r is not None for r in self.fell_reason])

    def result(self, i: int) -> CosimResult:
        """Variant ``i`` as a :class:`CosimResult`, ending at its fall."""
        e = int(self.end_index[i]) + 1
        return CosimResult.from_arrays(self.configs[i], self.t[:e], self.x[i, :e], self.torque_nm[i, :e],
                                       self.torque_net_nm[i, :e], self.servo_v[i, :e],
                                       self.fell_reason[i] is not None, self.fell_reason[i], self.dt_s)

    def results(self) -> list[CosimResult]:
        return [self.result(i) for i in range(len(self))]

    def summaries(self) -> list[dict]:
        return [self.result(i).summary() for i in range(len(self))]

    def amplitudes_deg(self) -> np.ndarray:
        """alpha amplitude [deg] per variant (largest |alpha| over the second half of its run)."""
        return np.array([s["alpha_amplitude_deg"] for s in self.summaries()])


# -- the kernel ------------------------------------------------------------------------------------

@functools.lru_cache(maxsize=256)
def _scalar_accel(params: RigParams):
    """The derived plant's accelerations for plain floats, specialised to one rig.

    The same generated code as :func:`cosim.plant.DerivedPlant` (sympy's lambdify, once per
    process), partially evaluated for the rig: every subexpression of the eight parameters alone
    is folded to a number (by the AST, so the arithmetic is the generated code's own), and the
    function takes the five state and torque values only. About a third of a single run's cost.
    """
    import ast
    import inspect

    fn = _compiled(True).accel_math
    coef = plant_coefficients(params)
    names = ("L", "m", "R", "g", "b", "c", "M", "I")
    try:
        tree = ast.parse(inspect.getsource(fn))
        fdef = tree.body[0]
        args = [a.arg for a in fdef.args.args]
        if not isinstance(fdef, ast.FunctionDef) or tuple(args[5:]) != names:
            raise ValueError("unexpected layout")
    except (OSError, TypeError, SyntaxError, ValueError, IndexError):  # pragma: no cover
        return lambda a, ad, b, bd, T: fn(a, ad, b, bd, T, *coef)
    env = dict(fn.__globals__)
    known = dict(zip(names, map(float, coef)))

    def constant(node):
        ids = {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}
        return ids <= set(known) | {k for k in env if callable(env.get(k))} and \
            any(isinstance(n, ast.Name) and n.id in known for n in ast.walk(node))

    class Fold(ast.NodeTransformer):
        def generic_visit(self, node):
            if isinstance(node, ast.expr) and not isinstance(node, (ast.Name, ast.Constant)) and constant(node):
                value = eval(compile(ast.Expression(node), "<fold>", "eval"), env, dict(known))  # noqa: S307
                return ast.copy_location(ast.Constant(float(value)), node)
            return super().generic_visit(node)

    body = []
    for stmt in fdef.body:
        if isinstance(stmt, ast.Assign) and len(stmt.targets) == 1 and isinstance(stmt.targets[0], ast.Name) \
                and constant(stmt.value):
            known[stmt.targets[0].id] = float(eval(compile(ast.Expression(stmt.value), "<fold>", "eval"),  # noqa: S307
                                                   env, dict(known)))
            continue
        body.append(Fold().visit(stmt))
    # names folded away become constants where still used
    class Sub(ast.NodeTransformer):
        def visit_Name(self, node):
            if isinstance(node.ctx, ast.Load) and node.id in known:
                return ast.copy_location(ast.Constant(known[node.id]), node)
            return node

    body = [Sub().visit(s) for s in body]
    fdef.body = body
    fdef.args.args = fdef.args.args[:5]
    ast.fix_missing_locations(tree)
    ns: dict = {}
    exec(compile(tree, "<accel>", "exec"), env, ns)  # noqa: S102
    return ns[fdef.name]


class _ScalarOps:
    """Plain-float operations for a single run (no array temporaries)."""

    @staticmethod
    def clip(x, lo, hi):
        return lo if x < lo else (hi if x > hi else x)

    @staticmethod
    def where(c, a, b):
        return a if c else b

    @staticmethod
    def table(xs, ys):
        xs, ys = list(map(float, xs)), list(map(float, ys))
        br = bisect.bisect_right
        x0, xn, y0, yn = xs[0], xs[-1], ys[0], ys[-1]

        def f(x):
            if x <= x0:
                return y0
            if x >= xn:
                return yn
            i = br(xs, x)
            xa, xb = xs[i - 1], xs[i]
            ya = ys[i - 1]
            return ya + (ys[i] - ya) * (x - xa) / (xb - xa)

        return f


class _ArrayOps:
    """numpy operations for a batch (one value per variant)."""

    @staticmethod
    def clip(x, lo, hi):
        return np.minimum(np.maximum(x, lo), hi)

    where = staticmethod(np.where)

    @staticmethod
    def table(xs, ys):
        xs, ys = np.asarray(xs, float), np.asarray(ys, float)
        return lambda x: np.interp(x, xs, ys)


def _collapse(values):
    """A float if all variants agree, else an array of shape (n,)."""
    arr = np.asarray(values, dtype=float)
    if arr.size == 1 or np.all(arr == arr.flat[0]):
        return float(arr.flat[0])
    return arr


_SHARED = ("fidelity", "model", "friction", "t_end_s", "compensator", "beta_dot_as_wired", "design_model", "integrator")


def _plan(configs: Sequence[LoopConfig], scalar: bool):
    """Everything the kernel needs, floats (or per-variant arrays where the variants differ)."""
    c0 = configs[0]
    for name in _SHARED:
        vals = {getattr(c, name) for c in configs}
        if len(vals) > 1:
            raise ValueError(f"a batch's runs must share {name}, got {sorted(map(str, vals))}")
    if c0.fidelity == "measured":
        ids = {id(c.characteristics) for c in configs}
        if len(ids) > 1:
            raise ValueError("a batch's measured runs must share one characteristics source")
    dts = {c.dt_s for c in configs}
    if len(dts) > 1:
        raise ValueError(f"a batch's runs must share dt_s, got {sorted(map(str, dts))}")
    h = c0.dt_s if c0.dt_s is not None else auto_step(configs)
    col = (lambda v: float(v[0])) if scalar else _collapse
    P: dict[str, Any] = {"h": h, "n": len(configs)}
    params = [c.params for c in configs]
    P["KaKm"] = col([p.Ka * p.Km for p in params])
    P["Kp"] = col([p.Kp for p in params])
    P["Kt"] = col([p.Kt for p in params])
    P["kpe"] = col([1 + c.pot_gain_error for c in configs])
    P["kte"] = col([1 + c.tach_gain_error for c in configs])
    P["kbe"] = col([1 + c.beta_pot_gain_error for c in configs])
    designs = [make_design(c) for c in configs]
    K = np.array([d.K for d in designs])
    for i in range(4):
        P[f"K{i}"] = col(K[:, i])
    refs = [c.alpha_ref for c in configs]
    if all(r is None for r in refs):
        P["ref"] = None
    else:
        P["ref"] = (col([0.0 if r is None else r.amplitude_rad for r in refs]),
                    col([1.0 if r is None else r.period_s for r in refs]))
    # plant
    if c0.model == "thesis":
        mats = [thesis_linear_model(p) for p in params]
        A = np.array([m.A for m in mats])
        B = np.array([m.B for m in mats])
        P["lin"] = {f"A{i}{j}": col(A[:, i, j]) for i in (1, 3) for j in range(4)}
        P["lin"].update({"B1": col(B[:, 1]), "B3": col(B[:, 3])})
        P["accel"] = None
    else:
        fns = _compiled(True)
        if scalar:
            coef = ()
            fn = _scalar_accel(params[0])
        else:
            coef = tuple(_collapse(v) for v in plant_coefficients(params))
            fn = fns.accel_np
        P["accel"] = (fn, coef)
        P["lin"] = None
    # friction
    fr = [make_friction(c) for c in configs]
    P["friction"] = c0.friction
    if c0.friction == "deadzone":
        P["thp"] = col([f.threshold_pos for f in fr])
        P["thn"] = col([f.threshold_neg for f in fr])
    elif c0.friction == "coulomb":
        for k in ("kinetic_pos", "kinetic_neg", "static_pos", "static_neg", "velocity_band", "settle_time"):
            P[k] = col([getattr(f, k) for f in fr])
    # noise
    P["noise"] = any(any(c.noise_std) for c in configs)
    P["noise_std"] = np.array([c.noise_std for c in configs])
    P["seeds"] = [c.seed for c in configs]
    # chain
    P["fidelity"] = c0.fidelity
    P["compensator"] = c0.compensator
    if c0.fidelity == "measured":
        from .measured import MeasuredChain

        chain = make_chain(c0)
        if not isinstance(chain, MeasuredChain):  # pragma: no cover
            raise RuntimeError("measured chain could not be built")
        g = np.array([chain.servo_gains(d.kz_sys, c0.beta_dot_as_wired) for d in designs])
        for i in range(4):
            P[f"g{i}"] = col(g[:, i])
        P["chain"] = chain
        w1, w2, kd = chain.w1_rad_s, chain.w2_rad_s, chain.kd_s
        P["w1w2"], P["w1pw2"] = w1 * w2, w1 + w2
        P["gd"] = -kd * w1 * w2
        P["trip_pos_v"], P["trip_neg_v"] = chain.trip_pos_v, chain.trip_neg_v
        P["enabled"] = chain.enabled_gain
        P["rail"] = chain.rail_v
        P["doff"], P["soff"] = chain.diff_offset_v, chain.summer_offset_v
    else:
        P["chain"] = None
    return P


def _make_stage(P, ops):
    """stage(t, a, ad, b, bd, z2, na, nt, nb) -> (add, bdd, v_bridge, T, T_net, v_servo, act)."""
    clip, where = ops.clip, ops.where
    scalar = ops is _ScalarOps
    K0, K1, K2, K3 = P["K0"], P["K1"], P["K2"], P["K3"]
    KaKm, Kp, Kt = P["KaKm"], P["Kp"], P["Kt"]
    kpe, kte, kbe = P["kpe"], P["kte"], P["kbe"]
    deg = 180.0 / math.pi
    rad = math.pi / 180.0
    ref = P["ref"]
    if ref is not None:
        r_amp, r_per = ref
        r_half = r_per * 0.5 if not isinstance(r_per, np.ndarray) else r_per * 0.5

        def reference(t):
            return where((t % r_per) < r_half, r_amp, -r_amp)
    else:
        reference = None

    if P["lin"] is not None:
        L = P["lin"]
        A10, A11, A12, A13 = L["A10"], L["A11"], L["A12"], L["A13"]
        A30, A31, A32, A33 = L["A30"], L["A31"], L["A32"], L["A33"]
        B1, B3 = L["B1"], L["B3"]

        def accel(a, ad, b, bd, T):
            return (A10 * a + A11 * ad + A12 * b + A13 * bd + B1 * T,
                    A30 * a + A31 * ad + A32 * b + A33 * bd + B3 * T)
    else:
        fn, coef = P["accel"]
        if coef:
            def accel(a, ad, b, bd, T):
                return fn(a, ad, b, bd, T, *coef)
        else:
            accel = fn

    fric = P["friction"]
    is_dz, is_coulomb = fric == "deadzone", fric == "coulomb"
    has_ref = reference is not None
    if fric == "deadzone":
        thp, thn = P["thp"], P["thn"]
        mthn = -thn
    elif fric == "coulomb":
        kpos, kneg = P["kinetic_pos"], P["kinetic_neg"]
        spos, sneg = P["static_pos"], P["static_neg"]
        band, settle = P["velocity_band"], P["settle_time"]

    comp = P["compensator"]
    measured = P["fidelity"] == "measured"
    if measured:
        chain = P["chain"]
        bridge = ops.table(chain.bridge_beta_deg, chain.bridge_v)
        dzmap = None
        if comp:
            # the step at the comparator's switching point is kept (no interpolation across it)
            xsw, (lx, ly), (rx, ry) = chain.deadzone_branches()
            dz_left, dz_right = ops.table(lx, ly), ops.table(rx, ry)

            def dzmap(v):
                return where(v < xsw, dz_left(v), dz_right(v))
        g0, g1, g2, g3 = P["g0"], P["g1"], P["g2"], P["g3"]
        doff, soff = P["doff"], P["soff"]
        gd, enabled, rail = P["gd"], P["enabled"], P["rail"]
        mrail = -rail
    else:
        cp = KaKm * DEADZONE_V_POS
        cn = KaKm * DEADZONE_V_NEG

    def stage(t, a, ad, b, bd, z2, na, nt, nb):
        # act: the torque reaching the plant follows the controller's (the regime etd2 linearises
        # with the loop closed); False inside the dead zone or with the summer at its rail
        r = reference(t) if has_ref else 0.0
        if measured:
            va = Kp * kpe * a + na - Kp * r
            vt = Kt * kte * ad + nt
            vb = bridge(deg * kbe * b + nb)
            s = g0 * va + g1 * vt + g2 * vb + g3 * (gd * z2 + doff) + soff
            if scalar:
                act = mrail < s < rail
                s = mrail if s <= mrail else (rail if s >= rail else s)
            else:
                act = (s > mrail) & (s < rail)
                s = clip(s, mrail, rail)
            if comp:
                s = dzmap(s)
            vs = enabled * s
            T = KaKm * vs
        else:
            vb = 0.0
            act = True
            T = -(K0 * (kpe * a + na / Kp - r) + K1 * (kte * ad + nt / Kt) + K2 * (kbe * b + rad * nb) + K3 * bd)
            if comp:
                T = T + where(T > 0, cp, where(T < 0, cn, 0.0))
            vs = T / KaKm
        if is_dz:
            if scalar:
                if T < mthn:
                    Tn = T - mthn
                elif T > thp:
                    Tn = T - thp
                else:
                    Tn, act = 0.0, False
            else:
                Tn = T - clip(T, mthn, thp)
                act = act & ((T < mthn) | (T > thp))
        elif is_coulomb:
            add0, bdd0 = accel(a, ad, b, bd, 0.0 * T)
            add1, bdd1 = accel(a, ad, b, bd, 0.0 * T + 1.0)
            f1 = add1 - add0
            t_stick = (-ad / settle - add0) / f1
            held = T + clip(t_stick - T, -spos, sneg)
            sliding = T - where(ad > 0, kpos, -kneg)
            Tn = where(abs(ad) < band, held, sliding)
            return add0 + f1 * Tn, bdd0 + (bdd1 - bdd0) * Tn, vb, T, Tn, vs, act
        else:
            Tn = T
        add, bdd = accel(a, ad, b, bd, Tn)
        return add, bdd, vb, T, Tn, vs, act

    return stage


class SensorNoise:
    """Seeded sensor noise as one process, whatever the step: per variant, an independent Gaussian
    sample per sensor (alpha pot [V], tachometer [V], beta [deg]) every ``NOISE_SAMPLE_S``
    (1 ms, the lock-step exchange period), held over it; white to about 1/(2 * 1 ms) = 500 Hz.

    ``next()`` gives the mean of the process over the next step of ``h`` (its exact average, so
    a 20 ms step sees the mean of 20 samples and a 0.1 ms step one sample held for 10 steps):
    ``(na, nt, nb)``, floats for one variant or arrays (n,). The samples come from
    ``numpy.random.default_rng(seed)``, three standard normals per sample, in the order that
    :func:`sensor_voltages` draws them, so a 1 ms step sees exactly its sequence.
    """

    def __init__(self, seeds, std, h: float, chunk_steps: int = 256):
        self.gens = [np.random.default_rng(s) for s in seeds]
        self.std = np.asarray(std, dtype=float).reshape(len(self.gens), 3)
        self.h = float(h)
        self.scalar = len(self.gens) == 1
        self.chunk = max(1, int(chunk_steps))
        self.step = 0                      # first step not yet handed out
        self.first_slot = 0                # slot of self.buf[:, 0]
        self.buf = np.zeros((len(self.gens), 0, 3))
        self.rows: list = []

    def _slot(self, t):
        return np.floor(np.asarray(t) / NOISE_SAMPLE_S + 1e-9).astype(int)

    def _fill(self):
        tau = NOISE_SAMPLE_S
        edges = (self.step + np.arange(self.chunk + 1)) * self.h
        first, last = int(self._slot(edges[0])), int(self._slot(edges[-1]))
        keep = self.buf[:, max(0, first - self.first_slot):]
        have = self.first_slot + self.buf.shape[1]
        fresh = np.stack([g.standard_normal((last + 1 - have, 3)) for g in self.gens]) if last >= have else \
            np.zeros((len(self.gens), 0, 3))
        self.buf = np.concatenate([keep, fresh], axis=1)
        self.first_slot = first
        draws = self.buf * self.std[:, None, :]                       # (n, slots, 3)
        C = np.concatenate([np.zeros((len(self.gens), 1, 3)), np.cumsum(draws, axis=1) * tau], axis=1)
        j = self._slot(edges) - first                                  # slot of each edge
        frac = np.maximum(edges - (first + j) * tau, 0.0)
        integral = C[:, j, :] + frac[None, :, None] * draws[:, j, :]    # (n, chunk + 1, 3)
        means = np.diff(integral, axis=1) / self.h                     # (n, chunk, 3)
        self.step += self.chunk
        if self.scalar:
            self.rows = [tuple(r) for r in means[0].tolist()]
        else:
            self.rows = [(means[:, k, 0], means[:, k, 1], means[:, k, 2]) for k in range(self.chunk)]
        self.rows.reverse()

    def __iter__(self):
        return self

    def __next__(self):
        if not self.rows:
            self._fill()
        return self.rows.pop()


def _noise_source(P):
    """Per-step noise (na, nt, nb): zeros, or the means of :class:`SensorNoise` per step."""
    if not P["noise"]:
        return itertools.repeat((0.0, 0.0, 0.0))
    return SensorNoise(P["seeds"], P["noise_std"], P["h"])


def _initial_filter(P, x0s, ops, scalar):
    """Differentiator state in steady state with the initial beta and beta_dot (a ramp)."""
    chain = P["chain"]
    bt, bv = chain.bridge_beta_deg, chain.bridge_v
    deg = 180.0 / math.pi
    kbe = P["kbe"]
    b0 = np.asarray(x0s[:, 2]) * deg * kbe
    bd0 = np.asarray(x0s[:, 3]) * deg * kbe
    v0 = np.interp(b0, bt, bv)
    slope = (np.interp(b0 + 1e-3, bt, bv) - np.interp(b0 - 1e-3, bt, bv)) / 2e-3
    r = slope * bd0
    w, s = P["w1w2"], P["w1pw2"]
    z1 = v0 / w - r * s / w**2
    z2 = r / w
    if scalar:
        return float(z1[0]), float(z2[0])
    return z1, z2


def _run(configs: Sequence[LoopConfig]):
    configs = list(configs)
    scalar = len(configs) == 1
    ops = _ScalarOps if scalar else _ArrayOps
    P = _plan(configs, scalar)
    stage = _make_stage(P, ops)
    h = P["h"]
    n_steps = int(math.ceil(configs[0].t_end_s / h - 1e-9))
    x0s = np.array([c.x0 for c in configs])
    measured = P["fidelity"] == "measured"
    noise = _noise_source(P)
    if measured:
        z1, z2 = _initial_filter(P, x0s, ops, scalar)
        tpv, tnv = P["trip_pos_v"], P["trip_neg_v"]
        Kp, kpe = P["Kp"], P["kpe"]
    else:
        z1 = z2 = 0.0
    if configs[0].scheme == "etd2":
        advance = _etd2_advance(P, stage, ops, scalar)
    else:
        advance = _rk4_advance(P, stage)
    if scalar:
        return _run_scalar(configs[0], P, stage, advance, noise, n_steps, h, measured, z1, z2, locals())
    return _run_array(configs, P, stage, advance, noise, n_steps, h, measured, z1, z2, locals())


def _rk4_advance(P, stage):
    """advance(t, a, ad, b, bd, z1, z2, k1b, k1d, v1, act, na, nt, nb) -> the states after one
    classical RK4 step (stage 1 given: the accelerations and bridge output at t)."""
    h = P["h"]
    h2, h6 = 0.5 * h, h / 6.0
    measured = P["fidelity"] == "measured"
    W, S = (P["w1w2"], P["w1pw2"]) if measured else (0.0, 0.0)

    def advance(t, a, ad, b, bd, z1, z2, k1b, k1d, v1, act, na, nt, nb):
        return _rk4_rest(stage, t, h, h2, h6, a, ad, b, bd, z1, z2, k1b, k1d, v1, measured, W, S, na, nt, nb)

    return advance


# -- etd2: exponential time differencing on the linearised loop ------------------------------------

def _regime_stages(P, ops):
    """The stage closed (friction and compensator off) and open (no torque), for linearising."""
    closed = dict(P, friction="none", compensator=False, ref=None)
    opened = dict(closed)
    if P["fidelity"] == "measured":
        opened["KaKm"] = 0.0
    else:
        opened.update(K0=0.0, K1=0.0, K2=0.0, K3=0.0)
    return _make_stage(closed, ops), _make_stage(opened, ops)


def _jacobian(stage, P, n, scalar, eps=1e-6):
    """The loop's Jacobian at its equilibrium (plant at rest at the origin, the filter settled on
    the bridge's output there), by central differences of ``stage``: (d, d), or (n, d, d) for a
    batch; d = 4 (plant) or 6 (plant and the differentiator's filter)."""
    measured = P["fidelity"] == "measured"
    d = 6 if measured else 4
    W, S = (P["w1w2"], P["w1pw2"]) if measured else (0.0, 0.0)
    zero = 0.0 if scalar else np.zeros(n)

    def rhs(x):
        a, ad, b, bd = x[:4]
        z1, z2 = (x[4], x[5]) if measured else (zero, zero)
        add, bdd, vb, *_ = stage(0.0, a, ad, b, bd, z2, zero, zero, zero)
        out = [ad, add, bd, bdd] + ([z2, vb - W * z1 - S * z2] if measured else [])
        return out if scalar else [np.broadcast_to(np.asarray(v, dtype=float), (n,)) for v in out]

    x_eq = [zero] * d
    if measured:
        vb0 = stage(0.0, zero, zero, zero, zero, zero, zero, zero, zero)[2]
        x_eq[4] = vb0 / W
    J = np.empty((n, d, d))
    for j in range(d):
        xp, xm = list(x_eq), list(x_eq)
        xp[j] = xp[j] + eps
        xm[j] = xm[j] - eps
        for i, (fp, fm) in enumerate(zip(rhs(xp), rhs(xm))):
            J[:, i, j] = (fp - fm) / (2.0 * eps)
    return J[0] if scalar else J


def etd2_matrices(J, h):
    """ETD2RK's matrices for x' = J x + N(x) over a step h: G1 = h phi1(hJ), G2 = h phi2(hJ)
    and Q = G1 - G2 - G2 J G1 (phi1(z) = (e^z - 1)/z, phi2(z) = (e^z - 1 - z)/z^2), from one
    exponential of the augmented matrix [[hJ, I, 0], [0, 0, I], [0, 0, 0]]. ``J`` may be stacked
    (..., d, d). With k = f(x) the loop's derivative, one step is

        p = x + G1 k(x),      x_next = x + Q k(x) + G2 k(p)

    (Cox and Matthews's ETD2RK written in the full derivative): exact when N is constant.
    """
    from scipy.linalg import expm

    J = np.asarray(J, dtype=float)
    d = J.shape[-1]
    Z = np.zeros(J.shape[:-2] + (3 * d, 3 * d))
    Z[..., :d, :d] = h * J
    Z[..., :d, d:2 * d] = np.eye(d)
    Z[..., d:2 * d, 2 * d:] = np.eye(d)
    E = expm(Z)
    G1, G2 = h * E[..., :d, d:2 * d], h * E[..., :d, 2 * d:]
    Q = G1 - G2 - G2 @ J @ G1
    return G1, G2, Q


@functools.lru_cache(maxsize=None)
def _affine_factory(d: int, n_mats: int):
    """make(c...) -> f(x_0..x_{d-1}, v0_0.., v1_0.., ...) = x + M0 v0 + M1 v1 + ..., plain floats.

    The arithmetic is written out once per shape (d, number of matrices) and compiled; the
    matrices' entries are the factory's arguments, so each run binds its own without compiling.
    """
    coef = [f"c{m}_{i}_{j}" for m in range(n_mats) for i in range(d) for j in range(d)]
    args = [f"x{i}" for i in range(d)] + [f"v{m}_{j}" for m in range(n_mats) for j in range(d)]
    rows = [" + ".join([f"x{i}"] + [f"c{m}_{i}_{j} * v{m}_{j}" for m in range(n_mats) for j in range(d)])
            for i in range(d)]
    src = (f"def make({', '.join(coef)}):\n"
           f"    def affine({', '.join(args)}):\n"
           f"        return ({', '.join(rows)},)\n"
           f"    return affine\n")
    ns: dict = {}
    exec(compile(src, f"<affine {d}x{n_mats}>", "exec"), {}, ns)  # noqa: S102 - our own generated arithmetic
    return ns["make"]


def _affine(*mats):
    """A plain-float function x, v0, v1, ... -> x + M0 v0 + M1 v1 + ... (no array temporaries)."""
    d = mats[0].shape[0]
    return _affine_factory(d, len(mats))(*[float(v) for M in mats for v in np.asarray(M).ravel()])


def _etd2_advance(P, stage, ops, scalar):
    """advance(...) as :func:`_rk4_advance`, by ETD2RK on the loop linearised in its regime.

    The loop is linearised twice at its equilibrium: closed (the torque follows the controller)
    and open (no torque reaches the plant: inside the dead zone, or the summer at its rail).
    Each step takes the regime of its start (``act``, from stage 1) and integrates the
    linearised loop exactly, the remainder f(x) - J x (the dead zone's offset, the plant's and
    the bridge's nonlinearity, the reference, noise) to second order.
    """
    h = P["h"]
    n = P["n"]
    measured = P["fidelity"] == "measured"
    W, S = (P["w1w2"], P["w1pw2"]) if measured else (0.0, 0.0)
    closed, opened = _regime_stages(P, ops)
    mats = {}
    for key, st in ((True, closed), (False, opened)):
        J = _jacobian(st, P, n, scalar)
        if not scalar and np.all(J == J[:1]):
            J = J[0]
        mats[key] = etd2_matrices(J, h)
    if scalar:
        fns = {k: (_affine(G1), _affine(Q, G2)) for k, (G1, G2, Q) in mats.items()}
        if measured:
            def advance(t, a, ad, b, bd, z1, z2, k1b, k1d, v1, act, na, nt, nb):
                r1 = v1 - W * z1 - S * z2
                point, step = fns[act]
                p0, p1, p2, p3, p4, p5 = point(a, ad, b, bd, z1, z2, ad, k1b, bd, k1d, z2, r1)
                k2b, k2d, v2 = stage(t + h, p0, p1, p2, p3, p5, na, nt, nb)[:3]
                return step(a, ad, b, bd, z1, z2, ad, k1b, bd, k1d, z2, r1,
                            p1, k2b, p3, k2d, p5, v2 - W * p4 - S * p5)
        else:
            def advance(t, a, ad, b, bd, z1, z2, k1b, k1d, v1, act, na, nt, nb):
                point, step = fns[act]
                p0, p1, p2, p3 = point(a, ad, b, bd, ad, k1b, bd, k1d)
                k2b, k2d = stage(t + h, p0, p1, p2, p3, 0.0, na, nt, nb)[:2]
                a, ad, b, bd = step(a, ad, b, bd, ad, k1b, bd, k1d, p1, k2b, p3, k2d)
                return a, ad, b, bd, z1, z2
        return advance

    def mv(M, V):
        return M @ V if M.ndim == 2 else np.einsum("nij,jn->in", M, V)

    def advance(t, a, ad, b, bd, z1, z2, k1b, k1d, v1, act, na, nt, nb):
        if measured:
            X = np.array(np.broadcast_arrays(a, ad, b, bd, z1, z2), dtype=float)
            K1 = np.array(np.broadcast_arrays(ad, k1b, bd, k1d, z2, v1 - W * z1 - S * z2), dtype=float)
        else:
            X = np.array(np.broadcast_arrays(a, ad, b, bd), dtype=float)
            K1 = np.array(np.broadcast_arrays(ad, k1b, bd, k1d), dtype=float)
        act = np.broadcast_to(act, (n,))
        keys = [k for k in (True, False) if (act if k else ~act).any()]
        pts = {k: X + mv(mats[k][0], K1) for k in keys}
        Pt = pts[keys[0]] if len(keys) == 1 else np.where(act, pts[True], pts[False])
        zp = Pt[5] if measured else 0.0
        k2b, k2d, v2 = stage(t + h, Pt[0], Pt[1], Pt[2], Pt[3], zp, na, nt, nb)[:3]
        if measured:
            K2 = np.array(np.broadcast_arrays(Pt[1], k2b, Pt[3], k2d, Pt[5], v2 - W * Pt[4] - S * Pt[5]), dtype=float)
        else:
            K2 = np.array(np.broadcast_arrays(Pt[1], k2b, Pt[3], k2d), dtype=float)
        nxt = {k: X + mv(mats[k][2], K1) + mv(mats[k][1], K2) for k in keys}
        Xn = nxt[keys[0]] if len(keys) == 1 else np.where(act, nxt[True], nxt[False])
        if measured:
            return Xn[0], Xn[1], Xn[2], Xn[3], Xn[4], Xn[5]
        return Xn[0], Xn[1], Xn[2], Xn[3], z1, z2

    return advance


def _rk4_rest(stage, t, h, h2, h6, a, ad, b, bd, z1, z2, k1b, k1d, v1, measured, W, S, na, nt, nb):
    """Stages 2-4 of one classical RK4 step and its result, for floats (one run) or arrays (a
    batch): the plant's four states and, in the measured loop, the differentiator's two, z1 and z2,
    with z1' = z2, z2' = v - W z1 - S z2 (v: the bridge output the stage returns)."""
    th = t + h2
    ad2, bd2 = ad + h2 * k1b, bd + h2 * k1d
    q2 = q3 = q4 = z2
    if measured:
        r1 = v1 - W * z1 - S * z2
        p2, q2 = z1 + h2 * z2, z2 + h2 * r1
    k2b, k2d, v2 = stage(th, a + h2 * ad, ad2, b + h2 * bd, bd2, q2, na, nt, nb)[:3]
    ad3, bd3 = ad + h2 * k2b, bd + h2 * k2d
    if measured:
        r2 = v2 - W * p2 - S * q2
        p3, q3 = z1 + h2 * q2, z2 + h2 * r2
    k3b, k3d, v3 = stage(th, a + h2 * ad2, ad3, b + h2 * bd2, bd3, q3, na, nt, nb)[:3]
    ad4, bd4 = ad + h * k3b, bd + h * k3d
    if measured:
        r3 = v3 - W * p3 - S * q3
        p4, q4 = z1 + h * q3, z2 + h * r3
    k4b, k4d, v4 = stage(t + h, a + h * ad3, ad4, b + h * bd3, bd4, q4, na, nt, nb)[:3]
    if measured:
        r4 = v4 - W * p4 - S * q4
        z1, z2 = (z1 + h6 * (z2 + 2 * q2 + 2 * q3 + q4),
                  z2 + h6 * (r1 + 2 * r2 + 2 * r3 + r4))
    return (a + h6 * (ad + 2 * ad2 + 2 * ad3 + ad4), ad + h6 * (k1b + 2 * k2b + 2 * k3b + k4b),
            b + h6 * (bd + 2 * bd2 + 2 * bd3 + bd4), bd + h6 * (k1d + 2 * k2d + 2 * k3d + k4d), z1, z2)


def _run_scalar(config, P, stage, advance, noise, n_steps, h, measured, z1, z2, L):
    a, ad, b, bd = config.x0
    xs, Ts, Tns, vss = [], [], [], []
    if measured:
        tpv, tnv, Kpk = L["tpv"], L["tnv"], L["Kp"] * L["kpe"]
    pi2, big_a, big_r = HALF_PI, DIVERGED_ANGLE_RAD, DIVERGED_RATE_RAD_S
    na, nt, nb = next(noise)
    i = 0
    while True:
        t = i * h
        reason = _scalar_fall(a, ad, b, bd, pi2, big_a, big_r)
        if reason is None and measured:
            v = Kpk * a + na
            if v > tpv or v < tnv:
                reason = "range_limit"
        k1b, k1d, v1, T, Tn, vs, act = stage(t, a, ad, b, bd, z2, na, nt, nb)
        xs.append((a, ad, b, bd))
        Ts.append(T)
        Tns.append(Tn)
        vss.append(vs)
        if reason is not None or i == n_steps:
            break
        a, ad, b, bd, z1, z2 = advance(t, a, ad, b, bd, z1, z2, k1b, k1d, v1, act, na, nt, nb)
        i += 1
        na, nt, nb = next(noise)
    t_arr = np.arange(len(xs)) * h
    return CosimResult.from_arrays(config, t_arr, np.array(xs), Ts, Tns, vss, reason is not None, reason, h)


def _scalar_fall(a, ad, b, bd, pi2, big_a, big_r):
    if not (abs(a) < big_a and abs(b) < big_a and abs(ad) < big_r and abs(bd) < big_r):
        return "diverged"  # NaN fails every comparison
    if abs(a + b) > pi2:
        return "theta"
    return None


def _array_fall(a, ad, b, bd, measured, L, na):
    with np.errstate(invalid="ignore"):
        div = ~((np.abs(a) < DIVERGED_ANGLE_RAD) & (np.abs(b) < DIVERGED_ANGLE_RAD)
                & (np.abs(ad) < DIVERGED_RATE_RAD_S) & (np.abs(bd) < DIVERGED_RATE_RAD_S))
        th = np.abs(a + b) > HALF_PI
        if measured:
            v = L["Kp"] * L["kpe"] * a + na
            rl = (v > L["tpv"]) | (v < L["tnv"])
        else:
            rl = np.zeros_like(div)
    # codes: 0 none, 1 theta, 2 range_limit, 3 diverged (divergence first, then theta, then relay)
    return np.where(div, 3, np.where(th, 1, np.where(rl, 2, 0)))


_REASONS = {0: None, 1: "theta", 2: "range_limit", 3: "diverged"}


def _run_array(configs, P, stage, advance, noise, n_steps, h, measured, z1, z2, L):
    n = len(configs)
    x0 = np.array([c.x0 for c in configs])
    a, ad, b, bd = (x0[:, k].copy() for k in range(4))
    if measured:
        z1, z2 = np.asarray(z1, float) * np.ones(n), np.asarray(z2, float) * np.ones(n)
    X = np.empty((n, n_steps + 1, 4))
    TT = np.empty((n, n_steps + 1))
    TN = np.empty((n, n_steps + 1))
    VS = np.empty((n, n_steps + 1))
    end = np.full(n, n_steps, dtype=int)
    codes = np.zeros(n, dtype=int)
    na, nt, nb = next(noise)
    na = na * np.ones(n) if np.ndim(na) == 0 else na
    c0 = _array_fall(a, ad, b, bd, measured, L, na)
    active = c0 == 0
    codes[~active] = c0[~active]
    end[~active] = 0
    ones = np.ones(n)
    last = n_steps
    for i in range(n_steps + 1):
        t = i * h
        k1b, k1d, v1, T, Tn, vs, act = stage(t, a, ad, b, bd, z2, na, nt, nb)
        X[:, i, 0], X[:, i, 1], X[:, i, 2], X[:, i, 3] = a, ad, b, bd
        TT[:, i], TN[:, i], VS[:, i] = T * ones, Tn * ones, vs * ones
        if i == n_steps or not active.any():
            last = i
            break
        na_, ad_, nb_, bd_, nz1, nz2 = advance(t, a, ad, b, bd, z1, z2, k1b, k1d, v1, act, na, nt, nb)
        a = np.where(active, na_, a)
        ad = np.where(active, ad_, ad)
        b = np.where(active, nb_, b)
        bd = np.where(active, bd_, bd)
        if measured:
            z1 = np.where(active, nz1, z1)
            z2 = np.where(active, nz2, z2)
        na, nt, nb = next(noise)
        nav = na * ones if np.ndim(na) == 0 else na
        c = _array_fall(a, ad, b, bd, measured, L, nav)
        newly = active & (c != 0)
        if newly.any():
            codes[newly] = c[newly]
            end[newly] = i + 1
            active = active & ~newly
    # the variants still running end at the last sample
    end = np.where(codes == 0, last, end)
    t_arr = np.arange(last + 1) * h
    return BatchResult(t_arr, X[:, :last + 1], TT[:, :last + 1], TN[:, :last + 1], VS[:, :last + 1], end,
                       [_REASONS[int(k)] for k in codes], tuple(configs), h)


# -- entry points ----------------------------------------------------------------------------------

def simulate(config: LoopConfig) -> CosimResult:
    """Run one closed loop (any fidelity).

    Parameters
    ----------
    config : LoopConfig

    Returns
    -------
    CosimResult

    Raises
    ------
    ValueError
        Bad configuration (also from the measured characteristics).
    RuntimeError
        ``spice`` when :mod:`cosim.lockstep` is not available, or ngspice fails.
    """
    if not isinstance(config, LoopConfig):
        raise ValueError(f"config must be a LoopConfig, got {config!r}")
    if config.fidelity == "spice":
        try:
            from .lockstep import run_spice
        except ImportError as exc:
            raise RuntimeError(f"the spice fidelity needs cosim.lockstep (the ngspice lock-step loop), "
                               f"which is not available: {exc}") from None
        return run_spice(config)
    return _run([config])


def simulate_batch(configs, **variants) -> BatchResult:
    """Run many variants of the ``ideal`` or ``measured`` loop at once.

    Parameters
    ----------
    configs : LoopConfig or sequence of LoopConfig
        The runs; or one config with ``variants``.
    **variants
        Per-variant values of LoopConfig fields, each a sequence of the same length n
        (``deadzone_fraction=np.linspace(0, 0.1, 50)``, ``seed=range(1000)``,
        ``params=[...]``, ``poles=[...]``, ``x0=array (n, 4)``). Fields not given are shared.

    Returns
    -------
    BatchResult
        Variants on the leading axis; each fallen variant frozen at its fall.

    Raises
    ------
    ValueError
        Empty batch, variants of different lengths, an unknown field, fields that must be
        shared (fidelity, model, friction, t_end_s, dt_s, compensator) differing, or ``spice``.

    Examples
    --------
    >>> b = simulate_batch(LoopConfig(t_end_s=4.0), deadzone_fraction=[0.01, 0.02])
    >>> b.x.shape[0], bool(b.amplitudes_deg()[1] > b.amplitudes_deg()[0])
    (2, True)
    """
    if isinstance(configs, LoopConfig):
        base = configs
        if not variants:
            cfgs = [base]
        else:
            lengths = {}
            for k, v in variants.items():
                try:
                    lengths[k] = len(v)
                except TypeError:
                    raise ValueError(f"variant {k} must be a sequence (one value per variant), got {v!r}") from None
            if len(set(lengths.values())) != 1:
                raise ValueError(f"variants must have one length, got {lengths}")
            n = next(iter(lengths.values()))
            cfgs = []
            for i in range(n):
                ch = {}
                for k, v in variants.items():
                    val = v[i]
                    if isinstance(val, np.ndarray):
                        val = tuple(val.tolist())
                    elif isinstance(val, np.generic):
                        val = val.item()
                    ch[k] = val
                cfgs.append(base.replace(**ch))
    else:
        if variants:
            raise ValueError("give variants only with a single base LoopConfig")
        cfgs = list(configs)
        if not all(isinstance(c, LoopConfig) for c in cfgs):
            raise ValueError("configs must be LoopConfig objects")
    if not cfgs:
        raise ValueError("a batch needs at least one run")
    if cfgs[0].fidelity == "spice":
        raise ValueError("simulate_batch runs the ideal and measured fidelities; spice runs one at a time")
    if len(cfgs) == 1:
        r = _run(cfgs)
        e = len(r.t) - 1
        return BatchResult(r.t, r.x[None], r.torque_nm[None], r.torque_net_nm[None], r.servo_v[None],
                           np.array([e]), [r.fell_reason], (cfgs[0],), r.dt_s)
    return _run(cfgs)
