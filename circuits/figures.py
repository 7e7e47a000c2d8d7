"""Figures of the circuits' results: a sizing's errors against its targets (no pyplot, no window)."""
from __future__ import annotations

from matplotlib.figure import Figure

__all__ = ["plot_sizing"]


def plot_sizing(sizing, fig=None) -> Figure:
    """Each target's relative error [%] as a bar, titled with the worst."""
    fig = fig or Figure(figsize=(6.0, 3.5))
    ax = fig.subplots()
    names = list(sizing.targets)
    ax.bar(names, [100 * sizing.errors[n] for n in names], color="tab:blue")
    ax.axhline(0.0, color="0.3", lw=0.8)
    ax.set_ylabel("error [%]")
    ax.set_title(f"{sizing.kind} sizing: worst error {100 * sizing.worst_error:.3f} %")
    return fig
