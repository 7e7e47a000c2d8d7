"""The motor position controller used while mounting the pendulum (Appendix A.2, Figure A-2).

A high-gain PD controller around the motor, from the α pot and the tachometer: an inverting
summer whose output drives the servo amplifier::

    V_servo = -(Rf/R1 * V_pot + Rf/R2 * V_tach)

The thesis shows the circuit but gives no values; it says only that the gain is very high and that
it should be engaged within ±15° of α = 0. Sized here for the bare motor and clamp
(I = J + M_clamp R_clamp², Appendix B.1) as a second-order loop with natural frequency
``wn_rad_s`` = 50 rad/s and damping ratio 0.7 (:meth:`PositionController.from_targets`), which
holds α against the Coulomb friction T_f = 0.0306 N·m within T_f / (K_a K_m G_p K_p) ≈ 0.4°.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from pendulab.circuits.base import CircuitBase, part, supplies
from pendulab.circuits.board import Board, Comment, Part, opamp_part, with_bench_parts
from pendulab.circuits.models import OpAmp
from pendulab.circuits.opamps import DatasheetOpAmp, default_opamp
from pendulab.circuits.spice import AC, DC, Deck

__all__ = ["PositionController", "RIG"]

#: Motor-side constants the sizing uses (Table 4.1 and thesis_init.m, Appendix B.1); a test
#: checks they equal pendulab.cosim.plant.params.THESIS_RIG's.
RIG = dict(
    inertia_kg_m2=9.97e-4 + 0.2106 * 0.0375 ** 2,  # I = J + M_clamp R_clamp^2, Appendix B.1
    ka_a_per_v=1.9368,      # servo amplifier, Table 4.1
    km_nm_per_a=0.1697,     # torque constant, Table 4.1
    kp_v_per_rad=0.2504,    # alpha pot, Table 4.1
    kt_v_per_rad_s=0.0286,  # tachometer, Table 4.1
)


@dataclass(frozen=True)
class PositionController(CircuitBase):
    """PD position controller; parts in ohms."""

    R1: float = part(10e3, "ohms", "proportional gain Gp = Rf/R1 for wn = 50 rad/s")
    R2: float = part(40.2e3, "ohms", "derivative gain Gd = Rf/R2 for zeta = 0.7")
    Rf: float = part(392e3, "ohms", "feedback")
    opamp: OpAmp | DatasheetOpAmp = field(default_factory=default_opamp)
    name: str = "position_controller"
    test_v: float = part(0.1, "volts")

    @staticmethod
    def required_gains(wn_rad_s: float = 50.0, zeta: float = 0.7, **rig) -> tuple[float, float]:
        """(Gp, Gd) [V/V] for a loop I α'' = -Ka Km (Gp Kp α + Gd Kt α')."""
        r = {**RIG, **rig}
        k = r["ka_a_per_v"] * r["km_nm_per_a"]
        gp = r["inertia_kg_m2"] * wn_rad_s ** 2 / (k * r["kp_v_per_rad"])
        gd = 2 * zeta * wn_rad_s * r["inertia_kg_m2"] / (k * r["kt_v_per_rad_s"])
        return gp, gd

    @classmethod
    def from_targets(cls, wn_rad_s: float = 50.0, zeta: float = 0.7, r1=10e3, series="E96", **kw):
        """Size Rf and R2 for the loop's ``wn_rad_s`` [rad/s] and ``zeta`` with R1 fixed."""
        from pendulab.circuits.eseries import nearest
        from pendulab.circuits.validation import check_positive

        wn_rad_s = check_positive("wn_rad_s", wn_rad_s, "rad/s")
        zeta = check_positive("zeta", zeta)
        r1 = check_positive("r1", r1, "ohm")
        gp, gd = cls.required_gains(wn_rad_s, zeta)
        rf = nearest(gp * r1, series)
        r2 = nearest(rf / gd, series)
        return cls(R1=r1, R2=r2, Rf=rf, **kw)

    @property
    def gains(self) -> tuple[float, float]:
        """(Gp, Gd) from the parts [V/V], as magnitudes of the inverting gains."""
        return self.Rf / self.R1, self.Rf / self.R2

    def loop(self) -> tuple[float, float]:
        """(wn [rad/s], zeta) of the mounting loop these gains give on the bare motor."""
        gp, gd = self.gains
        k = RIG["ka_a_per_v"] * RIG["km_nm_per_a"]
        wn = math.sqrt(k * gp * RIG["kp_v_per_rad"] / RIG["inertia_kg_m2"])
        return wn, k * gd * RIG["kt_v_per_rad_s"] / (2 * wn * RIG["inertia_kg_m2"])

    def board(self) -> Board:
        """The parts as built (:mod:`pendulab.circuits.board`); the subcircuit is rendered from it."""
        return with_bench_parts(Board(self.name, (("in1", "alpha pot in"), ("in2", "tachometer in"),
                                                  ("out", "servo amplifier input"), ("vcc", "+12 V"),
                                                  ("vee", "-12 V")), (
            Comment("in1: alpha pot, in2: tachometer; out: servo amplifier input"),
            Part("R1", "R", ("in1", "sum"), self.R1),
            Part("R2", "R", ("in2", "sum"), self.R2),
            Part("Rf", "R", ("sum", "out"), self.Rf),
            opamp_part("U1", "Xop", ("0", "sum", "out", "vcc", "vee"), self),
        ), title="PD position controller for mounting (Appendix A.2, Figure A-2)"), self)

    def subckt(self) -> str:
        return self.board().subckt()

    def bench(self) -> Deck:
        v = self.test_v
        gp, gd = self.gains
        return Deck(
            title=f"{self.name}: PD position controller for mounting, Appendix A.2",
            comments=(f"design gains Gp = {gp:.4g}, Gd = {gd:.4g} (inverting)",),
            body=tuple(supplies() + [
                "VIN1 in1 0 DC 0 AC 1",
                "VIN2 in2 0 DC 0",
                f"X{self.name} in1 in2 out vcc vee {self.name}",
                self.subckt(),
                *self.models(),
            ]),
            analyses=(DC("VIN1", -v, v, v / 10), DC("VIN2", -v, v, v / 10), AC(1.0, 10e6, 20)),
        )
