"""The search over preferred values shared by the calculators: grids, brackets, ranking."""
from __future__ import annotations


import numpy as np

from pendulab.circuits import eseries
from pendulab.circuits.eseries import check_range


from pendulab.circuits.sizing.result import N_ALTERNATIVES, Sizing, _PREFERRED_R, _TIE, _fmt_part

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


