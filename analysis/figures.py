"""Figures of the analysis's results (Bode data, measured characteristics), and saving any figure.

Plot functions take a result and return a :class:`matplotlib.figure.Figure` made without pyplot, so
nothing opens a window and no backend is chosen at import; saving writes PNG and SVG atomically.
The results' ``.plot()`` delegate here (python-control's ``timeresp`` / ``timeplot`` pattern)."""
from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from pendulab.analysis.jsonio import atomic_write_bytes

__all__ = ["bode_plot", "plot_characteristic", "save_figure", "mark_laid_out"]

#: PNG's zlib level: 3 instead of Pillow's 6 encodes a figure a sixth faster (the report's 40:
#: about 1 s) for files about 12 % larger
PNG = {"pil_kwargs": {"compress_level": 3}}

#: the attribute that marks a figure as laid out by its plot function (:func:`mark_laid_out`)
_LAID_OUT = "_pendulab_laid_out"


def mark_laid_out(fig):
    """Mark ``fig`` as laid out (its subplot positions final): :func:`save_figure` then adds no
    ``tight_layout``, which measures every label once more. Returns ``fig``."""
    setattr(fig, _LAID_OUT, True)
    return fig


def save_figure(fig, path, formats=("png", "svg")) -> list[Path]:
    """Save ``fig`` as ``path`` with each suffix in ``formats`` (written then renamed).

    The layout is made once, before the first format (``tight_layout`` unless the figure has a
    layout engine of its own or its plot function laid it out, :func:`mark_laid_out`), and each
    format renders the figure once: ``bbox_inches="tight"`` would draw it an extra time per
    format to find its extent, and so does a layout engine (matplotlib's savefig draws a figure
    with one twice: once for the engine, once to render).
    """
    path = Path(path)
    stem = path.with_suffix("") if path.suffix.lower() in (".png", ".svg") else path
    if fig.get_layout_engine() is None and not getattr(fig, _LAID_OUT, False):
        fig.tight_layout()
    out = []
    for fmt in formats:
        buf = io.BytesIO()
        fig.savefig(buf, format=fmt, dpi=120, **(PNG if fmt == "png" else {}))
        target = stem.with_suffix(f".{fmt}")
        atomic_write_bytes(target, buf.getvalue())
        out.append(target)
    return out


def bode_plot(data, fig=None):
    """Figure A-6 style: magnitude and phase against frequency in Hz (rad/s on a second axis)."""
    own = fig is None
    fig = fig or Figure(figsize=(7.5, 6.5))
    ax_m, ax_p = fig.subplots(2, 1, sharex=True)
    f = data.freq_hz
    ax_m.semilogx(f, data.mag_db, "b-", lw=1.8, label="ngspice")
    ax_m.semilogx(f, data.ideal_mag_db, "k--", lw=1.2, label=data.ideal_label)
    ax_p.semilogx(f, data.phase_deg, "b-", lw=1.8, label="ngspice")
    ax_p.semilogx(f, data.ideal_phase_deg, "k--", lw=1.2, label=data.ideal_label)
    for k, w in enumerate(data.breaks_rad_s):
        fb = w / (2 * math.pi)
        for ax in (ax_m, ax_p):
            ax.axvline(fb, color="r", ls=":", lw=1)
        ax_m.annotate(f"{fb:.1f} Hz\n({w:.4g} rad/s)", (fb, ax_m.get_ylim()[0]), xytext=(3, 5 + 24 * k),
                      textcoords="offset points", fontsize=8, color="r")
    ax_m.set_ylabel("Magnitude (dB)")
    ax_p.set_ylabel("Phase (degrees)")
    ax_p.set_xlabel("Frequency (Hz)")
    ax_m.set_title(f"{data.circuit}: frequency response")
    ax_m.legend(loc="best", fontsize=8)
    ax_m.grid(True, which="both", alpha=0.3)
    ax_p.grid(True, which="both", alpha=0.3)
    top = ax_m.secondary_xaxis("top", functions=(lambda x: 2 * np.pi * x, lambda w: w / (2 * np.pi)))
    top.set_xlabel("Frequency (rad/s)")
    if own:
        # a fixed layout (the labels' room measured on the three circuits' figures): tight_layout
        # updated both log axes' ticks and the secondary axis' once more, 45 % of the figure's cost
        fig.subplots_adjust(left=0.11, right=0.97, bottom=0.08, top=0.87, hspace=0.1)
    else:
        fig.tight_layout()
    return mark_laid_out(fig)


def _plot_against_targets(ax, ch):
    """A circuit without a static map to draw (the summer, the position controller): each figure
    measured over its target, with its tolerance band."""
    rows = [c for c in ch.comparisons if c.target and math.isfinite(c.measured)]
    names = [c.quantity for c in rows]
    ratio = np.array([c.measured / c.target for c in rows])
    band = np.array([c.limit / abs(c.target) for c in rows])
    y = np.arange(len(rows))
    ax.barh(y, ratio - 1.0, left=1.0, color=["tab:blue" if c.ok else "tab:red" for c in rows], height=0.5)
    ax.errorbar(np.ones(len(rows)), y, xerr=band, fmt="none", ecolor="0.4", capsize=6, lw=1,
                label="tolerance")
    ax.axvline(1.0, color="k", lw=1)
    ax.set_yticks(y, [f"{n}\n{c.measured:.4g} / {c.target:.4g} {c.unit}" for n, c in zip(names, rows)],
                  fontsize=8)
    ax.set_xlabel("measured / target")
    span = max(float(np.max(np.abs(ratio - 1.0))) if rows else 0.0, float(np.max(band)) if rows else 0.01) * 1.3
    ax.set_xlim(1.0 - span, 1.0 + span)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(f"{ch.circuit}: measured against its targets (ngspice)")


_LABELS = {"beta_deg": "Pot angle beta (deg)", "v_in_v": "V_in (V)", "v_out_v": "V_out (V)",
           "alpha_deg": "Motor angle alpha (deg)", "enabled": "Servo input enabled"}


def plot_characteristic(ch, fig=None):
    """The static map of a measured characteristic (transfer curve), with its key figures."""
    fig = fig or Figure(figsize=(6.5, 4.5))
    ax = fig.subplots()
    t = ch.table
    if ch.circuit == "range_limit":
        c = ch.curves
        ax.plot(c["alpha_deg"], c["v_out_v"], "b-", lw=1.2)
        for k in ("trip_pos_deg", "release_pos_deg", "trip_neg_deg", "release_neg_deg"):
            ax.axvline(ch.figures[k], color="r" if "trip" in k else "g", ls=":", lw=1)
        ax.set_xlabel(_LABELS["alpha_deg"])
        ax.set_ylabel("Servo amplifier input (V)")
        ax.set_title("range limit: relay trips (red) and releases (green)")
    elif ch.circuit == "differentiator":
        c = ch.curves
        ax.plot(c["t_s"], c["v_out_v"], "b-", label="V_out")
        ax.plot(c["t_s"], c["v_in_v"], "k--", label="V_in (ramp)")
        ax.set_xlabel("Time (s)")
        ax.set_ylabel("Voltage (V)")
        ax.set_title(f"differentiator: ramp response, K_d = {ch.figures['kd_s']:.4g} s")
        ax.legend()
    elif t and len(t.get("x", [])) > 2:
        ax.plot(t["x"], t["y"], "b-", lw=1.5)
        ax.set_xlabel(_LABELS.get(t["x_name"], t["x_name"]))
        ax.set_ylabel(_LABELS.get(t["y_name"], t["y_name"]))
        ax.set_title(f"{ch.circuit}: measured transfer characteristic")
    else:
        _plot_against_targets(ax, ch)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    return mark_laid_out(fig)
