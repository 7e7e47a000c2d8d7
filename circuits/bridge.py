"""The β measurement of Appendix A.3 (Figure A-3): Wheatstone bridge and differential amplifier.

One side of the bridge is the β potentiometer (Bourns 6639S-1-103: 10 kΩ, linear within 1 % over
340° of electrical travel) fed from the 4.94 V regulator; its wiper gives V_a. The other side is
the balancing potentiometer R8 between R6 and R7, whose wiper gives V_b; setting R8 moves the
zero of β. The differential amplifier (R9 = R10 = 10.0 kΩ, R11 = R12 = 98.1 kΩ) gives::

    V_out = R11/R10 * (V_a - V_b) = 9.81 (V_a - V_b)                   # eq. (A.2)

In the test bench the angle β [deg] is the voltage of ``VIN`` at node ``in`` (1 V per degree,
``.param beta_deg``): the pot's two halves are resistors whose values follow it.
R6, R7 and R8's value are not given in the thesis. They are chosen low (470 Ω, a 1 kΩ pot, 470 Ω:
2.6 mA from the regulator) because the reference leg's Thevenin resistance adds to R10 and the β
pot's wiper resistance (up to 2.5 kΩ) to R9: with a 10 kΩ pot and 4.7 kΩ resistors the bridge's
overall gain came out 31 % below K_bp·K_b. R8 still moves the zero by about ±88°.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from pendulab.circuits.base import CircuitBase, part, supplies, wiper
from pendulab.circuits.board import Board, Comment, Part, opamp_part, with_bench_parts
from pendulab.circuits.models import OpAmp
from pendulab.circuits.opamps import DatasheetOpAmp, default_opamp
from pendulab.circuits.spice import DC, OP, Deck, fmt
from pendulab.circuits.validation import check_finite

__all__ = ["Bridge", "THESIS_V_REG", "THESIS_TRAVEL_DEG", "THESIS_DIFFAMP_GAIN"]

THESIS_V_REG = 4.94          # regulator voltage [V], Appendix A.3
THESIS_TRAVEL_DEG = 340.0    # electrical travel of the beta pot [deg], Appendix A.3
THESIS_DIFFAMP_GAIN = 9.81   # R11/R10, eq. (A.2); measured 9.8147 (Figure A-4, Table 4.3)


@dataclass(frozen=True)
class Bridge(CircuitBase):
    """Bridge + differential amplifier, parts in ohms, volts and degrees.

    Examples
    --------
    >>> b = Bridge()
    >>> round(b.diffamp_gain, 2), round(b.pot_gain_v_per_deg, 6)
    (9.81, 0.014529)
    """

    v_reg: float = part(THESIS_V_REG, "volts", "4.94 V regulator (Appendix A.3)")
    r_pot: float = part(10e3, "ohms", "Bourns 6639S-1-103, 10 kOhm (Appendix A.3)")
    travel_deg: float = part(THESIS_TRAVEL_DEG, "degrees", "340 deg electrical travel (Appendix A.3)")
    R6: float = part(470.0, "ohms", "sets R8's adjustment range (not in the thesis)")
    R7: float = part(470.0, "ohms", "sets R8's adjustment range (not in the thesis)")
    R8: float = part(1e3, "ohms", "balancing pot (Appendix A.3; value not given)")
    R8_wiper: float = wiper(0.5, "bridge balanced at beta = 0 (fraction from the R7 end)")
    R9: float = part(10.0e3, "ohms", "R9 = R10 = 10.0 kOhm (Appendix A.3)")
    R10: float = part(10.0e3, "ohms", "R9 = R10 = 10.0 kOhm (Appendix A.3)")
    R11: float = part(98.1e3, "ohms", "R11 = R12 = 98.1 kOhm, gain 9.81 (eq. A.2)")
    R12: float = part(98.1e3, "ohms", "R11 = R12 = 98.1 kOhm, gain 9.81 (eq. A.2)")
    opamp: OpAmp | DatasheetOpAmp = field(default_factory=default_opamp)
    name: str = "bridge"
    #: the pot angle of the operating point [deg] (``.param beta_deg``)
    beta_deg: float = 0.0
    #: DC sweep step [deg]
    sweep_step_deg: float = part(1.0, "degrees")
    #: voltage followers on both bridge nodes (not in the thesis): the diff amp then no longer loads
    #: the pot's wiper and the reference leg, and the slope is K_bp * K_b
    buffered: bool = False

    def _check(self):
        if not isinstance(self.buffered, bool):
            raise ValueError(f"buffered must be True or False, got {self.buffered!r}")
        check_finite("beta_deg", self.beta_deg, "degrees")
        half = self.travel_deg / 2
        if abs(self.beta_deg) > half:
            raise ValueError(f"beta_deg must lie within the pot's travel, -{half:g}..{half:g} deg, "
                             f"got {self.beta_deg!r}")

    @classmethod
    def from_targets(cls, gain=THESIS_DIFFAMP_GAIN, beta0_deg=0.0, series="E96", slope_v_per_deg=None, **kw):
        """Size R10/R11 for the diff-amp ``gain`` and set R8 to zero the bridge at ``beta0_deg``.

        With ``slope_v_per_deg`` [V/deg] the diff amp is sized instead for the bridge's overall
        slope, its loading of the pot's wiper and of the reference leg included
        (:func:`pendulab.circuits.sizing.size_bridge_slope`); ``gain`` is then ignored.
        """
        if slope_v_per_deg is not None:
            from pendulab.circuits.sizing import size_bridge_slope

            base = cls(**kw)
            s = size_bridge_slope(slope_v_per_deg, beta0_deg=beta0_deg, v_reg=base.v_reg, r_pot=base.r_pot,
                                  travel_deg=base.travel_deg, R6=base.R6, R7=base.R7, R8=base.R8,
                                  series=series)
            return base.replace(**{k: s.parts[k] for k in ("R9", "R10", "R11", "R12", "R8_wiper")})
        from pendulab.circuits.sizing import size_diffamp

        g = size_diffamp(gain, series=series)
        parts = dict(R9=g.parts["R10"], R10=g.parts["R10"], R11=g.parts["R11"], R12=g.parts["R11"])
        return cls(**parts, **kw).balanced(beta0_deg)

    def balanced(self=None, beta0_deg: float = 0.0):
        """This design (or the thesis's, called on the class) with R8 set to zero it at ``beta0_deg``."""
        from pendulab.circuits.sizing import size_bridge_balance

        base = self if isinstance(self, Bridge) else Bridge()
        # the nodes' load: the diff amp's resistors, or (buffered) the followers' inputs, ~nothing
        load = dict(R9=base.R9, R10=base.R10, R11=base.R11, R12=base.R12)
        if base.buffered:
            load = dict.fromkeys(load, 1e12)
        bal = size_bridge_balance(beta0_deg, v_reg=base.v_reg, r_pot=base.r_pot,
                                  travel_deg=base.travel_deg, R6=base.R6, R7=base.R7, R8=base.R8, **load)
        # the calculator measures w from the R7 (ground) end, as R8_wiper does: R8b = w * R8
        return base.replace(R8_wiper=bal.parts["R8_wiper"])

    @property
    def diffamp_gain(self) -> float:
        return self.R11 / self.R10

    @property
    def pot_gain_v_per_deg(self) -> float:
        """K_bp = V_reg / travel [V/deg], eq. (A.1)."""
        return self.v_reg / self.travel_deg

    def output_v(self, beta_deg: float) -> float:
        """The diff amp's output [V] at pot angle ``beta_deg`` [deg], from the parts (ideal op-amp).

        Each side of the bridge is taken as its Thevenin source: the pot's wiper (``r_pot f (1-f)``
        behind ``v_reg f``, f = 0.5 + beta/travel) in series with R9 into R12, and the reference
        leg's wiper in series with R10 into the inverting node. Buffered, neither side is loaded.
        What the design should do; ngspice (with the 741 and the rails) measures what it does
        (:func:`pendulab.circuits.sizing.bridge_output_v`).
        """
        from pendulab.circuits.sizing import bridge_output_v

        return bridge_output_v(beta_deg, **{k: getattr(self, k) for k in (
            "v_reg", "r_pot", "travel_deg", "R6", "R7", "R8", "R8_wiper", "R9", "R10", "R11", "R12", "buffered")})

    @property
    def slope_v_per_deg(self) -> float:
        """The bridge's overall slope near beta = 0 [V/deg] that the parts imply (:meth:`output_v`).

        Below K_bp K_b when unbuffered: the diff amp loads the pot's wiper (about 6 % with the
        thesis's diff amp and the 470 / 1 k / 470 reference leg).
        """
        return (self.output_v(0.5) - self.output_v(-0.5)) / 1.0

    def board(self) -> Board:
        """The parts as built (:mod:`pendulab.circuits.board`). The beta pot (Rp) is the sensor on the
        pendulum, wired to the board; the deck makes its halves follow the angle V(in). R8 is a
        multi-turn trimmer, its setting measured from the R7 end (end 1)."""
        t, rp = fmt(self.travel_deg), fmt(self.r_pot)
        beta_pot = Part("Rp", "pot", ("0", "a", "vreg"), self.r_pot, 0.5, detail="sensor",
                        note="beta pot on the pendulum, Bourns 6639S-1-103 (Appendix A.3)",
                        spice_lines=(f"Rpa vreg a R = {{max({rp}*(0.5 - V(in)/{t}), 1e-3)}}",
                                     f"Rpb a 0 R = {{max({rp}*(0.5 + V(in)/{t}), 1e-3)}}"))
        items = [Comment(f"beta pot: wiper fraction 0.5 + beta/{t}, beta [deg] = V(in)"), beta_pot,
                 Comment("reference side: R6, balancing pot R8 (wiper b), R7"),
                 Part("R6", "R", ("vreg", "p1"), self.R6),
                 Part("R8", "pot", ("p2", "b", "p1"), self.R8, self.R8_wiper, detail="multiturn",
                      note="bridge balance (zeroes beta)"),
                 Part("R7", "R", ("p2", "0"), self.R7)]
        if self.buffered:
            items += [Comment("voltage followers: the diff amp does not load the bridge"),
                      opamp_part("U2", "Xbufa", ("a", "abuf", "abuf", "vcc", "vee"), self),
                      opamp_part("U3", "Xbufb", ("b", "bbuf", "bbuf", "vcc", "vee"), self)]
        a, b = ("abuf", "bbuf") if self.buffered else ("a", "b")
        items += [Comment("differential amplifier: V(out) = R11/R10 (V(a) - V(b))"),
                  Part("R9", "R", (a, "np"), self.R9),
                  Part("R12", "R", ("np", "0"), self.R12),
                  Part("R10", "R", (b, "nn"), self.R10),
                  Part("R11", "R", ("nn", "out"), self.R11),
                  opamp_part("U1", "Xop", ("np", "nn", "out", "vcc", "vee"), self)]
        ports = (("in", "beta angle (the pot's shaft; the deck's stimulus)"), ("a", "bridge side a"),
                 ("b", "bridge side b"), ("out", "beta out"), ("vcc", "+12 V"), ("vee", "-12 V"),
                 ("vreg", "+4.94 V regulator"))
        return with_bench_parts(Board(self.name, ports, tuple(items),
                                      title="bridge and difference amplifier (Appendix A.3, Figure A-3)"), self)

    def subckt(self) -> str:
        return self.board().subckt()

    def bench(self) -> Deck:
        half = self.travel_deg / 2
        return Deck(
            title=f"{self.name}: Wheatstone bridge and differential amplifier, Appendix A.3",
            comments=(f"diff-amp gain R11/R10 = {self.diffamp_gain:.5g}; "
                      f"pot gain {self.pot_gain_v_per_deg:.6g} V/deg; V(in) is beta in degrees",),
            body=tuple([f".param beta_deg={fmt(self.beta_deg)}"] + supplies() + [
                f"VREG vreg 0 {fmt(self.v_reg)}",
                "VIN in 0 DC {beta_deg}",
                f"X{self.name} in a b out vcc vee vreg {self.name}",
                self.subckt(),
                *self.models(),
            ]),
            analyses=(OP(), DC("VIN", -half, half, self.sweep_step_deg)),
            prints=("v(out)", "v(a)", "v(b)"),
        )
