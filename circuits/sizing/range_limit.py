"""Sizing the range limit's reference dividers for a trip angle (Appendix A.1)."""
from __future__ import annotations

import functools
import math

import numpy as np

from pendulab.circuits import eseries
from pendulab.circuits.eseries import DEFAULT_R_RANGE, check_range, check_series
from pendulab.circuits.validation import check_positive


from pendulab.circuits.sizing.result import Sizing
from pendulab.circuits.sizing.search import _bracket, _r_grid, _r_pref, _select, _with_alternatives

# --------------------------------------------------------------------------------------------
# Range-limit reference dividers, Appendix A.1
# --------------------------------------------------------------------------------------------


def size_range_reference(
    angle_limit_deg: float = 45.0, pot_gain_v_per_rad: float = 0.2584, amp_gain: float = 10.0,
    v_supply: float = 12.0, series: str = "E96", v_out_max: float = 10.5, r_range=DEFAULT_R_RANGE,
) -> Sizing:
    """Size the range-limit comparators' reference dividers (Appendix A.1).

    The motor angle, amplified, is compared with ``V_ref = pot_gain * amp_gain * angle``: a
    divider Rtop (from +supply) over Rbot (to ground) for the positive limit, and its mirror from
    the negative supply for the negative one (the same values, so one search serves both).

    Parameters
    ----------
    angle_limit_deg : float
        Trip angle [deg], in (0, 180); thesis about 45 deg.
    pot_gain_v_per_rad : float
        Motor-angle pot gain [V/rad]; 0.2584 V/rad in A.1 (Table 4.1 lists K_p = 0.2504 V/rad).
    amp_gain : float
        Gain of the amplifier ahead of the comparators [V/V]; thesis 10.
    v_supply : float
        Magnitude of the supplies the dividers hang from [V], +/-12 V.
    series : str
        Resistor series (E12 ... E192).
    v_out_max : float
        Op-amp output swing [V]: the amplified angle can go no further, so neither can V_ref.
    r_range : (float, float)
        Allowed values [ohm], default 1 kOhm - 1 MOhm.

    Returns
    -------
    Sizing
        Parts Rtop, Rbot [ohm] of the positive divider (the negative one, from the negative
        supply, uses the same two values); targets ``v_ref_pos_v``,
        ``v_ref_neg_v``, ``trip_pos_deg``, ``trip_neg_deg``.

    Raises
    ------
    ValueError
        If the reference would reach the supply or exceed the op-amp's output swing.

    Examples
    --------
    >>> s = size_range_reference()
    >>> round(s.targets["v_ref_pos_v"], 4), s.parts["Rtop"], s.parts["Rbot"]
    (2.0295, 13700.0, 2800.0)
    """
    angle = check_positive("angle_limit_deg", angle_limit_deg, "degrees")
    if not angle < 180:
        raise ValueError(f"angle_limit_deg must be below 180 degrees, got {angle:g}")
    kp = check_positive("pot_gain_v_per_rad", pot_gain_v_per_rad, "V/rad")
    ka = check_positive("amp_gain", amp_gain, "V/V")
    vsup = check_positive("v_supply", v_supply, "V")
    vmax = check_positive("v_out_max", v_out_max, "V")
    v_ref = kp * ka * math.radians(angle)
    if not v_ref < vsup:
        raise ValueError(
            f"the reference {v_ref:.4g} V for {angle:g} deg would reach the {vsup:g} V supply: "
            f"lower angle_limit_deg, pot_gain_v_per_rad or amp_gain"
        )
    if not v_ref <= vmax:
        raise ValueError(
            f"the reference {v_ref:.4g} V for {angle:g} deg exceeds the op-amp output swing of "
            f"+/-{vmax:g} V: the amplified angle could never trip the comparator"
        )
    series = check_series("series", series, "resistor")
    return _size_range_reference(v_ref, vsup, angle, series, check_range("r_range", r_range, "ohm"))


@functools.lru_cache(maxsize=128)
def _size_range_reference(v_ref, vsup, angle, series, r_range) -> Sizing:
    grid = _r_grid(series, r_range)
    ratio = v_ref / vsup
    top = np.repeat(grid, 4)
    bot = grid[_bracket(grid, grid * ratio / (1 - ratio), 2)].ravel()
    v = vsup * bot / (top + bot)
    err = np.abs(v / v_ref - 1)
    bad = (grid * ratio / (1 - ratio) > grid[-1] * 1.5).repeat(4) | (grid * ratio / (1 - ratio) < grid[0] / 1.5).repeat(4)
    err = np.where(bad, np.inf, err)
    if not np.isfinite(err).any() or err.min() > eseries.series_step(series):
        raise ValueError(
            f"no {series} divider in [{r_range[0]:g}, {r_range[1]:g}] ohm gives {v_ref:.4g} V "
            f"from {vsup:g} V (ratio {ratio:.4g})"
        )
    picks = _select(err, err**2, _r_pref(top, bot), v[:, None])
    targets = {"v_ref_pos_v": v_ref, "v_ref_neg_v": -v_ref, "trip_pos_deg": angle, "trip_neg_deg": -angle}
    out = []
    for i in picks:
        scale = v[i] / v_ref
        out.append(Sizing(
            "range_reference",
            targets,
            {"Rtop": top[i], "Rbot": bot[i]},
            {"v_ref_pos_v": v[i], "v_ref_neg_v": -v[i], "trip_pos_deg": angle * scale,
             "trip_neg_deg": -angle * scale},
            {"R": series},
        ))
    return _with_alternatives(out)


