"""The servo amplifier and motor, and the motor's friction models for the closed loop.

The servo amplifier is a voltage-controlled current source (K_a, A/V) and the motor a torque
constant (K_m, N m/A), Table 4.1: torque = K_a K_m V. Its friction was found to be Coulomb,
T_f = 0.0306 N m (eq. 5.1, Table 4.1), measured again as asymmetric thresholds of +0.12 V and
-0.08 V at the servo input (Appendix A.5).

Friction models share one call, ``net_torque(torque, x, plant) -> torque on the base``
(vectorised over leading batch axes; thresholds may be arrays, one per batch variant):

* :class:`NoFriction` - the torque passes unchanged;
* :class:`DeadZone` - the thesis's model, used in the Simulink runs of Figures 6-1 and 6-2: a
  static map of the commanded torque, lost below T_f and reduced by T_f above it. It does not
  depend on the motion (the base coasts freely inside the dead zone). ``from_fraction`` scales
  the measured T_f, as Figure 6-2 does (1 % and 10 %);
* :class:`CoulombStiction` - friction that opposes motion (kinetic level) and holds the base at
  rest up to a static level, by a Karnopp-style stick band (see its docstring for why it does
  not chatter and how to choose the band for a fixed-step integrator).

Both thresholded models take the asymmetric thresholds of Appendix A.5 as an option
(``appendix_a5``), and :func:`friction_model` builds any of them by name.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pendulab.cosim.plant.params import THESIS_RIG, RigParams

__all__ = [
    "ServoMotor",
    "NoFriction",
    "DeadZone",
    "CoulombStiction",
    "friction_model",
    "FRICTION_KINDS",
    "DEADZONE_V_POS",
    "DEADZONE_V_NEG",
    "velocity_band_for_step",
]

DEADZONE_V_POS = 0.12  # V at the servo input to turn in +alpha, Appendix A.5
DEADZONE_V_NEG = -0.08  # V at the servo input to turn in -alpha, Appendix A.5
FRICTION_KINDS = ("deadzone", "coulomb", "none")


def _nonnegative(value, what: str) -> float | np.ndarray:
    """A non-negative finite number or array of them (ValueError naming ``what`` otherwise)."""
    if isinstance(value, bool):
        raise ValueError(f"{what}, got {value!r}")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{what}, got {value!r}") from None
    if arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"{what}, got {value!r}")
    return float(arr) if arr.ndim == 0 else arr


def _threshold(name: str, value) -> float | np.ndarray:
    """A non-negative finite torque [N m], a float or (for a batch) a read-only array."""
    arr = _nonnegative(value, f"{name} must be a non-negative finite torque in N m")
    if isinstance(arr, np.ndarray):
        arr.setflags(write=False)
    return arr


def _fraction(value) -> float | np.ndarray:
    return _nonnegative(value, "fraction must be a non-negative finite number (of T_f)")


@dataclass(frozen=True)
class ServoMotor:
    """Servo amplifier (voltage-controlled current source) and DC motor, Table 4.1.

    Parameters
    ----------
    Ka : float
        Amplifier transconductance [A/V].
    Km : float
        Motor torque constant [N m/A].

    Examples
    --------
    >>> motor = ServoMotor.from_params()
    >>> round(float(motor.torque(0.12)), 4)   # Appendix A.5: 0.12 V -> 0.040 N m
    0.0394
    """

    Ka: float = THESIS_RIG.Ka
    Km: float = THESIS_RIG.Km

    def __post_init__(self):
        for name, unit in (("Ka", "A/V"), ("Km", "N m/A")):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not np.isfinite(v) or v <= 0:
                raise ValueError(f"{name} must be a positive finite value in {unit}, got {v!r}")
            object.__setattr__(self, name, float(v))

    @classmethod
    def from_params(cls, params: RigParams = THESIS_RIG) -> "ServoMotor":
        """The rig's amplifier and motor."""
        if not isinstance(params, RigParams):
            raise ValueError(f"params must be a RigParams, got {params!r}")
        return cls(params.Ka, params.Km)

    @property
    def torque_per_volt(self) -> float:
        """K_a K_m [N m/V]."""
        return self.Ka * self.Km

    def current(self, voltage):
        """Motor current [A] for servo-input ``voltage`` [V]."""
        return self.Ka * np.asarray(voltage, dtype=float)

    def torque(self, voltage):
        """Motor torque [N m] (before friction) for servo-input ``voltage`` [V]."""
        return self.torque_per_volt * np.asarray(voltage, dtype=float)

    def voltage_for(self, torque):
        """Servo-input voltage [V] that commands ``torque`` [N m]."""
        return np.asarray(torque, dtype=float) / self.torque_per_volt


@dataclass(frozen=True)
class NoFriction:
    """No motor friction: the commanded torque reaches the base unchanged."""

    name: str = field(default="none", init=False)

    def net_torque(self, torque, x=None, plant=None):
        """``torque`` [N m], as an array."""
        return np.asarray(torque, dtype=float)


@dataclass(frozen=True, eq=False)
class DeadZone:
    """The thesis's dead zone on the motor torque (Section 5.2, Figures 6-1 and 6-2).

    ``net = T - T_pos`` for ``T > T_pos``, ``T + T_neg`` for ``T < -T_neg``, else 0: torque below
    the threshold is lost, above it reduced by the threshold. A static map, continuous in T.

    Parameters
    ----------
    threshold_pos : float or array
        Threshold in the +alpha direction [N m] (an array for a batch of variants).
    threshold_neg : float or array, optional
        Magnitude of the threshold in the -alpha direction [N m]; ``threshold_pos`` if omitted.

    Examples
    --------
    >>> dz = DeadZone.from_fraction(0.01)    # Figure 6-2(a): T_f = 3.06e-4 N m
    >>> dz.net_torque([1e-4, 1e-3, -1e-3]).round(6).tolist()
    [0.0, 0.000694, -0.000694]
    """

    threshold_pos: Any
    threshold_neg: Any = None
    name: str = field(default="deadzone", init=False)

    def __post_init__(self):
        object.__setattr__(self, "threshold_pos", _threshold("threshold_pos", self.threshold_pos))
        neg = self.threshold_pos if self.threshold_neg is None else self.threshold_neg
        object.__setattr__(self, "threshold_neg", _threshold("threshold_neg", neg))

    @classmethod
    def from_fraction(cls, fraction=1.0, params: RigParams = THESIS_RIG) -> "DeadZone":
        """A symmetric dead zone of ``fraction`` times the measured T_f (Table 4.1: 0.0306 N m).

        Parameters
        ----------
        fraction : float or array
            Fraction of T_f (0.01 and 0.1 in Figure 6-2); an array for a batch.
        params : RigParams
            The rig (its ``Tf``).
        """
        if not isinstance(params, RigParams):
            raise ValueError(f"params must be a RigParams, got {params!r}")
        return cls(_fraction(fraction) * params.Tf)

    @classmethod
    def appendix_a5(cls, fraction=1.0, params: RigParams = THESIS_RIG) -> "DeadZone":
        """The asymmetric dead zone measured in Appendix A.5, scaled by ``fraction``.

        +0.12 V and -0.08 V at the servo input, times K_a K_m: 0.0394 and 0.0263 N m with the
        rig's gains (the thesis rounds them to 0.040 and 0.027 N m).
        """
        if not isinstance(params, RigParams):
            raise ValueError(f"params must be a RigParams, got {params!r}")
        f = _fraction(fraction)
        k = params.torque_per_volt
        return cls(f * DEADZONE_V_POS * k, f * -DEADZONE_V_NEG * k)

    def net_torque(self, torque, x=None, plant=None):
        """Torque on the base [N m] for commanded ``torque`` [N m] (shape (...))."""
        T = np.asarray(torque, dtype=float)
        return np.where(
            T > self.threshold_pos, T - self.threshold_pos, np.where(T < -self.threshold_neg, T + self.threshold_neg, 0.0)
        )


def velocity_band_for_step(step, params: RigParams = THESIS_RIG, torque_max=None, static=None) -> float:
    """The stick band |alpha_dot| < eps that a fixed-step integrator cannot jump across [rad/s].

    One step of length ``step`` changes alpha_dot by at most ``step (T_s + |T|max) / (I + M R^2)``
    (the base's effective inertia is never below I + M R^2); a band at least that wide catches
    the velocity as it passes through zero, so it sticks instead of flipping sign every step.

    Parameters
    ----------
    step : float
        Integrator step [s].
    params : RigParams
        The rig (I, M, R, and T_f as the static level by default).
    torque_max : float, optional
        Largest commanded torque [N m] while sticking; the static level if omitted.
    static : float, optional
        Static friction level [N m]; ``params.Tf`` if omitted.
    """
    if isinstance(step, bool) or not np.isfinite(step) or step <= 0:
        raise ValueError(f"step must be a positive finite time in s, got {step!r}")
    ts = params.Tf if static is None else float(static)
    tm = ts if torque_max is None else abs(float(torque_max))
    return float(step * (ts + tm) / (params.I + params.M * params.R**2))


@dataclass(frozen=True, eq=False)
class CoulombStiction:
    """Coulomb friction opposing motion, with stiction, by a Karnopp stick band.

    Outside the band (|alpha_dot| >= ``velocity_band``) the friction is the kinetic level against
    the motion: ``-kinetic_pos`` when alpha_dot > 0, ``+kinetic_neg`` when alpha_dot < 0 (eq. 5.1).

    Inside the band the friction is whatever holds the base, up to the static levels: the torque
    T_stick that makes alpha_ddot = -alpha_dot / ``settle_time`` (the base comes to rest
    smoothly rather than at a jump), found from the plant at the current state (alpha_ddot is
    affine in the base torque), so the pendulum's reaction and gravity on the base are held too.
    If holding needs more than the static level, the friction saturates there and the base breaks
    away. Because the motion inside the band is a smooth decay, the model does not chatter in a
    variable-step integrator; in a fixed-step one, choose ``velocity_band`` at least
    :func:`velocity_band_for_step` so that a step cannot jump across the band, and
    ``settle_time`` of a few steps or more.

    Parameters
    ----------
    kinetic_pos : float or array
        Friction level opposing +alpha motion [N m] (T_f, Table 4.1, by default in the factories).
    kinetic_neg : float or array, optional
        Level opposing -alpha motion [N m]; ``kinetic_pos`` if omitted.
    static_pos, static_neg : float or array, optional
        Break-away levels [N m], at least the kinetic ones; equal to them if omitted (the thesis
        measured a single level).
    velocity_band : float
        Half-width of the stick band [rad/s].
    settle_time : float
        Time constant of the velocity decay inside the band [s].
    """

    kinetic_pos: Any
    kinetic_neg: Any = None
    static_pos: Any = None
    static_neg: Any = None
    velocity_band: float = 1e-3
    settle_time: float = 0.01
    name: str = field(default="coulomb", init=False)

    def __post_init__(self):
        kp = _threshold("kinetic_pos", self.kinetic_pos)
        kn = _threshold("kinetic_neg", kp if self.kinetic_neg is None else self.kinetic_neg)
        sp_ = _threshold("static_pos", kp if self.static_pos is None else self.static_pos)
        sn = _threshold("static_neg", kn if self.static_neg is None else self.static_neg)
        if np.any(np.asarray(sp_) < np.asarray(kp)) or np.any(np.asarray(sn) < np.asarray(kn)):
            raise ValueError(
                f"static levels must be at least the kinetic ones, got static {self.static_pos!r}/"
                f"{self.static_neg!r} below kinetic {self.kinetic_pos!r}/{self.kinetic_neg!r}"
            )
        for name, unit in (("velocity_band", "rad/s"), ("settle_time", "s")):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not np.isfinite(v) or v <= 0:
                raise ValueError(f"{name} must be a positive finite value in {unit}, got {v!r}")
            object.__setattr__(self, name, float(v))
        for name, v in (("kinetic_pos", kp), ("kinetic_neg", kn), ("static_pos", sp_), ("static_neg", sn)):
            object.__setattr__(self, name, v)

    @classmethod
    def from_fraction(cls, fraction=1.0, params: RigParams = THESIS_RIG, **kwargs) -> "CoulombStiction":
        """Symmetric Coulomb friction of ``fraction`` times T_f (eq. 5.1); ``kwargs`` as the class."""
        if not isinstance(params, RigParams):
            raise ValueError(f"params must be a RigParams, got {params!r}")
        return cls(_fraction(fraction) * params.Tf, **kwargs)

    @classmethod
    def appendix_a5(cls, fraction=1.0, params: RigParams = THESIS_RIG, **kwargs) -> "CoulombStiction":
        """Asymmetric levels from Appendix A.5 (+0.12 V / -0.08 V times K_a K_m), scaled."""
        if not isinstance(params, RigParams):
            raise ValueError(f"params must be a RigParams, got {params!r}")
        f = _fraction(fraction)
        k = params.torque_per_volt
        return cls(f * DEADZONE_V_POS * k, f * -DEADZONE_V_NEG * k, **kwargs)

    def net_torque(self, torque, x, plant):
        """Torque on the base [N m]: commanded ``torque`` plus friction, at state ``x``.

        Parameters
        ----------
        torque : array_like, shape (...)
            Motor torque [N m].
        x : array_like, shape (..., 4)
            State [alpha, alpha_dot, beta, beta_dot].
        plant : object with ``rhs(x, torque)``
            The plant (:class:`pendulab.cosim.plant.derived.DerivedPlant` or :class:`pendulab.cosim.plant.derived.LinearModel`),
            to find the holding torque.
        """
        if plant is None or not hasattr(plant, "rhs"):
            raise ValueError("CoulombStiction needs the plant (an object with rhs(x, torque)) to hold the base")
        T = np.asarray(torque, dtype=float)
        x = np.asarray(x, dtype=float)
        ad = x[..., 1]
        shape = np.broadcast_shapes(T.shape, ad.shape)
        T = np.broadcast_to(T, shape)
        # alpha_ddot = f0 + f1 * torque (affine): two evaluations give both
        f0 = plant.rhs(x, np.zeros(shape))[..., 1]
        f1 = plant.rhs(x, np.ones(shape))[..., 1] - f0
        t_stick = (-ad / self.settle_time - f0) / f1
        held = T + np.clip(t_stick - T, -self.static_pos, self.static_neg)
        sliding = T - np.where(ad > 0, self.kinetic_pos, -self.kinetic_neg)
        return np.where(np.abs(ad) < self.velocity_band, held, sliding)


def friction_model(kind: str = "deadzone", fraction=1.0, params: RigParams = THESIS_RIG,
                   asymmetric: bool = False, **kwargs):
    """Build a friction model by name, for the co-simulation and the CLI.

    Parameters
    ----------
    kind : {"deadzone", "coulomb", "none"}
        The model.
    fraction : float or array
        Scale of the thresholds: of T_f = 0.0306 N m (Table 4.1), or of the Appendix A.5 levels
        with ``asymmetric``. 1 % and 10 % are the thesis's Figure 6-2 cases.
    params : RigParams
        The rig.
    asymmetric : bool
        Use the asymmetric thresholds of Appendix A.5 (+0.12 V / -0.08 V at the servo input).
    **kwargs
        For ``"coulomb"``: ``velocity_band``, ``settle_time``, static levels.

    Examples
    --------
    >>> round(friction_model("deadzone", 0.1).threshold_pos, 9)    # Figure 6-2(b)
    0.00306
    """
    if kind not in FRICTION_KINDS:
        raise ValueError(f"friction kind must be one of {', '.join(FRICTION_KINDS)}, got {kind!r}")
    if kind == "none":
        if kwargs:
            raise ValueError(f"friction 'none' takes no options, got {', '.join(kwargs)}")
        return NoFriction()
    if kind == "deadzone":
        if kwargs:
            raise ValueError(f"friction 'deadzone' takes no options, got {', '.join(kwargs)}")
        return DeadZone.appendix_a5(fraction, params) if asymmetric else DeadZone.from_fraction(fraction, params)
    known = {"velocity_band", "settle_time", "static_pos", "static_neg"}
    unknown = sorted(set(kwargs) - known)
    if unknown:
        raise ValueError(f"unknown coulomb option(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
    if asymmetric:
        return CoulombStiction.appendix_a5(fraction, params, **kwargs)
    return CoulombStiction.from_fraction(fraction, params, **kwargs)
