"""One result protocol (circuits/protocol.py), held by every result class: a one-line repr,
``summary() -> dict``, ``text()``, ``to_dict()`` / ``to_json(path)``, ``plot(ax=None) -> Figure`` and
``to_dataframe()``; the sets (a batch, a Monte Carlo) give statistics over their members."""
from __future__ import annotations

import json

import numpy as np
import pytest
from matplotlib.figure import Figure

pd = pytest.importorskip("pandas")


def _check(result, rows=None):
    from pendulab.circuits.protocol import Result

    assert isinstance(result, Result)
    text = repr(result)
    assert "\n" not in text and text.startswith(type(result).__name__ + "(")
    summary = result.summary()
    assert isinstance(summary, dict) and summary
    json.dumps(summary)                     # plain scalars
    assert isinstance(result.text(), str) and result.text()
    d = result.to_dict()
    assert isinstance(d, dict) and isinstance(json.loads(result.to_json()), dict)
    frame = result.to_dataframe()
    assert isinstance(frame, pd.DataFrame) and len(frame) > 0
    if rows is not None:
        assert len(frame) == rows
    return frame


def _check_plot(result):
    import matplotlib.pyplot as plt

    fig = result.plot()
    assert isinstance(fig, Figure) and fig.axes
    user, ax = plt.subplots()
    again = result.plot(ax=ax)          # the caller's figure is used
    assert again is user and again.axes
    plt.close("all")


def test_to_json_writes_atomically(tmp_path):
    from pendulab.circuits.sizing import size_diffamp

    s = size_diffamp(9.81)
    text = s.to_json(tmp_path / "s.json")
    assert (tmp_path / "s.json").read_text() == text and json.loads(text)["kind"] == "diffamp"


def test_sizing():
    from pendulab.circuits.sizing import size_differentiator

    s = size_differentiator(kd_s=0.02, w1_rad_s=50.0, w2_rad_s=200.0)
    frame = _check(s, rows=3)
    assert set(frame["target"]) == {"kd_s", "w1_rad_s", "w2_rad_s"}
    assert s.summary()["R1"] == s.parts["R1"]
    _check_plot(s)


def test_bode_data(runner):
    from pendulab.analysis.bode import bode

    b = bode("differentiator", runner=runner)
    frame = _check(b, rows=b.freq_hz.size)
    np.testing.assert_allclose(frame["mag_db"], b.mag_db)
    assert b.summary()["peak_db"] == pytest.approx(float(np.max(b.mag_db)))
    _check_plot(b)


def test_characteristic(runner):
    from pendulab.analysis.characteristics import measure

    ch = measure("differentiator", runner=runner)
    _check(ch)
    assert ch.summary()["kd_s"] == pytest.approx(ch.figures["kd_s"])
    _check_plot(ch)


def test_design():
    from pendulab.cosim import design_controller

    d = design_controller()
    frame = _check(d, rows=4)
    assert list(frame["state"]) == ["alpha", "alpha_dot", "beta", "beta_dot"]
    assert d.summary()["K_alpha"] == pytest.approx(d.K[0]) and d.summary()["stable"] is True
    _check_plot(d)


def test_model_comparison():
    from pendulab.cosim import compare_models

    c = compare_models()
    _check(c, rows=20)
    s = c.summary()
    # eq. (2.66) leaves out the hinge's reaction on the base: the thesis's K is unstable on the derived plant
    assert s["differing"] == 2 and s["thesis_K_on_derived_stable"] is False
    _check_plot(c)


def test_cosim_result_has_named_signals():
    from pendulab.cosim import LoopConfig, simulate
    from pendulab.cosim.loop.results import SIGNALS

    r = simulate(LoopConfig(t_end_s=2.0))
    frame = _check(r, rows=r.t.size)
    assert list(frame.columns) == list(SIGNALS) and frame.index.name == "t_s"
    np.testing.assert_array_equal(frame["alpha"].to_numpy(), r.x[:, 0])
    np.testing.assert_array_equal(r.signal("theta"), r.x[:, 0] + r.x[:, 2])
    with pytest.raises(ValueError, match="unknown signal 'gamma'; the signals are alpha"):
        r.signal("gamma")
    _check_plot(r)


def test_batch_result_gives_statistics_over_its_runs():
    from pendulab.cosim import LoopConfig, simulate_batch

    cfgs = [LoopConfig(t_end_s=2.0, x0=(a, 0.0, 0.0, 0.0)) for a in (0.01, 0.02, 0.04)]
    b = simulate_batch(cfgs)
    frame = _check(b, rows=3)
    amps = b.amplitudes_deg()
    np.testing.assert_allclose(frame["alpha_amplitude_deg"], amps)
    st = b.statistics()["alpha_amplitude_deg"]
    assert st["n"] == 3 and st["mean"] == pytest.approx(float(np.mean(amps)))
    assert st["min"] == pytest.approx(float(amps.min())) and st["max"] == pytest.approx(float(amps.max()))
    assert b.summary()["runs"] == 3
    _check_plot(b)


def test_study_result():
    from pendulab.cosim.studies import deadzone_study

    s = deadzone_study(fractions=(0.0, 0.01, 0.1), t_end_s=6.0)
    frame = _check(s, rows=3)
    assert "sim_alpha_amplitude_deg" in frame.columns
    assert s.statistics()["sim_alpha_amplitude_deg"]["n"] == 3
    _check_plot(s)


def test_montecarlo_result_gives_statistics_over_its_samples():
    from pendulab.cosim import run_montecarlo

    r = run_montecarlo(samples=3, seed=2, workers=1)
    frame = _check(r, rows=3)
    assert {"K_ratio.alpha", "max_real_pole.thesis", "alpha_amplitude_deg"} <= set(frame.columns)
    st = r.statistics()["K_ratio.alpha"]
    assert st["n"] == int(np.isfinite(frame["K_ratio.alpha"]).sum())
    assert st["mean"] == pytest.approx(float(np.nanmean(frame["K_ratio.alpha"])))
    _check_plot(r)
