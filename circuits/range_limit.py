"""Motor range limit and emergency off of Appendix A.1 (Figure A-1) and section 4.3.1.

The α pot (0.2584 V/rad, Appendix A.1) is amplified ×10 (here by an inverting stage, so
V_amp = -10 V_α) and compared by two 741s with ≈ ±2 V references, i.e. α = ±45°. A comparator
that goes high turns on its NPN through a base divider; the two collectors share the relay
coil, whose normally-open contact grounds the servo-amplifier input. An emergency-off toggle
(section 4.3.1) grounds the same node.

Pins: ``in1`` the α pot voltage, ``in2`` the control signal on its way to the servo amplifier,
``out`` the servo-amplifier input (loaded by ``R_load``), ``estop`` the toggle's control
(> 0.5 V = off).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from pendulab.circuits.base import CircuitBase, part, supplies
from pendulab.circuits.board import Board, Comment, Part, opamp_part, with_bench_parts
from pendulab.circuits.models import NPN, OpAmp, Relay
from pendulab.circuits.opamps import DatasheetOpAmp, default_opamp
from pendulab.circuits.spice import TRAN, Deck, fmt

__all__ = ["RangeLimit", "THESIS_POT_GAIN_V_PER_RAD", "THESIS_LIMIT_DEG"]

THESIS_POT_GAIN_V_PER_RAD = 0.2584   # geared alpha pot [V/rad], Appendix A.1
THESIS_LIMIT_DEG = 45.0              # trip angle, Appendix A.1 and section 5.1
#: the bench's slow windows about the design trip angle [deg] (the trip and release land about
#: +0.4 / -0.35 deg from it; a design's own parts set it, the op-amp's DC errors move it, RangeLimit.predicted_shift_deg;
#: a crossing outside the windows falls back to the full sweep). They were -2 / +2.5 deg: these
#: take 22 % fewer points for the same trip points (tests/test_range_limit_bench.py)
WINDOW_BELOW_DEG = 1.0
WINDOW_ABOVE_DEG = 1.5
FAST_FACTOR = 50.0                   # the bench's rate between the windows, in triangle rates
#: the windows' allowance beyond the comparators' switching angles as the op-amps' DC errors
#: move them (RangeLimit.predicted_shift_deg, within 0.03 deg of the measured shifts) [deg]. The
#: windows were widened by twice the largest shift instead (0.9 deg a side for the typical 741):
#: 576 time points for the first sample of seed 0 instead of 428, the same trips to 0.03 deg
#: (tests/test_range_limit_bench.py)
SHIFT_ALLOWANCE_DEG = 0.1
#: the windowed bench's step, sweep_s / WINDOW_STEPS (0.05 deg at the triangle's rate; the trip and
#: release points stay within 0.02 deg of the full sweep's 20,000 steps, tests/test_range_limit_bench.py)
WINDOW_STEPS = 5000


@dataclass(frozen=True)
class RangeLimit(CircuitBase):
    """Range-limit relay circuit; parts in ohms, volts."""

    pot_gain_v_per_rad: float = part(THESIS_POT_GAIN_V_PER_RAD, "V/rad", "alpha pot (Appendix A.1)")
    Ra_in: float = part(10e3, "ohms", "x10 amplifier input")
    Ra_f: float = part(100e3, "ohms", "x10 amplifier feedback (gain -10)")
    Rref_top: float = part(49.9e3, "ohms", "reference divider: 2.03 V = 45 deg (Appendix A.1)")
    Rref_bot: float = part(10.2e3, "ohms", "reference divider: 2.03 V = 45 deg (Appendix A.1)")
    Rb1: float = part(10e3, "ohms", "NPN base divider, series")
    Rb2: float = part(10e3, "ohms", "NPN base divider, to ground")
    R_series: float = part(470.0, "ohms", "control signal to servo input; limits the op-amp's current "
                                          "to ~22 mA when the relay grounds the node")
    R_load: float = part(100e3, "ohms", "servo amplifier input resistance (assumed; the thesis gives none)")
    relay: Relay = field(default_factory=Relay)
    npn: NPN = field(default_factory=NPN)
    opamp: OpAmp | DatasheetOpAmp = field(default_factory=default_opamp)
    name: str = "range_limit"
    #: bench: alpha swept 0 -> +sweep -> -sweep -> 0 over ``sweep_s`` [deg, s]
    sweep_deg: float = part(60.0, "degrees")
    sweep_s: float = part(0.4, "seconds")
    #: bench: emergency-off toggle engaged
    estop: bool = False
    #: bench: sweep the whole triangle at its rate (20,000 steps of ``sweep_s``/20000) instead of
    #: only the windows around the design's trip angles (:meth:`sweep_points`)
    full_sweep: bool = False

    def _check(self):
        if not isinstance(self.relay, Relay) or not isinstance(self.npn, NPN):
            raise ValueError("relay must be a Relay and npn an NPN")
        if not isinstance(self.estop, bool):
            raise ValueError(f"estop must be True or False, got {self.estop!r}")
        if not isinstance(self.full_sweep, bool):
            raise ValueError(f"full_sweep must be True or False, got {self.full_sweep!r}")

    @classmethod
    def from_targets(cls, angle_limit_deg=THESIS_LIMIT_DEG, pot_gain_v_per_rad=THESIS_POT_GAIN_V_PER_RAD,
                     amp_gain=10.0, series="E96", **kw):
        """Size the reference divider for a trip at ±``angle_limit_deg``."""
        from pendulab.circuits.sizing import size_range_reference

        s = size_range_reference(angle_limit_deg=angle_limit_deg, pot_gain_v_per_rad=pot_gain_v_per_rad,
                                 amp_gain=amp_gain, series=series)
        return cls(pot_gain_v_per_rad=pot_gain_v_per_rad, Rref_top=s.parts["Rtop"],
                   Rref_bot=s.parts["Rbot"], **kw)

    @property
    def amp_gain(self) -> float:
        return self.Ra_f / self.Ra_in

    @property
    def v_ref(self) -> float:
        return 12.0 * self.Rref_bot / (self.Rref_top + self.Rref_bot)

    @property
    def design_limit_deg(self) -> float:
        """The trip angle the parts imply, ignoring op-amp offsets [deg]."""
        return math.degrees(self.v_ref / (self.amp_gain * self.pot_gain_v_per_rad))

    def predicted_shift_deg(self) -> tuple[float, float]:
        """How far this design's op-amp DC errors move the comparators' switching angles, on the
        positive and on the negative side [deg, + is toward +alpha]; (0, 0) for an op-amp model
        without DC errors. The circuit's op-amps share one draw (vos, ib, ios). The x10 amplifier
        puts out vos (1 + G) + Raf (ib - ios/2) - G V_alpha (G = Raf/Rain); comparator A (alpha >
        0) switches where that meets -V_ref + vos less its bias current ib + ios/2 through the
        divider's R_th, comparator B where it meets +V_ref - vos less ib - ios/2 through R_th.
        Only where to look: the trips and releases are read off the sweep, and one outside its
        window sends the design to the full sweep. Over eight samples of the datasheet 741 the
        prediction was within 0.03 deg of the measured shift (the relay's own lag, +0.4 deg on the
        trip and -0.36 deg on the release, is what the windows' widths are for)."""
        errors = getattr(self.opamp, "errors", None)
        if errors is None:
            return 0.0, 0.0
        G = self.amp_gain
        r_th = self.Rref_top * self.Rref_bot / (self.Rref_top + self.Rref_bot)
        vos, i_p, i_n = errors.vos_v, errors.ib_a + errors.ios_a / 2.0, errors.ib_a - errors.ios_a / 2.0
        pos = vos + (self.Ra_f * i_n + r_th * i_p) / G
        neg = (vos * (2.0 + G) + (self.Ra_f + r_th) * i_n) / G
        return tuple(math.degrees(v / self.pot_gain_v_per_rad) for v in (pos, neg))

    def sweep_points(self) -> tuple:
        """The bench's alpha sweep as ``((t_s, alpha_deg), ...)`` corners of a piecewise-linear source.

        The full triangle 0 -> +A -> -A -> 0 over ``sweep_s`` (``full_sweep``), or the same
        triangle's rate kept only where the relay can act: on each side, from ``WINDOW_BELOW_DEG``
        below the angle where its comparator switches (the design's trip angle
        :attr:`design_limit_deg`, from its own parts, moved by its op-amps' DC errors,
        :meth:`predicted_shift_deg`) to ``WINDOW_ABOVE_DEG`` above it, each widened by
        ``SHIFT_ALLOWANCE_DEG``, and back, and 50 times that rate in between, stepped at
        ``sweep_s / WINDOW_STEPS``. The trip and release points come from the same rate as in the
        full sweep (the relay's coil and the 741s' slew make them rate-dependent), in about a
        tenth of its points. When the windows do not fit inside +/-A the full triangle is used.
        """
        A, T = self.sweep_deg, self.sweep_s
        full = ((0.0, 0.0), (T / 4, A), (3 * T / 4, -A), (T, 0.0))
        L = self.design_limit_deg
        shift_pos, shift_neg = self.predicted_shift_deg()
        r = SHIFT_ALLOWANCE_DEG
        lo_p, hi_p = L + shift_pos - WINDOW_BELOW_DEG - r, min(L + shift_pos + WINDOW_ABOVE_DEG + r, A)
        lo_n, hi_n = L - shift_neg - WINDOW_BELOW_DEG - r, min(L - shift_neg + WINDOW_ABOVE_DEG + r, A)
        if self.full_sweep or not (0.0 < lo_p < hi_p) or not (0.0 < lo_n < hi_n) or L >= A:
            return full
        slow = 4.0 * A / T          # [deg/s], the triangle's rate
        fast = FAST_FACTOR * slow
        pts, t = [(0.0, 0.0)], 0.0
        for target, rate in ((lo_p, fast), (hi_p, slow), (lo_p, slow), (-lo_n, fast), (-hi_n, slow), (-lo_n, slow),
                             (0.0, fast)):
            t += abs(target - pts[-1][1]) / rate
            pts.append((t, target))
        return tuple(pts)

    def models(self):
        return [self.opamp.subckt(), self.relay.subckt(), self.npn.model(),
                ".model sestop SW(VT=0.5 VH=0.1 RON=0.05 ROFF=1e9)"]

    def board(self) -> Board:
        """The parts as built (:mod:`pendulab.circuits.board`): U1 the x10 amplifier, U2/U3 the
        comparators, K1 the relay (its flyback diode D1 is inside the deck's relay model), SW1 the
        emergency-off toggle (the deck's switch closes on ``estop``); Rload stands for the servo
        amplifier's input and is not on the board."""
        q = self.npn.name
        return with_bench_parts(Board(self.name, (
            ("in1", "alpha pot in"), ("in2", "control in"), ("out", "servo amplifier input"),
            ("estop", "emergency off (the deck's toggle control)"), ("vcc", "+12 V"), ("vee", "-12 V")), (
            Comment("x10 amplifier (inverting): amp = -10 * V(alpha pot)"),
            Part("Rain", "R", ("in1", "ninv"), self.Ra_in),
            Part("Raf", "R", ("ninv", "amp"), self.Ra_f),
            opamp_part("U1", "Xamp", ("0", "ninv", "amp", "vcc", "vee"), self),
            Comment("references +/-V_ref from the rails"),
            Part("Rrp1", "R", ("vcc", "refp"), self.Rref_top),
            Part("Rrp2", "R", ("refp", "0"), self.Rref_bot),
            Part("Rrn1", "R", ("vee", "refn"), self.Rref_top),
            Part("Rrn2", "R", ("refn", "0"), self.Rref_bot),
            Comment("comparator A: alpha > +limit (amp < -V_ref); comparator B: alpha < -limit (amp > +V_ref)"),
            opamp_part("U2", "Xca", ("refn", "amp", "ca", "vcc", "vee"), self),
            opamp_part("U3", "Xcb", ("amp", "refp", "cb", "vcc", "vee"), self),
            Comment("NPN drivers through base dividers; collectors share the relay coil"),
            Part("Rba1", "R", ("ca", "ba"), self.Rb1),
            Part("Rba2", "R", ("ba", "0"), self.Rb2),
            Part("Rbb1", "R", ("cb", "bb"), self.Rb1),
            Part("Rbb2", "R", ("bb", "0"), self.Rb2),
            Part("Qa", "npn", ("coil", "ba", "0"), model=q, detail="2N3904"),
            Part("Qb", "npn", ("coil", "bb", "0"), model=q, detail="2N3904"),
            Part("K1", "relay", ("vcc", "coil", "out", "0"), spice_ref="Xrelay", model="relay",
                 detail=f"12 V coil, {fmt(self.relay.coil_ohm)} ohm, SPST-NO (pull-in {self.relay.pull_in_a * 1e3:g} mA)"),
            Part("D1", "D", ("coil", "vcc"), simulated=False, detail="1N4148",
                 note="flyback diode across K1's coil (inside the deck's relay model)"),
            Comment("control signal to the servo amplifier input; the relay contact and the toggle ground it"),
            Part("Rs", "R", ("in2", "out"), self.R_series),
            Part("Rload", "R", ("out", "0"), self.R_load, detail="external",
                 note="the servo amplifier's input resistance (not a part of this board)"),
            Part("SW1", "switch", ("out", "0"), spice_ref="Sestop", model="sestop", detail="SPST toggle",
                 note="emergency off (section 4.3.1)", spice_lines=("Sestop out 0 estop 0 sestop",)),
        ), title="motor range limit and emergency off (Appendix A.1, Figure A-1)"), self)

    def subckt(self) -> str:
        return self.board().subckt()

    def bench(self) -> Deck:
        pts = self.sweep_points()
        k = self.pot_gain_v_per_rad
        tri = "PWL(" + " ".join(f"{fmt(t)} {fmt(k * math.radians(a))}" for t, a in pts) + ")"
        T, stop = self.sweep_s, pts[-1][0]
        shape = ("" if len(pts) == 4 else f" (at the triangle's rate only within -{WINDOW_BELOW_DEG:g}/+"
                 f"{WINDOW_ABOVE_DEG:g} deg of the design trip)")
        return Deck(
            title=f"{self.name}: motor range limit and emergency off, Appendix A.1",
            comments=(f"V(in1) = alpha pot, {fmt(self.pot_gain_v_per_rad)} V/rad; alpha swept 0 -> "
                      f"+{fmt(self.sweep_deg)} -> -{fmt(self.sweep_deg)} -> 0 deg{shape}; design trip "
                      f"+/-{self.design_limit_deg:.4g} deg",),
            body=tuple(supplies() + [
                f"VIN1 in1 0 {tri}",
                "VIN2 in2 0 DC 1",
                f"VESTOP estop 0 DC {1 if self.estop else 0}",
                f"X{self.name} in1 in2 out estop vcc vee {self.name}",
                self.subckt(),
                *self.models(),
            ]),
            analyses=((TRAN(T / 20000, stop, T / 20000),) if len(pts) == 4 else
                      (TRAN(T / WINDOW_STEPS, stop, T / WINDOW_STEPS),)),
            # the windowed bench: Gear's method and a looser truncation-error factor (trtol, 7 by
            # default) step through the coil's flyback tail after each release in tens of points
            # instead of about 1500 (560 points in all instead of 2125, the same trip points)
            options=() if len(pts) == 4 else (".options method=gear trtol=20",),
            prints=("v(out)", "v(in1)"),
        )
