"""The dead-zone compensator of Appendix A.5 (Figure A-7).

It "preloads" the servo input so that the motor's asymmetric dead zone (about +0.12 V in the
+α direction, -0.08 V in the -α direction, Appendix A.5) is overcome::

    V_out = V_in + 0.12 V  if V_in > 0,   V_in - 0.08 V  if V_in < 0

Op-amp 1 compares V_in with ground (inverting input, so its output is low for V_in > 0), op-amp 2
inverts it: V_s ≈ +10.5 V for V_in > 0 and ≈ -10.5 V for V_in < 0. The divider R3 (from V_s),
R4 (from +12 V) and R5 (to -12 V) gives V_off = +1.20 V or -0.80 V. Op-amp 3 forms
-(10 V_in + V_off) (R_in = Rf3/10, R6 = Rf3), op-amp 4 divides by -10. The node ``off`` is loaded
by R6 into op-amp 3's virtual ground; the sizing calculator accounts for it. The ×10 stage
saturates when |10 V_in + V_off| exceeds the op-amp's swing: |V_in| ≳ 0.93 V (the thesis's
footnote to A.5 says ≈ 1 V).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from pendulab.circuits.base import CircuitBase, part, supplies
from pendulab.circuits.board import Board, Comment, Part, opamp_part, with_bench_parts
from pendulab.circuits.models import OpAmp
from pendulab.circuits.opamps import DatasheetOpAmp, default_opamp
from pendulab.circuits.spice import DC, Deck

__all__ = ["DeadZone", "THESIS_OFFSET_POS_V", "THESIS_OFFSET_NEG_V"]

THESIS_OFFSET_POS_V = 0.12    # measured dead zone, +alpha direction [V at the servo input], Appendix A.5
THESIS_OFFSET_NEG_V = -0.08   # measured dead zone, -alpha direction [V], Appendix A.5


@dataclass(frozen=True)
class DeadZone(CircuitBase):
    """Dead-zone compensator; parts in ohms."""

    Rc: float = part(10e3, "ohms", "comparator input")
    Ri1: float = part(10e3, "ohms", "inverter input (gain -1)")
    Ri2: float = part(10e3, "ohms", "inverter feedback (gain -1)")
    R3: float = part(22.1e3, "ohms", "V_off = +1.20 V / -0.80 V for V_s = +/-10.5 V (Appendix A.5)")
    R4: float = part(4.64e3, "ohms", "V_off = +1.20 V / -0.80 V for V_s = +/-10.5 V (Appendix A.5)")
    R5: float = part(4.87e3, "ohms", "V_off = +1.20 V / -0.80 V for V_s = +/-10.5 V (Appendix A.5)")
    R_in: float = part(10e3, "ohms", "x10 on V_in")
    R6: float = part(100e3, "ohms", "x1 on V_off")
    Rf3: float = part(100e3, "ohms", "summing stage feedback")
    R7: float = part(100e3, "ohms", "divide-by-10 stage input")
    R8: float = part(10e3, "ohms", "divide-by-10 stage feedback")
    opamp: OpAmp | DatasheetOpAmp = field(default_factory=default_opamp)
    name: str = "deadzone"
    #: DC sweep of V_in [V], Appendix A.5's range of interest
    sweep_v: float = part(1.5, "volts")
    sweep_step_v: float = part(5e-3, "volts")

    @classmethod
    def from_targets(cls, offset_pos_v=THESIS_OFFSET_POS_V, offset_neg_v=THESIS_OFFSET_NEG_V,
                     vs_v=10.5, series="E96", r_range=(1e3, 100e3), **kw):
        """Size R3-R5 for the output offsets [V] (V_off is ten times them) with V_s = ±``vs_v``.

        ``r_range`` keeps the divider near the impedances the thesis used (a 10 kΩ pot for R4+R5
        and a 50 kΩ pot for R3, Appendix A.5); left to 1 MΩ the best fit is a high-impedance
        divider that the next stage's input resistor dominates.
        """
        from pendulab.circuits.sizing import size_deadzone_divider
        from pendulab.circuits.validation import check_finite, check_positive

        offset_pos_v = check_finite("offset_pos_v", offset_pos_v, "V")
        offset_neg_v = check_finite("offset_neg_v", offset_neg_v, "V")
        vs_v = check_positive("vs_v", vs_v, "V")
        base = cls(**kw)
        gain = base.Rf3 / base.R_in
        s = size_deadzone_divider(v_off_pos=gain * offset_pos_v, v_off_neg=gain * offset_neg_v,
                                  vs_high=vs_v, vs_low=-vs_v, r_load=base.R6, series=series,
                                  r_range=r_range)
        return base.replace(R3=s.parts["R3"], R4=s.parts["R4"], R5=s.parts["R5"])

    def v_off(self, v_s: float) -> float:
        """V_off for a given V_s, by nodal analysis of the loaded divider [V]."""
        g = 1 / self.R3 + 1 / self.R4 + 1 / self.R5 + 1 / self.R6
        return (v_s / self.R3 + 12.0 / self.R4 - 12.0 / self.R5) / g

    def board(self) -> Board:
        """The parts as built (:mod:`pendulab.circuits.board`): op-amps U1 (comparator) to U4."""
        return with_bench_parts(Board(self.name, (("in", "control in"), ("out", "compensated out"),
                                                  ("vcc", "+12 V"), ("vee", "-12 V")), (
            Comment("op-amp 1: comparator (low for V_in > 0); op-amp 2: inverter -> V_s"),
            Part("Rc", "R", ("in", "cmi"), self.Rc),
            opamp_part("U1", "Xcmp", ("0", "cmi", "c1", "vcc", "vee"), self),
            Part("Ri1", "R", ("c1", "ii"), self.Ri1),
            Part("Ri2", "R", ("ii", "vs"), self.Ri2),
            opamp_part("U2", "Xinv", ("0", "ii", "vs", "vcc", "vee"), self),
            Comment("divider: V_off from V_s and the rails"),
            Part("R3", "R", ("vs", "off"), self.R3),
            Part("R4", "R", ("vcc", "off"), self.R4),
            Part("R5", "R", ("off", "vee"), self.R5),
            Comment("op-amp 3: -(10 V_in + V_off); op-amp 4: divide by -10"),
            Part("Rin", "R", ("in", "s3"), self.R_in),
            Part("R6", "R", ("off", "s3"), self.R6),
            Part("Rf3", "R", ("s3", "a3"), self.Rf3),
            opamp_part("U3", "X3", ("0", "s3", "a3", "vcc", "vee"), self),
            Part("R7", "R", ("a3", "s4"), self.R7),
            Part("R8", "R", ("s4", "out"), self.R8),
            opamp_part("U4", "X4", ("0", "s4", "out", "vcc", "vee"), self),
        ), title="dead-zone compensator (Appendix A.5, Figure A-7)"), self)

    def subckt(self) -> str:
        return self.board().subckt()

    def bench(self) -> Deck:
        v = self.sweep_v
        return Deck(
            title=f"{self.name}: dead-zone compensator, Appendix A.5",
            comments=(f"design V_off = {self.v_off(10.5):.4g} V / {self.v_off(-10.5):.4g} V for V_s = +/-10.5 V",),
            body=tuple(supplies() + [
                "VIN in 0 DC 0",
                f"X{self.name} in out vcc vee {self.name}",
                self.subckt(),
                *self.models(),
            ]),
            analyses=(DC("VIN", -v, v, self.sweep_step_v),),
        )
