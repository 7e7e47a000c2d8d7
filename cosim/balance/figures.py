"""Plots of a balance search: each candidate's yield against hinge damping b, and its limit cycles.

Each function takes a :class:`pendulab.cosim.balance.result.BalanceResult` (or a
:class:`~pendulab.cosim.balance.scoring.YieldResult`, a :class:`~pendulab.cosim.balance.ceiling.CeilingResult`)
and returns a matplotlib ``Figure`` (Agg canvas, never a window): a new one, or ``fig`` (cleared by
the result's ``plot(ax=...)``).
"""
from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

__all__ = ["plot_balance", "plot_yield", "plot_ceiling"]


def _yield_curve(ax, result, label):
    rows = result.yield_by_b()
    x = [np.sqrt(r["b_lo"] * r["b_hi"]) for r in rows if r["yield"] is not None]
    y = [100 * r["yield"] for r in rows if r["yield"] is not None]
    ax.plot(x, y, "o-", label=f"{label} ({100 * result.yield_fraction:.0f} %)")


def _figure(fig, size):
    if fig is None:
        fig = Figure(figsize=size)
        FigureCanvasAgg(fig)
    return fig


def plot_yield(result, fig=None) -> Figure:
    """Yield in bins of b, and the limit-cycle amplitude of each run that stayed up, for one candidate."""
    fig = _figure(fig, (9, 3.6))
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


def plot_balance(result, fig=None) -> Figure:
    """Every candidate's yield against b, the thesis's among them, b* marked."""
    fig = _figure(fig, (7, 4))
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


def plot_ceiling(ceiling, fig=None) -> Figure:
    """The catch envelopes against b (:class:`pendulab.cosim.balance.ceiling.CeilingResult`): the
    largest release tilt caught within the alpha limit by the cheap-control bound, with the rig's
    torque limit and noise, and by any controller; the criterion's tilt and b* marked."""
    fig = _figure(fig, (7, 4))
    ax = fig.add_subplot(1, 1, 1)
    d = ceiling.to_dict()
    for key, style, label in (("any_controller", ":", "any controller (infimum)"),
                              ("ceiling", "-", "cheap-control LQR (ideal sensors, unlimited torque)"),
                              ("ceiling_limited", "--", f"within {ceiling.torque_limit_nm:.3g} N m, with the noise")):
        env = d[key]["envelope"]
        ax.plot([r["b"] for r in env], [r["envelope_deg"] for r in env], style, marker=".",
                label=f"{label}: {100 * d[key]['yield']:.1f} %")
    ax.axhline(ceiling.tilt_max_deg, color="k", ls="--", lw=0.8, label=f"releases up to {ceiling.tilt_max_deg:g} deg")
    ax.axvline(ceiling.b_star, color="k", ls=":", lw=1, label=f"b* = {ceiling.b_star:.4f} (uncontrollable)")
    ax.set(xscale="log", xlabel="hinge damping b [kg m^2/s]", ylabel="largest release caught [deg]",
           ylim=(0, 1.05 * ceiling.alpha_limit_deg),
           title=f"catch envelope: |alpha| within {ceiling.alpha_limit_deg:g} deg")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig
