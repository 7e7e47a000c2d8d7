"""The figures of the DC studies: the rest point's Monte Carlo, the DC sensitivity, the trim, the
real parts' offsets and what a bench's trim leaves. Each takes its result and returns a matplotlib
``Figure`` (a new one, or ``fig`` cleared by the result's ``plot(ax=...)``), never a window."""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

__all__ = ["plot_rest_points", "plot_sensitivity", "plot_trim", "plot_offsets", "plot_residuals"]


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


def _bars(fig, names, values, ylabel, title, size=(6.0, 3.5)):
    fig = fig or Figure(figsize=size)
    ax = fig.subplots()
    ax.bar(list(names), list(values), color="C0")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.tick_params(axis="x", labelrotation=20, labelsize=8)
    fig.tight_layout()
    return fig


def plot_sensitivity(result, fig=None) -> Figure:
    """The balance point's shift [deg of alpha] per mV of offset at each node of the chain
    (:class:`pendulab.cosim.studies.sensitivity.DCSensitivity`): one bar a node."""
    return _bars(fig, result.deg_per_mv, result.deg_per_mv.values(), "balance-point shift [deg/mV]",
                 f"DC sensitivity ({result.deg_per_mnm:+.3g} deg per mN m of torque bias)")


def plot_trim(result, fig=None) -> Figure:
    """Each trim step's reading [mV] before and after, with its tolerance band
    (:class:`pendulab.cosim.studies.trim.TrimResult`): bar series ``before`` and ``after``."""
    fig = fig or Figure(figsize=(6.0, 3.5))
    ax = fig.subplots()
    keys = [r.step.key for r in result.readings]
    x = np.arange(len(keys))
    ax.bar(x - 0.2, [r.before_v * 1e3 for r in result.readings], 0.4, label="before")
    ax.bar(x + 0.2, [r.after_v * 1e3 for r in result.readings], 0.4, label="after")
    for i, r in enumerate(result.readings):
        lo, hi = (r.step.target_v - r.step.tolerance_v) * 1e3, (r.step.target_v + r.step.tolerance_v) * 1e3
        ax.plot([i - 0.45, i + 0.45], [lo, lo], "k:", lw=0.8)
        ax.plot([i - 0.45, i + 0.45], [hi, hi], "k:", lw=0.8)
    ax.set_xticks(x, keys)
    ax.set_yscale("symlog", linthresh=0.1)
    ax.set_ylabel("reading at the test point [mV]")
    ax.set_title("the trim procedure: " + ("every step within tolerance" if result.ok else "OUT OF TOLERANCE"))
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_offsets(result, fig=None) -> Figure:
    """Each block's measured output offset [mV] (:class:`pendulab.cosim.studies.realparts.RealParts`)."""
    o = result.offsets()
    return _bars(fig, [k.removesuffix("_v") for k in o], [v * 1e3 for v in o.values()], "offset [mV]",
                 f"{result.part}: the measured chain's offsets")


def plot_residuals(result, fig=None) -> Figure:
    """Each trim step's and lock's share [deg] of the rest-point error a careful bench is left with
    (:class:`pendulab.cosim.studies.trim_residual.TrimResiduals`)."""
    names = [s.key for s in result.steps] + [f"{lk.key} lock" for lk in result.locks]
    values = [s.residual_deg for s in result.steps] + [lk.residual_deg for lk in result.locks]
    return _bars(fig, names, values, "rest-point error [deg]",
                 f"a careful bench's trim: within +/-{result.worst_deg:.2g} deg")
