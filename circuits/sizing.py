"""Sizing calculators: targets in, preferred-value parts out, with the error achieved.

Each calculator takes the figures a circuit of Appendix A must meet, searches the allowed
preferred-number values (:mod:`circuits.eseries`) and returns a :class:`Sizing`: the parts, what
they achieve, the relative error on each target, and a ranked list of alternatives (best first,
each achieving something different from the others). Infeasible targets raise ValueError saying
why.

:data:`THESIS_TARGETS` holds each calculator's thesis targets, so a circuit takes its default
parts as ``size_differentiator(**THESIS_TARGETS["differentiator"])`` (or
``thesis_sizing("differentiator")``); every calculator's defaults are those same targets. Results
are cached (``functools.lru_cache``) and immutable, so that call is cheap and always the same.

Ranking: the worst relative error first, then the sum of squared errors, then a preference for
resistors near 10 kOhm (a comfortable impedance for 741-class op-amps, and the thesis's own
choice in A.3) so that equally good solutions in different decades resolve the same way.
"""
from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

import numpy as np
from scipy.optimize import brentq

from . import eseries
from .eseries import DEFAULT_C_RANGE, DEFAULT_R_RANGE, check_range, check_series
from .validation import check_finite, check_fraction, check_positive

__all__ = [
    "Sizing",
    "SCHEMA_VERSION",
    "N_ALTERNATIVES",
    "THESIS_TARGETS",
    "SUMMER_GAINS_B0",
    "CALCULATORS",
    "thesis_sizing",
    "size_diffamp",
    "size_bridge_balance",
    "bridge_balance_range",
    "size_differentiator",
    "size_summer",
    "size_deadzone_divider",
    "deadzone_offsets",
    "size_range_reference",
]

SCHEMA_VERSION = 1
N_ALTERNATIVES = 5
_PREFERRED_R = 10e3  # [ohm] tie-break: prefer resistors near this
_TIE = 9  # relative errors equal to this many decimals are a tie


def _frozen(mapping) -> Mapping:
    return MappingProxyType(dict(mapping))


def _rel_error(achieved: float, target: float) -> float:
    # A zero target (a balance angle of 0 deg, an open summer input) has no relative error:
    # the absolute difference stands in for it.
    if target == 0:
        return achieved - target
    return (achieved - target) / abs(target)


# --------------------------------------------------------------------------------------------
# The result type
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Sizing:
    """Parts sized for a set of targets, what they achieve, and ranked alternatives.

    Parameters
    ----------
    kind : str
        Calculator that made it (``"diffamp"``, ``"differentiator"``, ...).
    targets : mapping of str to float
        Wanted figures, SI, the unit in each name (``w1_rad_s``, ``v_off_pos_v``).
    parts : mapping of str to float
        Part values, SI: resistors [ohm] (``R1``, ``P1`` for a pot), capacitors [F],
        wiper settings ``w*`` as a fraction in [0, 1], flags (``invert1``) as 0 or 1.
    achieved : mapping of str to float
        The figures the parts give, same keys as ``targets``.
    series : mapping of str to str
        Series used per part family, e.g. ``{"R": "E96", "C": "E12"}``.
    alternatives : tuple of Sizing
        Further candidates, best first, each achieving different figures (no nested
        alternatives).
    errors : mapping of str to float
        Relative error ``(achieved - target) / |target|`` per target (the plain difference
        where a target is 0); computed.

    Examples
    --------
    >>> s = size_diffamp(9.81)
    >>> s.parts["R10"], s.parts["R11"]
    (10700.0, 105000.0)
    >>> f"{s.worst_error:.2%}"
    '0.03%'
    """

    kind: str
    targets: Mapping[str, float]
    parts: Mapping[str, float]
    achieved: Mapping[str, float]
    series: Mapping[str, str]
    alternatives: tuple = ()
    errors: Mapping[str, float] = field(init=False)

    def __post_init__(self):
        if set(self.targets) != set(self.achieved):
            raise ValueError(
                f"achieved must have the keys of targets ({', '.join(self.targets)}), "
                f"got {', '.join(self.achieved)}"
            )
        # Plain floats (not numpy scalars) so results print, compare and serialise simply.
        for name in ("targets", "parts", "achieved"):
            values = {k: float(v) for k, v in getattr(self, name).items()}
            object.__setattr__(self, name, _frozen(values))
        object.__setattr__(self, "series", _frozen(self.series))
        object.__setattr__(self, "alternatives", tuple(self.alternatives))
        errors = {k: _rel_error(self.achieved[k], t) for k, t in self.targets.items()}
        object.__setattr__(self, "errors", _frozen(errors))

    def __reduce__(self):  # mappingproxy does not pickle; rebuild from plain dicts
        return (
            Sizing,
            (self.kind, dict(self.targets), dict(self.parts), dict(self.achieved),
             dict(self.series), self.alternatives),
        )

    @property
    def worst_error(self) -> float:
        """Largest absolute relative error over the targets."""
        return max((abs(e) for e in self.errors.values()), default=0.0)

    def to_dict(self) -> dict:
        """JSON-ready form, with ``schema_version``; alternatives without their own alternatives."""
        out = {
            "schema_version": SCHEMA_VERSION,
            "kind": self.kind,
            "targets": dict(self.targets),
            "parts": dict(self.parts),
            "achieved": dict(self.achieved),
            "errors": dict(self.errors),
            "worst_error": self.worst_error,
            "series": dict(self.series),
        }
        out["alternatives"] = [
            {k: v for k, v in alt.to_dict().items() if k not in ("alternatives", "schema_version")}
            for alt in self.alternatives
        ]
        return out

    def to_text(self) -> str:
        """A plain-text table: parts; target, achieved, error; then the ranked alternatives."""
        series = ", ".join(f"{k}: {v}" for k, v in self.series.items())
        lines = [f"{self.kind} sizing ({series})" if series else f"{self.kind} sizing", ""]
        lines.append(f"  {'part':<10} {'value':>14}")
        for name, value in self.parts.items():
            lines.append(f"  {name:<10} {_fmt_part(name, value):>14}")
        lines.append("")
        lines.append(f"  {'target':<18} {'wanted':>12} {'achieved':>12} {'error':>9}")
        for name, target in self.targets.items():
            lines.append(
                f"  {name:<18} {target:>12.6g} {self.achieved[name]:>12.6g} "
                f"{100 * self.errors[name]:>+8.3f}%"
            )
        lines.append(f"  worst error {100 * self.worst_error:.3f} %")
        if self.alternatives:
            lines.append("")
            lines.append("alternatives (best first):")
            for i, alt in enumerate(self.alternatives, 1):
                parts = " ".join(f"{k}={_fmt_part(k, v, short=True)}" for k, v in alt.parts.items())
                lines.append(f"  {i}. worst {100 * alt.worst_error:.3f} %  {parts}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.to_text()


_PREFIXES = ((1e6, "M"), (1e3, "k"), (1.0, ""), (1e-3, "m"), (1e-6, "u"), (1e-9, "n"), (1e-12, "p"))


def _eng(value: float) -> str:
    for scale, prefix in _PREFIXES:
        if abs(value) >= scale * 0.9995:
            return f"{value / scale:.4g}{prefix}"
    return f"{value:.4g}"


def _fmt_part(name: str, value: float, short: bool = False) -> str:
    if name.startswith(("R", "P")):
        return _eng(value) + ("" if short else " ohm")
    if name.startswith("C"):
        return _eng(value) + ("F" if short else " F")
    if name.startswith("invert"):
        return str(int(value))
    return f"{value:.4f}"


# --------------------------------------------------------------------------------------------
# Search helpers
# --------------------------------------------------------------------------------------------


def _r_grid(series: str, r_range, name: str = "r_range") -> np.ndarray:
    lo, hi = check_range(name, r_range, "ohm")
    grid = eseries._grid(series, lo, hi)
    if grid.size == 0:
        raise ValueError(f"{name} ({lo:g}, {hi:g}) ohm holds no {series} value")
    return grid


def _c_grid(series: str, c_range) -> np.ndarray:
    lo, hi = check_range("c_range", c_range, "F")
    grid = eseries._grid(series, lo, hi)
    if grid.size == 0:
        raise ValueError(f"c_range ({lo:g}, {hi:g}) F holds no {series} value")
    return grid


def _bracket(grid: np.ndarray, ideal: np.ndarray, k: int = 1) -> np.ndarray:
    """Indices of the ``k`` grid values at or below and ``k`` above each ideal, shape (n, 2k)."""
    i = np.searchsorted(grid, ideal, side="right")
    offsets = np.arange(-k, k)
    return np.clip(i[..., None] + offsets, 0, grid.size - 1)


def _r_pref(*resistors: np.ndarray) -> np.ndarray:
    return sum(np.abs(np.log10(r / _PREFERRED_R)) for r in resistors)


def _select(worst: np.ndarray, sumsq: np.ndarray, pref: np.ndarray, achieved: np.ndarray) -> list[int]:
    """Indices of the best candidate and up to N_ALTERNATIVES more, each differing from the
    others in ``achieved`` (shape (n, m): the figures achieved, or whatever else tells
    candidates apart), compared to 6 significant digits."""
    order = np.lexsort((pref, np.round(sumsq, 2 * _TIE), np.round(worst, _TIE)))
    chosen, seen = [], set()
    for i in order:
        if not np.isfinite(worst[i]):
            break
        signature = tuple(f"{v:.6g}" for v in achieved[i])
        if signature in seen:
            continue
        seen.add(signature)
        chosen.append(int(i))
        if len(chosen) > N_ALTERNATIVES:
            break
    return chosen


def _require_resolution(best: Sizing, step: float, series: str, advice: str) -> None:
    """Raise ValueError if the best candidate misses a target by more than the series' step."""
    if not best.worst_error <= step:
        parts = ", ".join(f"{k}={_fmt_part(k, v, short=True)}" for k, v in best.parts.items())
        raise ValueError(
            f"no {best.kind} parts meet the targets within the {series} resolution "
            f"({100 * step:.1f} %): the best ({parts}) is {100 * best.worst_error:.1f} % off; {advice}"
        )


def _with_alternatives(sizings: list[Sizing]) -> Sizing:
    best = sizings[0]
    return Sizing(best.kind, best.targets, best.parts, best.achieved, best.series, tuple(sizings[1:]))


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

    def beta_for(self, w: float) -> float:
        """Pot angle [deg] at which wiper setting ``w`` balances the bridge (nan if none)."""
        half = self.travel_deg / 2
        target = self.v_b(w)
        lo, hi = self.v_a(-half) - target, self.v_a(half) - target
        if lo * hi > 0:
            return math.nan
        if lo == 0 or hi == 0:
            return -half if lo == 0 else half
        return brentq(lambda b: self.v_a(b) - target, -half, half, xtol=1e-12, rtol=1e-14)


def _bridge(v_reg, r_pot, travel_deg, R6, R7, R8, R9, R10, R11, R12) -> _Bridge:
    if None in (R9, R10, R11, R12):
        amp = thesis_sizing("diffamp").parts
        R9 = amp["R9"] if R9 is None else R9
        R10 = amp["R10"] if R10 is None else R10
        R11 = amp["R11"] if R11 is None else R11
        R12 = amp["R12"] if R12 is None else R12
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
    *, v_reg=4.94, r_pot=10e3, travel_deg=340.0, R6=4.7e3, R7=4.7e3, R8=10e3,
    R9=None, R10=None, R11=None, R12=None,
) -> tuple[float, float]:
    """The pot angles [deg] the balancing pot R8 can zero, at ``w = 0`` and ``w = 1``.

    Arguments as for :func:`size_bridge_balance`.

    Examples
    --------
    >>> lo, hi = bridge_balance_range()
    >>> round(lo, 1), round(hi, 1)
    (-88.8, 84.0)
    """
    bridge = _bridge(v_reg, r_pot, travel_deg, R6, R7, R8, R9, R10, R11, R12)
    return bridge.beta_for(0.0), bridge.beta_for(1.0)


def size_bridge_balance(
    beta0_deg: float = 0.0, *, v_reg=4.94, r_pot=10e3, travel_deg=340.0, R6=4.7e3, R7=4.7e3,
    R8=10e3, R9=None, R10=None, R11=None, R12=None,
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
        Reference-leg resistors and the balancing pot [ohm]; 4.7 kOhm, 4.7 kOhm, 10 kOhm.
    R9, R10, R11, R12 : float or None
        Differential-amplifier resistors [ohm]; ``None`` takes them from the thesis diff-amp
        sizing (``thesis_sizing("diffamp")``).

    Returns
    -------
    Sizing
        Parts R6, R7, R8 [ohm] and ``w``, the R8 wiper fraction from the R7 end; target
        ``beta0_deg``, achieved = the angle that setting balances. No alternatives: w is
        continuous.

    Raises
    ------
    ValueError
        If ``beta0_deg`` lies outside the range R8 can balance (the message gives it).

    Examples
    --------
    >>> s = size_bridge_balance(0.0)
    >>> round(s.parts["w"], 4)
    0.5193
    >>> size_bridge_balance(120.0)
    Traceback (most recent call last):
    ...
    ValueError: beta0_deg must lie in the balancing pot's range -88.8 to 84.0 deg, got 120
    """
    beta0 = check_finite("beta0_deg", beta0_deg, "degrees")
    bridge = _bridge(v_reg, r_pot, travel_deg, R6, R7, R8, R9, R10, R11, R12)
    return _size_bridge(beta0, bridge)


@functools.lru_cache(maxsize=128)
def _size_bridge(beta0: float, bridge: _Bridge) -> Sizing:
    lo, hi = bridge.beta_for(0.0), bridge.beta_for(1.0)
    if not (lo <= beta0 <= hi):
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
        w = brentq(lambda w: bridge.v_b(w) - target, 0.0, 1.0, xtol=1e-14, rtol=1e-15)
    w = check_fraction("w", min(max(w, 0.0), 1.0))
    return Sizing(
        "bridge_balance",
        {"beta0_deg": beta0},
        {"R6": bridge.r6, "R7": bridge.r7, "R8": bridge.r8, "w": w},
        {"beta0_deg": bridge.beta_for(w)},
        {},
    )


# --------------------------------------------------------------------------------------------
# Differentiator, Appendix A.4
# --------------------------------------------------------------------------------------------


def size_differentiator(
    kd_s: float = 0.0105, w1_rad_s: float = 95.9, w2_rad_s: float = 352.0,
    r_series: str = "E96", c_series: str = "E12", r_range=DEFAULT_R_RANGE, c_range=DEFAULT_C_RANGE,
) -> Sizing:
    """Size the band-limited differentiator ``H(s) = -R2C1 s / ((R1C1 s + 1)(R2C2 s + 1))`` (eq. A.3).

    Every pair of capacitors C1, C2 from ``c_series`` is tried with the resistors around their
    ideal values; the result minimises the worst of the three relative errors. Note
    ``Kd * w2 = C1/C2``: the capacitor series' ratios bound how well K_d and w2 can both be met.

    Parameters
    ----------
    kd_s : float
        Differentiator gain K_d = R2 C1 [s]; thesis 0.0105 s (Table 4.3).
    w1_rad_s : float
        Lower break 1/(R1 C1) [rad/s]; thesis 95.9 rad/s (A.4).
    w2_rad_s : float
        Upper break 1/(R2 C2) [rad/s], above ``w1_rad_s``; thesis 352 rad/s (A.4).
    r_series, c_series : str
        Resistor series (E12 ... E192) and capacitor series (E6, E12).
    r_range, c_range : (float, float)
        Allowed values [ohm] and [F]; default 1 kOhm - 1 MOhm and 1 nF - 10 uF.

    Returns
    -------
    Sizing
        Parts R1, C1, R2, C2; targets ``kd_s``, ``w1_rad_s``, ``w2_rad_s``.

    Raises
    ------
    ValueError
        Unless ``w2_rad_s > w1_rad_s > 0`` and ``kd_s > 0``, or if no parts in range fit.

    Examples
    --------
    >>> s = size_differentiator()
    >>> [s.parts[k] for k in ("R1", "C1", "R2", "C2")]
    [10500.0, 1e-06, 10500.0, 2.7e-07]
    >>> size_differentiator(w1_rad_s=400.0)
    Traceback (most recent call last):
    ...
    ValueError: w2_rad_s must exceed w1_rad_s (the upper break above the lower), got w1 = 400 and w2 = 352 rad/s
    """
    kd = check_positive("kd_s", kd_s, "s")
    w1 = check_positive("w1_rad_s", w1_rad_s, "rad/s")
    w2 = check_positive("w2_rad_s", w2_rad_s, "rad/s")
    if not w2 > w1:
        raise ValueError(
            f"w2_rad_s must exceed w1_rad_s (the upper break above the lower), "
            f"got w1 = {w1:g} and w2 = {w2:g} rad/s"
        )
    r_series = check_series("r_series", r_series, "resistor")
    c_series = check_series("c_series", c_series, "capacitor")
    return _size_differentiator(
        kd, w1, w2, r_series, c_series,
        check_range("r_range", r_range, "ohm"), check_range("c_range", c_range, "F"),
    )


@functools.lru_cache(maxsize=128)
def _size_differentiator(kd, w1, w2, r_series, c_series, r_range, c_range) -> Sizing:
    rg, cg = _r_grid(r_series, r_range), _c_grid(c_series, c_range)
    # C1 fixes the rest (R1 = 1/(w1 C1), R2 = Kd/C1, C2 = C1/(Kd w2)); each must be in range.
    (rlo, rhi), (clo, chi) = r_range, c_range
    kw2 = kd * w2
    c1_lo = max(clo, clo * kw2, 1 / (w1 * rhi), kd / rhi)
    c1_hi = min(chi, chi * kw2, 1 / (w1 * rlo), kd / rlo)
    if not c1_lo <= c1_hi:
        raise ValueError(
            f"kd_s = {kd:g} s, w1 = {w1:g} rad/s, w2 = {w2:g} rad/s need R1 C1 = {1 / w1:.4g} s, "
            f"R2 C1 = {kd:.4g} s and C1/C2 = Kd w2 = {kw2:.4g}, which no resistors in "
            f"[{rlo:g}, {rhi:g}] ohm and capacitors in [{clo:g}, {chi:g}] F can give"
        )
    c1, c2 = (a.ravel() for a in np.meshgrid(cg, cg, indexing="ij"))
    # R2 sets both Kd (with C1) and w2 (with C2): try the values around each ideal and their
    # geometric mean, where the two errors balance.
    r2_kd, r2_w2 = kd / c1, 1.0 / (w2 * c2)
    r2_idx = np.concatenate(
        [_bracket(rg, r2_kd), _bracket(rg, r2_w2), _bracket(rg, np.sqrt(r2_kd * r2_w2), 2)], axis=1
    )
    r1_idx = _bracket(rg, 1.0 / (w1 * c1))
    n2, n1 = r2_idx.shape[1], r1_idx.shape[1]
    pair = np.repeat(np.arange(c1.size), n2 * n1)
    r2 = rg[np.repeat(r2_idx, n1, axis=1).ravel()]
    r1 = rg[np.tile(r1_idx, (1, n2)).ravel()]
    c1, c2 = c1[pair], c2[pair]
    achieved = np.column_stack([r2 * c1, 1.0 / (r1 * c1), 1.0 / (r2 * c2)])
    err = achieved / np.array([kd, w1, w2]) - 1
    worst = np.abs(err).max(axis=1)
    # Reject candidates whose ideal resistor fell outside the range (clipped to the end).
    slack = 1 + eseries.series_step(r_series)
    inside = (
        (r2_kd[pair] <= rg[-1] * slack) & (r2_kd[pair] >= rg[0] / slack)
        & (r2_w2[pair] <= rg[-1] * slack) & (r2_w2[pair] >= rg[0] / slack)
        & (1.0 / (w1 * c1) <= rg[-1] * slack) & (1.0 / (w1 * c1) >= rg[0] / slack)
    )
    worst = np.where(inside, worst, np.inf)
    if not np.isfinite(worst).any():
        raise ValueError(
            f"no {r_series}/{c_series} parts in r_range {r_range} ohm, c_range {c_range} F give "
            f"kd_s = {kd:g} s, w1 = {w1:g} rad/s, w2 = {w2:g} rad/s (needs R1 C1 = {1 / w1:.4g} s, "
            f"R2 C1 = {kd:.4g} s and C1/C2 = Kd w2 = {kd * w2:.4g})"
        )
    picks = _select(worst, (err**2).sum(axis=1), _r_pref(r1, r2), achieved)
    targets = {"kd_s": kd, "w1_rad_s": w1, "w2_rad_s": w2}
    best = _with_alternatives([
        Sizing(
            "differentiator",
            targets,
            {"R1": r1[i], "C1": c1[i], "R2": r2[i], "C2": c2[i]},
            dict(zip(targets, achieved[i])),
            {"R": r_series, "C": c_series},
        )
        for i in picks
    ])
    step = max(eseries.series_step(r_series), eseries.series_step(c_series))
    coarse = c_series if eseries.series_step(c_series) >= eseries.series_step(r_series) else r_series
    _require_resolution(best, step, coarse, "widen r_range or c_range, or use a finer series")
    return best


# --------------------------------------------------------------------------------------------
# Summing amplifier, section 4.3.3 and Appendix B.3
# --------------------------------------------------------------------------------------------


def _gains_tuple(gains) -> tuple[float, ...]:
    try:
        values = tuple(gains)
    except TypeError:
        raise ValueError(f"gains must be a sequence of 4 gains in V/V, got {gains!r}") from None
    if len(values) != 4:
        raise ValueError(f"gains must hold 4 gains in V/V (alpha, alpha_dot, beta, beta_dot), got {len(values)}")
    values = tuple(check_finite(f"gains[{i}]", g, "V/V") for i, g in enumerate(values))
    if not any(values):
        raise ValueError("gains must have at least one nonzero gain, got all zeros")
    return values


def _pots_tuple(pot) -> tuple[float, ...] | None:
    if pot is None:
        return None
    if isinstance(pot, (int, float, np.generic)) and not isinstance(pot, bool):
        return (check_positive("pot", pot, "ohm"),) * 4
    try:
        values = tuple(pot)
    except TypeError:
        raise ValueError(f"pot must be a pot resistance in ohm or 4 of them, got {pot!r}") from None
    if len(values) != 4:
        raise ValueError(f"pot must be one pot resistance in ohm or 4 of them, got {len(values)}")
    return tuple(check_positive(f"pot[{i}]", p, "ohm") for i, p in enumerate(values))


def size_summer(
    gains=None, rf: float = 100e3, series: str = "E96", pot=None, r_range=(1e3, 10e6)
) -> Sizing:
    """Size the inverting summing amplifier that forms the control signal (section 4.3.3).

    ``V_out = sum_i -(Rf / R_i) s_i V_i`` over the inputs alpha, alpha_dot, beta, beta_dot.
    A positive target gain routes its input through a unity inverter (``s_i = -1``,
    ``invert_i = 1``); a negative one goes in directly; a zero gain leaves the input open (its
    ``R_i`` is omitted from the parts).

    Two modes:

    * ``pot=None``: fixed input resistors R_i from the series, nearest to ``Rf/|g_i|``.
    * ``pot`` given (one resistance [ohm] for all inputs, or four): each input is a fixed
      series resistor R_i (from the series, at most the total needed) plus a rheostat-wired pot
      P_i at wiper setting w_i with ``Rf / (R_i + w_i P_i) = |g_i|`` exactly. R_i is chosen to
      put the wiper nearest mid-travel, so the gain can be trimmed both ways (the thesis tuned
      these gains by hand).

    Parameters
    ----------
    gains : sequence of 4 float
        Target gains [V/V], sign included, order alpha, alpha_dot, beta, beta_dot. Default the
        thesis's gains, ``-K_sys`` of Appendix B.3 with hinge damping b = 0.004
        (``THESIS_TARGETS["summer"]["gains"]``).
    rf : float
        Feedback resistor [ohm].
    series : str
        Resistor series for the R_i (E12 ... E192).
    pot : float or sequence of 4 float or None
        Gain-pot resistance(s) [ohm]; ``None`` for fixed resistors.
    r_range : (float, float)
        Allowed fixed R_i [ohm], default 1 kOhm - 10 MOhm: the thesis's beta gain (0.0776)
        needs 1.29 MOhm with Rf = 100 kOhm.

    Returns
    -------
    Sizing
        Parts Rf, R1..R4 (connected inputs only), invert1..invert4 (0/1) and, with pots,
        P1..P4 [ohm] and w1..w4; targets ``gain1_v_per_v`` .. ``gain4_v_per_v``. With pots the
        alternatives rank by how far the wipers sit from mid-travel.

    Raises
    ------
    ValueError
        If a gain is out of reach: ``Rf/|g|`` outside the allowed resistors (or beyond
        R_i plus the pot's full travel).

    Examples
    --------
    >>> s = size_summer((-3.477, -4.472, 0.0, 1.5))
    >>> s.parts["R1"], s.parts["R2"], "R3" in s.parts, s.parts["invert4"]
    (28700.0, 22600.0, False, 1.0)
    >>> s = size_summer((-3.477, -4.472, 0.0, 1.5), pot=10e3)
    >>> s.parts["R1"], round(s.parts["w1"], 3), round(s.achieved["gain1_v_per_v"], 6)
    (23700.0, 0.506, -3.477)
    """
    gains = THESIS_TARGETS["summer"]["gains"] if gains is None else gains
    gains = _gains_tuple(gains)
    rf = check_positive("rf", rf, "ohm")
    series = check_series("series", series, "resistor")
    pots = _pots_tuple(pot)
    return _size_summer(gains, rf, series, pots, check_range("r_range", r_range, "ohm"))


@functools.lru_cache(maxsize=128)
def _size_summer(gains, rf, series, pots, r_range) -> Sizing:
    grid = _r_grid(series, r_range)
    half = math.sqrt(1 + eseries.series_step(series))
    per_input = []  # per input: list of (parts, achieved gain, score)
    for i, g in enumerate(gains, 1):
        if g == 0:
            per_input.append([({f"invert{i}": 0}, 0.0, 0.0)])
            continue
        need = rf / abs(g)
        sign = -1.0 if g < 0 else 1.0  # achieved gain's sign, set by the inverter
        flag = {f"invert{i}": int(g > 0)}
        reach = f"|gain{i}| = {abs(g):g} needs {need:.4g} ohm with rf = {rf:g} ohm"
        if pots is None:
            if not grid[0] / half <= need <= grid[-1] * half:
                raise ValueError(
                    f"gain {g:g} (input {i}) is out of reach: {reach}, outside the {series} "
                    f"resistors in [{grid[0]:g}, {grid[-1]:g}] ohm"
                )
            cands = []
            for r in grid[_bracket(grid, np.array([need]))[0]]:
                achieved = sign * rf / r
                cands.append(({f"R{i}": float(r), **flag}, achieved, abs(achieved / g - 1)))
        else:
            p = pots[i - 1]
            fits = grid[(grid <= need * (1 + 1e-12)) & (grid >= need - p)]
            if fits.size == 0:
                below = grid[grid <= need]
                if grid[0] <= need <= grid[-1] + p and below.size:
                    why = (f"the nearest {series} value below it, {below[-1]:g} ohm, is "
                           f"{need - below[-1]:.4g} ohm short, more than the {p:g} ohm pot")
                else:
                    why = (f"the {series} resistors in [{grid[0]:g}, {grid[-1]:g}] ohm plus the "
                           f"{p:g} ohm pot span only {grid[0]:g} to {grid[-1] + p:g} ohm")
                raise ValueError(f"gain {g:g} (input {i}) is out of reach: {reach}, and {why}")
            cands = []
            for r in fits:
                w = min(max((need - r) / p, 0.0), 1.0)
                achieved = sign * rf / (r + w * p)
                cands.append(({f"R{i}": float(r), f"P{i}": p, f"w{i}": w, **flag}, achieved, abs(w - 0.5)))
        cands.sort(key=lambda c: (round(c[2], _TIE), abs(math.log10(next(iter(c[0].values())) / _PREFERRED_R))))
        per_input.append(cands[:3])

    combos = list(itertools.product(*per_input))
    scores = np.array([[c[2] for c in combo] for combo in combos])
    achieved = np.array([[c[1] for c in combo] for combo in combos])
    prefs = np.array([
        sum(abs(math.log10(c[0][f"R{i}"] / _PREFERRED_R)) for i, c in enumerate(combo, 1) if f"R{i}" in c[0])
        for combo in combos
    ])
    # With pots every candidate achieves the gains exactly: tell them apart by their wipers.
    distinct = achieved if pots is None else scores
    picks = _select(scores.max(axis=1), (scores**2).sum(axis=1), prefs, distinct)
    targets = {f"gain{i}_v_per_v": g for i, g in enumerate(gains, 1)}
    out = []
    for k in picks:
        parts = {"Rf": rf}
        for c in combos[k]:
            parts.update(c[0])
        order = [f"{p}{i}" for p in ("R", "P", "w", "invert") for i in range(1, 5)]
        parts = {"Rf": rf, **{name: parts[name] for name in order if name in parts}}
        out.append(Sizing("summer", targets, parts, dict(zip(targets, achieved[k])), {"R": series}))
    return _with_alternatives(out)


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
    v_hi, v_lo = deadzone_offsets(r3, r4, r5, vs_high=vsh, vs_low=vsl, v_pos_rail=vp, v_neg_rail=vn, r_load=r_load)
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


# --------------------------------------------------------------------------------------------
# Thesis targets
# --------------------------------------------------------------------------------------------

# Summer gains -K_sys, with K_sys from Appendix B.3 (Ackermann, poles -2 +/- 1.5i, -10, -10;
# Appendix B.2) on the B.1 plant with hinge damping b = 0.004 (and m = 0.0636 kg, as B.1's code).
_SUMMER_GAINS = (-3.4771377, -4.4720430, -0.07757035, -0.7823157)
#: The same with b = 0 (undamped hinge): the signs flip and the magnitudes change.
SUMMER_GAINS_B0 = (4.8518250, 3.7747971, 0.17769381, 1.0995404)

#: Thesis targets per calculator, ``size_<kind>(**THESIS_TARGETS[kind])``.
THESIS_TARGETS: Mapping[str, Mapping] = MappingProxyType({
    # Appendix A.3, eq. (A.2): R11/R10 = 98.1k/10.0k
    "diffamp": MappingProxyType({"gain": 9.81, "series": "E96"}),
    # Appendix A.3: pot zeroed at mid-travel when the pendulum is upright
    "bridge_balance": MappingProxyType({"beta0_deg": 0.0}),
    # Appendix A.4 and Table 4.3
    "differentiator": MappingProxyType(
        {"kd_s": 0.0105, "w1_rad_s": 95.9, "w2_rad_s": 352.0, "r_series": "E96", "c_series": "E12"}
    ),
    # Section 4.3.3 / Appendix B.3. The beta gain needs 100k/0.0776 = 1.29 MOhm, beyond the
    # 1 MOhm ceiling of the other calculators, hence the wider range.
    "summer": MappingProxyType(
        {"gains": _SUMMER_GAINS, "rf": 100e3, "series": "E96", "r_range": (1e3, 10e6)}
    ),
    # Appendix A.5: ten times the +0.12 V / -0.08 V dead zone
    "deadzone": MappingProxyType(
        {"v_off_pos": 1.20, "v_off_neg": -0.80, "vs_high": 10.5, "vs_low": -10.5, "series": "E96"}
    ),
    # Appendix A.1: +/-45 deg through a 0.2584 V/rad pot and a x10 amplifier
    "range_reference": MappingProxyType(
        {"angle_limit_deg": 45.0, "pot_gain_v_per_rad": 0.2584, "amp_gain": 10.0, "v_supply": 12.0,
         "series": "E96"}
    ),
})

CALCULATORS = MappingProxyType({
    "diffamp": size_diffamp,
    "bridge_balance": size_bridge_balance,
    "differentiator": size_differentiator,
    "summer": size_summer,
    "deadzone": size_deadzone_divider,
    "range_reference": size_range_reference,
})


def thesis_sizing(kind: str) -> Sizing:
    """The sizing of one thesis circuit from its :data:`THESIS_TARGETS` (cached).

    Examples
    --------
    >>> thesis_sizing("diffamp").parts["R11"]
    105000.0
    """
    if kind not in CALCULATORS:
        raise ValueError(f"kind must be one of {', '.join(CALCULATORS)}; got {kind!r}")
    return CALCULATORS[kind](**THESIS_TARGETS[kind])
