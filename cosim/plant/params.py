"""The physical parameters of a rig: pendulum, arcing base, motor, amplifier and sensors.

One frozen dataclass of SI values, :class:`RigParams`, feeds every plant model (the thesis's
linear model and the derived nonlinear one), the controller design and the co-simulation.
:data:`THESIS_RIG` is the rig of Sobhani (2003) with the values its simulations used.

Where the thesis disagrees with itself
--------------------------------------
The thesis's MATLAB file ``thesis_init.m`` (Appendix B.1) and its tables differ in three places.
The defaults follow ``thesis_init.m``, because that file produced every simulated figure
(Figures 3-4, 6-1 and 6-2) and the design of Appendix B.2-B.3:

* **Pendulum mass m.** ``thesis_init.m`` has ``m = 0.0636`` kg; Table 4.2 prints 0.00636 kg.
  Default: 0.0636 kg (:data:`M_PENDULUM_CODE`). The table's value is kept as
  :data:`M_PENDULUM_TABLE_4_2`; ``dataclasses.replace(THESIS_RIG, m=M_PENDULUM_TABLE_4_2)``
  gives that rig. The code's value is also the one consistent with the thesis's text: the
  linear loop from Figure 6-1's initial condition (alpha = 0.02 rad) needs a peak torque of
  0.0153 N m with m = 0.0636 kg, the "0.0154 Nm" of Section 5.2; with 0.00636 kg it would need
  0.0019 N m.
* **Load inertia J.** Table 4.1 prints 9.94e-4 (with a garbled exponent and unit,
  "9.94 x 10^4 kg/m^2"); ``thesis_init.m`` has 9.97e-4 kg m^2. Default: 9.97e-4, because only
  that value reproduces Table 4.2's total inertia: J + M_clamp R_clamp^2 = 1.29316e-3 kg m^2,
  printed as 0.001293 (with 9.94e-4 it would be 1.2902e-3).
* **Base-angle pot gain Kp.** Table 4.1 and ``thesis_init.m`` both have 0.2504 V/rad;
  Appendix A.1 describes the same geared pot as 0.2584 V/rad. Default: 0.2504 V/rad (the value
  the gains of Appendix B.3 were computed with); 0.2584 is kept as :data:`KP_APPENDIX_A1`.

Table 4.1 also gives the Coulomb friction coefficient K_f in "kg m^2/sec"; it is a torque,
T_f = 0.0306 N m (Chapter 5, eq. 5.1), and is stored as ``Tf``.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from pendulab.circuits.validation import MAGNITUDE

__all__ = [
    "RigParams",
    "THESIS_RIG",
    "M_PENDULUM_CODE",
    "M_PENDULUM_TABLE_4_2",
    "J_TABLE_4_1",
    "J_CODE",
    "I_TABLE_4_2",
    "KP_TABLE_4_1",
    "KP_APPENDIX_A1",
    "KBP_V_PER_DEG",
    "ASSUMED_MOTOR_LIMITS",
]

M_PENDULUM_CODE = 0.0636  # kg, thesis_init.m (Appendix B.1): what the simulations used
M_PENDULUM_TABLE_4_2 = 0.00636  # kg, Table 4.2: a factor 10 smaller than the code
J_CODE = 9.97e-4  # kg m^2, thesis_init.m (Appendix B.1)
J_TABLE_4_1 = 9.94e-4  # kg m^2, Table 4.1
I_TABLE_4_2 = 0.001293  # kg m^2, Table 4.2 (total inertia, rounded)
KP_TABLE_4_1 = 0.2504  # V/rad, Table 4.1 and thesis_init.m
KP_APPENDIX_A1 = 0.2584  # V/rad, Appendix A.1 (the range-limit circuit's description)
KBP_V_PER_DEG = 0.014529  # V/deg, Table 4.3 and eq. (A.1)

# field -> (unit, rule); rule "positive" (> 0) or "nonnegative" (>= 0)
_FIELDS = {
    "L": ("m", "positive"),
    "m": ("kg", "positive"),
    "I_cm": ("kg m^2", "nonnegative"),
    "R": ("m", "nonnegative"),
    "g": ("m/s^2", "positive"),
    "b": ("N m s/rad", "nonnegative"),
    "c": ("N m s/rad", "nonnegative"),
    "M": ("kg", "nonnegative"),
    "J": ("kg m^2", "positive"),
    "M_clamp": ("kg", "nonnegative"),
    "R_clamp": ("m", "nonnegative"),
    "Ka": ("A/V", "positive"),
    "Km": ("N m/A", "positive"),
    "Tf": ("N m", "nonnegative"),
    "Kt": ("V/(rad/s)", "positive"),
    "Kp": ("V/rad", "positive"),
    "Kbp": ("V/rad", "positive"),
    "Kd": ("s", "positive"),
    "Kb": ("V/V", "positive"),
    "I_max": ("A", "positive"),
    "V_max": ("V", "positive"),
    "R_a": ("ohm", "positive"),
}

#: the servo amplifier's limits, which the thesis does not give (section 4.1 names the Aerotech
#: 4020-LS and Table 4.1 only its gain): ASSUMED defaults, printed as such wherever they are used
#: until a rig configuration's ``[motor]`` states them
ASSUMED_MOTOR_LIMITS = {
    "I_max": "ASSUMED 4 A: the servo amplifier's current limit (the thesis gives none)",
    "V_max": "ASSUMED 40 V: the servo amplifier's voltage compliance (the thesis gives none)",
    "R_a": "ASSUMED 2 ohm: the motor's armature resistance, for the compliance (the thesis gives none)",
}


@dataclass(frozen=True)
class RigParams:
    """Parameters of the arcing-base pendulum rig, in SI units.

    Defaults are the thesis's rig as simulated (``thesis_init.m``, Appendix B.1; Tables 4.1-4.3);
    see the module docstring for the three places where the thesis's tables differ from its code.
    Change a value with ``dataclasses.replace(THESIS_RIG, b=0.0)``.

    Parameters
    ----------
    L : float
        Distance from the pivot P to the pendulum's centre of mass [m]. Table 4.2.
    m : float
        Pendulum mass, its centre of mass at ``L`` [kg]. 0.0636 as in ``thesis_init.m``;
        Table 4.2 prints 0.00636 (:data:`M_PENDULUM_TABLE_4_2`).
    I_cm : float
        The pendulum's moment of inertia about its own centre of mass [kg m^2]. 0 (the
        default) is the thesis's point mass at ``L`` (Section 2.2); a uniform rod of length
        2 L hinged at its end has ``m L^2 / 3``. Its inertia about the pivot is
        ``m L^2 + I_cm`` (:attr:`pivot_inertia`).
    R : float
        Radius of the arc travelled by the pivot about the motor axis Q [m]. Table 4.2.
        Zero is allowed (pivot on the motor axis), though the rig is then uncontrollable
        unless the hinge is damped.
    g : float
        Gravitational acceleration [m/s^2].
    b : float
        Viscous damping of the pendulum hinge, on beta_dot [N m s/rad]. Estimated as 0.004
        in Section 5.2.
    c : float
        Viscous friction of the motor, on alpha_dot [N m s/rad]. Zero: the motor's friction was
        found to be Coulomb only (Section 5.2).
    M : float
        Mass of the pendulum's base bracket, a point mass at ``R`` [kg]. Table 4.2.
    J : float
        Inertia of the motor's aluminium load inertia [kg m^2]. 9.97e-4 as in ``thesis_init.m``
        (Table 4.1 prints 9.94e-4).
    M_clamp : float
        Mass of the clamp holding the base to the load inertia [kg]. Appendix B.1.
    R_clamp : float
        Radius at which the clamp's mass is taken [m]. Appendix B.1.
    Ka : float
        Servo amplifier transconductance [A/V]. Table 4.1.
    Km : float
        Motor torque constant [N m/A]. Table 4.1.
    Tf : float
        Coulomb friction torque of the motor, the dead zone [N m]. Table 4.1, eq. (5.1).
    Kt : float
        Tachometer gain [V/(rad/s)]. Table 4.1.
    Kp : float
        Base-angle (alpha) potentiometer gain [V/rad]. Table 4.1 (Appendix A.1: 0.2584).
    Kbp : float
        Pendulum-angle (beta) potentiometer gain [V/rad]: 0.014529 V/deg of Table 4.3 converted
        as in ``thesis_init.m`` (``Kbp*180/pi``).
    Kd : float
        Differentiator gain R2 C1 [s] (Table 4.3 prints "V/V"; it is V per V/s).
    Kb : float
        Gain of the bridge's differential amplifier [V/V]. Table 4.3.
    I_max : float
        The servo amplifier's current limit [A]: the motor's torque is clipped at K_m I_max in
        every fidelity. The thesis gives none: 4 A is an ASSUMPTION (:data:`ASSUMED_MOTOR_LIMITS`).
    V_max : float
        The servo amplifier's voltage compliance [V]: the current it can drive is also held within
        (+/-V_max - K_m alpha_dot) / R_a (the back EMF at the base's rate). ASSUMED 40 V.
    R_a : float
        The motor's armature resistance [ohm], for the compliance. ASSUMED 2 ohm.

    Raises
    ------
    ValueError
        If any value is not a finite number, or is negative, or is zero where it must be
        positive (lengths L, masses m, inertia J, gravity and all gains); the message names the
        field, its unit and the value.

    Examples
    --------
    >>> THESIS_RIG.m
    0.0636
    >>> round(THESIS_RIG.I, 7)
    0.0012932
    >>> RigParams(m=-1.0)
    Traceback (most recent call last):
    ...
    ValueError: m must be a positive finite value in kg, got -1.0
    """

    L: float = 0.0532  # Table 4.2, thesis_init.m
    m: float = M_PENDULUM_CODE  # thesis_init.m (Table 4.2: 0.00636)
    I_cm: float = 0.0  # the thesis's point mass (Section 2.2)
    R: float = 0.0725  # Table 4.2
    g: float = 9.81  # thesis_init.m
    b: float = 0.004  # Section 5.2, thesis_init.m
    c: float = 0.0  # Section 5.2, thesis_init.m
    M: float = 0.05338  # Table 4.2
    J: float = J_CODE  # thesis_init.m (Table 4.1: 9.94e-4)
    M_clamp: float = 0.2106  # thesis_init.m
    R_clamp: float = 0.0375  # thesis_init.m
    Ka: float = 1.9368  # Table 4.1
    Km: float = 0.1697  # Table 4.1
    Tf: float = 0.0306  # Table 4.1 (K_f), eq. (5.1)
    Kt: float = 0.0286  # Table 4.1
    Kp: float = KP_TABLE_4_1  # Table 4.1 (Appendix A.1: 0.2584)
    Kbp: float = KBP_V_PER_DEG * 180.0 / math.pi  # Table 4.3, converted as in thesis_init.m
    Kd: float = 0.0105  # Table 4.3
    Kb: float = 9.8147  # Table 4.3
    I_max: float = 4.0  # ASSUMED (the thesis gives no amplifier limit)
    V_max: float = 40.0  # ASSUMED
    R_a: float = 2.0  # ASSUMED

    def __post_init__(self):
        for name, (unit, rule) in _FIELDS.items():
            value = getattr(self, name)
            ok_type = not isinstance(value, bool) and isinstance(value, (int, float))
            if not ok_type:
                try:  # numpy scalars
                    import numpy as np

                    ok_type = isinstance(value, (np.integer, np.floating))
                except ImportError:  # pragma: no cover
                    pass
            what = f"a {rule.replace('nonnegative', 'non-negative')} finite value in {unit}"
            if not ok_type:
                raise ValueError(f"{name} must be {what}, got {value!r}")
            try:
                v = float(value)
            except OverflowError:  # an integer of hundreds of digits
                raise ValueError(f"{name} must be {what}, got an integer of {len(str(abs(value)))} digits") from None
            bad = not math.isfinite(v) or (v <= 0 if rule == "positive" else v < 0)
            if bad:
                raise ValueError(f"{name} must be {what}, got {value!r}")
            # magnitudes whose products and quotients stay finite (5e-324 or 1e308 would not)
            lo, hi = MAGNITUDE
            if v > hi or (v != 0 and v < lo):
                raise ValueError(f"{name} must be {what} between {lo:g} and {hi:g}" + (" or 0" if rule != "positive"
                                 else "") + f", got {value!r}")
            object.__setattr__(self, name, v)

    @property
    def I(self) -> float:  # noqa: E743 - the thesis's symbol
        """Total inertia of the motor side, J + M_clamp R_clamp^2 [kg m^2] (Appendix B.1).

        Table 4.2 prints this as 0.001293 (:data:`I_TABLE_4_2`).
        """
        return self.J + self.M_clamp * self.R_clamp**2

    @property
    def pivot_inertia(self) -> float:
        """The pendulum's moment of inertia about its hinge, m L^2 + I_cm [kg m^2] (parallel axes)."""
        return self.m * self.L**2 + self.I_cm

    @property
    def torque_per_volt(self) -> float:
        """Servo amplifier and motor together, Ka Km [N m/V] (Table 4.1)."""
        return self.Ka * self.Km

    @property
    def torque_limit_nm(self) -> float:
        """The largest motor torque the servo amplifier can drive, K_m I_max [N m] (at rest)."""
        return self.Km * self.I_max

    def torque_bounds(self, alpha_dot_rad_s: float = 0.0) -> tuple[float, float]:
        """(lo, hi) [N m]: the torque the amplifier can drive at the base's rate ``alpha_dot_rad_s``,
        its current within +/-I_max and within its compliance, (+/-V_max - K_m alpha_dot) / R_a
        (the back EMF K_m alpha_dot in SI units).

        Examples
        --------
        >>> round(THESIS_RIG.torque_bounds(0.0)[1], 4)
        0.6788
        """
        km, w = self.Km, float(alpha_dot_rad_s)
        hi = min(self.I_max, (self.V_max - km * w) / self.R_a)
        lo = max(-self.I_max, (-self.V_max - km * w) / self.R_a)
        return km * lo, km * hi

    def assumed_motor_limits(self) -> tuple[str, ...]:
        """The amplifier limits of this rig that are still the ASSUMED defaults, one line each."""
        return tuple(text for k, text in ASSUMED_MOTOR_LIMITS.items() if getattr(self, k) == getattr(THESIS_RIG, k))

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """Names of the fields, in order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def field_unit(cls, name: str) -> str:
        """The SI unit of field ``name``; ValueError listing the fields if unknown."""
        if name not in _FIELDS:
            raise ValueError(f"unknown rig parameter {name!r}; known: {', '.join(_FIELDS)}")
        return _FIELDS[name][0]

    def with_overrides(self, **values) -> "RigParams":
        """A copy with some fields replaced, rejecting unknown names (listing the known ones).

        Examples
        --------
        >>> THESIS_RIG.with_overrides(b=0.0).b
        0.0
        """
        unknown = sorted(set(values) - set(_FIELDS))
        if unknown:
            raise ValueError(
                f"unknown rig parameter(s) {', '.join(unknown)}; known: {', '.join(_FIELDS)}"
            )
        return dataclasses.replace(self, **values)

    def to_dict(self) -> dict:
        """The fields as a plain dict of floats (SI units), plus the derived inertia ``I``."""
        d = dataclasses.asdict(self)
        d["I"] = self.I
        return d


THESIS_RIG = RigParams()
"""The thesis's rig as simulated: ``thesis_init.m`` (Appendix B.1) and Tables 4.1-4.3."""
