"""Results read well in a notebook: a short repr of key figures (no arrays), .plot() and .to_dict()."""
from __future__ import annotations

import json

from matplotlib.figure import Figure

from pendulab.cosim import LoopConfig, design_controller, simulate, simulate_batch


def _short(text):
    assert "array(" not in text and "\n" not in text and len(text) < 300, text
    return text


def test_cosim_result():
    r = simulate(LoopConfig(deadzone_fraction=0.01, t_end_s=10.0))
    text = _short(repr(r))
    amp = r.summary()["alpha_amplitude_deg"]
    assert text.startswith("CosimResult(ideal, thesis plant, 10 s") and f"{amp:.3g}" in text
    assert isinstance(r.plot(), Figure)
    json.dumps(r.to_dict())
    fell = simulate(LoopConfig(x0=(1.7, 0.0, 0.0, 0.0), t_end_s=5.0))   # theta past 90 deg
    assert fell.fell and "fell (" in repr(fell)


def test_batch_result():
    b = simulate_batch(LoopConfig(t_end_s=3.0), deadzone_fraction=[0.0, 0.01, 0.02])
    text = _short(repr(b))
    assert text.startswith("BatchResult(3 runs, ideal") and "3 up, 0 fell" in text
    fig = b.plot()
    assert len(fig.axes[0].lines) == 3
    d = b.to_dict()
    assert d["runs"] == 3 and len(d["results"]) == 3
    json.dumps(d)


def test_design():
    d = design_controller("derived")
    text = _short(repr(d))
    assert text.startswith("Design(acker on the derived model") and "stable" in text
    fig = d.plot()
    assert [ln.get_label() for ln in fig.axes[0].lines[:2]] == ["closed loop", "asked for"]
    json.dumps(d.to_dict())


def test_analysis_results():
    from pendulab.analysis.bode import bode
    from pendulab.analysis.characteristics import measure

    ch = measure("summer")
    text = _short(repr(ch))
    assert text.startswith("Characteristic(summer: ")
    assert isinstance(ch.plot(), Figure)
    json.dumps(ch.to_dict())
    bd = bode("differentiator")
    assert _short(repr(bd)).startswith("BodeData(differentiator: ")
    assert isinstance(bd.plot(), Figure)


def test_montecarlo_result():
    from pendulab.cosim import run_montecarlo

    mc = run_montecarlo(samples=2, seed=4, workers=1, corners=False, cosim=False)
    text = _short(repr(mc))
    assert text.startswith("MonteCarloResult(2 samples, seed 4") and "2 measured, 0 failed" in text
    assert isinstance(mc.plot(), Figure)
    json.dumps(mc.to_dict())
