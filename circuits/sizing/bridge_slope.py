"""Sizing the bridge and its differential amplifier for an overall slope in V/deg (Appendix A.3).

The bridge's slope is K_bp K_b only when nothing loads it: the diff amp's R9 sits behind the
pot's wiper resistance and R10 behind the reference leg's, so the slope the parts give
(:attr:`pendulab.circuits.bridge.Bridge.slope_v_per_deg`) is a few percent lower. This
calculator sizes R9..R12 for the slope itself, the loading included, and sets R8 to zero the
bridge at ``beta0_deg``.
"""
from __future__ import annotations

from pendulab.circuits.eseries import DEFAULT_R_RANGE, check_range, check_series
from pendulab.circuits.validation import check_finite, check_positive

from pendulab.circuits.sizing.bridge import bridge_output_v, size_bridge_balance
from pendulab.circuits.sizing.diffamp import size_diffamp
from pendulab.circuits.sizing.result import Sizing

__all__ = ["size_bridge_slope"]

_ITERATIONS = 6


def size_bridge_slope(slope_v_per_deg: float = 0.014529 * 9.81, *, beta0_deg: float = 0.0, v_reg=4.94,
                      r_pot=10e3, travel_deg=340.0, R6=470.0, R7=470.0, R8=1e3, series="E96",
                      r_range=DEFAULT_R_RANGE) -> Sizing:
    """The diff-amp resistors (R9 = R10, R11 = R12) and R8's setting for a bridge slope [V/deg].

    Parameters
    ----------
    slope_v_per_deg : float
        The wanted slope of the diff amp's output against beta [V/deg], positive; the thesis's
        K_bp K_b = 0.014529 V/deg x 9.81 = 0.1425 V/deg (Table 4.3).
    beta0_deg : float
        Pot angle at which R8 zeroes the bridge [deg].
    v_reg, r_pot, travel_deg : float
        Regulator [V], pot resistance [ohm] and electrical travel [deg] (4.94 V, 10 kOhm, 340 deg).
    R6, R7, R8 : float
        The reference leg [ohm], as built: 470, 470 and a 1 kOhm pot.
    series : str
        Resistor series of R9..R12.
    r_range : (float, float)
        Allowed resistor values [ohm].

    Returns
    -------
    Sizing
        Parts R6, R7, R8, R8_wiper (fraction from the R7 end), R9..R12; target and achieved
        ``slope_v_per_deg`` (achieved: from the parts with an ideal op-amp).

    Examples
    --------
    >>> s = size_bridge_slope(0.1425)
    >>> abs(s.errors["slope_v_per_deg"]) < 0.01
    True
    """
    slope = check_positive("slope_v_per_deg", slope_v_per_deg, "V/deg")
    beta0 = check_finite("beta0_deg", beta0_deg, "degrees")
    series = check_series("series", series, "resistor")
    r_range = check_range("r_range", r_range, "ohm")
    leg = dict(v_reg=check_positive("v_reg", v_reg, "V"), r_pot=check_positive("r_pot", r_pot, "ohm"),
               travel_deg=check_positive("travel_deg", travel_deg, "degrees"), R6=check_positive("R6", R6, "ohm"),
               R7=check_positive("R7", R7, "ohm"), R8=check_positive("R8", R8, "ohm"))

    def build(amp: Sizing) -> dict:
        """The bridge's parts with this diff amp, R8 re-zeroed at beta0, and their slope."""
        amp_parts = {k: amp.parts[k] for k in ("R9", "R10", "R11", "R12")}
        w = size_bridge_balance(beta0, **leg, **amp_parts).parts["R8_wiper"]
        parts = {**leg, "R8_wiper": w, **amp_parts}
        return {**parts, "slope": bridge_output_v(beta0 + 0.5, **parts) - bridge_output_v(beta0 - 0.5, **parts)}

    # the loading depends on R9..R12 (through R9 + R12 and R10): size for a gain, see the slope
    # the sized parts give, correct the gain, and keep the best candidate seen
    gain = slope / (leg["v_reg"] / leg["travel_deg"])
    seen = []
    for _ in range(_ITERATIONS):
        amp = size_diffamp(gain, series=series, r_range=r_range)
        primary = build(amp)
        seen += [primary] + [build(a) for a in amp.alternatives]
        gain *= slope / primary["slope"]
    best = min(seen, key=lambda b: (round(abs(b["slope"] / slope - 1), 9), abs(b["R10"] - 10e3)))
    parts = {k: best[k] for k in ("R6", "R7", "R8", "R8_wiper", "R9", "R10", "R11", "R12")}
    return Sizing("bridge_slope", {"slope_v_per_deg": slope}, parts,
                  {"slope_v_per_deg": best["slope"]}, {"R": series})
