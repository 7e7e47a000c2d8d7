"""A pass fraction's confidence interval: Wilson's score interval, by scipy.stats.

The Monte Carlo's yield table and the balance search's yields both say how sure a fraction of
passing samples is: :func:`wilson_interval` is scipy's ``binomtest(k, n).proportion_ci`` with
``method="wilson"`` (the normal quantile exact, not rounded to 1.96).

Examples
--------
>>> lo, hi = wilson_interval(338, 1000)
>>> round(lo, 4), round(hi, 4)
(0.3094, 0.3679)
>>> wilson_interval(0, 0)
(0.0, 1.0)
"""
from __future__ import annotations

__all__ = ["wilson_interval"]


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson's interval for ``k`` passes in ``n`` samples, at ``confidence`` (0.95: 95 %).

    ``n = 0`` gives the whole range ``(0.0, 1.0)``: no sample says nothing.
    """
    if isinstance(k, bool) or isinstance(n, bool) or int(k) != k or int(n) != n or not 0 <= k <= n:
        raise ValueError(f"k and n must be whole numbers with 0 <= k <= n, got k={k!r}, n={n!r}")
    if n == 0:
        return (0.0, 1.0)
    from scipy.stats import binomtest  # at call: scipy.stats' import is heavy

    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=confidence, method="wilson")
    return (max(0.0, float(ci.low)), min(1.0, float(ci.high)))
