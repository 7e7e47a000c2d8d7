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


def _choice(choices):
    def check(name, v):
        if v not in choices:
            raise ValueError(f"{name} must be one of {', '.join(choices)}, got {v!r}")
        return v
    return check


def _optional_choice(choices):
    def check(name, v):
        if v is not None and v not in choices:
            raise ValueError(f"{name} must be one of {', '.join(choices)} or None, got {v!r}")
        return v
    return check


def _flag(name, v):
    if not isinstance(v, bool):
        raise ValueError(f"{name} must be True or False, got {v!r}")
    return v


def _numbers(v, n, ok) -> tuple | None:
    """``v`` as ``n`` floats, each passing ``ok``; None if it is not."""
    try:
        t = tuple(float(x) for x in v)
    except (TypeError, ValueError, OverflowError):
        return None
    return t if len(t) == n and all(ok(x) for x in t) else None


def _deadzone_fraction(name, v):
    fr = _finite(name, v, "(fraction of T_f)", nonnegative=True)
    if fr > 100:
        raise ValueError(f"{name} must be a non-negative fraction of T_f of at most 100, got {fr!r}")
    return fr


def _gain_error(name, v):
    v = _finite(name, v, "(fraction)")
    if v <= -1:
        raise ValueError(f"{name} must be a fraction above -1 (0.05 = +5 %), got {v}")
    return v


def _params(name, v):
    if not isinstance(v, RigParams):
        raise ValueError(f"{name} must be a RigParams, got {v!r}")
    return v


def _poles(name, v):
    return _checked_poles(v)


def _gains(name, v):
    if v is None:
        return None
    g = _numbers(v, 4, math.isfinite)
    if g is None:
        raise ValueError(f"{name} must be None or 4 finite gains K (N m/rad, N m s/rad, N m/rad, N m s/rad), got {v!r}")
    return g


def _integral_gain(name, v):
    return check_integral_gain(v, name)


def _circuits(name, v):
    if v is not None and not (isinstance(v, Mapping) and all(hasattr(d, "subckt") for d in v.values())):
        raise ValueError(f"{name} must map circuit names to designs (pendulab.circuits.catalog), got {v!r}")
    return v


def _characteristics(name, v):
    if v is not None and not isinstance(v, (str, Path, Mapping)):
        raise ValueError(f"{name} must be a path, a dict of the analyze JSON or None, got {v!r}")
    return v


def _as_given(name, v):
    return v


def _dither(name, v):
    if v is None:
        return None
    d = _numbers(v, 2, math.isfinite)
    if d is None or not (0 < d[0] <= 100 and MIN_DITHER_HZ <= d[1]):
        raise ValueError(f"{name} must be None or (amplitude in (0, 100] V, frequency of at least "
                         f"{MIN_DITHER_HZ:g} Hz), got {v!r}")
    return d


def _servo_offset(name, v):
    off = _finite(name, v, "V")
    if abs(off) > 100:
        raise ValueError(f"{name} must be a finite offset in V of at most 100 V, got {v!r}")
    return off


def _x0(name, v):
    x0 = _numbers(v, 4, lambda x: math.isfinite(x) and abs(x) <= 1e6)
    if x0 is None:
        raise ValueError(f"{name} must be 4 finite numbers (alpha rad, alpha_dot rad/s, beta rad, beta_dot rad/s), "
                         f"got {v!r}")
    return x0


def _alpha_ref(name, v):
    if v is not None and not isinstance(v, SquareWave):
        raise ValueError(f"{name} must be a SquareWave or None, got {v!r}")
    return v


def _noise_std(name, v):
    ns = _numbers(v, 3, lambda x: math.isfinite(x) and 0 <= x <= 1e6)
    if ns is None:
        raise ValueError(f"{name} must be 3 non-negative finite numbers (alpha pot V, tachometer V, beta deg), "
                         f"got {v!r}")
    return ns


def _seed(name, v):
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
        raise ValueError(f"{name} must be a non-negative integer, got {v!r}")
    return int(v)


def _t_end(name, v):
    t = _finite(name, v, "s", positive=True)
    if t > MAX_T_END_S:
        raise ValueError(f"{name} must be a positive finite number in s of at most {MAX_T_END_S:g} s, got {t!r}")
    return t


def _dt(name, v):
    return None if v is None else _finite(name, v, "s", positive=True)


#: LoopConfig's fields by what they describe (issue 23 item 5), each with the one check that
#: takes its value alone (ValueError naming it) and returns it normalised; what one field asks
#: of another is :func:`_check_together`. :meth:`pendulab.cosim.config.RigConfig.loop_config`
#: derives the rig and controller groups from a rig configuration.
FIELD_GROUPS: dict[str, dict] = {
    # the rig as built: its plant, friction and sensors
    "rig": {"model": _choice(LOOP_MODELS), "params": _params, "friction": _choice(FRICTION_KINDS),
            "deadzone_fraction": _deadzone_fraction, "asymmetric_deadzone": _flag,
            "pot_gain_error": _gain_error, "tach_gain_error": _gain_error, "beta_pot_gain_error": _gain_error},
    # the controller: how it is modelled, its gains, its circuits and their errors
    "controller": {"fidelity": _choice(FIDELITIES), "design_model": _optional_choice(LOOP_MODELS), "poles": _poles,
                   "gains": _gains, "integral_gain": _integral_gain, "compensator": _flag,
                   "beta_dot_as_wired": _flag, "circuits": _circuits, "characteristics": _characteristics,
                   "opamp_errors": _as_given, "servo_offset_v": _servo_offset, "dither": _dither},
    # what the run starts from and what disturbs it
    "disturbances": {"x0": _x0, "alpha_ref": _alpha_ref, "noise_std": _noise_std, "seed": _seed},
    # how it is integrated
    "solver": {"t_end_s": _t_end, "dt_s": _dt, "integrator": _choice(INTEGRATORS)},
}
_CHECKS = {name: check for group in FIELD_GROUPS.values() for name, check in group.items()}
#: the fields :func:`_check_together` reads: a variant changing one of them is checked whole
CROSSED = frozenset({"fidelity", "friction", "integrator", "t_end_s", "dt_s", "dither", "servo_offset_v"})


def _check_together(c) -> None:
    """What one field of a LoopConfig asks of another (its fields each already checked)."""
    if c.integrator == "etd2" and c.friction == "coulomb":
        raise ValueError("integrator 'etd2' does not take friction 'coulomb' (its stick phase is not one of the "
                         "linearised loop's regimes); use 'rk4' or 'auto'")
    if c.integrator == "etd2" and c.fidelity == "spice":
        raise ValueError("integrator 'etd2' is for the ideal and measured fidelities; spice advances the plant "
                         "by RK4 between ngspice's points (use 'auto' or 'rk4')")
    if c.fidelity == "spice" and c.t_end_s > MAX_SPICE_T_END_S:   # the chain's deck runs at most that long
        raise ValueError(f"t_end_s must be at most {MAX_SPICE_T_END_S:g} s with fidelity 'spice' (one ngspice "
                         f"transient), got {c.t_end_s!r}")
    if c.dt_s is not None:
        if c.dt_s > c.t_end_s:
            raise ValueError(f"dt_s must not exceed t_end_s ({c.t_end_s} s), got {c.dt_s}")
        if c.t_end_s / c.dt_s > MAX_STEPS:
            raise ValueError(f"dt_s must be at least t_end_s / {MAX_STEPS:.0e} = {c.t_end_s / MAX_STEPS:.3g} s "
                             f"(at most {MAX_STEPS:.0e} steps fit in memory), got {c.dt_s}")
    if c.dither is not None and 20 * c.dither[1] * c.t_end_s > MAX_STEPS:  # a tenth of its half-period per step
        raise ValueError(f"dither frequency must be at most {MAX_STEPS / (20 * c.t_end_s):.4g} Hz over "
                         f"{c.t_end_s:g} s (at most {MAX_STEPS:.0e} steps), got {c.dither[1]!r}")
    if c.servo_offset_v and c.fidelity == "spice":
        raise ValueError("servo_offset_v is for the ideal and measured fidelities; spice gives each op-amp its "
                         "own errors (opamp_errors)")


def _column(name: str, values) -> list:
    """``values`` of field ``name`` each checked (each distinct value once)."""
    check = _CHECKS[name]
    seen: dict = {}
    out = []
    for v in values.tolist() if isinstance(values, np.ndarray) else values:
        if isinstance(v, np.ndarray):
            v = tuple(v.tolist())
        elif isinstance(v, np.generic):
            v = v.item()
        elif isinstance(v, list):
            v = tuple(v)
        try:
            key = (type(v), v)
            out.append(seen[key])
        except KeyError:
            seen[key] = check(name, v)
            out.append(seen[key])
        except TypeError:   # not hashable: checked on its own
            out.append(check(name, v))
    return out


@dataclass(frozen=True)
class LoopConfig:
    """One closed-loop run, validated when built (ValueError naming the field).

    Its fields fall in four groups (:data:`FIELD_GROUPS`): the **rig** (``model``, ``params``,
    ``friction``, ``deadzone_fraction``, ``asymmetric_deadzone``, the sensors' gain errors), the
    **controller** (``fidelity``, ``design_model``, ``poles``, ``gains``, ``integral_gain``,
    ``compensator``, ``beta_dot_as_wired``, ``circuits``, ``characteristics``, ``opamp_errors``,
    ``servo_offset_v``, ``dither``), the **disturbances** (``x0``, ``alpha_ref``, ``noise_std``,
    ``seed``) and the **solver** (``t_end_s``, ``dt_s``, ``integrator``). A rig configuration's
    loop is derived in one place, :meth:`pendulab.cosim.config.RigConfig.loop_config`; variants
    are built through the same checks (:meth:`replace`, :meth:`variants`).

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
        as without it. ``ideal``: the integral of the sensed alpha, leaking at the 1/(R2 C1) of
        ``circuits["integrator"]`` where given (the same controller as ``measured`` and ``spice``
        run), else an ideal integrator. ``measured``: the op-amp integrator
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
        # each field alone, group by group (FIELD_GROUPS), then what the fields ask of one another
        for group in FIELD_GROUPS.values():
            for name, check in group.items():
                object.__setattr__(self, name, check(name, getattr(self, name)))
        _check_together(self)

    @classmethod
    def variants(cls, base: "LoopConfig", columns: Mapping[str, Any], n: int) -> list:
        """``n`` copies of ``base`` with the per-variant ``columns`` (field -> n values), validated.

        Each distinct value of a column passes its field's own check (as ``__post_init__`` runs
        it), and each variant changing a field another one reads (:data:`CROSSED`) passes the
        checks of the fields together: the same errors as ``n`` calls of :meth:`replace`, in
        about a tenth of the time (a batch of 100,000 variants builds in well under a second).
        """
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(columns) - known)
        if unknown:
            raise ValueError(f"unknown LoopConfig field(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        checked = {k: _column(k, v) for k, v in columns.items()}
        if any(len(v) != n for v in checked.values()):
            raise ValueError(f"variants must each have {n} values, got {({k: len(v) for k, v in checked.items()})}")
        crossed = bool(CROSSED & set(checked))
        names, fields = list(checked), base.__dict__
        out = []
        for row in zip(*(checked[k] for k in names)):
            c = object.__new__(cls)   # the values are checked above: a copy of base with them
            c.__dict__.update(fields)
            c.__dict__.update(zip(names, row))
            if crossed:
                _check_together(c)
            out.append(c)
        return out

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
        """The integrator ``"auto"`` resolves to: "etd2", or "rk4" with Coulomb friction or ``spice``.

        Why etd2 (issue 29, chosen by error per cost where a step serves every loop; measured in
        ``benchmarks/cosim.py`` A and B and held by ``tests/test_integrator_default.py``): on the
        benchmark's ideal loop etd2 at its 20 ms step is 0.031 deg from the converged alpha at
        10 s and 0.30 deg at 100 s; RK4 at the same 20 ms is closer (0.013 and 0.026 deg) at about
        the same CPU, but on the measured loop RK4 at 20 ms or 10 ms is unstable (the
        differentiator's fast modes closed through the plant: the run falls at the range limit)
        and needs 5 ms, four times the steps, the memory and the time of every batch the Monte
        Carlo and the balance search run, where etd2 stays at 20 ms (0.085 deg at 10 s). One
        default for both fidelities keeps a run and its batch alike; a run longer than about 20 s,
        or one whose alpha matters below a tenth of a degree, should pass ``integrator="rk4"``
        (at its own auto step: 0.0006 deg at 10 s, 0.0007 deg at 100 s on the ideal loop)."""
        if self.integrator != "auto":
            return self.integrator
        return "rk4" if self.friction == "coulomb" or self.fidelity == "spice" else "etd2"


