"""One result protocol (circuits/protocol.py), held by every result class: a one-line repr,
``summary() -> dict``, ``text()``, ``to_dict()`` / ``to_json(path)``, ``plot(ax=None) -> Figure`` and
``to_dataframe()``; the sets (a batch, a Monte Carlo, a candidate's yield) give statistics over
their members.

The result classes are found in the source (every class of the package that has a ``summary``
method or whose name ends in ``Result``): :data:`MAKERS` names the fixture that makes one of each,
and :func:`test_every_result_class_follows_the_protocol` runs the protocol's checks on it. A new
result class without a maker, or one that does not follow the protocol, fails that test."""
from __future__ import annotations

import ast
import json
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

# pandas is in the test extra (pip install -e '.[test]', as make test does): there every result's
# to_dataframe() is tested; a checkout whose environment lacks it skips this file rather than fail
pd = pytest.importorskip("pandas", reason="pandas, in the test extra, is not installed here")

ROOT = Path(__file__).resolve().parent.parent
#: folder -> the import name it installs as (pyproject's package-dir)
FOLDERS = {"circuits": "pendulab.circuits", "analysis": "pendulab.analysis", "cosim": "pendulab.cosim",
           "pendulab": "pendulab"}
#: the protocol's own mixins
PROTOCOL = {"pendulab.circuits.protocol.Result", "pendulab.circuits.protocol.ResultSet"}


def _discover() -> list[str]:
    """``module.Class`` of every class in the package's source with a ``summary`` method or a name
    ending in ``Result`` (read from the source, nothing imported)."""
    found = []
    for folder, name in FOLDERS.items():
        for path in sorted((ROOT / folder).rglob("*.py")):
            rel = path.relative_to(ROOT / folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            module = ".".join([name, *parts])
            for node in ast.parse(path.read_text()).body:
                if not isinstance(node, ast.ClassDef):
                    continue
                methods = {n.name for n in node.body if isinstance(n, ast.FunctionDef)}
                qual = f"{module}.{node.name}"
                if ("summary" in methods or node.name.endswith("Result")) and qual not in PROTOCOL:
                    found.append(qual)
    return found


RESULT_CLASSES = _discover()

#: result class -> the fixture (below) that makes one
MAKERS = {
    "pendulab.circuits.sizing.result.Sizing": "sizing",
    "pendulab.analysis.bode.BodeData": "bode_data",
    "pendulab.analysis.characteristics.Characteristic": "characteristic",
    "pendulab.cosim.controller.design.Design": "design",
    "pendulab.cosim.controller.compare.ModelComparison": "model_comparison",
    "pendulab.cosim.loop.results.CosimResult": "cosim_result",
    "pendulab.cosim.loop.results.BatchResult": "batch_result",
    "pendulab.cosim.studies.sweeps.StudyResult": "study_result",
    "pendulab.cosim.studies.montecarlo.result.MonteCarloResult": "montecarlo_result",
    "pendulab.cosim.studies.sensitivity.DCSensitivity": "dc_sensitivity",
    "pendulab.cosim.studies.realparts.RealParts": "real_parts",
    "pendulab.cosim.studies.trim.TrimResult": "trim_result",
    "pendulab.cosim.studies.trim_residual.TrimResiduals": "trim_residuals",
    "pendulab.cosim.studies.dcrest.DCMonteCarloResult": "dc_montecarlo",
    "pendulab.cosim.balance.scoring.YieldResult": "yield_result",
    "pendulab.cosim.balance.result.BalanceResult": "balance_result",
    "pendulab.cosim.balance.ceiling.CeilingResult": "ceiling_result",
    "pendulab.cosim.config_check.ConfigCheck": "config_check",
    "pendulab.schematic.Schematic": "schematic",
    "pendulab.cosim.identify.swing.SwingResult": "swing_result",
    "pendulab.cosim.identify.basefit.BaseResult": "base_result",
    "pendulab.cosim.identify.repeats.CombinedResult": "combined_result",
    "pendulab.cosim.identify.coverage.CoverageResult": "coverage_result",
    "pendulab.cosim.identify.coverage_base.BaseCoverageResult": "base_coverage_result",
    "pendulab.cosim.identify.plan.SwingPlan": "swing_plan",
    "pendulab.cosim.identify.study.IdentificationStudy": "identification_study",
}


def _check(result):
    from pendulab.circuits.protocol import Result

    assert isinstance(result, Result)
    text = repr(result)
    assert "\n" not in text and text.startswith(type(result).__name__ + "(")
    summary = result.summary()
    assert isinstance(summary, dict) and summary
    json.dumps(summary)                     # plain data
    assert isinstance(result.text(), str) and result.text()
    d = result.to_dict()
    assert isinstance(d, dict) and isinstance(json.loads(result.to_json()), dict)
    frame = result.to_dataframe()
    assert isinstance(frame, pd.DataFrame) and len(frame) > 0
    return frame


def _check_plot(result):
    import matplotlib.pyplot as plt

    fig = result.plot()
    assert isinstance(fig, Figure) and fig.axes
    user, ax = plt.subplots()
    again = result.plot(ax=ax)          # the caller's figure is used
    assert again is user and again.axes
    plt.close("all")


@pytest.mark.parametrize("name", RESULT_CLASSES)
def test_every_result_class_follows_the_protocol(name, request):
    assert name in MAKERS, (f"{name} looks like a result class (a summary() or a name ending in Result): mix "
                            "circuits.protocol.Result in and add a maker for it to MAKERS")
    result = request.getfixturevalue(MAKERS[name])
    assert f"{type(result).__module__}.{type(result).__qualname__}" == name
    _check(result)
    _check_plot(result)
    from pendulab.circuits.protocol import ResultSet

    if isinstance(result, ResultSet):
        stats = result.statistics()
        assert stats and all(set(s) >= {"n", "mean", "min", "max"} for s in stats.values())


def test_every_maker_makes_a_discovered_class():
    assert set(MAKERS) <= set(RESULT_CLASSES), sorted(set(MAKERS) - set(RESULT_CLASSES))
    assert "pendulab.cosim.loop.results.CosimResult" in RESULT_CLASSES   # the discovery reads the tree


def test_to_json_writes_atomically(tmp_path):
    from pendulab.circuits.sizing import size_diffamp

    s = size_diffamp(9.81)
    text = s.to_json(tmp_path / "s.json")
    assert (tmp_path / "s.json").read_text() == text and json.loads(text)["kind"] == "diffamp"


# the makers (module-scoped: the protocol's test and the class's own test below share one result)

@pytest.fixture(scope="module")
def sizing():
    from pendulab.circuits.sizing import size_differentiator

    return size_differentiator(kd_s=0.02, w1_rad_s=50.0, w2_rad_s=200.0)


@pytest.fixture(scope="module")
def bode_data(runner):
    from pendulab.analysis.bode import bode

    return bode("differentiator", runner=runner)


@pytest.fixture(scope="module")
def characteristic(runner):
    from pendulab.analysis.characteristics import measure

    return measure("differentiator", runner=runner)


@pytest.fixture(scope="module")
def design():
    from pendulab.cosim import design_controller

    return design_controller()


@pytest.fixture(scope="module")
def model_comparison():
    from pendulab.cosim import compare_models

    return compare_models()


@pytest.fixture(scope="module")
def cosim_result():
    from pendulab.cosim import LoopConfig, simulate

    return simulate(LoopConfig(t_end_s=2.0))


@pytest.fixture(scope="module")
def batch_result():
    from pendulab.cosim import LoopConfig, simulate_batch

    return simulate_batch([LoopConfig(t_end_s=2.0, x0=(a, 0.0, 0.0, 0.0)) for a in (0.01, 0.02, 0.04)])


@pytest.fixture(scope="module")
def study_result():
    from pendulab.cosim.studies import deadzone_study

    return deadzone_study(fractions=(0.0, 0.01, 0.1), t_end_s=6.0)


@pytest.fixture(scope="module")
def montecarlo_result():
    from pendulab.cosim import run_montecarlo

    # without the ten corners (ten more measured chains; tests/test_montecarlo.py's result has them):
    # the protocol and the statistics over the set are the samples'
    return run_montecarlo(samples=3, seed=2, workers=1, corners=False)


@pytest.fixture(scope="module")
def real_parts():
    from pendulab.cosim.studies.realparts import cached_real_parts

    return cached_real_parts("ua741")


@pytest.fixture(scope="module")
def dc_sensitivity(real_parts):
    from pendulab.cosim.studies.sensitivity import dc_sensitivity

    return dc_sensitivity(real_parts.config("measured", friction="none"))


@pytest.fixture(scope="module")
def trim_result(real_parts, runner):
    from pendulab.cosim.studies.trim import trimmed_config

    return trimmed_config(real_parts.config("spice", friction="none", t_end_s=1.0), runner)[1]


@pytest.fixture(scope="module")
def trim_residuals(real_parts, runner):
    from pendulab.cosim.studies.trim_residual import bench_residuals

    return bench_residuals(real_parts.config("spice", friction="none", t_end_s=1.0), runner=runner)


@pytest.fixture(scope="module")
def dc_montecarlo():
    # the spread's arithmetic on given rest points (tests/test_dcrest.py runs the Monte Carlo itself)
    from pendulab.cosim.studies.dcrest import DCMonteCarloResult

    return DCMonteCarloResult(part="ua741", seed=0, untrimmed_deg=np.array([50.0, -3.0, 0.5, 2.0]),
                              trimmed_deg=np.array([0.1, -0.2, 0.05, 0.3]),
                              untrimmed_range_limit=np.array([True, False, False, False]),
                              trimmed_range_limit=np.zeros(4, bool), trim_ok=np.ones(4, bool), nominal_deg=-43.5)


@pytest.fixture(scope="module")
def _balance_pieces():
    from pendulab.cosim.balance.scoring import evaluate_candidate
    from pendulab.cosim.balance.search import thesis_candidate
    from pendulab.cosim.balance.structures import Candidate
    from pendulab.cosim.balance.uncertainty import Uncertainty, draw_samples
    from pendulab.cosim.controller.design import design_controller
    from pendulab.cosim.plant.params import THESIS_RIG

    u = Uncertainty(t_end_s=1.0)
    samples = draw_samples(u, 4, seed=0)
    thesis = evaluate_candidate(thesis_candidate(THESIS_RIG), samples, u, "ideal", None, THESIS_RIG)
    sf = Candidate("state feedback", "state_feedback", design_controller("derived").K, params=THESIS_RIG)
    return u, thesis, evaluate_candidate(sf, samples, u, "ideal", None, THESIS_RIG)


@pytest.fixture(scope="module")
def yield_result(_balance_pieces):
    return _balance_pieces[2]


@pytest.fixture(scope="module")
def balance_result(_balance_pieces):
    # the result of a search, put together from two scored candidates (tests/test_balance.py runs the search)
    from pendulab.cosim.balance.result import BalanceResult
    from pendulab.cosim.balance.structures import uncontrollable_damping
    from pendulab.cosim.plant.params import THESIS_RIG

    u, thesis, sf = _balance_pieces
    return BalanceResult((sf, thesis), None, None, u, 4, 0, uncontrollable_damping(THESIS_RIG), {"total": 0.0})


@pytest.fixture(scope="module")
def ceiling_result():
    from pendulab.cosim.balance.ceiling import ceiling
    from pendulab.cosim.plant.params import THESIS_RIG

    return ceiling(THESIS_RIG, (0.003, 0.004), n_b=2)


@pytest.fixture(scope="module")
def config_check():
    from pendulab.cosim.config import THESIS_CONFIG
    from pendulab.cosim.config_check import check_config

    return check_config(THESIS_CONFIG)


@pytest.fixture(scope="module")
def schematic():
    from pendulab.circuits.catalog import default_design
    from pendulab.schematic import draw_design

    return draw_design(default_design("differentiator"))


@pytest.fixture(scope="module")
def swing_result():
    from pendulab.cosim.identify import fit_swing, simulate_swing

    return fit_swing(simulate_swing(seed=1))


@pytest.fixture(scope="module")
def base_result():
    from pendulab.cosim.identify import fit_ramp, simulate_ramp

    return fit_ramp(simulate_ramp())


@pytest.fixture(scope="module")
def combined_result(swing_result):
    from pendulab.cosim.identify import combine, fit_swing, simulate_swing

    return combine([swing_result, fit_swing(simulate_swing(seed=2))])


@pytest.fixture(scope="module")
def coverage_result():
    from pendulab.cosim.identify.coverage import coverage_study

    return coverage_study({"b": (0.004,), "noise_v": (1e-3,), "rate_hz": (1000.0,), "angle_deg": (30.0,),
                           "pendulum": ("point",), "tau_c_nm": (0.0,)}, recordings=1)


@pytest.fixture(scope="module")
def base_coverage_result():
    from pendulab.cosim.identify.coverage_base import BaseCell, BaseCoverageResult, base_cell_coverage

    return BaseCoverageResult((base_cell_coverage(BaseCell("step", 1e-3), n=1, seed=3),), 1, 3)


@pytest.fixture(scope="module")
def swing_plan():
    from pendulab.cosim.identify.plan import plan_swing

    return plan_swing()


@pytest.fixture(scope="module")
def identification_study(swing_result):
    from pendulab.cosim.config import THESIS_CONFIG
    from pendulab.cosim.identify import identification_study
    from pendulab.cosim.identify.fitting import Estimate

    tf = Estimate.from_std("Tf", 0.0329, 0.0005, "N m")
    return identification_study(swing_result.b, tf, THESIS_CONFIG, n_b=2, t_end_s=2.0)


# what each class's table and statistics hold

def test_sizing(sizing):
    frame = sizing.to_dataframe()
    assert len(frame) == 3 and set(frame["target"]) == {"kd_s", "w1_rad_s", "w2_rad_s"}
    assert sizing.summary()["R1"] == sizing.parts["R1"]


def test_bode_data(bode_data):
    frame = bode_data.to_dataframe()
    assert len(frame) == bode_data.freq_hz.size
    np.testing.assert_allclose(frame["mag_db"], bode_data.mag_db)
    assert bode_data.summary()["peak_db"] == pytest.approx(float(np.max(bode_data.mag_db)))


def test_characteristic(characteristic):
    assert characteristic.summary()["kd_s"] == pytest.approx(characteristic.figures["kd_s"])


def test_design(design):
    frame = design.to_dataframe()
    assert list(frame["state"]) == ["alpha", "alpha_dot", "beta", "beta_dot"]
    assert design.summary()["K_alpha"] == pytest.approx(design.K[0]) and design.summary()["stable"] is True


def test_model_comparison(model_comparison):
    assert len(model_comparison.to_dataframe()) == 20
    s = model_comparison.summary()
    # eq. (2.66) leaves out the hinge's reaction on the base: the thesis's K is unstable on the derived plant
    assert s["differing"] == 2 and s["thesis_K_on_derived_stable"] is False


def test_cosim_result_has_named_signals(cosim_result):
    from pendulab.cosim.loop.results import SIGNALS

    r = cosim_result
    frame = r.to_dataframe()
    assert len(frame) == r.t.size
    assert list(frame.columns) == list(SIGNALS) and frame.index.name == "t_s"
    np.testing.assert_array_equal(frame["alpha"].to_numpy(), r.x[:, 0])
    np.testing.assert_array_equal(r.signal("theta"), r.x[:, 0] + r.x[:, 2])
    with pytest.raises(ValueError, match="unknown signal 'gamma'; the signals are alpha"):
        r.signal("gamma")


def test_batch_result_gives_statistics_over_its_runs(batch_result):
    b = batch_result
    frame = b.to_dataframe()
    assert len(frame) == 3
    amps = b.amplitudes_deg()
    np.testing.assert_allclose(frame["alpha_amplitude_deg"], amps)
    st = b.statistics()["alpha_amplitude_deg"]
    assert st["n"] == 3 and st["mean"] == pytest.approx(float(np.mean(amps)))
    assert st["min"] == pytest.approx(float(amps.min())) and st["max"] == pytest.approx(float(amps.max()))
    assert b.summary()["runs"] == 3


def test_study_result(study_result):
    frame = study_result.to_dataframe()
    assert len(frame) == 3 and "sim_alpha_amplitude_deg" in frame.columns
    assert study_result.statistics()["sim_alpha_amplitude_deg"]["n"] == 3


def test_montecarlo_result_gives_statistics_over_its_samples(montecarlo_result):
    r = montecarlo_result
    frame = r.to_dataframe()
    assert len(frame) == 3
    assert {"K_ratio.alpha", "max_real_pole.thesis", "alpha_amplitude_deg"} <= set(frame.columns)
    st = r.statistics()["K_ratio.alpha"]
    assert st["n"] == int(np.isfinite(frame["K_ratio.alpha"]).sum())
    assert st["mean"] == pytest.approx(float(np.nanmean(frame["K_ratio.alpha"])))


def test_dc_sensitivity_tabulates_each_node(dc_sensitivity):
    from pendulab.cosim.studies.sensitivity import NODES

    frame = dc_sensitivity.to_dataframe()
    assert list(frame["node"]) == list(NODES)
    np.testing.assert_allclose(frame["deg_per_mv"], [dc_sensitivity.deg_per_mv[n] for n in NODES])
    assert dc_sensitivity.summary()["deg_per_mv.servo_input"] == dc_sensitivity.deg_per_mv["servo_input"]
    fig = dc_sensitivity.plot()
    assert [p.get_height() for p in fig.axes[0].patches] == [dc_sensitivity.deg_per_mv[n] for n in NODES]


def test_trim_result_tabulates_each_step(trim_result):
    frame = trim_result.to_dataframe()
    assert list(frame["step"]) == [r.step.key for r in trim_result.readings]
    assert trim_result.summary()["ok"] is trim_result.ok
    assert trim_result.summary()["null.after_v"] == trim_result.readings[1].after_v
    assert "mV ->" in trim_result.text()


def test_the_rest_point_spread_leaves_out_samples_that_do_not_rest(dc_montecarlo):
    st = dc_montecarlo.statistics()
    # the sample past the range limit is in the raw column and out of the rest points' spread
    assert st["untrimmed_deg"]["n"] == 4 and st["untrimmed_rest_deg"]["n"] == 3
    assert st["untrimmed_rest_deg"]["max"] == 2.0
    s = dc_montecarlo.summary()
    assert s["untrimmed.past_range_limit"] == 0.25 and s["samples"] == 4
    assert s["untrimmed.mean_deg"] == pytest.approx(st["untrimmed_rest_deg"]["mean"])


def test_trim_residuals_tabulate_steps_and_locks(trim_residuals):
    frame = trim_residuals.to_dataframe()
    assert set(frame["kind"]) == {"step", "lock"}
    assert frame["residual_deg"].sum() == pytest.approx(trim_residuals.worst_deg)


def test_a_candidates_yield_gives_statistics_over_its_samples(yield_result):
    frame = yield_result.to_dataframe()
    assert len(frame) == yield_result.n == 4
    assert yield_result.statistics()["passed"]["mean"] == pytest.approx(yield_result.yield_fraction)


def test_balance_result_tabulates_its_candidates(balance_result):
    frame = balance_result.to_dataframe()
    assert list(frame["name"]) == ["state feedback", "thesis"]
    assert balance_result.summary()["chosen"]["name"] == "state feedback"


def test_ceiling_result_tabulates_its_envelopes(ceiling_result):
    frame = ceiling_result.to_dataframe()
    assert list(frame["b"]) == list(ceiling_result.cheap.b)
    assert ceiling_result.summary()["ceiling.yield"] == pytest.approx(ceiling_result.yield_fraction)
    assert (frame["any_controller_deg"] >= frame["ceiling_deg"] - 1e-9).all()   # the infimum is the widest


def test_config_check_tabulates_its_values(config_check):
    frame = config_check.to_dataframe()
    assert list(frame["key"]) == [r["key"] for r in config_check.rows]
    texts = [c.get_text().get_text() for c in config_check.plot().axes[0].tables[0].get_celld().values()]
    assert "sensors.Kd" in texts


def test_a_schematic_tabulates_its_parts_as_drawn(schematic):
    frame = schematic.to_dataframe()
    assert list(frame["ref"]) == [p.ref for p in schematic.board.parts]
    assert schematic.summary()["test_points"] == len(schematic.test_points()) > 0


def test_a_fit_summarises_its_estimates_with_their_intervals(swing_result, combined_result):
    s = swing_result.summary()
    assert s["b"] == swing_result.b.value and s["b_low"] < s["b"] < s["b_high"]
    assert len(combined_result.to_dataframe()) == 1 and "swing experiment" in swing_result.text()
