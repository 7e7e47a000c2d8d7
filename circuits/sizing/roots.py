"""A bracketed root of a monotone function of one variable, by bisection.

The sizing calculators solve a circuit's response for one part's setting (the bridge's balance
pot for its zero angle, an angle for a voltage). Bisection needs no more than the bracket, is as
exact as the float grid allows, and keeps scipy.optimize (0.3 s to import) off the path of every
fresh ngspice worker, which sizes the default chain before its first run.
"""
from __future__ import annotations

import math

__all__ = ["bracketed_root"]


def bracketed_root(f, lo: float, hi: float, xtol: float = 1e-14, rtol: float = 1e-15,
                   max_iter: int = 200) -> float:
    """x in [lo, hi] with f(x) = 0, for f continuous with f(lo) and f(hi) of opposite signs (or
    zero): the midpoint once the bracket is narrower than ``xtol + rtol |x|``, or the float
    grid cannot split it further.

    >>> round(bracketed_root(lambda x: x * x - 2.0, 0.0, 2.0), 12)
    1.414213562373
    >>> bracketed_root(lambda x: x + 1.0, 0.0, 1.0)
    Traceback (most recent call last):
    ...
    ValueError: the root is not bracketed: f(0) = 1 and f(1) = 2 have the same sign
    """
    lo, hi = float(lo), float(hi)
    flo, fhi = f(lo), f(hi)
    if flo == 0.0:
        return lo
    if fhi == 0.0:
        return hi
    if not (math.isfinite(flo) and math.isfinite(fhi)) or (flo > 0) == (fhi > 0):
        raise ValueError(f"the root is not bracketed: f({lo:g}) = {flo:g} and f({hi:g}) = {fhi:g} "
                         "have the same sign")
    for _ in range(max_iter):
        mid = 0.5 * (lo + hi)
        if hi - lo <= xtol + rtol * abs(mid) or mid in (lo, hi):
            return mid
        fm = f(mid)
        if fm == 0.0:
            return mid
        if (fm > 0) == (flo > 0):
            lo, flo = mid, fm
        else:
            hi = mid
    return 0.5 * (lo + hi)
