"""Sizing calculators for the controller stages a balancing design adds (``pendulab balance``).

Two stages the thesis does not have, each sized from its targets with E-series parts:

* :func:`size_integrator`: the op-amp integrator of integral action on alpha,
  ``V_out/V_in = -(R2/R1) / (R2 C1 s + 1)``: gain ``k_i = 1/(R1 C1)`` [1/s] above the leak
  corner ``w_leak = 1/(R2 C1)`` [rad/s] (the leak resistor R2 bounds the DC gain, so offsets do
  not walk the output to a rail);
* :func:`size_position_command`: the cascade's position-command summing stage, a two-input
  inverting summer of the beta and beta_dot signals, ``V_cmd = -(Rf/R1 s1 V_beta + Rf/R2 s2 V_beta_dot)``.

Both return :class:`pendulab.circuits.sizing.Sizing`, like the thesis circuits' calculators.
"""
from __future__ import annotations

import functools
import math

from pendulab.circuits import eseries
from pendulab.circuits.eseries import DEFAULT_R_RANGE, check_range, check_series
from pendulab.circuits.sizing.result import Sizing
from pendulab.circuits.validation import check_finite, check_positive

__all__ = ["size_integrator", "size_position_command", "BALANCE_TARGETS"]

#: Default targets (the balancing search resizes them for its chosen gains)
BALANCE_TARGETS = {
    "integrator": {"ki_per_s": 10.0, "w_leak_rad_s": 0.1, "r_series": "E96", "c_series": "E12"},
    "position_command": {"gains": (-1.0, -0.1), "rf": 100e3, "series": "E96"},
}


def size_integrator(ki_per_s: float = 10.0, w_leak_rad_s: float = 0.1, r_series: str = "E96",
                    c_series: str = "E12", r_range=DEFAULT_R_RANGE, c_range=(1e-9, 10e-6),
                    r_leak_max: float = 10e6) -> Sizing:
    """Size the leaky inverting integrator ``-(R2/R1) / (R2 C1 s + 1)``.

    Every capacitor C1 of ``c_series`` in ``c_range`` is tried with the resistors of ``r_series``
    nearest to R1 = 1/(k_i C1) and R2 = 1/(w_leak C1); the result minimises the larger of the two
    relative errors, preferring the smaller capacitor (film capacitors above 1 uF are bulky).

    Parameters
    ----------
    ki_per_s : float
        Integrator gain 1/(R1 C1) [1/s].
    w_leak_rad_s : float
        Leak corner 1/(R2 C1) [rad/s], below ``ki_per_s`` (the DC gain R2/R1 = k_i/w_leak > 1).
    r_series, c_series : str
        Resistor and capacitor series.
    r_range, c_range : (float, float)
        Allowed R1 [ohm] and C1 [F].
    r_leak_max : float
        Largest leak resistor R2 [ohm] (default 10 MOhm; the 741's bias current through it sets
        the output offset, so a lab may want less).

    Returns
    -------
    Sizing
        Parts R1, C1, R2; targets ``ki_per_s``, ``w_leak_rad_s``.

    Raises
    ------
    ValueError
        Non-positive targets, ``w_leak_rad_s >= ki_per_s``, or no parts in range.

    Examples
    --------
    >>> s = size_integrator(10.0, 0.1)
    >>> s.parts["R1"], s.parts["C1"], s.parts["R2"]
    (100000.0, 1e-06, 10000000.0)
    """
    ki = check_positive("ki_per_s", ki_per_s, "1/s")
    wl = check_positive("w_leak_rad_s", w_leak_rad_s, "rad/s")
    if not wl < ki:
        raise ValueError(f"w_leak_rad_s must be below ki_per_s (a DC gain above 1), got {wl:g} >= {ki:g}")
    r_series = check_series("r_series", r_series, "resistor")
    c_series = check_series("c_series", c_series, "capacitor")
    rmax = check_positive("r_leak_max", r_leak_max, "ohm")
    return _size_integrator(ki, wl, r_series, c_series, check_range("r_range", r_range, "ohm"),
                            check_range("c_range", c_range, "F"), rmax)


@functools.lru_cache(maxsize=64)
def _size_integrator(ki, wl, r_series, c_series, r_range, c_range, rmax) -> Sizing:
    caps = eseries.series_values(c_series, *c_range, part="capacitor")
    best = []
    for c1 in caps:
        r1_ideal, r2_ideal = 1.0 / (ki * c1), 1.0 / (wl * c1)
        if not (r_range[0] <= r1_ideal <= r_range[1]) or not (r_range[0] <= r2_ideal <= rmax):
            continue
        r1 = eseries.nearest(r1_ideal, r_series, *r_range)
        r2 = eseries.nearest(r2_ideal, r_series, r_range[0], rmax)
        ach = {"ki_per_s": 1.0 / (r1 * c1), "w_leak_rad_s": 1.0 / (r2 * c1)}
        err = max(abs(ach["ki_per_s"] / ki - 1), abs(ach["w_leak_rad_s"] / wl - 1))
        best.append((round(err, 9), c1, {"R1": r1, "C1": c1, "R2": r2}, ach))
    if not best:
        raise ValueError(
            f"no {r_series}/{c_series} parts give ki_per_s = {ki:g} 1/s and w_leak_rad_s = {wl:g} rad/s "
            f"with R1 in [{r_range[0]:g}, {r_range[1]:g}] ohm, R2 <= {rmax:g} ohm and C1 in "
            f"[{c_range[0]:g}, {c_range[1]:g}] F (R1 C1 = {1 / ki:.4g} s, R2 C1 = {1 / wl:.4g} s)")
    best.sort(key=lambda r: (r[0], r[1]))
    targets = {"ki_per_s": ki, "w_leak_rad_s": wl}
    sizings = [Sizing("integrator", targets, parts, ach, {"R": r_series, "C": c_series})
               for _, _, parts, ach in best[:4]]
    return Sizing(sizings[0].kind, targets, sizings[0].parts, sizings[0].achieved, sizings[0].series,
                  tuple(sizings[1:]))


def size_position_command(gains=(-1.0, -0.1), rf: float = 100e3, series: str = "E96",
                          r_range=(1e3, 10e6)) -> Sizing:
    """Size the cascade's position-command stage: ``V_cmd = sum_i -(Rf/R_i) s_i V_i``.

    Inputs: 1 the bridge's beta signal, 2 the differentiator's output. A positive gain goes
    through a unity inverter (``invert_i = 1``), a zero gain leaves the input open.

    Parameters
    ----------
    gains : 2 floats
        Target gains [V/V], sign included.
    rf : float
        Feedback resistor [ohm].
    series : str
        Resistor series.
    r_range : (float, float)
        Allowed input resistors [ohm].

    Returns
    -------
    Sizing
        Parts Rf, R1, R2 (connected inputs), invert1, invert2; targets ``gain1_v_per_v``,
        ``gain2_v_per_v``.

    Examples
    --------
    >>> s = size_position_command((-2.0, 0.25))
    >>> s.parts["R1"], s.parts["R2"], s.parts["invert2"]
    (49900.0, 402000.0, 1.0)
    """
    try:
        g = tuple(gains)
    except TypeError:
        raise ValueError(f"gains must be 2 gains in V/V (beta, beta_dot), got {gains!r}") from None
    if len(g) != 2:
        raise ValueError(f"gains must be 2 gains in V/V (beta, beta_dot), got {len(g)}")
    g = tuple(check_finite(f"gains[{i}]", v, "V/V") for i, v in enumerate(g))
    if not any(g):
        raise ValueError("gains must have at least one nonzero gain, got all zeros")
    rf = check_positive("rf", rf, "ohm")
    series = check_series("series", series, "resistor")
    lo, hi = check_range("r_range", r_range, "ohm")
    parts: dict = {"Rf": rf}
    ach = {}
    for i, gi in enumerate(g, 1):
        parts[f"invert{i}"] = 1.0 if gi > 0 else 0.0
        if gi == 0:
            ach[f"gain{i}_v_per_v"] = 0.0
            continue
        ideal = rf / abs(gi)
        if not (lo / (1 + eseries.series_step(series)) <= ideal <= hi * (1 + eseries.series_step(series))):
            raise ValueError(f"gain {i} ({gi:g} V/V) needs R{i} = {ideal:.4g} ohm with Rf = {rf:g} ohm, outside "
                             f"r_range [{lo:g}, {hi:g}] ohm; change rf or r_range")
        r = eseries.nearest(ideal, series, lo, hi)
        parts[f"R{i}"] = r
        ach[f"gain{i}_v_per_v"] = math.copysign(rf / r, gi)
    targets = {f"gain{i}_v_per_v": gi for i, gi in enumerate(g, 1)}
    return Sizing("position_command", targets, parts, ach, {"R": series})

