"""Plots of a Monte-Carlo result: histograms of the realised gains, poles, amplitudes, characteristics.

Each function takes a :class:`pendulab.cosim.studies.montecarlo.MonteCarloResult` and returns a matplotlib
``Figure`` (Agg canvas, never a window). In every panel the random samples are the histogram, the
nominal design a dashed black line and the worst-case corners thin grey lines. The panels sit on a
fixed grid (no layout engine), so saving draws each figure once.
"""
from __future__ import annotations

import io
import math

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from pendulab.analysis.figures import PNG, mark_laid_out

__all__ = ["plot_histograms", "plot_characteristics", "characteristic_circuits", "figure_png", "HISTOGRAM_PANELS"]

#: (title, x label, getter(result, kind) -> array) for :func:`plot_histograms`
HISTOGRAM_PANELS = (
    ("K_alpha realised / designed", "ratio", lambda r, k: r.K_ratio(k)[:, 0]),
    ("K_alpha_dot realised / designed", "ratio", lambda r, k: r.K_ratio(k)[:, 1]),
    ("K_beta realised / designed", "ratio", lambda r, k: r.K_ratio(k)[:, 2]),
    ("K_beta_dot realised / designed", "ratio", lambda r, k: r.K_ratio(k)[:, 3]),
    ("max Re(pole), thesis model", "1/s", lambda r, k: r.max_real_pole("thesis", k)),
    ("max Re(pole), derived model", "1/s", lambda r, k: r.max_real_pole("derived", k)),
    ("alpha amplitude (dead zone)", "deg", lambda r, k: r.alpha_amplitude(k)),
    ("bridge slope", "V/deg", lambda r, k: r.values("bridge.gain_v_per_deg", k)),
    ("differentiator kd", "s", lambda r, k: r.values("differentiator.kd_s", k)),
)


#: the panels' grid, in inches: margins and gaps fixed rather than found by a layout engine, which
#: measures every tick label and title several times (constrained layout took 60 % of a figure)
# the right margin holds half of a panel's last tick label ("-1.04" ran off the edge at 0.15 in)
_LEFT_IN, _RIGHT_IN, _TOP_IN, _BOTTOM_IN, _WGAP_IN, _HGAP_IN = 0.65, 0.35, 0.55, 0.5, 0.75, 0.75


def _new_figure(n_panels: int, cols: int = 3, fig=None):
    rows = max(1, math.ceil(n_panels / cols))
    w, h = 4.0 * cols, 2.8 * rows
    if fig is None:
        fig = Figure(figsize=(w, h))
        FigureCanvasAgg(fig)
    else:  # a figure of the caller's (result.plot(ax=...)): drawn at its own size
        w, h = fig.get_size_inches()
    aw = (w - _LEFT_IN - _RIGHT_IN - _WGAP_IN * (cols - 1)) / cols
    ah = (h - _TOP_IN - _BOTTOM_IN - _HGAP_IN * (rows - 1)) / rows
    fig.subplots_adjust(left=_LEFT_IN / w, right=1 - _RIGHT_IN / w, bottom=_BOTTOM_IN / h, top=1 - _TOP_IN / h,
                        wspace=_WGAP_IN / aw, hspace=_HGAP_IN / ah)
    axes = [fig.add_subplot(rows, cols, i + 1) for i in range(n_panels)]
    return mark_laid_out(fig), axes


def _panel(ax, title, xlabel, samples, nominal, corners, bins=30):
    v = np.asarray(samples, dtype=float)
    v = v[np.isfinite(v)]
    if v.size:
        # one filled outline, not a rectangle a bin: the same picture, a 30th of the artists
        ax.hist(v, bins=bins, color="tab:blue", alpha=0.8, histtype="stepfilled", label=f"samples (n={v.size})")
    c = np.asarray(corners, dtype=float)
    c = c[np.isfinite(c)]
    if c.size:  # the corners as one collection of lines the axes' height
        ax.vlines(c, 0.0, 1.0, transform=ax.get_xaxis_transform(), colors="0.55", lw=0.8)
    for c in np.asarray(nominal, dtype=float):
        if np.isfinite(c):
            ax.axvline(c, color="k", ls="--", lw=1.2, label="nominal")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("count")
    # four ticks a side: five-digit labels at a panel's width otherwise run into each other
    ax.xaxis.set_major_locator(MaxNLocator(nbins=4))
    ax.yaxis.set_major_locator(MaxNLocator(nbins=4, integer=True))


def plot_histograms(result, bins: int = 30, fig=None) -> Figure:
    """Realised gain ratios, the largest pole real part on each model, alpha amplitude, bridge, kd.

    Returns
    -------
    matplotlib.figure.Figure
        One axes per entry of :data:`HISTOGRAM_PANELS`, in that order.
    """
    fig, axes = _new_figure(len(HISTOGRAM_PANELS), fig=fig)
    for ax, (title, xlabel, get) in zip(axes, HISTOGRAM_PANELS):
        _panel(ax, title, xlabel, get(result, "random"), get(result, "nominal"), get(result, "corner"), bins)
        if title.startswith("max Re"):
            ax.axvline(0.0, color="tab:red", lw=1.0)
        if title.startswith("alpha amplitude"):
            fell = result.fell("random")
            if fell.size:
                ax.text(0.98, 0.95, f"fell: {int(fell.sum())} of {fell.size}", transform=ax.transAxes,
                        ha="right", va="top", fontsize=8)
    axes[0].legend(fontsize=7)
    t = result.tolerances
    fig.suptitle(f"Monte Carlo: {result.n_samples} samples (seed {result.seed}), R {100 * t.R:g} %, "
                 f"C {100 * t.C:g} %, pot {100 * t.pot:g} %, {t.distribution}", fontsize=10)
    return fig


def plot_characteristics(result, quantities=None, bins: int = 30, circuit: str | None = None) -> Figure:
    """Histograms of measured characteristics (default: every figure that varies across samples).

    ``circuit``: only that circuit's figures (``"bridge"``), panels titled without its prefix; a
    report shows one such figure per circuit, each readable at a page's width.
    """
    if quantities is None:
        quantities = []
        for q in result.quantities():
            if circuit is not None and not q.startswith(f"{circuit}."):
                continue
            v = result.values(q)
            v = v[np.isfinite(v)]
            if v.size > 1 and np.ptp(v) > 1e-9 * max(1e-30, np.abs(v).max()):
                quantities.append(q)
    quantities = list(quantities) or result.quantities()[:1]
    fig, axes = _new_figure(len(quantities), cols=3)
    for ax, q in zip(axes, quantities):
        title = q.split(".", 1)[1] if circuit is not None and "." in q else q
        _panel(ax, title, "", result.values(q), result.values(q, "nominal"), result.values(q, "corner"), bins)
    what = f"{circuit}: " if circuit else ""
    fig.suptitle(f"{what}measured characteristics over {result.n_samples} Monte-Carlo samples (ngspice)",
                 fontsize=10)
    return fig


def characteristic_circuits(result) -> list[str]:
    """The circuits with a measured figure that varies across the samples (one figure each)."""
    out = []
    for q in result.quantities():
        name = q.split(".", 1)[0]
        v = result.values(q)
        v = v[np.isfinite(v)]
        if name not in out and v.size > 1 and np.ptp(v) > 1e-9 * max(1e-30, np.abs(v).max()):
            out.append(name)
    return out


def figure_png(fig: Figure, dpi: int = 100) -> bytes:
    """The figure as PNG bytes, without a software/version stamp (the same data, the same bytes)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None}, **PNG)
    return buf.getvalue()
