"""The figure of the rest point's Monte Carlo: where each sample rests, untrimmed and trimmed."""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

__all__ = ["plot_rest_points"]


def plot_rest_points(result, fig=None) -> Figure:
    """Rest points [deg of alpha] per sample, untrimmed and trimmed, beside the range limit.

    Parameters
    ----------
    result : pendulab.cosim.studies.dcrest.DCMonteCarloResult
    fig : matplotlib.figure.Figure, optional

    Returns
    -------
    matplotlib.figure.Figure
        One axes: point series ``untrimmed``, ``untrimmed, past the range limit`` and ``trimmed``.
    """
    fig = fig or Figure(figsize=(6.0, 3.5))
    ax = fig.subplots()
    n = np.arange(len(result.untrimmed_deg))
    rest = ~result.untrimmed_range_limit & np.isfinite(result.untrimmed_deg)
    ax.plot(n[rest], result.untrimmed_deg[rest], "o", label="untrimmed")
    past = result.untrimmed_range_limit
    ax.plot(n[past], np.clip(result.untrimmed_deg[past], -90, 90), "x", color="C3",
            label="untrimmed, past the range limit")
    ax.plot(n, result.trimmed_deg, "s", mfc="none", color="C2", label="trimmed")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlabel("sample")
    ax.set_ylabel("rest point alpha [deg]")
    ax.set_title(f"{result.part}: the friction-free loop's rest point (seed {result.seed})")
    ax.legend(fontsize=8)
    return fig
