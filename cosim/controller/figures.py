"""The figure of a controller design: its closed-loop poles in the s-plane."""
from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

__all__ = ["plot_design", "plot_comparison"]


def plot_design(design, fig=None) -> Figure:
    """Closed-loop poles eig(A - B K) (crosses) beside the poles asked for (circles) [1/s].

    Parameters
    ----------
    design : pendulab.cosim.controller.Design
    fig : matplotlib.figure.Figure, optional

    Returns
    -------
    matplotlib.figure.Figure
        One axes: lines ``closed loop`` and, for a placed design, ``asked for``.
    """
    fig = fig or Figure(figsize=(5.0, 4.0))
    ax = fig.subplots()
    p = np.asarray(design.closed_loop_poles)
    ax.plot(p.real, p.imag, "x", ms=9, mew=2, label="closed loop")
    if design.desired_poles is not None:
        d = np.asarray(design.desired_poles)
        ax.plot(d.real, d.imag, "o", mfc="none", ms=11, label="asked for")
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xlabel("Re [1/s]")
    ax.set_ylabel("Im [rad/s]")
    verdict = "stable" if design.stable else "UNSTABLE"
    ax.set_title(f"{design.method} on the {design.model} model: {verdict}", fontsize=10)
    ax.legend(loc="best")
    ax.grid(True, alpha=0.3)
    return fig


def plot_comparison(cmp, fig=None) -> Figure:
    """The thesis's poles as placed on its own model, and where its K puts the derived plant's."""
    fig = fig or Figure(figsize=(6.0, 4.5))
    ax = fig.subplots()
    placed, moved = np.asarray(cmp.poles), np.asarray(cmp.derived_poles_with_thesis_K)
    ax.plot(placed.real, placed.imag, "x", ms=10, mew=2, label="placed (the thesis's model)")
    ax.plot(moved.real, moved.imag, "o", mfc="none", ms=9, mew=1.5,
            label="the thesis's K on the derived plant")
    ax.axvline(0.0, color="0.3", lw=0.8)
    ax.set_xlabel("real [1/s]")
    ax.set_ylabel("imaginary [rad/s]")
    ax.set_title(f"eq. (2.66) against the derived plant, b = {cmp.params.b:g} N m s/rad")
    ax.legend(loc="best", fontsize=8)
    ax.grid(True, alpha=0.3)
    return fig
