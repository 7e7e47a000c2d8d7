"""The examples of the three user stories run, on ngspice for real, and print what they measured."""
from __future__ import annotations

import runpy
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _load(name):
    return runpy.run_path(str(EXAMPLES / f"{name}.py"), run_name="example")


def test_bode_example_regenerates_figure_a6(tmp_path, capsys):
    fit, paths = _load("bode_differentiator")["main"](str(tmp_path / "bode"))
    assert [p.suffix for p in paths] == [".png", ".svg"] and all(p.stat().st_size > 1000 for p in paths)
    assert fit["kd_s"] == pytest.approx(0.0105, rel=0.02)          # Table 4.3
    assert fit["w1_rad_s"] == pytest.approx(95.9, rel=0.03)        # Appendix A.4
    assert "fitted: K_d" in capsys.readouterr().out


def test_size_example_meets_its_own_targets(capsys):
    sizing, measured = _load("size_and_analyze")["main"]()
    for key, target in (("kd_s", 0.02), ("w1_rad_s", 50.0), ("w2_rad_s", 200.0)):
        assert measured[key] == pytest.approx(target, rel=0.05), key
    assert "error" in capsys.readouterr().out


@pytest.mark.slow
def test_cosim_example_runs_every_fidelity(capsys):
    results = _load("cosim_fidelities")["main"](3.0)
    assert set(results) == {"ideal", "measured", "spice"}
    assert not any(r.fell for r in results.values())
    a_meas = results["measured"].summary()["alpha_amplitude_deg"]
    a_spice = results["spice"].summary()["alpha_amplitude_deg"]
    assert a_spice == pytest.approx(a_meas, rel=0.25)
    out = capsys.readouterr().out
    assert out.count("CosimResult(") == 3
