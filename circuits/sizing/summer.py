"""Sizing the summing amplifier for the four state-feedback gains (section 4.3.3, Appendix B.3)."""
from __future__ import annotations

import functools
import itertools
import math

import numpy as np

from pendulab.circuits import eseries
from pendulab.circuits.eseries import check_range, check_series
from pendulab.circuits.validation import check_finite, check_positive


from pendulab.circuits.sizing.result import Sizing, _PREFERRED_R, _TIE
from pendulab.circuits.sizing.search import _bracket, _r_grid, _select, _with_alternatives
from pendulab.circuits.sizing.targets import THESIS_TARGETS

# --------------------------------------------------------------------------------------------
# Summing amplifier, section 4.3.3 and Appendix B.3
# --------------------------------------------------------------------------------------------


def summer_fields(parts) -> dict:
    """The :class:`pendulab.circuits.summer.Summer` fields of a summer sizing's parts: Rf, each
    input's R, its gain pot and wiper (w = 0 with no pot) and its inverter flag."""
    fields = {"Rf": parts["Rf"]}
    for i in range(1, 5):
        fields[f"R{i}"] = parts[f"R{i}"]
        fields[f"P{i}"] = parts.get(f"P{i}")
        fields[f"w{i}"] = parts[f"w{i}"] if f"P{i}" in parts else 0.0
        fields[f"invert{i}"] = bool(parts.get(f"invert{i}", 0))
    return {k: v for k, v in fields.items() if v is not None}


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


