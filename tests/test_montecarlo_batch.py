"""The Monte Carlo's batched path (each distinct design measured once, the samples' loops in one
batch) against the per-sample path, and the batch kernel's per-variant chains and storage."""
import dataclasses

import numpy as np
import pytest

from pendulab.cosim.config import THESIS_CONFIG
from pendulab.cosim.controller.calibrate import calibrated_params
from pendulab.cosim.loop import LoopConfig, simulate, simulate_batch
from pendulab.cosim.loop.measured import measured_characteristics
from pendulab.cosim.studies.montecarlo import (CosimSpec, evaluate_sample, run_montecarlo, sample_specs,
                                               trim_designs)
from pendulab.cosim.studies.montecarlo.samples import MEASUREMENTS

SEED = 7


@pytest.fixture(scope="module")
def calibrated():
    """The report's second Monte Carlo: K_sys calibrated to the measured bridge, samples trimmed."""
    cal = calibrated_params(THESIS_CONFIG.rig, measured_characteristics())
    return THESIS_CONFIG.replace(rig=cal)


@pytest.fixture(scope="module")
def batched(calibrated, runner):
    return run_montecarlo(calibrated, samples=5, seed=SEED, corners=False, trim=True, runners=[runner])


#: "circuit.figure" -> (abs, rel) between the batched and the per-sample measurement. The batched
#: path runs up to 16 designs of a circuit in one deck (analysis/batch.py); ngspice's Newton
#: iteration then stops when every copy has converged, so a copy's values move within the
#: convergence tolerance (tests/test_batch.py gives each figure's reason). Everything else: 1e-9.
FIGURE_TOL = {"bridge.offset_v": (1e-4, 0), "bridge.zero_deg": (1e-3, 0), "bridge.linearity_error_pct": (1e-4, 0),
              "bridge.saturation_pos_v": (1e-4, 0), "bridge.saturation_neg_v": (1e-4, 0),
              "bridge.gain_v_per_deg": (0, 1e-7), "deadzone.offset_pos_v": (1e-5, 0),
              "deadzone.offset_neg_v": (1e-5, 0), "deadzone.slope_pos": (0, 1e-5), "deadzone.slope_neg": (0, 1e-5),
              "deadzone.switch_v": (1e-7, 0),
              # the datasheet 741's bias currents on the differentiator's inverting node: its ramp
              # output's last digits follow the merged deck's convergence (seen: 6e-12 V of 5 mV)
              "differentiator.ramp_output_v": (1e-10, 0), "differentiator.offset_v": (1e-10, 0),
              "differentiator.ramp_gain_s": (0, 1e-8)}


def test_batched_and_per_sample_paths_agree_for_one_seed(calibrated, batched, runner):
    nominal = calibrated.circuit_designs()
    cosim = CosimSpec.for_config(calibrated)
    specs = [dataclasses.replace(s, designs=trim_designs(s.designs, nominal), cosim=cosim)
             for s in sample_specs(nominal, calibrated.tolerances, 5, SEED)]
    alone = [evaluate_sample(s, runner, cache=None) for s in specs]   # each circuit on its own bench
    assert [o.index for o in batched.samples] == [o.index for o in alone]
    exact = 0
    for b, a in zip(batched.samples, alone):
        assert b.ok and a.ok
        fb, fa = b.flat(), a.flat()
        assert fb.keys() == fa.keys()
        for k, v in fa.items():
            atol, rtol = FIGURE_TOL.get(k, (1e-12, 1e-9))
            assert fb[k] == pytest.approx(v, rel=rtol, abs=atol), k
            exact += fb[k] == v
        assert b.fell_reason == a.fell_reason
        # the loop in a batch (arrays) rounds otherwise than alone (1e-9), and the figures above move it
        # (with each sample's datasheet-741 errors drawn, issue 23, the loops' limit cycles follow the
        # offsets' last digits further: seen 3e-4 relative at 5 deg)
        assert b.alpha_amplitude_deg == pytest.approx(a.alpha_amplitude_deg, rel=1e-3, abs=1e-6)
    # the range limit runs alone in both paths: bit for bit; and some merged figures differ
    assert all(b.figures["range_limit"] == a.figures["range_limit"] for b, a in zip(batched.samples, alone))
    assert exact < sum(len(a.flat()) for a in alone)
    # the comparison means something: some of the trimmed samples stay up, with different amplitudes
    up = [o.alpha_amplitude_deg for o in alone if not o.fell]
    assert up and len(set(np.round(up, 9))) == len(up)


def test_each_distinct_design_is_measured_once(calibrated, batched, runner):
    misses = MEASUREMENTS.misses
    again = run_montecarlo(calibrated, samples=5, seed=SEED, corners=False, trim=True, runners=[runner])
    assert MEASUREMENTS.misses == misses                     # nothing ran in ngspice again
    assert [o.figures for o in again.samples] == [o.figures for o in batched.samples]
    np.testing.assert_array_equal(again.alpha_amplitude(), batched.alpha_amplitude())
    # the untrimmed study shares every circuit but the trimmed bridge and summer
    before = MEASUREMENTS.misses
    run_montecarlo(calibrated, samples=5, seed=SEED, corners=False, trim=False, runners=[runner])
    assert MEASUREMENTS.misses - before <= 2 * 5 + 2


def test_a_batch_runs_each_variant_on_its_own_chain(batched, calibrated):
    chars = measured_characteristics()
    other = dict(chars, bridge=dict(chars["bridge"], table=dict(chars["bridge"]["table"])))
    other["bridge"]["table"]["y"] = [1.03 * v for v in chars["bridge"]["table"]["y"]]
    other["differentiator"] = dict(chars["differentiator"], w1_rad_s=0.9 * chars["differentiator"]["w1_rad_s"])
    base = LoopConfig(fidelity="measured", params=calibrated.rig, t_end_s=4.0, deadzone_fraction=0.01)
    cfgs = [base.replace(characteristics=c) for c in (chars, other, chars)]
    b = simulate_batch(cfgs)
    for i, c in enumerate(cfgs):
        one = simulate(c)
        np.testing.assert_allclose(b.result(i).x, one.x, rtol=1e-9, atol=1e-12)
    assert not np.allclose(b.x[0], b.x[1])


def test_batches_without_traces_keep_the_states():
    fr = np.linspace(0.0, 0.05, 4)
    full = simulate_batch(LoopConfig(t_end_s=4.0), deadzone_fraction=fr)
    lean = simulate_batch(LoopConfig(t_end_s=4.0), traces=False, deadzone_fraction=fr)
    assert lean.torque_nm is None and lean.servo_v is None
    np.testing.assert_array_equal(lean.x, full.x)
    assert np.isnan(lean.result(1).torque_nm).all()
    np.testing.assert_array_equal(lean.amplitudes_deg(), [s["alpha_amplitude_deg"] for s in full.summaries()])


def test_a_batch_in_chunks_is_the_batch_at_once(monkeypatch):
    from pendulab.cosim.loop import kernels

    # a few variants fall (theta) early, one chunk entirely: its rows are frozen to the end
    x0 = np.zeros((7, 4))
    x0[:, 0] = [0.02, 0.02, 0.02, 1.4, 1.4, 1.4, 0.03]
    base = LoopConfig(t_end_s=3.0)
    fr = np.linspace(0.0, 0.05, 7)
    whole = simulate_batch(base, deadzone_fraction=fr, x0=x0)
    monkeypatch.setattr(kernels, "BATCH_CHUNK", 3)
    parts = simulate_batch(base, deadzone_fraction=fr, x0=x0)
    # the same arithmetic per variant; BLAS's matrix products round a column by where it sits in
    # the batch (its own path for the last few columns), so to 1e-14 rather than bit for bit
    np.testing.assert_allclose(parts.x, whole.x, rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(parts.torque_nm, whole.torque_nm, rtol=1e-9, atol=1e-13)
    np.testing.assert_array_equal(parts.end_index, whole.end_index)
    assert parts.fell_reason == whole.fell_reason and parts.dt_s == whole.dt_s
    assert any(whole.fell) and not all(whole.fell)


def test_loops_run_per_chunk_as_the_samples_are_measured(calibrated, batched, runner, monkeypatch):
    from pendulab.cosim.studies.montecarlo import samples

    monkeypatch.setattr(samples, "LOOP_CHUNK", 2)     # 6 specs: three batches of loops
    chunked = run_montecarlo(calibrated, samples=5, seed=SEED, corners=False, trim=True, runners=[runner])
    for a, b in zip(chunked.samples, batched.samples):
        assert a.figures == b.figures and a.fell_reason == b.fell_reason
        assert a.alpha_amplitude_deg == pytest.approx(b.alpha_amplitude_deg, rel=1e-9, abs=1e-12)
