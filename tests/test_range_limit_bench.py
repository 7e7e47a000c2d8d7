"""The range limit's windowed bench against the full triangle sweep of 20,000 forced steps."""
import numpy as np
import pytest

from pendulab.analysis.characteristics import measure
from pendulab.analysis.runner import _with_saves
from pendulab.circuits.catalog import default_design
from pendulab.circuits.models import Relay
from pendulab.circuits.range_limit import SHIFT_ALLOWANCE_DEG, WINDOW_ABOVE_DEG, WINDOW_BELOW_DEG
from pendulab.cosim.config import THESIS_CONFIG
from pendulab.cosim.studies.montecarlo import sample_specs

POINTS = ("trip_pos_deg", "release_pos_deg", "trip_neg_deg", "release_neg_deg")


def _designs():
    nominal = THESIS_CONFIG.circuit_designs()
    specs = sample_specs(nominal, THESIS_CONFIG.tolerances, 2, seed=3)
    return [nominal["range_limit"]] + [s.designs["range_limit"] for s in specs]


@pytest.mark.parametrize("k", range(3), ids=["nominal", "sample0", "sample1"])
def test_windowed_bench_finds_the_full_sweeps_trip_points(runner, k):
    rl = _designs()[k]
    assert len(rl.sweep_points()) == 8 and len(rl.replace(full_sweep=True).sweep_points()) == 4
    fast = measure("range_limit", rl, runner).figures
    full = measure("range_limit", rl.replace(full_sweep=True), runner).figures
    for q in POINTS:
        assert fast[q] == pytest.approx(full[q], abs=0.1), q          # the tolerance
    assert fast["enabled_gain_v_per_v"] == pytest.approx(full["enabled_gain_v_per_v"], rel=1e-9)
    # the hysteresis is the sweep's rate through the relay's coil: the windows keep that rate
    assert fast["hysteresis_pos_deg"] == pytest.approx(full["hysteresis_pos_deg"], abs=0.1)
    assert full["hysteresis_pos_deg"] > 0.3


def test_windowed_bench_runs_a_fraction_of_the_steps(runner):
    rl = default_design("range_limit")
    n_fast = runner.simulate(rl).tran.scale.size
    n_full = runner.simulate(rl.replace(full_sweep=True)).tran.scale.size
    assert n_full >= 20000 and n_fast < n_full / 5


def test_a_trip_outside_the_windows_falls_back_to_the_full_sweep(runner):
    # a coil 40x slower delays the pull-in by several degrees at the sweep's rate: past the window
    rl = default_design("range_limit").replace(relay=Relay(coil_h=4.0))
    full = measure("range_limit", rl.replace(full_sweep=True), runner).figures
    assert full["trip_pos_deg"] > max(a for _, a in rl.sweep_points())
    fast = measure("range_limit", rl, runner).figures
    assert [fast[q] for q in POINTS] == [full[q] for q in POINTS]


def test_windows_sit_about_the_comparators_switching_angles():
    rl = default_design("range_limit")
    angles = np.array([a for _, a in rl.sweep_points()])
    L, r = rl.design_limit_deg, SHIFT_ALLOWANCE_DEG
    pos, neg = rl.predicted_shift_deg()
    assert 0.1 < abs(pos) < 0.8 and 0.1 < abs(neg) < 0.8   # the typical 741's V_os and I_b: about 0.45 deg
    assert angles.max() == pytest.approx(L + pos + WINDOW_ABOVE_DEG + r)
    assert angles.min() == pytest.approx(-(L - neg + WINDOW_ABOVE_DEG + r))
    inner = sorted(set(np.round(angles, 9)))
    assert pytest.approx(L + pos - WINDOW_BELOW_DEG - r) in inner
    assert pytest.approx(-(L - neg - WINDOW_BELOW_DEG - r)) in inner
    from pendulab.circuits.catalog import designs_with_opamp

    assert designs_with_opamp("ua741_ideal")["range_limit"].predicted_shift_deg() == (0.0, 0.0)


@pytest.mark.parametrize("k", [0, 2])
def test_the_predicted_shift_is_the_measured_one(runner, k):
    """The comparators' switching angles as the drawn DC errors move them: the measured trip of a
    sample against the same parts with error-free op-amps, within 0.05 deg of the prediction."""
    from pendulab.circuits.opamps import OpAmpErrors

    spec = sample_specs(THESIS_CONFIG.circuit_designs(), THESIS_CONFIG.tolerances, 3, 0)[k]
    rl = spec.designs["range_limit"]
    clean = rl.replace(opamp=rl.opamp.replace(drawn=OpAmpErrors(0.0, 0.0, 0.0)))
    got, ref = measure("range_limit", rl, runner).figures, measure("range_limit", clean, runner).figures
    pos, neg = rl.predicted_shift_deg()
    assert got["trip_pos_deg"] - ref["trip_pos_deg"] == pytest.approx(pos, abs=0.05)
    assert got["trip_neg_deg"] - ref["trip_neg_deg"] == pytest.approx(neg, abs=0.05)
    assert min(abs(pos), abs(neg)) > 0.3    # these samples' draws move the trips well past the tolerance


def test_the_default_741s_offsets_do_not_send_the_bench_to_the_full_sweep(runner, monkeypatch):
    # the datasheet 741's typical offsets move the trips about 0.44 deg; with windows blind to them
    # the negative release fell outside and every design ran the full sweep too (0.8 s, not 23 ms)
    from pendulab.analysis import characteristics

    runs = []
    real = characteristics._run

    def counting(runner_, design, save, analyses=None):
        runs.append(design.full_sweep)
        return real(runner_, design, save, analyses)

    monkeypatch.setattr(characteristics, "_run", counting)
    for rl in _designs():
        runs.clear()
        measure("range_limit", rl, runner)
        assert runs == [False]


@pytest.mark.parametrize("save, message", [(("v(out); shell rm",), "expected vector names"),
                                           (("out",), "expected vector names")], ids=["injection", "bare"])
def test_save_names_are_checked(save, message):
    with pytest.raises(ValueError, match=message):
        _with_saves("* t\n.save all\n.end\n", save)


def test_save_needs_a_save_all_line():
    with pytest.raises(ValueError, match="no '.save all'"):
        _with_saves("* t\n.end\n", ("v(out)",))
