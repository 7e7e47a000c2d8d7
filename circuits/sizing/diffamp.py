"""Sizing the bridge's differential amplifier for a gain (Appendix A.3, eq. A.2)."""
from __future__ import annotations

import functools
import math

import numpy as np

from pendulab.circuits import eseries
from pendulab.circuits.eseries import DEFAULT_R_RANGE, check_range, check_series
from pendulab.circuits.validation import check_positive


from pendulab.circuits.sizing.result import Sizing
from pendulab.circuits.sizing.search import _bracket, _r_grid, _r_pref, _require_resolution, _select, _with_alternatives

# --------------------------------------------------------------------------------------------
# Differential amplifier, Appendix A.3
# --------------------------------------------------------------------------------------------


def size_diffamp(gain: float = 9.81, series: str = "E96", r_range=DEFAULT_R_RANGE) -> Sizing:
    """Size the bridge's differential amplifier, ``V_out = R11/R10 (Va - Vb)`` (eq. A.2).

    R9 = R10 and R12 = R11, so the one ratio sets the gain and the common-mode rejection.

    Parameters
    ----------
    gain : float
        Wanted differential gain R11/R10 [V/V], positive (swap the inputs for a negative one).
        The thesis designed 9.81 with R10 = 10.0 kOhm, R11 = 98.1 kOhm (Appendix A.3).
    series : str
        Resistor series (E12, E24, E48, E96, E192).
    r_range : (float, float)
        Allowed resistor values [ohm], default 1 kOhm to 1 MOhm.

    Returns
    -------
    Sizing
        Parts R9, R10, R11, R12 [ohm]; target ``gain_v_per_v``.

    Raises
    ------
    ValueError
        If the gain is not positive, or the ratio of two allowed values cannot reach it.

    Examples
    --------
    >>> s = size_diffamp(9.81, series="E24")
    >>> s.parts["R10"], s.parts["R11"], round(s.achieved["gain_v_per_v"], 4)
    (10000.0, 100000.0, 10.0)
    """
    gain = check_positive("gain", gain, "V/V")
    series = check_series("series", series, "resistor")
    return _size_diffamp(gain, series, check_range("r_range", r_range, "ohm"))


@functools.lru_cache(maxsize=128)
def _size_diffamp(gain: float, series: str, r_range: tuple[float, float]) -> Sizing:
    grid = _r_grid(series, r_range)
    half = math.sqrt(1 + eseries.series_step(series))
    lo_ratio, hi_ratio = grid[0] / grid[-1], grid[-1] / grid[0]
    if not lo_ratio / half <= gain <= hi_ratio * half:
        raise ValueError(
            f"gain {gain:g} is out of reach: with {series} resistors in [{r_range[0]:g}, "
            f"{r_range[1]:g}] ohm the ratio R11/R10 spans {lo_ratio:.4g} to {hi_ratio:.4g}"
        )
    r10 = np.repeat(grid, 4)
    r11 = grid[_bracket(grid, grid * gain, 2)].ravel()
    achieved = r11 / r10
    err = np.abs(achieved / gain - 1)
    picks = _select(err, err**2, _r_pref(r10), achieved[:, None])
    best = _with_alternatives([
        Sizing(
            "diffamp",
            {"gain_v_per_v": gain},
            {"R9": r10[i], "R10": r10[i], "R11": r11[i], "R12": r11[i]},
            {"gain_v_per_v": achieved[i]},
            {"R": series},
        )
        for i in picks
    ])
    _require_resolution(best, eseries.series_step(series), series, "widen r_range")
    return best


