"""Progress where work is long, and figures that say what ran (issue 11)."""
import argparse
import sys
import types

import numpy as np
import pytest

from pendulab.cli.main import main
from pendulab.progress import ProgressBar, progress_bar, wanted


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("ns, enabled, expect", [
    (dict(quiet=True, progress=True), None, False),     # --quiet wins
    (dict(quiet=False, progress=True), None, True),     # asked for
    (dict(), None, False),                              # piped (pytest's stderr is no terminal)
    (dict(), False, False),
    (dict(), True, True),
], ids=["quiet", "progress", "piped", "off", "on"])
def test_when_a_bar_is_wanted(ns, enabled, expect, monkeypatch):
    monkeypatch.delenv("PENDULAB_PROGRESS", raising=False)
    assert wanted(argparse.Namespace(**ns), enabled) is expect


def test_a_notebook_gets_a_bar(monkeypatch):
    class ZMQInteractiveShell:
        pass

    fake = types.ModuleType("IPython")
    fake.get_ipython = lambda: ZMQInteractiveShell()
    monkeypatch.setitem(sys.modules, "IPython", fake)
    monkeypatch.delenv("PENDULAB_PROGRESS", raising=False)
    assert wanted(argparse.Namespace()) is True
    fake.get_ipython = lambda: None     # plain IPython in a terminal: its stderr decides
    assert wanted(argparse.Namespace()) is False


def test_the_bar_counts_and_notes():
    with ProgressBar(7, "report", show=True) as bar:
        bar.note("[3/7] designing")
        assert bar.count == 2
        bar.to(7, 7)
        assert bar.count == 7
    silent = progress_bar(3, "x", enabled=False)
    silent.update("a")
    assert not silent.shown and silent.count == 1


def test_analyze_shows_progress_only_when_asked(capsys):
    code, out, err = run(capsys, "analyze", "differentiator", "--progress")
    assert code == 0 and "analyze" in err and "100%" in err
    code, out, err = run(capsys, "analyze", "differentiator")          # piped: quiet
    assert code == 0 and err == ""
    code, out, err = run(capsys, "analyze", "differentiator", "--progress", "-q")
    assert code == 0 and err == ""


def test_cosim_spice_reports_progress_from_the_ngspice_worker(capsys, tmp_path):
    code, out, err = run(capsys, "--progress", "cosim", "--fidelity", "spice", "--t-end", "0.4",
                         "--no-animation", "--out", tmp_path)
    assert code == 0, err
    assert "cosim spice" in err and "/400" in err       # 400 exchanges of 1 ms
    code, out, err = run(capsys, "cosim", "--fidelity", "spice", "--t-end", "0.4", "--no-animation",
                         "--out", tmp_path, "--progress", "--quiet")
    assert code == 0 and err == ""


def test_runner_progress_callback_sees_every_report(runner):
    from pendulab.cosim.loop import LoopConfig
    from pendulab.cosim.loop.lockstep import run_spice_here

    seen = []
    runner.call(run_spice_here, LoopConfig(fidelity="spice", t_end_s=0.2), progress=lambda d, t: seen.append((d, t)))
    assert seen and all(t == 200 for _, t in seen) and seen == sorted(seen) and seen[-1][0] == 200


def test_cosim_title_says_what_ran(mplcleanup):
    from pendulab.cosim.loop import LoopConfig, simulate
    from pendulab.cosim.loop.figures import plot_cosim

    r = simulate(LoopConfig(friction="none", t_end_s=1.0))
    title = plot_cosim(r).axes[0].get_title()
    assert "no friction" in title and "none" not in title and "% of T_f" not in title
    # started past 90 degrees of theta: it falls at once
    r = simulate(LoopConfig(friction="deadzone", deadzone_fraction=0.5, t_end_s=2.0, x0=(0.0, 0.0, 1.5, 0.0),
                            model="derived", design_model="thesis"))
    assert r.fell
    fig = plot_cosim(r)
    assert "dead zone 50 % of T_f" in fig.axes[0].get_title()
    assert "K on the thesis model" in fig.axes[0].get_title()
    ax2 = fig.axes[1]
    label = next(t for t in ax2.texts if t.get_text().startswith("fell"))
    # drawn in the axes' upper left, where the upper-right legend is not
    assert label.get_transform() == ax2.transAxes and label.get_position()[0] < 0.5
    assert ax2.get_legend()._loc == 1   # upper right


def test_circuits_without_a_static_map_are_drawn_not_written(mplcleanup):
    from pendulab.analysis.characteristics import measure_all
    from pendulab.analysis.figures import plot_characteristic

    for name in ("summer", "position_controller"):
        ch = measure_all([name])[name]
        ax = plot_characteristic(ch).axes[0]
        assert ax.axison and len(ax.patches) == len(ch.comparisons)
        widths = [p.get_width() for p in ax.patches]
        assert widths == pytest.approx([c.measured / c.target - 1 for c in ch.comparisons])
        assert "against its targets" in ax.get_title()


def test_montecarlo_characteristics_one_readable_figure_per_circuit(mplcleanup):
    from pendulab.cosim.studies.montecarlo import run_montecarlo
    from pendulab.cosim.studies.montecarlo.figures import characteristic_circuits, plot_characteristics

    mc = run_montecarlo(samples=3, seed=2, workers=2, corners=False)
    circuits = characteristic_circuits(mc)
    assert "bridge" in circuits and "differentiator" in circuits
    fig = plot_characteristics(mc, circuit="differentiator")
    titles = [ax.get_title() for ax in fig.axes]
    assert "kd_s" in titles and not any(t.startswith("bridge") for t in titles)
    assert fig.get_size_inches()[0] <= 12.0
    assert all(np.isfinite(ax.get_xlim()).all() for ax in fig.axes)


def test_a_figure_laid_out_by_its_plot_is_saved_as_laid_out(tmp_path, mplcleanup):
    """save_figure adds a tight_layout only to a figure nobody laid out (mark_laid_out: the Monte
    Carlo's fixed grid, and bode_plot and plot_characteristic, which lay out their own)."""
    from matplotlib.figure import Figure

    from pendulab.analysis.figures import mark_laid_out, save_figure
    from pendulab.cosim.studies.montecarlo.figures import _new_figure

    def params(fig):
        p = fig.subplotpars
        return (p.left, p.right, p.bottom, p.top, p.wspace, p.hspace)

    fixed, axes = _new_figure(9)
    assert len(axes) == 9
    before = params(fixed)
    save_figure(fixed, tmp_path / "fixed", formats=("png",))
    assert params(fixed) == before and (tmp_path / "fixed.png").stat().st_size > 0
    loose = Figure(figsize=(4, 3))
    loose.add_subplot().set_title("a title")
    before = params(loose)
    save_figure(loose, tmp_path / "loose", formats=("png",))
    assert params(loose) != before  # laid out on saving
    assert mark_laid_out(loose) is loose


def _outside(fig) -> list:
    """The texts of ``fig`` (titles, axis and tick labels) that reach past its edges when drawn."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = fig.canvas if hasattr(fig.canvas, "get_renderer") else FigureCanvasAgg(fig)
    canvas.draw()
    r = canvas.get_renderer()
    w, h = fig.bbox.width, fig.bbox.height
    out = []
    def shown(axis):   # the tick labels matplotlib draws: ticks within the view limits
        lo, hi = sorted(axis.get_view_interval())
        return [tick.label1 for tick in axis.get_major_ticks() if lo <= tick.get_loc() <= hi]

    for ax in fig.axes:
        texts = [ax.title, ax.xaxis.label, ax.yaxis.label, *shown(ax.xaxis), *shown(ax.yaxis)]
        for t in texts:
            if not t.get_visible() or not t.get_text():
                continue
            b = t.get_window_extent(r)
            if b.x0 < -0.5 or b.y0 < -0.5 or b.x1 > w + 0.5 or b.y1 > h + 0.5:
                out.append(t.get_text())
    return out


def test_the_fixed_layouts_keep_every_label_inside_the_figure(mplcleanup):
    # plot_cosim and bode_plot are laid out by hand (no tight_layout pass on saving): the widest
    # tick labels they meet (a loop settling within 0.01 deg: "-0.010") and the three Bode plots
    from pendulab.analysis.bode import AC_CIRCUITS, bode
    from pendulab.cosim.config import THESIS_CONFIG
    from pendulab.cosim.loop import LoopConfig, simulate
    from pendulab.analysis.figures import bode_plot
    from pendulab.cosim.loop.figures import plot_cosim

    tiny = simulate(LoopConfig(t_end_s=4.0, friction="none", x0=(-2e-5, 0, 0, 0)))
    big = simulate(LoopConfig(t_end_s=4.0, friction="deadzone", deadzone_fraction=0.2, x0=(0.05, 0, 0, 0)))
    for r in (tiny, big):
        assert _outside(plot_cosim(r)) == []
    designs = THESIS_CONFIG.circuit_designs()
    for name in AC_CIRCUITS:
        assert _outside(bode_plot(bode(name, designs[name]))) == []
