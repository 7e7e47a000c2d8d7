"""Savitzky-Golay smoothing and differentiation of a uniformly sampled signal.

The identification's fits (:mod:`pendulab.cosim.identify.basefit`, :mod:`~pendulab.cosim.identify.swing`)
take a recording's velocity and acceleration as the derivatives of a local least-squares
polynomial: at each sample, the polynomial of degree ``order`` fitted to the ``window`` samples
centred on it, differentiated ``deriv`` times. Within half a window of either end, where no
centred window fits, the polynomial fitted to the first (last) ``window`` samples is used (the
``interp`` mode of the usual filter).

Written here rather than taken from ``scipy.signal``: importing that package (which imports
``scipy.stats`` and ``scipy.ndimage``) cost 0.5-0.9 s of CPU in a fresh process here, for this one
filter; the package now imports ``scipy.stats`` only where a fit computes an interval or a test.
The results agree with ``scipy.signal.savgol_filter`` to rounding (``tests/test_identify.py``).
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["savgol"]


def _check(x, window, order, deriv, delta):
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1 or window % 2 == 0:
        raise ValueError(f"window must be a positive odd number of samples, got {window!r}")
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not 0 <= order < window:
        raise ValueError(f"order must be an integer from 0 to window - 1 = {window - 1}, got {order!r}")
    if isinstance(deriv, bool) or not isinstance(deriv, (int, np.integer)) or deriv < 0:
        raise ValueError(f"deriv must be a non-negative integer, got {deriv!r}")
    if not (isinstance(delta, (int, float, np.floating)) and math.isfinite(delta) and delta > 0):
        raise ValueError(f"delta must be a positive sample spacing, got {delta!r}")
    if x.ndim != 1:
        raise ValueError(f"the signal must be one-dimensional, got shape {x.shape}")
    if x.size < window:
        raise ValueError(f"the signal has {x.size} samples, fewer than the window of {window}")


def savgol(x, window: int, order: int, deriv: int = 0, delta: float = 1.0) -> np.ndarray:
    """The ``deriv``-th derivative of ``x`` (samples ``delta`` apart) by local polynomials.

    Parameters
    ----------
    x : array_like
        The signal, one-dimensional, at least ``window`` samples.
    window : int
        Samples in each fit (odd).
    order : int
        Degree of the fitted polynomial (below ``window``).
    deriv : int
        Order of the derivative (0: the smoothed signal); above ``order`` it is zero.
    delta : float
        The sample spacing (the derivative's unit is the signal's per ``delta``'s unit ** deriv).
    """
    x = np.asarray(x, dtype=float)
    _check(x, window, order, deriv, delta)
    out = np.zeros_like(x)
    if deriv > order:
        return out
    half = window // 2
    # the centred window's weights: the least-squares polynomial's deriv-th derivative at its centre
    pos = np.arange(-half, half + 1, dtype=float)
    A = pos[None, :] ** np.arange(order + 1)[:, None]               # (order + 1, window)
    rhs = np.zeros(order + 1)
    rhs[deriv] = math.factorial(deriv) / delta ** deriv
    h, *_ = np.linalg.lstsq(A, rhs, rcond=None)
    out[half: x.size - half] = np.lib.stride_tricks.sliding_window_view(x, window) @ h
    # the ends: the polynomial fitted to the first and last window, at their outer half windows
    t = np.arange(window, dtype=float)
    for seg, at, ends in ((x[:window], t[:half], slice(0, half)),
                          (x[x.size - window:], t[window - half:], slice(x.size - half, x.size))):
        poly = np.polyfit(t, seg, order)
        out[ends] = np.polyval(np.polyder(poly, deriv) if deriv else poly, at) / delta ** deriv
    return out
