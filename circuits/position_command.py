"""The cascade's position-command summing stage (section 6.2, eq. 6.1; ``pendulab balance``).

Section 6.2 suggests controlling the base's position instead of its torque: the position
servo of Appendix A.2 (:class:`pendulab.circuits.position_controller.PositionController`, the alpha pot
and the tachometer) becomes the inner loop, and the pendulum loop commands the base's position.
This stage forms that command from the pendulum's signals, the bridge's beta and the
differentiator's beta_dot, as a two-input inverting summer::

    V_c = -(s1 * Rf/R1 * V_beta + s2 * Rf/R2 * V_beta_dot)

(s_i = -1 through a unity inverter, for a positive gain). V_c enters the position controller's
summing node through ``R_cmd``, equal to the controller's R1, so that the servo input becomes
-(Gp (V_alpha + V_c) + Gd V_tach): alpha is driven to the command -V_c / K_p.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from pendulab.circuits.base import CircuitBase, part, supplies
from pendulab.circuits.board import Board, Comment, Part, opamp_part, with_bench_parts
from pendulab.circuits.models import OpAmp
from pendulab.circuits.opamps import DatasheetOpAmp, default_opamp
from pendulab.circuits.spice import AC, DC, Deck, fmt

__all__ = ["PositionCommand", "COMMAND_INPUTS"]

COMMAND_INPUTS = ("beta", "beta_dot")


@dataclass(frozen=True)
class PositionCommand(CircuitBase):
    """Two-input inverting summer for the base-position command; parts in ohms."""

    Rf: float = part(100e3, "ohms", "feedback resistor")
    R1: float = part(100e3, "ohms", "beta gain Rf/R1")
    R2: float = part(1e6, "ohms", "beta_dot gain Rf/R2")
    invert1: bool = False
    invert2: bool = False
    R_inv: float = part(10e3, "ohms", "unity inverters on inverted inputs")
    R_cmd: float = part(10e3, "ohms", "into the position controller's summing node (= its R1)")
    opamp: OpAmp | DatasheetOpAmp = field(default_factory=default_opamp)
    name: str = "position_command"
    test_v: float = part(0.1, "volts")

    def _check(self):
        for i in (1, 2):
            v = getattr(self, f"invert{i}")
            if not isinstance(v, bool):
                raise ValueError(f"invert{i} must be True or False, got {v!r}")

    @classmethod
    def from_gains(cls, gains=(-1.0, -0.1), rf=100e3, series="E96", r_range=(1e3, 10e6), **kw):
        """Size R1, R2 for ``gains`` [V/V, order beta, beta_dot, sign included]."""
        from pendulab.circuits.sizing.balance import size_position_command

        s = size_position_command(tuple(gains), rf=rf, series=series, r_range=r_range)
        p = s.parts
        fields = {"Rf": p["Rf"], "invert1": bool(p["invert1"]), "invert2": bool(p["invert2"])}
        for i in (1, 2):
            if f"R{i}" in p:
                fields[f"R{i}"] = p[f"R{i}"]
        return cls(**fields, **kw)

    @property
    def gains(self) -> tuple[float, float]:
        """Design gains from the parts [V/V]."""
        return tuple((1 if getattr(self, f"invert{i}") else -1) * self.Rf / getattr(self, f"R{i}")
                     for i in (1, 2))

    def board(self) -> Board:
        """The parts as built (:mod:`pendulab.circuits.board`); U1 sums, U2... invert."""
        items, n_inv = [], 0
        for i in (1, 2):
            src = f"in{i}"
            if getattr(self, f"invert{i}"):
                n_inv += 1
                items += [Comment(f"input {i} ({COMMAND_INPUTS[i - 1]}) through a unity inverter"),
                          Part(f"Ri{i}a", "R", (f"in{i}", f"ni{i}"), self.R_inv),
                          Part(f"Ri{i}b", "R", (f"ni{i}", f"inv{i}"), self.R_inv),
                          opamp_part(f"U{1 + n_inv}", f"Xinv{i}", ("0", f"ni{i}", f"inv{i}", "vcc", "vee"), self)]
                src = f"inv{i}"
            items.append(Part(f"R{i}", "R", (src, "sum"), getattr(self, f"R{i}")))
        items += [Part("Rf", "R", ("sum", "out"), self.Rf),
                  opamp_part("U1", "Xop", ("0", "sum", "out", "vcc", "vee"), self)]
        ports = (("in1", "beta in"), ("in2", "beta_dot in"), ("out", "position command out"), ("vcc", "+12 V"),
                 ("vee", "-12 V"))
        return with_bench_parts(Board(self.name, ports, tuple(items),
                                      title="position-command summer of the cascade (section 6.2)"), self)

    def subckt(self) -> str:
        return self.board().subckt()

    def bench(self) -> Deck:
        v = self.test_v
        g1, g2 = self.gains
        return Deck(
            title=f"{self.name}: position-command summing stage of the cascade, section 6.2",
            comments=(f"inputs in1 beta, in2 beta_dot; design gains {g1:.5g}, {g2:.5g}; "
                      f"R_cmd = {fmt(self.R_cmd)} ohm into the position controller's summing node",),
            body=tuple(supplies() + [
                "VIN1 in1 0 DC 0 AC 1",
                "VIN2 in2 0 DC 0",
                f"X{self.name} in1 in2 out vcc vee {self.name}",
                self.subckt(),
                *self.models(),
            ]),
            analyses=(DC("VIN1", -v, v, v / 10), DC("VIN2", -v, v, v / 10), AC(1.0, 10e6, 20)),
        )
