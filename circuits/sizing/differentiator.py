"""Sizing the op-amp differentiator for K_d, w1 and w2 (Appendix A.4, Table 4.3)."""
from __future__ import annotations

import functools

import numpy as np

from pendulab.circuits import eseries
from pendulab.circuits.eseries import DEFAULT_C_RANGE, DEFAULT_R_RANGE, check_range, check_series
from pendulab.circuits.validation import check_positive


from pendulab.circuits.sizing.result import Sizing
from pendulab.circuits.sizing.search import _bracket, _c_grid, _r_grid, _r_pref, _require_resolution, _select, _with_alternatives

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


