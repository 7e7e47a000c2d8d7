"""The dead zone's one-run bench (its table and the fine sweep about its predicted switching
point in one deck) against the bench before: the table, then the two sweeps that bracket the
step from it (and the whole +/-20 mV where they missed)."""
import dataclasses

import numpy as np
import pytest

from pendulab.analysis import characteristics as ch
from pendulab.circuits.catalog import designs_with_opamp
from pendulab.cosim.config import THESIS_CONFIG
from pendulab.cosim.studies.montecarlo import sample_specs


def _designs():
    nominal = THESIS_CONFIG.circuit_designs()
    specs = sample_specs(nominal, THESIS_CONFIG.tolerances, 4, seed=2)
    return ([nominal["deadzone"]] + [s.designs["deadzone"] for s in specs]
            + [designs_with_opamp("ua741_ideal", ["deadzone"])["deadzone"]])


class Counting:
    """A runner that counts its ngspice runs."""

    def __init__(self, runner):
        self.runner, self.runs = runner, 0

    def simulate(self, deck, timeout_s=None, save=None):
        self.runs += 1
        return self.runner.simulate(deck, timeout_s=timeout_s, save=save)


def _staged(runner, design):
    """The bench before: the table, the stages across its step, the whole fine span if they missed."""
    dc = runner.simulate(design.bench(), save=ch.SAVES["deadzone"]).dc
    fine = ch.deadzone_stages(runner, design, dc)
    x = ch._switch_point(fine.scale, fine["out"].real)
    if x is None:
        whole = dataclasses.replace(design.bench(), analyses=(ch.DC("VIN", -ch.FINE_SPAN_V, ch.FINE_SPAN_V,
                                                                    ch.FINE_STEP_V),))
        fine = runner.simulate(whole, save=ch.DEADZONE_FINE_SAVE).dc
        x = ch._switch_point(fine.scale, fine["out"].real)
    return dc, x


@pytest.mark.parametrize("k", range(6), ids=["nominal", "s0", "s1", "s2", "s3", "error-free 741"])
def test_one_run_measures_what_the_staged_bench_measured(runner, k):
    d = _designs()[k]
    counting = Counting(runner)
    new = ch.measure("deadzone", d, counting)
    assert counting.runs == 1
    dc, switch = _staged(runner, d)
    assert new.figures["switch_v"] == pytest.approx(switch, abs=1e-9)
    np.testing.assert_allclose(np.asarray(new.table["y"]), dc["out"].real, rtol=0, atol=1e-9)
    # the prediction only places the window: the crossing is read off the sweep, within it
    assert abs(new.figures["switch_v"] - ch.predicted_switch_v(d)) < ch.PREDICTED_WINDOW_V / 2


def test_a_window_beside_the_step_falls_back_to_the_stages(runner, monkeypatch):
    d = _designs()[1]
    right = ch.measure("deadzone", d, runner).figures["switch_v"]
    monkeypatch.setattr(ch, "predicted_switch_v", lambda design: 0.05)   # 50 mV beside it: no step there
    counting = Counting(runner)
    assert ch.measure("deadzone", d, counting).figures["switch_v"] == pytest.approx(right, abs=1e-9)
    assert counting.runs >= 3
