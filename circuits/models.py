"""Device models shared by the circuits: op-amps, the NPN transistor, the relay.

Each model renders its own ``.subckt``/``.model`` text. Op-amps are selectable per circuit:

``ideal``
    Open-loop gain 1e6 and no dynamics, zero output resistance; its output is clamped at the
    supply rails (by diodes on the gain node, as in the 741 model), so it still works as a
    comparator.
``ua741_ideal``
    A 741-class macromodel of our own: 2 MΩ input resistance, open-loop gain 2e5 with a single
    pole at 5 Hz (GBW ≈ 1 MHz), slew rate 0.5 V/µs (a transconductance that saturates into the
    compensation capacitor), and an output that saturates 1.5 V inside either rail — the
    ≈ ±10.5 V the thesis measured on ±12 V supplies (Appendix A.5).

Both are free of DC errors (no offset voltage, no bias currents): the teaching models, chosen by
name (``opamp = "ideal"`` or ``"ua741_ideal"`` in a configuration). Every circuit's default op-amp
is the real part, the datasheet 741 (``"ua741"``, :func:`pendulab.circuits.opamps.default_opamp`),
generated from its datasheet with its offsets, bias currents, swing against the load and current
limit (:mod:`pendulab.circuits.opamps`); one name means one part everywhere.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from pendulab.circuits.spice import fmt
from pendulab.circuits.validation import check_choice, check_name, check_positive

__all__ = ["OPAMP_MODELS", "OpAmp", "NPN", "Relay", "SUPPLY_V"]

SUPPLY_V = 12.0  # ±12 V bench supplies (Appendix A.1, A.5)

OPAMP_MODELS = ("ideal", "ua741_ideal")


@dataclass(frozen=True)
class OpAmp:
    """Op-amp model parameters [SI]. Pins: ``inp inn out vcc vee``."""

    model: str = "ua741_ideal"
    open_loop_gain: float = 2e5
    gbw_hz: float = 1e6
    slew_v_per_s: float = 0.5e6
    headroom_v: float = 1.5
    r_in_ohm: float = 2e6
    r_out_ohm: float = 75.0

    def __post_init__(self):
        check_choice("opamp model", self.model, OPAMP_MODELS)
        check_positive("open_loop_gain", self.open_loop_gain)
        check_positive("gbw_hz", self.gbw_hz, "Hz")
        check_positive("slew_v_per_s", self.slew_v_per_s, "V/s")
        check_positive("headroom_v", self.headroom_v, "volts")
        check_positive("r_in_ohm", self.r_in_ohm, "ohms")
        check_positive("r_out_ohm", self.r_out_ohm, "ohms")

    @property
    def subckt_name(self) -> str:
        return f"opamp_{self.model}"

    #: nothing to add on an instance line (no DC errors): as :attr:`DatasheetOpAmp.instance_params`
    instance_params = ""

    def subckt(self) -> str:
        if self.model == "ideal":
            # The same clamp structure as the 741 without its capacitor: a hard clip (min/max)
            # or a tanh leaves Newton no slope and the operating points of feedback circuits fail.
            return "\n".join([
                f".subckt {self.subckt_name} inp inn out vcc vee",
                "* ideal: gain 1e6, no dynamics, output clamped at the rails",
                "Bgm 0 n1 I = {max(min(V(inp,inn), 1), -1)}",
                "R1 n1 0 1e6",
                "Dhi n1 vcc dclamp",
                "Dlo vee n1 dclamp",
                ".model dclamp D(IS=1e-15 N=0.05)",
                "Eo out 0 n1 0 1",
                ".ends",
            ])
        # Gain stage: transconductance gm into R||C; gm*R = A0, 1/(2 pi R C) = GBW/A0,
        # the current limit I_max = slew*C sets the slew rate. Diodes clamp the internal node
        # (and so the output) `headroom_v` inside the rails without wind-up.
        r = 1e6
        gm = self.open_loop_gain / r
        c = self.open_loop_gain / (2 * math.pi * r * self.gbw_hz)
        imax = self.slew_v_per_s * c
        h = fmt(self.headroom_v)
        return "\n".join([
            f".subckt {self.subckt_name} inp inn out vcc vee",
            f"* 741-class: A0={fmt(self.open_loop_gain)}, GBW={fmt(self.gbw_hz)} Hz, "
            f"slew={fmt(self.slew_v_per_s)} V/s, swing {h} V inside the rails",
            f"Rin inp inn {fmt(self.r_in_ohm)}",
            f"Bgm 0 n1 I = {{max(min({fmt(gm)}*V(inp,inn), {fmt(imax)}), {fmt(-imax)})}}",
            f"R1 n1 0 {fmt(r)}",
            f"C1 n1 0 {fmt(c)}",
            f"Bhi hi 0 V = {{V(vcc)-{h}}}",
            f"Blo lo 0 V = {{V(vee)+{h}}}",
            "Dhi n1 hi dclamp",
            "Dlo lo n1 dclamp",
            ".model dclamp D(IS=1e-15 N=0.05)",
            "Eo o2 0 n1 0 1",
            f"Ro o2 out {fmt(self.r_out_ohm)}",
            ".ends",
        ])


@dataclass(frozen=True)
class NPN:
    """A small-signal NPN switching transistor (2N2222/2N3904 class)."""

    beta_f: float = 200.0
    i_s_a: float = 1e-14
    name: str = "qnpn"

    def __post_init__(self):
        check_name("NPN.name", self.name)
        check_positive("beta_f", self.beta_f)
        check_positive("i_s_a", self.i_s_a, "amperes")

    def model(self) -> str:
        return (f".model {self.name} NPN(IS={fmt(self.i_s_a)} BF={fmt(self.beta_f)} VAF=100 "
                "BR=4 RB=10 RC=1 CJE=20p CJC=8p TF=0.4n TR=50n)")


@dataclass(frozen=True)
class Relay:
    """A relay: coil (R, L) whose current, through a sensing source, drives a switch.

    Pins ``coil_p coil_n com no``: the normally-open contact closes when the coil current rises
    above ``pull_in_a`` and opens again when it falls below ``drop_out_a`` (hysteresis).
    A flyback diode across the coil is part of the model.
    """

    coil_ohm: float = 400.0
    coil_h: float = 0.1
    pull_in_a: float = 20e-3
    drop_out_a: float = 8e-3
    r_on_ohm: float = 0.05
    r_off_ohm: float = 1e9

    def __post_init__(self):
        for f in ("coil_ohm", "coil_h", "pull_in_a", "drop_out_a", "r_on_ohm", "r_off_ohm"):
            check_positive(f, getattr(self, f))
        if not self.drop_out_a < self.pull_in_a:
            raise ValueError(
                f"drop_out_a must be below pull_in_a, got {self.drop_out_a} >= {self.pull_in_a}")

    def subckt(self) -> str:
        # The switch works on the coil current in mA (1 V per mA from the CCVS).
        vt = (self.pull_in_a + self.drop_out_a) / 2 * 1e3
        vh = (self.pull_in_a - self.drop_out_a) / 2 * 1e3
        return "\n".join([
            ".subckt relay coil_p coil_n com no",
            f"* coil {fmt(self.coil_ohm)} ohm {fmt(self.coil_h)} H; pull-in {fmt(self.pull_in_a)} A, "
            f"drop-out {fmt(self.drop_out_a)} A",
            f"Rcoil coil_p c1 {fmt(self.coil_ohm)}",
            f"Lcoil c1 c2 {fmt(self.coil_h)}",
            "Vsense c2 coil_n 0",
            "Dfly coil_n coil_p dfly",
            ".model dfly D(IS=1e-14 N=1)",
            "Hsense ctl 0 Vsense 1000",
            "Rctl ctl 0 1meg",
            "S1 com no ctl 0 scontact",
            f".model scontact SW(VT={fmt(vt)} VH={fmt(vh)} RON={fmt(self.r_on_ohm)} ROFF={fmt(self.r_off_ohm)})",
            ".ends",
        ])
