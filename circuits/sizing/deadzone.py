"""Sizing the dead-zone compensator's offset divider (Appendix A.5)."""
from __future__ import annotations

import functools

import numpy as np

from pendulab.circuits import eseries
from pendulab.circuits.eseries import DEFAULT_R_RANGE, check_range, check_series
from pendulab.circuits.validation import check_finite, check_positive


from pendulab.circuits.sizing.result import Sizing
from pendulab.circuits.sizing.search import _bracket, _r_grid, _r_pref, _require_resolution, _select, _with_alternatives

# --------------------------------------------------------------------------------------------
# Dead-zone offset divider, Appendix A.5
# --------------------------------------------------------------------------------------------


def deadzone_offsets(
    r3: float, r4: float, r5: float, *, vs_high=10.5, vs_low=-10.5, v_pos_rail=12.0,
    v_neg_rail=-12.0, r_load=100e3,
) -> tuple[float, float]:
    """V_off [V] when V_s is high and when it is low, for divider resistors R3, R4, R5 [ohm].

    ``V_off = (V_s/R3 + V+/R4 + V-/R5) / (1/R3 + 1/R4 + 1/R5 + 1/r_load)`` (node equation; the
    summing stage's input resistor ``r_load`` goes to a virtual ground).

    Examples
    --------
    >>> hi, lo = deadzone_offsets(61.9e3, 13.7e3, 14.3e3)
    >>> round(hi, 3), round(lo, 3)
    (1.221, -0.786)
    """
    from pendulab.circuits.validation import check_finite, check_positive

    r3, r4, r5 = (check_positive(n, v, "ohm") for n, v in (("r3", r3), ("r4", r4), ("r5", r5)))
    r_load = check_positive("r_load", r_load, "ohm")
    vs_high, vs_low, v_pos_rail, v_neg_rail = (
        check_finite(n, v, "V") for n, v in (("vs_high", vs_high), ("vs_low", vs_low),
                                             ("v_pos_rail", v_pos_rail), ("v_neg_rail", v_neg_rail)))
    return _offsets(r3, r4, r5, vs_high, vs_low, v_pos_rail, v_neg_rail, r_load)


def _offsets(r3, r4, r5, vs_high, vs_low, v_pos_rail, v_neg_rail, r_load):
    """:func:`deadzone_offsets` unchecked, on arrays (the sizing search's grids)."""
    g3, g4, g5, gl = 1 / r3, 1 / r4, 1 / r5, 1 / r_load
    s = g3 + g4 + g5 + gl
    rails = v_pos_rail * g4 + v_neg_rail * g5
    return (vs_high * g3 + rails) / s, (vs_low * g3 + rails) / s


def size_deadzone_divider(
    v_off_pos: float = 1.20, v_off_neg: float = -0.80, vs_high: float = 10.5, vs_low: float = -10.5,
    v_pos_rail: float = 12.0, v_neg_rail: float = -12.0, r_load: float = 100e3,
    series: str = "E96", r_range=DEFAULT_R_RANGE,
) -> Sizing:
    """Size the dead-zone compensator's offset divider R3, R4, R5 (Appendix A.5).

    Node ``off`` connects through R3 to V_s (the comparator/inverter output, high or low),
    through R4 to the positive rail, through R5 to the negative rail, and through ``r_load`` to
    the next stage's virtual ground. Both offsets are met together: every R3, R4 pair of the
    series is tried with the R5 values around the ones that would hit each target, minimising
    the worst relative error.

    The thesis calibrated the circuit instead: a 10 kOhm pot in place of R4 + R5 set so that
    V_off = 0.2 V (midway) with V_s disconnected, then a 50 kOhm pot for R3 set for the
    offsets. That two-step procedure cannot hit both offsets in general: once R3 is connected
    the midpoint becomes ``0.2 V * (1 - w3)`` with ``w3 = G3 / S`` the share of R3 in the node's
    conductance, and R3 is the only knob left for the difference. For the thesis's figures
    ``w3 = 2.0 / 21 = 0.095``, so it gives +1.181 V / -0.819 V, 19 mV off each target (setting
    the first step to 0.2 V / (1 - w3) = 0.221 V instead would hit both). This calculator
    solves for both offsets at once.

    Parameters
    ----------
    v_off_pos : float
        V_off when V_s is high [V], positive; thesis 1.20 V (ten times the +0.12 V dead zone).
    v_off_neg : float
        V_off when V_s is low [V], negative; thesis -0.80 V.
    vs_high, vs_low : float
        Comparator output high and low [V]; thesis about +/-10.5 V.
    v_pos_rail, v_neg_rail : float
        Supply rails [V], +/-12 V.
    r_load : float
        Input resistor of the summing stage, to virtual ground [ohm].
    series : str
        Resistor series (E12 ... E192).
    r_range : (float, float)
        Allowed values [ohm], default 1 kOhm - 1 MOhm. The rails' currents through R4 and R5
        nearly cancel (their net sets the 0.2 V midpoint), so a divider much stiffer than
        ``r_load`` multiplies the series' rounding: at the thesis's pot scale (about 10 kOhm,
        ``r_range=(1e3, 100e3)``) E96 meets the offsets only to about 1.8 %, while the default
        range allows a divider near ``r_load``'s impedance that meets them to 0.06 %.

    Returns
    -------
    Sizing
        Parts R3, R4, R5 [ohm]; targets ``v_off_pos_v``, ``v_off_neg_v``.

    Raises
    ------
    ValueError
        If a voltage lies outside the rails, the offsets are out of order or differ by more than
        V_s swings, or no resistor triple in range meets them.

    Examples
    --------
    >>> s = size_deadzone_divider()
    >>> {k: s.parts[k] for k in ("R3", "R4", "R5")}
    {'R3': 768000.0, 'R4': 768000.0, 'R5': 931000.0}
    >>> s = size_deadzone_divider(r_range=(1e3, 100e3))
    >>> {k: s.parts[k] for k in ("R3", "R4", "R5")}, f"{s.worst_error:.1%}"
    ({'R3': 61900.0, 'R4': 13700.0, 'R5': 14300.0}, '1.8%')
    """
    vp = check_finite("v_pos_rail", v_pos_rail, "V")
    vn = check_finite("v_neg_rail", v_neg_rail, "V")
    if not vp > 0 > vn:
        raise ValueError(f"the rails must straddle 0 V (v_pos_rail > 0 > v_neg_rail), got {vp:g} and {vn:g} V")
    values = {}
    for name, v in (("v_off_pos", v_off_pos), ("v_off_neg", v_off_neg), ("vs_high", vs_high), ("vs_low", vs_low)):
        v = check_finite(name, v, "V")
        if not vn <= v <= vp:
            raise ValueError(f"{name} must lie within the rails [{vn:g}, {vp:g}] V, got {v:g}")
        values[name] = v
    hi, lo, vsh, vsl = values["v_off_pos"], values["v_off_neg"], values["vs_high"], values["vs_low"]
    if not hi > 0:
        raise ValueError(f"v_off_pos must be a positive offset in V, got {hi:g}")
    if not lo < 0:
        raise ValueError(f"v_off_neg must be a negative offset in V, got {lo:g}")
    if not vsh > vsl:
        raise ValueError(f"vs_high must exceed vs_low, got {vsh:g} and {vsl:g} V")
    # V_off(high) - V_off(low) = (vs_high - vs_low) G3/S with G3/S < 1 of the node's conductance.
    w3 = (hi - lo) / (vsh - vsl)
    if not w3 < 1:
        raise ValueError(
            f"the offsets differ by {hi - lo:g} V but V_s swings only {vsh - vsl:g} V: "
            f"v_off_pos - v_off_neg must be less than vs_high - vs_low"
        )
    # With G4, G5 > 0 the rest of the node is a weighted mean of the rails (and 0 V).
    rest = hi - vsh * w3
    if not vn * (1 - w3) < rest < vp * (1 - w3):
        raise ValueError(
            f"offsets {hi:g} V and {lo:g} V cannot be reached: the rails would have to supply "
            f"{rest / (1 - w3):g} V through R4 and R5, outside [{vn:g}, {vp:g}] V"
        )
    r_load = check_positive("r_load", r_load, "ohm")
    series = check_series("series", series, "resistor")
    return _size_deadzone(hi, lo, vsh, vsl, vp, vn, r_load, series, check_range("r_range", r_range, "ohm"))


@functools.lru_cache(maxsize=128)
def _size_deadzone(hi, lo, vsh, vsl, vp, vn, r_load, series, r_range) -> Sizing:
    grid = _r_grid(series, r_range)
    gl = 1 / r_load
    # The two targets leave a one-parameter family: R3 fixes the node's total conductance
    # S = G3 (vs_high - vs_low) / (v_off_pos - v_off_neg), and then G4 and G5 follow from
    # G4 + G5 = S - G3 - GL and vp G4 + vn G5 = v_off_pos S - vs_high G3. Each R3 of the series
    # is tried with the R4 values around its ideal ...
    g3_all = 1 / grid
    s_all = g3_all * (vsh - vsl) / (hi - lo)
    b = s_all - g3_all - gl
    a = hi * s_all - vsh * g3_all
    g4_ideal = (a - vn * b) / (vp - vn)
    ok = (g4_ideal > 0) & (b - g4_ideal > 0)
    if not ok.any():
        raise ValueError(
            f"no R3 in r_range [{r_range[0]:g}, {r_range[1]:g}] ohm leaves positive R4 and R5 "
            f"for offsets {hi:g} V and {lo:g} V with r_load = {r_load:g} ohm"
        )
    r4_idx = _bracket(grid, 1 / np.where(ok, g4_ideal, 1.0), 3)
    valid = np.repeat(ok, r4_idx.shape[1])
    r3 = np.repeat(grid, r4_idx.shape[1])
    r4 = grid[r4_idx.ravel()]
    g3, g4 = 1 / r3, 1 / r4
    # ... and, for each (R3, R4): the G5 that hits each target, V (S0 + G5) = N0 + vn G5, and
    # the G5 between them where the two relative errors are equal and opposite (the minimax
    # optimum: both offsets fall as G5 grows, so the worst error is unimodal in G5).
    s0 = g3 + g4 + gl
    n_hi, n_lo = vsh * g3 + vp * g4, vsl * g3 + vp * g4
    g5_hi = (n_hi - hi * s0) / (hi - vn)
    g5_lo = (n_lo - lo * s0) / (lo - vn)
    slope = (vn - hi) / hi + (vn - lo) / -lo
    g5_mid = -((n_hi - hi * s0) / hi + (n_lo - lo * s0) / -lo) / slope
    cands = []
    for g5, k in ((g5_hi, 1), (g5_lo, 1), (g5_mid, 2)):
        r5_ideal = 1 / np.where(g5 > 0, g5, 1 / grid[-1])
        cands.append(_bracket(grid, r5_ideal, k))
    r5_idx = np.concatenate(cands, axis=1)
    n = r5_idx.shape[1]
    r3, r4, valid = np.repeat(r3, n), np.repeat(r4, n), np.repeat(valid, n)
    r5 = grid[r5_idx.ravel()]
    v_hi, v_lo = _offsets(r3, r4, r5, vsh, vsl, vp, vn, r_load)
    achieved = np.column_stack([v_hi, v_lo])
    err = (achieved - np.array([hi, lo])) / np.array([hi, -lo])
    worst = np.where(valid, np.abs(err).max(axis=1), np.inf)
    picks = _select(worst, (err**2).sum(axis=1), _r_pref(r3, r4, r5), achieved)
    targets = {"v_off_pos_v": hi, "v_off_neg_v": lo}
    best = _with_alternatives([
        Sizing(
            "deadzone",
            targets,
            {"R3": r3[i], "R4": r4[i], "R5": r5[i]},
            dict(zip(targets, achieved[i])),
            {"R": series},
        )
        for i in picks
    ])
    # Small offsets need R4 and R5 nearly equal (their net current sets the midpoint), which a
    # coarse series cannot resolve.
    _require_resolution(best, eseries.series_step(series), series, "use a finer series or widen r_range")
    return best


