"""The closed loop's configuration: one run, validated when built (:class:`LoopConfig`), and the
square-wave reference of Figure 3-2 (:class:`SquareWave`)."""
from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from pendulab.cosim.controller.design import validate_poles
from pendulab.cosim.plant.motor import FRICTION_KINDS
from pendulab.cosim.plant.params import THESIS_RIG, RigParams
from pendulab.cosim.plant.thesis_model import THESIS_POLES



FIDELITIES = ("ideal", "measured", "spice")
INTEGRATORS = ("auto", "etd2", "rk4")
LOOP_MODELS = ("thesis", "derived")
COSIM_SCHEMA_VERSION = 1
DIVERGED_ANGLE_RAD = 10.0
DIVERGED_RATE_RAD_S = 1e3
NOISE_SAMPLE_S = 1e-3   # the sensor noise's sample-and-hold period (SensorNoise)
HALF_PI = 0.5 * math.pi
#: the longest run [s] and the most fixed steps one run may take: a step holds about 20 float64
#: (states, torques, sensors) in the result, so 2e6 steps is about 320 MB and minutes of work
MAX_T_END_S = 1000.0
MAX_STEPS = 2_000_000
#: the longest spice-fidelity run [s]: the chain's transient (pendulab.circuits.chain.Chain.test_stop_s)
MAX_SPICE_T_END_S = 60.0
#: a dither's lowest frequency [Hz]: a half-period of 500 s is already a step for any run
MIN_DITHER_HZ = 1e-3


def _finite(name, value, unit, *, positive=False, nonnegative=False):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a finite number in {unit}, got {value!r}")
    try:
        v = float(value)
    except OverflowError:  # an integer of hundreds of digits
        v = math.inf
    if not math.isfinite(v) or (positive and v <= 0) or (nonnegative and v < 0) or abs(v) > 1e24 \
            or 0 < abs(v) < 1e-24:
        kind = "positive " if positive else "non-negative " if nonnegative else ""
        raise ValueError(f"{name} must be a {kind}finite number in {unit}, got {value!r}")
    return v


def check_integral_gain(value, name: str = "integral_gain", error=ValueError) -> float:
    """k_I [N m/(rad s)] checked: a finite number (0: no integral action); ``error`` names ``name``."""
    try:
        return _finite(name, value, "N m/(rad s) (0: no integral action)")
    except ValueError as exc:
        raise error(str(exc)) from None


@functools.lru_cache(maxsize=1024)
def _checked_poles_cached(poles: tuple) -> tuple:
    return tuple(complex(z) for z in validate_poles(poles))


def _checked_poles(poles) -> tuple:
    """validate_poles, once per distinct set (a batch's variants share theirs)."""
    try:
        key = tuple(poles)
        hash(key)
    except TypeError:
        return tuple(complex(z) for z in validate_poles(poles))
    return _checked_poles_cached(key)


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
        Motor friction model (:func:`pendulab.cosim.plant.motor.friction_model`).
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
        The analyze JSON for ``measured``, an override; None: measure ``circuits`` now in
        ngspice (each distinct design once per process).
    beta_dot_as_wired : bool
        ``measured``: feed the differentiator's inverted output to the summer without the
        inverter ``pendulab.circuits.chain.Chain`` puts on input 4 (see :mod:`pendulab.cosim.loop.measured`); False
        (default) is the chain as built.
    design_model : {"thesis", "derived"} or None
        The model K is placed on; None (default) the plant's own ``model``. ``"thesis"`` with
        ``model="derived"`` is the thesis's K on the derived plant (unstable: 0.114 +/- 1.81j).
    circuits : mapping or None
        ``measured`` and ``spice``: circuit name -> design for the chain's blocks (a rig
        configuration's ``circuit_designs()``); None, the thesis's. ``spice`` sizes the summer
        for K_sys; ``measured`` carries its measured gains as ratios to the ones it was sized for.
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
    gains : 4 floats or None
        A fixed gain row K [N m/rad, N m s/rad, N m/rad, N m s/rad] (u = -K x), as a built
        controller has: it is used as given on whatever ``params`` the run has (``poles`` is then
        ignored). None (default): K is placed at ``poles`` on the run's own rig.
    dither : (float, float) or None
        A square-wave dither into the summer, (amplitude [V at the servo input], frequency [Hz]);
        its first half-period positive. None (default): no dither. Steps are then at most a tenth
        of its half-period.
    integral_gain : float
        k_I [N m/(rad s)] of integral action on alpha: the torque gets -k_I times the integral of
        the sensed alpha (u = -K x - k_I q, q' = alpha). 0 (default): no integrator state, the loop
        as without it. ``ideal``: an ideal integrator. ``measured``: the op-amp integrator
        ``circuits["integrator"]`` (:class:`pendulab.circuits.Integrator`; the default design if
        absent) on the alpha pot's voltage, into a fifth summer input sized for k_I against its
        nominal 1/(R1 C1): its leak 1/(R2 C1), its output clipped at its op-amp's swing (which is
        what bounds its windup) and, with a datasheet op-amp, its offset and bias current
        (``opamp_errors`` rows for block ``"integrator"`` override the part's typical figures).
        ``spice``: the same circuit in the deck (:mod:`pendulab.cosim.loop.lockstep`).
    servo_offset_v : float
        ``ideal`` and ``measured``: a DC offset [V] added at the summer's output (on top of the
        measured chain's own), e.g. op-amp errors referred there
        (:mod:`pendulab.cosim.balance.opamp_offsets`); a torque bias of K_a K_m times it. 0 (default).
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
    gains: tuple | None = None
    dither: tuple | None = None
    integral_gain: float = 0.0
    servo_offset_v: float = 0.0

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
        if fr > 100:
            raise ValueError(f"deadzone_fraction must be a non-negative fraction of T_f of at most 100, got {fr!r}")
        object.__setattr__(self, "deadzone_fraction", fr)
        try:
            x0 = tuple(float(v) for v in self.x0)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"x0 must be 4 numbers (alpha rad, alpha_dot rad/s, beta rad, beta_dot rad/s), "
                             f"got {self.x0!r}") from None
        if len(x0) != 4 or not all(math.isfinite(v) and abs(v) <= 1e6 for v in x0):
            raise ValueError(f"x0 must be 4 finite numbers (alpha rad, alpha_dot rad/s, beta rad, beta_dot rad/s), "
                             f"got {self.x0!r}")
        object.__setattr__(self, "x0", x0)
        t_end = _finite("t_end_s", self.t_end_s, "s", positive=True)
        if t_end > MAX_T_END_S:
            raise ValueError(f"t_end_s must be a positive finite number in s of at most {MAX_T_END_S:g} s, got {t_end!r}")
        if self.fidelity == "spice" and t_end > MAX_SPICE_T_END_S:   # the chain's deck runs at most that long
            raise ValueError(f"t_end_s must be at most {MAX_SPICE_T_END_S:g} s with fidelity 'spice' (one ngspice "
                             f"transient), got {t_end!r}")
        object.__setattr__(self, "t_end_s", t_end)
        if self.dt_s is not None:
            dt = _finite("dt_s", self.dt_s, "s", positive=True)
            if dt > self.t_end_s:
                raise ValueError(f"dt_s must not exceed t_end_s ({self.t_end_s} s), got {dt}")
            if self.t_end_s / dt > MAX_STEPS:
                raise ValueError(f"dt_s must be at least t_end_s / {MAX_STEPS:.0e} = {self.t_end_s / MAX_STEPS:.3g} s "
                                 f"(at most {MAX_STEPS:.0e} steps fit in memory), got {dt}")
            object.__setattr__(self, "dt_s", dt)
        if self.design_model is not None and self.design_model not in LOOP_MODELS:
            raise ValueError(f"design_model must be one of {', '.join(LOOP_MODELS)} or None, got {self.design_model!r}")
        if self.alpha_ref is not None and not isinstance(self.alpha_ref, SquareWave):
            raise ValueError(f"alpha_ref must be a SquareWave or None, got {self.alpha_ref!r}")
        try:
            ns = tuple(float(v) for v in self.noise_std)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"noise_std must be 3 numbers (alpha pot V, tachometer V, beta deg), "
                             f"got {self.noise_std!r}") from None
        if len(ns) != 3 or not all(math.isfinite(v) and 0 <= v <= 1e6 for v in ns):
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
        object.__setattr__(self, "poles", _checked_poles(self.poles))
        for name in ("compensator", "beta_dot_as_wired", "asymmetric_deadzone"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be True or False, got {getattr(self, name)!r}")
        if self.circuits is not None and not (isinstance(self.circuits, Mapping) and all(
                hasattr(d, "subckt") for d in self.circuits.values())):
            raise ValueError(f"circuits must map circuit names to designs (pendulab.circuits.catalog), got {self.circuits!r}")
        ch = self.characteristics
        if ch is not None and not isinstance(ch, (str, Path, Mapping)):
            raise ValueError(f"characteristics must be a path, a dict of the analyze JSON or None, got {ch!r}")
        if self.gains is not None:
            try:
                g = tuple(float(v) for v in self.gains)
            except (TypeError, ValueError, OverflowError):
                g = ()
            if len(g) != 4 or not all(math.isfinite(v) for v in g):
                raise ValueError(f"gains must be None or 4 finite gains K (N m/rad, N m s/rad, N m/rad, N m s/rad), "
                                 f"got {self.gains!r}")
            object.__setattr__(self, "gains", g)
        if self.dither is not None:
            try:
                d = tuple(float(v) for v in self.dither)
            except (TypeError, ValueError, OverflowError):
                d = ()
            if len(d) != 2 or not (0 < d[0] <= 100 and MIN_DITHER_HZ <= d[1] < math.inf):
                raise ValueError(f"dither must be None or (amplitude in (0, 100] V, frequency of at least "
                                 f"{MIN_DITHER_HZ:g} Hz), got {self.dither!r}")
            if 20 * d[1] * self.t_end_s > MAX_STEPS:  # a tenth of its half-period per step
                raise ValueError(f"dither frequency must be at most {MAX_STEPS / (20 * self.t_end_s):.4g} Hz over "
                                 f"{self.t_end_s:g} s (at most {MAX_STEPS:.0e} steps), got {d[1]!r}")
            object.__setattr__(self, "dither", d)
        object.__setattr__(self, "integral_gain", check_integral_gain(self.integral_gain))
        off = _finite("servo_offset_v", self.servo_offset_v, "V")
        if abs(off) > 100:
            raise ValueError(f"servo_offset_v must be a finite offset in V of at most 100 V, got {self.servo_offset_v!r}")
        if off and self.fidelity == "spice":
            raise ValueError("servo_offset_v is for the ideal and measured fidelities; spice gives each op-amp its "
                             "own errors (opamp_errors)")
        object.__setattr__(self, "servo_offset_v", off)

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
            "gains": None if self.gains is None else list(self.gains),
            "dither": None if self.dither is None else list(self.dither),
            "integral_gain": self.integral_gain,
            "servo_offset_v": self.servo_offset_v,
        }

    @property
    def scheme(self) -> str:
        """The integrator ``"auto"`` resolves to: "etd2", or "rk4" with Coulomb friction or ``spice``."""
        if self.integrator != "auto":
            return self.integrator
        return "rk4" if self.friction == "coulomb" or self.fidelity == "spice" else "etd2"


