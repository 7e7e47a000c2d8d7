"""Figures and the animation of closed-loop runs and studies (made without pyplot: nothing opens a window).

* :func:`plot_cosim` - Figures 3-4 and 6-1 as ``plot_penddemo.m`` (Appendix B.6) draws them:
  alpha (dotted) and beta (solid) above, theta below, degrees against seconds;
* :func:`animate_cosim` - the pendulum on its arcing base, the geometry of ``pendan.m``
  (Appendix B.5) with the rig's real R and L, as a GIF;
* :func:`plot_study` - a study's simulated and describing-function amplitudes.
"""
from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

__all__ = ["plot_cosim", "plot_batch", "animate_cosim", "plot_study", "save_figure"]


def save_figure(fig, path, formats=("png", "svg")):
    """Save ``fig`` as PNG and SVG beside ``path``'s stem, atomically (:func:`pendulab.analysis.figures.save_figure`)."""
    from pendulab.analysis.figures import save_figure as _save

    return _save(fig, path, formats)


def plot_cosim(result, fig=None) -> Figure:
    """alpha and beta above, theta below [deg] against time [s] (Figure 6-1, plot_penddemo.m).

    Parameters
    ----------
    result : pendulab.cosim.loop.CosimResult
    fig : matplotlib.figure.Figure, optional

    Returns
    -------
    matplotlib.figure.Figure
        Axes 0: lines ``Alpha`` and ``Beta``, the peak |alpha| over the whole run (a marker labelled
        ``peak |alpha| ...``), the catch (a vertical line ``caught at ...``; none when the run fell)
        and the late cycle (a band ``late cycle +/-...`` over the second half); axes 1: ``Theta``.
    """
    own = fig is None
    fig = fig or Figure(figsize=(7.0, 5.5))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    if own:
        # a fixed layout with room for six-character tick labels ("-0.002"): tight_layout measured
        # every label once more before saving, a third of the figure's cost (13 of them a report)
        from pendulab.analysis.figures import mark_laid_out

        # (right: half the last time tick, "1.75", inside the canvas)
        fig.subplots_adjust(left=0.13, right=0.965, bottom=0.09, top=0.94, hspace=0.1)
        mark_laid_out(fig)
    t = result.t
    deg = 180.0 / math.pi
    ax1.plot(t, result.x[:, 0] * deg, "b:", label="Alpha")  # plot_penddemo.m: 'b:' alpha, 'b-' beta
    ax1.plot(t, result.x[:, 2] * deg, "b-", label="Beta")
    _mark_peak_and_catch(ax1, result)
    ax1.set_ylabel("Angle (degrees)")
    c = result.config
    title = _wrap_at_commas(f"Response of the Pendulum ({run_label(c)})", 80)
    ax1.set_title(title, fontsize=10)
    if own and "\n" in title:
        # the fixed layout's top margin holds one line of title at this width (7 in, 10 pt: ~80 characters)
        fig.subplots_adjust(top=0.91)
    ax1.legend(loc="upper right", fontsize=8)
    ax1.grid(True, alpha=0.3)
    ax2.plot(t, (result.x[:, 0] + result.x[:, 2]) * deg, "b-", label="Theta")
    ax2.set_xlabel("Time (sec)")
    ax2.set_ylabel("Angle (degrees)")
    ax2.legend(loc="upper right")
    ax2.grid(True, alpha=0.3)
    if result.fell:
        # the legend sits upper right: the fall is marked by a line and a label at the upper left
        for ax in (ax1, ax2):
            ax.axvline(t[-1], color="r", ls="--", lw=1)
        ax2.text(0.02, 0.95, f"fell ({result.fell_reason}) at {t[-1]:.2f} s", transform=ax2.transAxes,
                 ha="left", va="top", color="r", fontsize=9,
                 bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8})
    return fig


def _mark_peak_and_catch(ax, result):
    """The run's peak |alpha| (the release's catch included), when it was caught and its late cycle,
    as its summary has them (issue 24: the peak, not only the late cycle)."""
    s = result.summary()
    peak, tp = s["alpha_peak_deg"], s["alpha_peak_time_s"]
    if tp is None or not math.isfinite(peak):
        return
    k = int(np.argmin(np.abs(result.t - tp)))
    ax.plot([tp], [math.degrees(result.x[k, 0])], "ro", ms=5, label=f"peak |alpha| {peak:.2f} deg at {tp:.2f} s")
    late = s["alpha_amplitude_deg"]
    if s["catch_time_s"] is not None:
        ax.axvline(s["catch_time_s"], color="g", ls="-.", lw=1, label=f"caught at {s['catch_time_s']:.2f} s")
    if late is not None and math.isfinite(late) and not result.fell:
        half = result.t >= 0.5 * result.t[-1]
        ax.fill_between(result.t[half], -late, late, color="b", alpha=0.12, lw=0,
                        label=f"late cycle +/-{late:.2f} deg")


def _wrap_at_commas(text: str, width: int) -> str:
    """``text`` broken into lines of at most ``width`` characters, only after its commas (a run's
    label keeps each of its items whole: "dead zone 100 % of T_f (A.5 thresholds)")."""
    lines = [""]
    for item in text.split(", "):
        if lines[-1] and len(lines[-1]) + 2 + len(item) > width:
            lines[-1] += ","
            lines.append(item)
        else:
            lines[-1] = f"{lines[-1]}, {item}" if lines[-1] else item
    return "\n".join(lines)


def run_label(c) -> str:
    """What was run, in words: ``spice, thesis model, dead zone 1 % of T_f, compensator``."""
    if c.friction == "none":
        friction = "no friction"
    elif c.friction == "deadzone":
        friction = (f"dead zone {100 * c.deadzone_fraction:g} % of T_f"
                    + (" (A.5 thresholds)" if c.asymmetric_deadzone else ""))
    else:
        friction = f"Coulomb friction {100 * c.deadzone_fraction:g} % of T_f"
    parts = [c.fidelity, f"{c.model} model"]
    if c.design_model and c.design_model != c.model:
        parts.append(f"K on the {c.design_model} model")
    parts.append(friction)
    if c.compensator:
        parts.append("compensator")
    if any(c.noise_std):
        parts.append("sensor noise")
    return ", ".join(parts)


def plot_batch(batch, fig=None, max_lines: int = 200) -> Figure:
    """alpha [deg] against time [s] of every run of a batch (a fallen run ends at its fall).

    Parameters
    ----------
    batch : pendulab.cosim.loop.BatchResult
    fig : matplotlib.figure.Figure, optional
    max_lines : int
        At most this many runs are drawn (evenly spread over the batch).

    Returns
    -------
    matplotlib.figure.Figure
        One axes, a line per run drawn (red where the run fell).
    """
    fig = fig or Figure(figsize=(7.0, 4.0))
    ax = fig.subplots()
    n = len(batch)
    idx = np.unique(np.linspace(0, n - 1, min(n, max_lines)).astype(int))
    deg = 180.0 / math.pi
    fell = batch.fell
    for i in idx:
        e = int(batch.end_index[i]) + 1
        ax.plot(batch.t[:e], batch.x[i, :e, 0] * deg, color="tab:red" if fell[i] else "tab:blue",
                lw=0.8, alpha=0.6)
    c = batch.configs[0]
    ax.set_title(f"{n} runs ({c.fidelity}, {c.model} plant): {n - int(fell.sum())} up, {int(fell.sum())} fell "
                 f"(red)", fontsize=10)
    ax.set_xlabel("Time (sec)")
    ax.set_ylabel("Alpha (degrees)")
    ax.grid(True, alpha=0.3)
    return fig


def animate_cosim(result, path, fps: int = 10, max_frames: int = 120, size_in: float = 3.2, dpi: int = 60):
    """Write a GIF of the pendulum on its arcing base (``pendan.m``, Appendix B.5).

    The pivot P is at (R sin alpha, R cos alpha) from the motor axis Q, the pendulum's centre of
    mass at P + L (sin theta, cos theta), with the rig's R and L; frames are sampled at ``fps``
    from the run (at most ``max_frames``, the run's time stretched to fit), written to a temporary
    file and renamed.

    Parameters
    ----------
    result : pendulab.cosim.loop.CosimResult
    path : path-like
        The ``.gif`` to write.
    fps : int
        Frames per second of the GIF (and of the run's sampling) [1/s].
    max_frames : int
        Cap on the number of frames.

    Returns
    -------
    pathlib.Path
    """
    if isinstance(fps, bool) or not isinstance(fps, int) or fps <= 0:
        raise ValueError(f"fps must be a positive integer, got {fps!r}")
    if isinstance(max_frames, bool) or not isinstance(max_frames, int) or max_frames <= 0:
        raise ValueError(f"max_frames must be a positive integer, got {max_frames!r}")
    path = Path(path)
    p = result.config.params
    R, L = p.R, 2 * p.L  # draw the rod to twice the centre of mass, as a uniform rod would be
    t = result.t
    n = int(min(max_frames, max(2, math.floor(t[-1] * fps) + 1)))
    tf = np.linspace(t[0], t[-1], n)
    a = np.interp(tf, t, result.x[:, 0])
    th = np.interp(tf, t, result.x[:, 0] + result.x[:, 2])
    fig = Figure(figsize=(size_in, size_in), dpi=dpi)
    ax = fig.add_subplot(1, 1, 1)
    span = 1.15 * (R + L)
    ax.set_xlim(-span, span)
    ax.set_ylim(-0.45 * span, span)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    arc = np.linspace(-math.pi / 2, math.pi / 2, 60)
    ax.plot(R * np.sin(arc), R * np.cos(arc), ":", color="0.6", lw=1)
    ax.plot([0], [0], "ko", ms=4)
    ax.plot([-0.3 * span, 0.3 * span], [-0.35 * span] * 2, "-", color="0.3", lw=3)  # the bench
    (arm,) = ax.plot([], [], "-", color="0.35", lw=3)
    (block,) = ax.plot([], [], "-", color="tab:blue", lw=6, solid_capstyle="butt")
    (rod,) = ax.plot([], [], "-", color="tab:red", lw=2)
    (bob,) = ax.plot([], [], "o", color="tab:red", ms=5)
    label = ax.text(0.03, 0.95, "", transform=ax.transAxes, fontsize=8, va="top")
    half = 0.18 * R  # half-width of the base block, across the arm

    def draw(k):
        xp, yp = R * math.sin(a[k]), R * math.cos(a[k])
        arm.set_data([0, xp], [0, yp])
        cx, cy = half * math.cos(a[k]), -half * math.sin(a[k])  # pendan.m: PDcosA, PDsinA
        block.set_data([xp - cx, xp + cx], [yp - cy, yp + cy])
        xe, ye = xp + L * math.sin(th[k]), yp + L * math.cos(th[k])
        rod.set_data([xp, xe], [yp, ye])
        bob.set_data([xp + 0.5 * L * math.sin(th[k])], [yp + 0.5 * L * math.cos(th[k])])
        label.set_text(f"t = {tf[k]:5.2f} s")
        return arm, block, rod, bob, label

    path.parent.mkdir(parents=True, exist_ok=True)
    from pendulab.circuits.atomic import file_mode

    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".gif")
    os.close(fd)
    try:
        _write_gif(fig, draw, n, fps, tmp)
        os.chmod(tmp, file_mode())          # mkstemp's 0600 -> what the user's umask gives
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def _write_gif(fig, draw, n: int, fps: int, path) -> None:
    """Draw frames ``draw(0..n-1)`` of ``fig`` and write them as a looping GIF at ``fps``.

    The still background (arc, axis, bench, the axes' frame) is rendered once and each frame
    restores it and draws only the artists ``draw`` returns on top (blitting), which saves about a
    quarter of an animation's CPU (most of the rest is the time label's text rendering). The
    frames are a full redraw's pixel for pixel while the moving artists stay inside the axes'
    frame (a full redraw draws the spines over them), as the pendulum does (the limits are 1.15
    times its reach); ``tests/test_gif_blit.py``. Every frame has the same few colours, so
    one palette, taken from the first frame, serves all of them: Pillow's own GIF writer
    (matplotlib's PillowWriter) quantizes each frame afresh, which was most of the rest.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from PIL import Image

    canvas = FigureCanvasAgg(fig)
    moving = draw(0)
    for a in moving:
        a.set_animated(True)       # left out of the background's draw
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    frames = []
    for k in range(n):
        canvas.restore_region(background)
        for a in draw(k):
            a.axes.draw_artist(a)
        frames.append(Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3].copy()))
    for a in moving:
        a.set_animated(False)
    palette = frames[0].quantize(colors=128, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    indexed = [palette] + [f.quantize(palette=palette, dither=Image.Dither.NONE) for f in frames[1:]]
    indexed[0].save(path, format="GIF", save_all=True, append_images=indexed[1:], duration=int(round(1000 / fps)),
                    loop=0)


def plot_study(study, fig=None) -> Figure:
    """Simulated (markers) and describing-function (dashed) alpha amplitude against the sweep.

    Lines are labelled ``simulated`` and ``describing function``; the thesis's points (dead
    zone study) ``thesis (Figure 6-2)``.
    """
    fig = fig or Figure(figsize=(7.0, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    x = study.column(study.x_name)
    if study.name == "deadzone":
        xs, xlabel = 100 * x, "Dead zone (% of T_f = 0.0306 N m)"
    else:
        xs, xlabel = x, "Hinge damping b (N m s/rad)"
    sim = study.column("sim_alpha_amplitude_deg")
    df = study.column("df_alpha_amplitude_deg")
    fell = np.array([bool(r["fell"]) for r in study.rows])
    ax.plot(xs, np.where(fell, np.nan, sim), "bo-", label="simulated")
    if fell.any():
        ax.plot(xs[fell], sim[fell], "rx", ms=9, label="fell")
    ax.plot(xs, df, "k--", label="describing function")
    th = study.column("thesis_alpha_deg")
    if np.isfinite(th).any():
        m = np.isfinite(th)
        ax.plot(xs[m], th[m], "r*", ms=12, label="thesis (Figure 6-2)")
        for xv, tv in zip(xs[m], th[m]):
            ax.annotate(f"±{tv:g}°", (xv, tv), xytext=(6, -12), textcoords="offset points", color="r")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("alpha amplitude (degrees)")
    ax.set_title(f"Limit cycle of alpha: {study.name} study ({study.base.fidelity}, {study.base.model} model)",
                 fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend()
    return fig
