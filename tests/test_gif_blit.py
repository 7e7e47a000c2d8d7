"""The animation's frames drawn by blitting (the still background once, the moving artists on it)
are the frames a full redraw of the figure gives, pixel for pixel."""
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image, ImageSequence

from pendulab.cosim.loop.figures import _write_gif


def _scene():
    fig = Figure(figsize=(2.0, 2.0), dpi=50)
    ax = fig.add_subplot(1, 1, 1)
    ax.set_xlim(-1, 1)
    ax.set_ylim(-1, 1)
    ax.plot([-1, 1], [-0.5, -0.5], "-", color="0.3", lw=3)      # still
    (rod,) = ax.plot([], [], "-", color="tab:red", lw=2)
    label = ax.text(0.05, 0.9, "", transform=ax.transAxes, fontsize=8)

    def draw(k):
        rod.set_data([0, 0.5 * np.sin(0.3 * k)], [0, 0.5 * np.cos(0.3 * k)])  # inside the frame, as the pendulum
        label.set_text(f"t = {k / 10:4.1f} s")
        return rod, label

    return fig, draw


def _frames(path):
    with Image.open(path) as im:
        return [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(im)]


def test_blitted_frames_equal_full_redraws(tmp_path):
    fig, draw = _scene()
    _write_gif(fig, draw, 6, 10, tmp_path / "a.gif")
    # the same frames by a full redraw each, written the same way
    fig2, draw2 = _scene()
    canvas = FigureCanvasAgg(fig2)
    full = []
    for k in range(6):
        draw2(k)
        canvas.draw()
        full.append(Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3].copy()))
    palette = full[0].quantize(colors=128, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    indexed = [palette] + [f.quantize(palette=palette, dither=Image.Dither.NONE) for f in full[1:]]
    indexed[0].save(tmp_path / "b.gif", format="GIF", save_all=True, append_images=indexed[1:], duration=100, loop=0)
    got, want = _frames(tmp_path / "a.gif"), _frames(tmp_path / "b.gif")
    assert len(got) == len(want) == 6
    assert not np.array_equal(got[0], got[5])          # the frames move
    for g, w in zip(got, want):
        assert np.array_equal(g, w)
