"""Many designs in one ngspice deck (analysis/batch.py) against each design on its own bench.

The copies' matrix is block diagonal, so a copy's Newton iterates are its own, but the iteration
stops only when every copy has converged: a copy gets iterations past its own stopping point
(and another pivot order). Its figures then move within ngspice's convergence tolerance
(RELTOL 1e-3 of the step, VNTOL 1 uV), far less than the measurement's own resolution: the
tolerances below are each figure's, a little above the largest difference seen over 32 samples.
"""
import numpy as np
import pytest

from pendulab.analysis import characteristics as ch
from pendulab.analysis.batch import COPIES, measure_group, multi_deck, split
from pendulab.cosim.config import THESIS_CONFIG
from pendulab.cosim.studies.montecarlo import sample_specs

#: (absolute, relative) tolerance of a figure between a merged deck and the design's own bench;
#: the default is rounding only. Loosened where the extra Newton iterations show:
TOL = {
    # the bridge's diode clamps (N = 0.05) converge last: its offset (about 2e-5 V) and what
    # follows from it, the zero angle and the linearity error; the clamp level itself
    ("bridge", "offset_v"): (1e-4, 0.0),
    ("bridge", "zero_deg"): (1e-3, 0.0),
    ("bridge", "linearity_error_pct"): (1e-4, 0.0),
    ("bridge", "gain_v_per_deg"): (0.0, 1e-7),
    ("bridge", "saturation_pos_v"): (1e-4, 0.0),
    ("bridge", "saturation_neg_v"): (1e-4, 0.0),
    ("deadzone", "offset_pos_v"): (1e-5, 0.0),
    ("deadzone", "offset_neg_v"): (1e-5, 0.0),
    ("deadzone", "slope_pos"): (0.0, 1e-5),
    ("deadzone", "slope_neg"): (0.0, 1e-5),
    ("deadzone", "switch_v"): (1e-7, 0.0),
}
DEFAULT = (1e-12, 1e-9)
MERGED = [c for c, n in COPIES.items() if n > 1]


@pytest.fixture(scope="module")
def designs():
    # the parts' draw alone: with each sample's op-amp errors drawn too (the Monte Carlo's default),
    # seed 21's sample 2 compensator has two DC solutions and its bench alone sweeps into the railed
    # one (output 11.3 V) where the merged deck does not; the merge itself is checked here
    specs = sample_specs(THESIS_CONFIG.circuit_designs(), THESIS_CONFIG.tolerances, 5, seed=21, opamp_errors=False)
    return specs


def _close(circuit, merged: dict, alone: dict):
    for k, b in alone.items():
        a = merged[k]
        atol, rtol = TOL.get((circuit, k), DEFAULT)
        if isinstance(b, (list, tuple)):
            np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), rtol=rtol, atol=atol, err_msg=k)
        elif isinstance(b, float):
            assert a == pytest.approx(b, rel=rtol, abs=atol), (circuit, k, a, b)
        else:
            assert a == b, (circuit, k)


@pytest.mark.parametrize("circuit", MERGED)
def test_a_merged_deck_measures_what_each_bench_does(runner, designs, circuit):
    ds = [s.designs[circuit] for s in designs]
    got = runner.call(measure_group, circuit, ds)   # in the worker, where ngspice is
    for d, (figures, _) in zip(ds, got):
        alone = ch.measure(circuit, d, runner).figures
        _close(circuit, figures, alone)
    # the designs differ: the comparison means something
    first = [f for f, _ in got]
    assert any(first[0][k] != first[1][k] for k in first[0] if isinstance(first[0][k], float))


def test_the_range_limit_runs_alone_in_a_group(runner, designs):
    ds = [s.designs["range_limit"] for s in designs[:2]]
    got = runner.call(measure_group, "range_limit", ds)
    for d, (figures, _) in zip(ds, got):
        assert figures == ch.measure("range_limit", d, runner).figures   # the same deck: bit for bit


def test_a_merged_deck_has_one_subcircuit_and_output_per_copy(designs):
    ds = [s.designs["deadzone"] for s in designs[:3]]
    text, saved = multi_deck(ds, ch.SAVES["deadzone"])
    assert saved == ("v(out__0)", "v(out__1)", "v(out__2)", "v(xdeadzone__0.a3)", "v(xdeadzone__1.a3)",
                     "v(xdeadzone__2.a3)")
    lines = text.splitlines()
    assert [ln for ln in lines if ln.startswith("Xdeadzone")] == [f"Xdeadzone__{k} in out__{k} vcc vee deadzone__{k}"
                                                                   for k in range(3)]
    assert sum(ln.startswith(".subckt opamp_") for ln in lines) == 1    # shared models once
    assert sum(ln.startswith("VIN ") for ln in lines) == 1                   # one swept source
    assert sum(ln.startswith(".dc ") for ln in lines) == 1
    # each copy's own part values
    assert f"Rc in cmi {ch.catalog.default_design('deadzone').replace(Rc=ds[1].Rc).Rc:.9g}" in text


def test_designs_with_different_sweeps_are_refused(designs):
    d = designs[0].designs["deadzone"]
    with pytest.raises(ValueError, match="differ in their analyses"):
        multi_deck([d, d.replace(sweep_v=1.0)], ch.SAVES["deadzone"])


def test_split_hands_each_copy_its_own_vectors(runner, designs):
    ds = [s.designs["position_controller"] for s in designs[:2]]
    text, _ = multi_deck(ds, ch.SAVES["position_controller"])
    data = runner.simulate(text)
    one, two = split(data, 2)
    assert set(one.dc.vectors) == {"v-sweep", "out", "in1", "in2"}
    assert not np.array_equal(one.dc["out"], two.dc["out"])
    np.testing.assert_array_equal(one.dc["in1"], two.dc["in1"])              # the shared input


def test_the_fine_window_finds_the_whole_fine_sweeps_switch_point(runner, designs):
    """The dead zone's switching point from ~350 points about the step, against the 2001 points
    of the whole +/-20 mV sweep (the bench before): the same crossing, to 1e-7 V. The steepest
    interval the bench read before moved by a point or two (20-40 uV) with a 1e-9 V change."""
    from pendulab.circuits.spice import DC

    for s in designs[:3]:
        d = s.designs["deadzone"]
        fast = ch.measure("deadzone", d, runner).figures["switch_v"]
        whole = runner.simulate(d.replace(sweep_v=ch.FINE_SPAN_V, sweep_step_v=ch.FINE_STEP_V)).dc
        assert fast == pytest.approx(ch._switch_point(whole.scale, whole["out"].real), abs=1e-7)
        jump = int(np.argmax(np.abs(np.diff(whole["out"].real))))
        assert fast == pytest.approx(whole.scale[jump:jump + 2].mean(), abs=1e-4)    # the old reading
        assert len(ch.deadzone_window(runner.simulate(d).dc)) == 1
        assert isinstance(ch.deadzone_window(runner.simulate(d).dc)[0], DC)


def test_the_1_ms_ramp_finds_the_0_2_ms_ramps_figures(runner, designs):
    """The differentiator's ramp transient in 1 ms steps (215 points) against the 0.2 ms steps
    (1014 points) of the bench before: the settled output to 1e-8 (seen: 5e-10)."""
    from pendulab.circuits.differentiator import TRAN_STEP_S
    from pendulab.circuits.spice import AC, TRAN

    assert TRAN_STEP_S == 1e-3
    for s in [None, *designs[:2]]:
        d = ch.catalog.default_design("differentiator") if s is None else s.designs["differentiator"]
        new = ch.measure("differentiator", d, runner).figures
        old_bench = (AC(0.1, 10e3, 50), TRAN(0.2e-3, 0.2, 0.2e-3))
        tr = ch._run(runner, d, ch.SAVES["differentiator"], old_bench).tran
        assert tr.scale.size > 1000
        t, v = tr.scale, tr["out"].real
        assert new["ramp_output_v"] == pytest.approx(float(np.mean(v[t > t[-1] - 0.02])), rel=1e-8)
        assert new["offset_v"] == pytest.approx(float(v[0]), abs=1e-12)
