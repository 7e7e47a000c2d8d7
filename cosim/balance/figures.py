"""Plots of a balance search: each candidate's yield against hinge damping b, and its limit cycles.

Each function takes a :class:`pendulab.cosim.balance.search.BalanceResult` (or a
:class:`~pendulab.cosim.balance.scoring.YieldResult`) and returns a matplotlib ``Figure`` (Agg
canvas, never a window).
"""
from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["plot_balance", "plot_yield"]


def _yield_curve(ax, result, label):
    rows = result.yield_by_b()
    x = [np.sqrt(r["b_lo"] * r["b_hi"]) for r in rows if r["yield"] is not None]
    y = [100 * r["yield"] for r in rows if r["yield"] is not None]
    ax.plot(x, y, "o-", label=f"{label} ({100 * result.yield_fraction:.0f} %)")


def plot_yield(result, ax=None) -> Figure:
    """Yield in bins of b, and the limit-cycle amplitude of each run that stayed up, for one candidate."""
    fig = Figure(figsize=(9, 3.6))
    FigureCanvasAgg(fig)
    a1, a2 = fig.subplots(1, 2)
    _yield_curve(a1, result, result.candidate.name)
    a1.set(xscale="log", xlabel="hinge damping b [kg m^2/s]", ylabel="yield [%]", ylim=(-5, 105),
           title="yield against b")
    up = [s for s in result.scores if s.fell_reason is None]
    a2.semilogx([s.b for s in up], [s.max_alpha_deg for s in up], ".", ms=3, label="max |alpha|")
    a2.axhline(result.alpha_limit_deg, color="k", ls="--", lw=0.8, label="limit")
    a2.set(xlabel="hinge damping b [kg m^2/s]", ylabel="|alpha| [deg]", title="runs that stayed up")
    a2.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_balance(result, ax=None) -> Figure:
    """Every candidate's yield against b, the thesis's among them, b* marked."""
    fig = Figure(figsize=(7, 4))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    for r in result.results:
        if r.candidate.structure != "cascade":  # the cascade's loop is the state feedback's
            _yield_curve(ax, r, r.candidate.name)
    if result.rig_change is not None:
        _yield_curve(ax, result.rig_change, result.rig_change.candidate.name + " (rig change)")
    ax.axvline(result.b_star, color="k", ls=":", lw=1, label=f"b* = {result.b_star:.4f} (uncontrollable)")
    ax.set(xscale="log", xlabel="hinge damping b [kg m^2/s]", ylabel="yield [%]", ylim=(-5, 105),
           title="balance: yield against hinge damping")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig
