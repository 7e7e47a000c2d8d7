"""IEC 60063 preferred-number series (E6 ... E192) and look-ups within a range of values.

The tables are the published values, not the formula ``round(10**(i/N))``: E24 keeps its
historical 2.7, 3.0, 3.3, 3.6, 3.9, 4.3, 4.7 and 8.2 (the formula gives 2.6, 2.9, 3.2, ...),
and E192 has 9.20 where the formula gives 9.19. E6/E12/E24 have two significant figures,
E48/E96/E192 three.

Values are built from the decimal digits (``float("976e2")``), so ``97.6e3`` in a series is the
same double a user types, and membership tests are exact.

Resistors may use E12, E24, E48, E96 (and E192); capacitors E6 and E12. The default ranges are
1 kOhm to 1 MOhm for resistors and 1 nF to 10 uF for capacitors.
"""
from __future__ import annotations

import bisect
import functools
import math

import numpy as np

from pendulab.circuits.validation import check_positive

__all__ = [
    "SERIES",
    "RESISTOR_SERIES",
    "CAPACITOR_SERIES",
    "DEFAULT_R_RANGE",
    "DEFAULT_C_RANGE",
    "check_series",
    "check_range",
    "series_step",
    "series_values",
    "nearest",
    "is_member",
]

# IEC 60063, as integers of the series' significant figures (two for E6..E24, three above).
_E24 = (10, 11, 12, 13, 15, 16, 18, 20, 22, 24, 27, 30, 33, 36, 39, 43, 47, 51, 56, 62, 68, 75, 82, 91)
_E192 = (
    100, 101, 102, 104, 105, 106, 107, 109, 110, 111, 113, 114, 115, 117, 118, 120,
    121, 123, 124, 126, 127, 129, 130, 132, 133, 135, 137, 138, 140, 142, 143, 145,
    147, 149, 150, 152, 154, 156, 158, 160, 162, 164, 165, 167, 169, 172, 174, 176,
    178, 180, 182, 184, 187, 189, 191, 193, 196, 198, 200, 203, 205, 208, 210, 213,
    215, 218, 221, 223, 226, 229, 232, 234, 237, 240, 243, 246, 249, 252, 255, 258,
    261, 264, 267, 271, 274, 277, 280, 284, 287, 291, 294, 298, 301, 305, 309, 312,
    316, 320, 324, 328, 332, 336, 340, 344, 348, 352, 357, 361, 365, 370, 374, 379,
    383, 388, 392, 397, 402, 407, 412, 417, 422, 427, 432, 437, 442, 448, 453, 459,
    464, 470, 475, 481, 487, 493, 499, 505, 511, 517, 523, 530, 536, 542, 549, 556,
    562, 569, 576, 583, 590, 597, 604, 612, 619, 626, 634, 642, 649, 657, 665, 673,
    681, 690, 698, 706, 715, 723, 732, 741, 750, 759, 768, 777, 787, 796, 806, 816,
    825, 835, 845, 856, 866, 876, 887, 898, 909, 920, 931, 942, 953, 965, 976, 988,
)
# Each series is every other value of the next finer one (E6 < E12 < E24; E48 < E96 < E192).
_DIGITS = {
    "E6": _E24[::4],
    "E12": _E24[::2],
    "E24": _E24,
    "E48": _E192[::4],
    "E96": _E192[::2],
    "E192": _E192,
}

#: Mantissas in [1, 10) of each series, e.g. ``SERIES["E12"][5] == 2.7``.
SERIES: dict[str, tuple[float, ...]] = {
    name: tuple(float(f"{d}e{1 - len(str(d))}") for d in digits) for name, digits in _DIGITS.items()
}
RESISTOR_SERIES = ("E12", "E24", "E48", "E96", "E192")
CAPACITOR_SERIES = ("E6", "E12")
DEFAULT_R_RANGE = (1e3, 1e6)  # [ohm]
MAX_RANGE_SPAN = 1e9  # a part range's hi / lo: nine decades (1 ohm to 1 Gohm)
DEFAULT_C_RANGE = (1e-9, 10e-6)  # [F]

_ALLOWED = {"resistor": RESISTOR_SERIES, "capacitor": CAPACITOR_SERIES, None: tuple(SERIES)}


def check_series(name: str, value, part: str | None = None) -> str:
    """Return the canonical series name (``"e96"`` -> ``"E96"``), or raise ValueError.

    Parameters
    ----------
    name : str
        Argument name for the message.
    value : str
        Series name, any case.
    part : {"resistor", "capacitor", None}
        Restrict to the series allowed for that kind of part; ``None`` allows every table.

    Examples
    --------
    >>> check_series("series", "e96", "resistor")
    'E96'
    >>> check_series("c_series", "E96", "capacitor")
    Traceback (most recent call last):
    ...
    ValueError: c_series must be a capacitor series, one of E6, E12; got 'E96'
    """
    allowed = _ALLOWED[part]
    canonical = value.upper() if isinstance(value, str) else value
    if canonical not in allowed:
        kind = f"a {part} series" if part else "an E-series"
        raise ValueError(f"{name} must be {kind}, one of {', '.join(allowed)}; got {value!r}")
    return canonical


def check_range(name: str, value, unit: str) -> tuple[float, float]:
    """Return ``(lo, hi)`` as floats with ``0 < lo <= hi``, or raise ValueError naming ``name``."""
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (lo, hi) in {unit}, got {value!r}") from None
    lo = check_positive(f"{name}[0]", lo, unit)
    hi = check_positive(f"{name}[1]", hi, unit)
    if lo > hi:
        raise ValueError(f"{name} must have lo <= hi, got ({lo:g}, {hi:g}) {unit}")
    if hi / lo > MAX_RANGE_SPAN:  # the search grids grow with the decades (and as their square)
        raise ValueError(f"{name} may span at most {math.log10(MAX_RANGE_SPAN):g} decades, got ({lo:g}, {hi:g}) {unit}")
    return lo, hi


def series_step(series: str) -> float:
    """Relative step between neighbours of a series, ``10**(1/N) - 1``.

    Examples
    --------
    >>> round(series_step("E96"), 5)
    0.02428
    """
    series = check_series("series", series)
    return 10.0 ** (1.0 / len(SERIES[series])) - 1.0


@functools.lru_cache(maxsize=256)
def _grid(series: str, lo: float, hi: float) -> np.ndarray:
    digits = _DIGITS[series]
    ndig = len(str(digits[0]))
    values = []
    # A hair of slack either side, so a range typed as 1e3 includes the double 1000.0 however
    # the bound was computed (1e-3 * 1e6 etc.).
    lo_s, hi_s = lo * (1 - 1e-12), hi * (1 + 1e-12)
    for decade in range(math.floor(math.log10(lo)) - 1, math.ceil(math.log10(hi)) + 1):
        for d in digits:
            v = float(f"{d}e{decade - ndig + 1}")
            if lo_s <= v <= hi_s:
                values.append(v)
    grid = np.array(sorted(values))
    grid.flags.writeable = False
    return grid


def _checked_grid(series: str, lo: float, hi: float, part: str | None) -> np.ndarray:
    series = check_series("series", series, part)
    lo, hi = check_range("range", (lo, hi), "SI units")
    grid = _grid(series, lo, hi)
    if grid.size == 0:
        raise ValueError(f"no {series} value lies in [{lo:g}, {hi:g}]")
    return grid


def series_values(series: str, lo: float, hi: float, part: str | None = None) -> tuple[float, ...]:
    """All values of ``series`` in ``[lo, hi]``, ascending.

    Parameters
    ----------
    series : str
        Series name (``"E6"`` ... ``"E192"``).
    lo, hi : float
        Inclusive bounds [SI units, e.g. ohm or F].
    part : {"resistor", "capacitor", None}
        Restrict the allowed series (see :func:`check_series`).

    Examples
    --------
    >>> series_values("E6", 1e3, 10e3)
    (1000.0, 1500.0, 2200.0, 3300.0, 4700.0, 6800.0, 10000.0)
    """
    return tuple(float(v) for v in _checked_grid(series, lo, hi, part))


def nearest(value: float, series: str, lo: float | None = None, hi: float | None = None) -> float:
    """The value of ``series`` nearest to ``value`` in ratio (log scale), within ``[lo, hi]``.

    ``lo`` and ``hi`` default to one decade either side of ``value``. A tie goes to the lower value.

    Examples
    --------
    >>> nearest(98.1e3, "E96")
    97600.0
    >>> nearest(1.289e6, "E96", 1e3, 1e6)
    1000000.0
    """
    value = check_positive("value", value)
    lo = value / 10 if lo is None else lo
    hi = value * 10 if hi is None else hi
    grid = _checked_grid(series, lo, hi, None)
    return float(grid[_nearest_index(grid, value)])


def _nearest_index(grid: np.ndarray, value: float) -> int:
    i = bisect.bisect_left(grid, value)
    if i == 0:
        return 0
    if i == len(grid):
        return len(grid) - 1
    below, above = grid[i - 1], grid[i]
    return i - 1 if value / below <= above / value else i


def is_member(value: float, series: str) -> bool:
    """True if ``value`` [SI] is a value of ``series`` in some decade.

    Examples
    --------
    >>> is_member(97.6e3, "E96"), is_member(98.1e3, "E96")
    (True, False)
    """
    series = check_series("series", series)
    v = check_positive("value", value)
    decade = math.floor(math.log10(v))
    grid = _grid(series, 10.0 ** (decade - 1), 10.0 ** (decade + 2))
    return bool(np.any(grid == v))
