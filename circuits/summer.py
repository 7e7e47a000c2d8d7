"""The four-input inverting summing amplifier of section 4.3.3, with a gain pot per input.

The four states (α, α̇, β, β̇), as voltages from the α pot, the tachometer, the bridge and the
differentiator, are summed with gains K_sys (Appendix B.3). Each input is a fixed resistor R_i
in series with a gain potentiometer P_i wired as a rheostat at wiper setting w_i, so that::

    V_out = -sum_i s_i * Rf / (R_i + w_i * P_i) * V_i

where s_i = -1 when input i first passes a unity inverter (``invert_i``), for a positive gain.
The thesis adjusted the four pots per test condition and gives no parts; the defaults meet the
gains of the thesis design (``THESIS_GAINS``) with E96 resistors and 10 kΩ trim pots.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from pendulab.circuits.base import CircuitBase, part, supplies, wiper
from pendulab.circuits.board import Board, Comment, Part, opamp_part, with_bench_parts
from pendulab.circuits.models import OpAmp
from pendulab.circuits.opamps import DatasheetOpAmp, default_opamp
from pendulab.circuits.sizing import THESIS_TARGETS
from pendulab.circuits.spice import AC, DC, Deck, fmt

__all__ = ["Summer", "THESIS_GAINS", "INPUTS"]

INPUTS = ("alpha", "alpha_dot", "beta", "beta_dot")

#: Summer gains [V/V] of the thesis design: -K_sys, where K_sys is Kz_system.m's result
#: (Appendix B.3) for thesis_init.m's model (b = 0.004) with poles -2 +/- 1.5i, -10, -10
#: (Appendix B.2); the sizing calculator's thesis target. ``pendulab design --model thesis``
#: recomputes K_sys and tests/test_design.py checks the two agree.
THESIS_GAINS = tuple(THESIS_TARGETS["summer"]["gains"])


@dataclass(frozen=True)
class Summer(CircuitBase):
    """Four-input inverting summer; parts in ohms, wipers as fractions."""

    Rf: float = part(100e3, "ohms", "feedback resistor")
    R1: float = part(28.0e3, "ohms", "alpha gain with P1")
    R2: float = part(22.1e3, "ohms", "alpha_dot gain with P2")
    R3: float = part(1.27e6, "ohms", "beta gain with P3")
    R4: float = part(127e3, "ohms", "beta_dot gain with P4")
    P1: float = part(10e3, "ohms", "alpha gain pot")
    P2: float = part(10e3, "ohms", "alpha_dot gain pot")
    P3: float = part(100e3, "ohms", "beta gain pot")
    P4: float = part(10e3, "ohms", "beta_dot gain pot")
    w1: float = wiper(0.07589)
    w2: float = wiper(0.02107)
    w3: float = wiper(0.18941)
    w4: float = wiper(0.08279)
    invert1: bool = False
    invert2: bool = False
    invert3: bool = False
    invert4: bool = False
    R_inv: float = part(10e3, "ohms", "unity inverters on inverted inputs")
    opamp: OpAmp | DatasheetOpAmp = field(default_factory=default_opamp)
    name: str = "summer"
    #: DC test level on each input [V]
    test_v: float = part(0.1, "volts")

    def _check(self):
        for i in range(1, 5):
            v = getattr(self, f"invert{i}")
            if not isinstance(v, bool):
                raise ValueError(f"invert{i} must be True or False, got {v!r}")

    @classmethod
    def from_gains(cls, gains=THESIS_GAINS, rf=100e3, series="E96", pot=(10e3, 10e3, 100e3, 10e3),
                   r_range=(1e3, 10e6), **kw):
        """Size the inputs for ``gains`` [V/V, order α, α̇, β, β̇] through the sizing calculator.

        The β gain (0.0776) needs about 1.29 MΩ with Rf = 100 kΩ, so the resistor range reaches
        10 MΩ and that input's trim pot is 100 kΩ (an E96 step there is ≈ 31 kΩ).
        """
        from pendulab.circuits.sizing.summer import size_summer, summer_fields

        s = size_summer(gains, rf=rf, series=series, pot=pot, r_range=r_range)
        p = s.parts
        for i in range(1, 5):
            if f"R{i}" not in p:  # the sizing leaves a zero gain's input open; this circuit has four
                raise ValueError(f"gains[{i - 1}] is 0: the summer's input {i} would be left open, and this "
                                 "design has a resistor on each of its four inputs; give a nonzero gain")
        fields = summer_fields(p)
        if isinstance(pot, (int, float)) or pot is None:
            pots = (pot,) * 4
        else:
            pots = tuple(pot)
        for i in range(1, 5):
            if f"P{i}" not in p and pots[i - 1]:
                fields[f"P{i}"] = pots[i - 1]
        return cls(**fields, **kw)

    def input_resistance(self, i: int) -> float:
        """R_i + w_i P_i [ohms] for input i (1..4)."""
        return getattr(self, f"R{i}") + getattr(self, f"w{i}") * getattr(self, f"P{i}")

    @property
    def gains(self) -> tuple[float, ...]:
        """Design gains from the part values [V/V] (ngspice measures the real ones)."""
        return tuple((1 if getattr(self, f"invert{i}") else -1) * self.Rf / self.input_resistance(i)
                     for i in range(1, 5))

    def board(self) -> Board:
        """The parts as built (:mod:`pendulab.circuits.board`): each gain pot P_i a multi-turn trimmer
        wired as a rheostat; U1 the summing op-amp (with its offset-null pot), U2... the inverters."""
        items, n_inv = [], 0
        for i in range(1, 5):
            src = f"in{i}"
            if getattr(self, f"invert{i}"):
                n_inv += 1
                items += [Comment(f"input {i} ({INPUTS[i - 1]}) through a unity inverter"),
                          Part(f"Ri{i}a", "R", (f"in{i}", f"ni{i}"), self.R_inv),
                          Part(f"Ri{i}b", "R", (f"ni{i}", f"inv{i}"), self.R_inv),
                          opamp_part(f"U{1 + n_inv}", f"Xinv{i}", ("0", f"ni{i}", f"inv{i}", "vcc", "vee"), self)]
                src = f"inv{i}"
            w, p = getattr(self, f"w{i}"), getattr(self, f"P{i}")
            items.append(Comment(f"input {i}: {INPUTS[i - 1]}, R{i} + gain pot P{i} ({fmt(p)} ohm) at w{i} = {fmt(w)}"))
            mid = f"m{i}" if w * p > 0 else "sum"
            items += [Part(f"R{i}", "R", (src, mid), getattr(self, f"R{i}")),
                      Part(f"P{i}", "pot", (mid, "sum", "sum"), p, w, detail="multiturn",
                           note=f"{INPUTS[i - 1]} gain, rheostat")]
        items += [Part("Rf", "R", ("sum", "out"), self.Rf),
                  opamp_part("U1", "Xop", ("0", "sum", "out", "vcc", "vee"), self)]
        ports = tuple((f"in{i}", f"{INPUTS[i - 1]} in") for i in range(1, 5)) + (
            ("out", "summer out"), ("vcc", "+12 V"), ("vee", "-12 V"))
        return with_bench_parts(Board(self.name, ports, tuple(items),
                                      title="four-input summing amplifier (section 4.3.3)"), self, nulled=("U1",))

    def subckt(self) -> str:
        return self.board().subckt()

    def bench(self) -> Deck:
        v = self.test_v
        return Deck(
            title=f"{self.name}: four-input inverting summing amplifier, section 4.3.3",
            comments=("inputs in1..in4: alpha, alpha_dot, beta, beta_dot; design gains "
                      + ", ".join(f"{g:.5g}" for g in self.gains),),
            body=tuple(supplies() + [
                "VIN1 in1 0 DC 0 AC 1",
                "VIN2 in2 0 DC 0",
                "VIN3 in3 0 DC 0",
                "VIN4 in4 0 DC 0",
                f"X{self.name} in1 in2 in3 in4 out vcc vee {self.name}",
                self.subckt(),
                *self.models(),
            ]),
            analyses=tuple(DC(f"VIN{i}", -v, v, v / 10) for i in range(1, 5)) + (AC(1.0, 10e6, 20),),
        )
