"""Sizing the Wheatstone bridge's balance (R6-R8) so that it zeroes at a given angle (Appendix A.3)."""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass


from pendulab.circuits.validation import check_finite, check_fraction, check_positive


from pendulab.circuits.sizing.result import Sizing


def _positive_root(a: float, b: float, c: float) -> float:
    """The positive root of a x^2 + b x + c = 0 for a > 0 > c (the other root is negative), in the
    form that does not cancel: both loaded dividers below are such quadratics."""
    s = math.sqrt(b * b - 4.0 * a * c)
    return -2.0 * c / (b + s) if b >= 0 else (s - b) / (2.0 * a)

__all__ = ["bridge_balance_range", "size_bridge_balance", "bridge_output_v"]

# --------------------------------------------------------------------------------------------
# Wheatstone bridge balance, Appendix A.3
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Bridge:
    v_reg: float
    r_pot: float
    travel_deg: float
    r6: float
    r7: float
    r8: float
    load_a: float  # R9 + R12 [ohm]
    load_b: float  # R10 + R11 [ohm], with V_out = 0 at balance

    def v_a(self, beta_deg: float) -> float:
        """Loaded voltage at the beta-pot wiper [V]."""
        f = 0.5 + beta_deg / self.travel_deg
        rs = self.r_pot * f * (1 - f)
        return self.v_reg * f * self.load_a / (self.load_a + rs)

    def v_b(self, w: float) -> float:
        """Loaded voltage at the R8 wiper [V]; ``w`` measured from the R7 (ground) end."""
        total = self.r6 + self.r8 + self.r7
        r_lo = self.r7 + w * self.r8
        rs = r_lo * (total - r_lo) / total
        return self.v_reg * r_lo / total * self.load_b / (self.load_b + rs)

    def fraction_for_a(self, v: float) -> float:
        """The beta pot's wiper fraction f at which :meth:`v_a` is ``v`` [V]: the divider's
        v (la + Rp f (1 - f)) = V la f is the quadratic v Rp f^2 + (V la - v Rp) f - v la = 0."""
        if v <= 0.0:
            return 0.0
        return _positive_root(v * self.r_pot, self.v_reg * self.load_a - v * self.r_pot, -v * self.load_a)

    def w_for_b(self, v: float) -> float:
        """The R8 wiper setting w at which :meth:`v_b` is ``v`` [V]: with r = R7 + w R8 and T the
        three resistors' sum, v (T lb + r (T - r)) = V r lb is v r^2 + (V lb - v T) r - v T lb = 0."""
        total = self.r6 + self.r8 + self.r7
        if v <= 0.0:
            return -self.r7 / self.r8
        r = _positive_root(v, self.v_reg * self.load_b - v * total, -v * total * self.load_b)
        return (r - self.r7) / self.r8

    def beta_for(self, w: float) -> float:
        """Pot angle [deg] at which wiper setting ``w`` balances the bridge (nan if none)."""
        half = self.travel_deg / 2
        target = self.v_b(w)
        lo, hi = self.v_a(-half) - target, self.v_a(half) - target
        if lo * hi > 0:
            return math.nan
        if lo == 0 or hi == 0:
            return -half if lo == 0 else half
        return min(max((self.fraction_for_a(target) - 0.5) * self.travel_deg, -half), half)


def _bridge(v_reg, r_pot, travel_deg, R6, R7, R8, R9, R10, R11, R12) -> _Bridge:
    if None in (R9, R10, R11, R12):
        # the diff amp as built: R9 = R10 = 10.0 kOhm, R11 = R12 = 98.1 kOhm (Appendix A.3)
        R9 = 10.0e3 if R9 is None else R9
        R10 = 10.0e3 if R10 is None else R10
        R11 = 98.1e3 if R11 is None else R11
        R12 = 98.1e3 if R12 is None else R12
    return _Bridge(
        check_positive("v_reg", v_reg, "V"),
        check_positive("r_pot", r_pot, "ohm"),
        check_positive("travel_deg", travel_deg, "degrees"),
        check_positive("R6", R6, "ohm"),
        check_positive("R7", R7, "ohm"),
        check_positive("R8", R8, "ohm"),
        check_positive("R9", R9, "ohm") + check_positive("R12", R12, "ohm"),
        check_positive("R10", R10, "ohm") + check_positive("R11", R11, "ohm"),
    )


def bridge_balance_range(
    *, v_reg=4.94, r_pot=10e3, travel_deg=340.0, R6=470.0, R7=470.0, R8=1e3,
    R9=None, R10=None, R11=None, R12=None,
) -> tuple[float, float]:
    """The pot angles [deg] the balancing pot R8 can zero, at ``w = 0`` and ``w = 1``.

    Arguments as for :func:`size_bridge_balance`.

    Examples
    --------
    >>> lo, hi = bridge_balance_range()
    >>> round(lo, 1), round(hi, 1)
    (-86.5, 91.0)
    """
    bridge = _bridge(v_reg, r_pot, travel_deg, R6, R7, R8, R9, R10, R11, R12)
    return bridge.beta_for(0.0), bridge.beta_for(1.0)


def size_bridge_balance(
    beta0_deg: float = 0.0, *, v_reg=4.94, r_pot=10e3, travel_deg=340.0, R6=470.0, R7=470.0,
    R8=1e3, R9=None, R10=None, R11=None, R12=None,
) -> Sizing:
    """The balancing-pot setting that zeroes the Wheatstone bridge at pot angle ``beta0_deg``.

    The beta pot (``r_pot`` over ``travel_deg`` of electrical travel, Appendix A.3) spans
    ``v_reg`` and ground with its wiper at fraction ``0.5 + beta/travel``. The reference leg is
    ``v_reg -> R6 -> R8 (wiper w) -> R7 -> ground``. Each node is loaded by the differential
    amplifier: node a by R9 + R12 to ground, node b by R10 + R11 (V_out = 0 at balance). The
    wiper setting is solved exactly (root-find in w) so the loaded voltages are equal.

    Parameters
    ----------
    beta0_deg : float
        Pot angle [deg] to balance at, measured from the pot's mid-travel.
    v_reg : float
        Regulator voltage [V]; 4.94 V measured (eq. A.1).
    r_pot, travel_deg : float
        Beta pot resistance [ohm] and electrical travel [deg]: 10 kOhm over 340 deg (A.3).
    R6, R7, R8 : float
        Reference-leg resistors and the balancing pot [ohm]; by default the bridge as built,
        470 Ohm, 470 Ohm and a 1 kOhm pot (:class:`pendulab.circuits.bridge.Bridge`).
    R9, R10, R11, R12 : float or None
        Differential-amplifier resistors [ohm]; ``None``: as built, 10.0 kOhm and 98.1 kOhm
        (Appendix A.3).

    Returns
    -------
    Sizing
        Parts R6, R7, R8 [ohm] and ``R8_wiper``, the wiper fraction from the R7 end; target
        ``beta0_deg``, achieved = the angle that setting balances. No alternatives: w is
        continuous.

    Raises
    ------
    ValueError
        If ``beta0_deg`` lies outside the range R8 can balance (the message gives it).

    Examples
    --------
    >>> s = size_bridge_balance(0.0)
    >>> round(s.parts["R8_wiper"], 4)
    0.4823
    >>> size_bridge_balance(120.0)
    Traceback (most recent call last):
    ...
    ValueError: beta0_deg must lie in the balancing pot's range -86.5 to 91.0 deg, got 120
    """
    beta0 = check_finite("beta0_deg", beta0_deg, "degrees")
    bridge = _bridge(v_reg, r_pot, travel_deg, R6, R7, R8, R9, R10, R11, R12)
    return _size_bridge(beta0, bridge)


@functools.lru_cache(maxsize=128)
def _size_bridge(beta0: float, bridge: _Bridge) -> Sizing:
    lo, hi = bridge.beta_for(0.0), bridge.beta_for(1.0)
    if not (lo - 1e-9 <= beta0 <= hi + 1e-9):  # the range's ends to rounding
        raise ValueError(
            f"beta0_deg must lie in the balancing pot's range {lo:.1f} to {hi:.1f} deg, got {beta0:g}"
        )
    target = bridge.v_a(beta0)
    # v_b rises with w; at the ends of the range the root sits on a bound (to rounding)
    if bridge.v_b(0.0) >= target:
        w = 0.0
    elif bridge.v_b(1.0) <= target:
        w = 1.0
    else:
        w = bridge.w_for_b(target)
    w = check_fraction("w", min(max(w, 0.0), 1.0))
    return Sizing(
        "bridge_balance",
        {"beta0_deg": beta0},
        {"R6": bridge.r6, "R7": bridge.r7, "R8": bridge.r8, "R8_wiper": w},
        {"beta0_deg": bridge.beta_for(w)},
        {},
    )




def bridge_output_v(beta_deg: float, *, v_reg=4.94, r_pot=10e3, travel_deg=340.0, R6=470.0, R7=470.0, R8=1e3,
                    R8_wiper=0.5, R9=10e3, R10=10e3, R11=98.1e3, R12=98.1e3, buffered=False) -> float:
    """The bridge's diff-amp output [V] at pot angle ``beta_deg`` [deg], ideal op-amp (Appendix A.3).

    Each side as its Thevenin source: the beta pot's wiper (``r_pot f (1 - f)`` behind
    ``v_reg f``, f = 0.5 + beta/travel) in series with R9 into R12; the reference leg's wiper
    (``R8_wiper`` from the R7 end) in series with R10 into the inverting node, R11 the feedback.
    ``buffered``: voltage followers on both nodes, so neither is loaded.

    Examples
    --------
    >>> slope = bridge_output_v(0.5, R8_wiper=0.4823) - bridge_output_v(-0.5, R8_wiper=0.4823)
    >>> round(slope, 4)      # below K_bp K_b = 0.1425 V/deg: the diff amp loads the wiper
    0.1335
    """
    f = 0.5 + float(beta_deg) / travel_deg
    v_a, r_a = v_reg * f, r_pot * f * (1 - f)
    total = R6 + R8 + R7
    r_lo = R7 + R8_wiper * R8
    v_b, r_b = v_reg * r_lo / total, r_lo * (total - r_lo) / total
    if buffered:
        r_a = r_b = 0.0
    v_np = v_a * R12 / (r_a + R9 + R12)
    return v_np - R11 * (v_b - v_np) / (r_b + R10)
