"""The op-amp integrator of a balancing design's integral action on alpha (``pendulab balance``).

A leaky inverting integrator: R1 into the inverting node, C1 in feedback with the leak resistor
R2 across it::

    V_out/V_in = -(R2/R1) / (R2*C1*s + 1)  ~  -1/(R1*C1*s)   above 1/(R2*C1)

so that the alpha pot's voltage is integrated with gain k_i = 1/(R1 C1) [1/s] and its DC gain is
bounded by R2/R1 (an ideal integrator walks any offset to a rail). The thesis has no integrator;
the parts come from :func:`pendulab.circuits.sizing.balance.size_integrator`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from pendulab.circuits.base import CircuitBase, part, supplies
from pendulab.circuits.board import Board, Part, opamp_part, with_bench_parts
from pendulab.circuits.models import OpAmp
from pendulab.circuits.opamps import DatasheetOpAmp, default_opamp
from pendulab.circuits.spice import AC, TRAN, Deck, fmt

__all__ = ["Integrator"]


@dataclass(frozen=True)
class Integrator(CircuitBase):
    """Leaky op-amp integrator, parts in ohms and farads.

    Examples
    --------
    >>> i = Integrator()
    >>> round(i.ki_per_s, 6), round(i.w_leak_rad_s, 6), round(i.dc_gain, 3)
    (10.0, 0.1, 100.0)
    """

    R1: float = part(100e3, "ohms", "k_i = 1/(R1*C1)")
    C1: float = part(1e-6, "farads", "k_i = 1/(R1*C1)")
    R2: float = part(10e6, "ohms", "leak corner 1/(R2*C1)")
    opamp: OpAmp | DatasheetOpAmp = field(default_factory=default_opamp)
    name: str = "integrator"
    #: step applied by the transient test bench [V]
    test_v: float = part(0.1, "volts")

    @classmethod
    def from_targets(cls, ki_per_s: float = 10.0, w_leak_rad_s: float = 0.1, r_series="E96", c_series="E12", **kw):
        """Size R1, C1, R2 for ``ki_per_s`` [1/s] and ``w_leak_rad_s`` [rad/s] from E-series."""
        from pendulab.circuits.sizing.balance import size_integrator

        s = size_integrator(ki_per_s, w_leak_rad_s, r_series=r_series, c_series=c_series)
        return cls(**{k: s.parts[k] for k in ("R1", "C1", "R2")}, **kw)

    @property
    def ki_per_s(self) -> float:
        """Integrator gain 1/(R1 C1) [1/s]."""
        return 1.0 / (self.R1 * self.C1)

    @property
    def w_leak_rad_s(self) -> float:
        """Leak corner 1/(R2 C1) [rad/s]."""
        return 1.0 / (self.R2 * self.C1)

    @property
    def dc_gain(self) -> float:
        """|V_out/V_in| at DC, R2/R1 [V/V]."""
        return self.R2 / self.R1

    def transfer_function(self):
        """Ideal ``(num, den)`` in s, highest power first: -(R2/R1) / (R2 C1 s + 1)."""
        return [-self.dc_gain], [self.R2 * self.C1, 1.0]

    def board(self) -> Board:
        """The parts as built (:mod:`pendulab.circuits.board`); U1 has its offset-null pot (its offset
        sets where alpha rests)."""
        return with_bench_parts(Board(self.name, (("in", "alpha pot in"), ("out", "integrator out"),
                                                  ("vcc", "+12 V"), ("vee", "-12 V")), (
            Part("R1", "R", ("in", "inv"), self.R1),
            Part("C1", "C", ("inv", "out"), self.C1),
            Part("R2", "R", ("inv", "out"), self.R2),
            opamp_part("U1", "Xop", ("0", "inv", "out", "vcc", "vee"), self),
        ), title="leaky integrator, integral action on alpha"), self, nulled=("U1",))

    def subckt(self) -> str:
        return self.board().subckt()

    def bench(self) -> Deck:
        # AC from well below the leak corner to past the op-amp's; transient: a step of test_v at
        # 10 ms, so the output ramps at -k_i * test_v (V/s) until the leak or a rail bends it.
        t0, t1 = 10e-3, 0.5
        step = f"PWL(0 0 {fmt(t0)} 0 {fmt(t0 + 1e-6)} {fmt(self.test_v)})"
        return Deck(
            title=f"{self.name}: leaky integrator for integral action on alpha",
            comments=(f"ki = 1/(R1*C1) = {self.ki_per_s:.5g} 1/s, leak 1/(R2*C1) = {self.w_leak_rad_s:.5g} rad/s, "
                      f"DC gain R2/R1 = {self.dc_gain:.5g}",),
            body=tuple(supplies() + [
                f"VIN in 0 DC 0 AC 1 {step}",
                f"X{self.name} in out vcc vee {self.name}",
                self.subckt(),
                *self.models(),
            ]),
            analyses=(AC(1e-3, 10e3, 20), TRAN(1e-3, t1, 1e-3)),
        )
