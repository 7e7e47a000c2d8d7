"""The measured loop's integration: coarse steps against a fine-step RK4 reference.

The six states (plant and the differentiator's filter) are integrated by one scheme. With
``rk4`` the fast modes of the filter closed through the plant (about -333 and -163 rad/s) are well
damped and inside its stability region up to about 8 ms. ``etd2`` (the default) integrates the
loop linearised in its regime exactly and the remainder to second order, so its step is set by the
slow motion (20 ms by default). Each tolerance is above the error seen (stated beside it) and far
below what the former integrating-factor scheme on the filter alone gave (30 % at 2 ms, a fall at
5 ms).
"""
import numpy as np
import pytest

from pendulab.cosim.loop import LoopConfig, simulate, simulate_batch


@pytest.fixture(scope="module")
def characteristics_file(tmp_path_factory):
    """The chain's characteristics measured in ngspice now, saved as `pendulab analyze --json` does;
    the error-free 741 (``ua741_ideal``): the integration is compared on a loop that stays up, which
    the datasheet 741's untrimmed offsets (the default) do not leave it."""
    from pendulab.analysis.jsonio import write_json
    from pendulab.circuits.catalog import designs_with_opamp
    from pendulab.cosim.loop.measured import measured_characteristics

    path = tmp_path_factory.mktemp("chars") / "analysis.json"
    write_json(path, measured_characteristics(designs_with_opamp("ua741_ideal")))
    return path


@pytest.fixture(scope="module")
def benchmark_case(characteristics_file):
    """The case of benchmarks/cosim.py: derived plant, dead zone 1 % T_f, K_sys calibrated."""
    from pendulab.analysis.jsonio import read_json
    from pendulab.cosim.controller.calibrate import calibrated_params

    base = LoopConfig(model="derived", friction="deadzone", deadzone_fraction=0.01, x0=(0.02, 0, 0, 0),
                      t_end_s=10.0)
    return base.replace(fidelity="measured", characteristics=str(characteristics_file),
                        params=calibrated_params(base.params, read_json(characteristics_file)))


@pytest.fixture(scope="module")
def reference(benchmark_case):
    return simulate(benchmark_case.replace(dt_s=1e-4, integrator="rk4"))


# error in the alpha amplitude seen (relative): rk4 2e-6 at 1 ms, 1e-6 at 2 ms, 3e-6 at 5 ms;
# etd2 1e-6 at 1 ms, 5e-6 at 2 ms, 7e-6 at 5 ms, 3e-4 at 10 ms, 2e-4 at 20 ms (its default);
# in the frequency: rk4 below 4e-6; etd2 below 4e-5 up to 5 ms, 3e-4 at 10 ms, 1e-3 at 20 ms
@pytest.mark.parametrize("integrator, dt_s, amp_rel, freq_rel", [
    ("rk4", 1e-3, 1e-4, 1e-3), ("rk4", 2e-3, 1e-4, 1e-3), ("rk4", 5e-3, 1e-4, 1e-3),
    ("etd2", 2e-3, 1e-4, 1e-3), ("etd2", 5e-3, 1e-4, 1e-3), ("etd2", 1e-2, 1e-3, 2e-3), ("etd2", 2e-2, 1e-3, 3e-3),
], ids=["rk4-1ms", "rk4-2ms", "rk4-5ms", "etd2-2ms", "etd2-5ms", "etd2-10ms", "etd2-20ms"])
def test_limit_cycle_amplitude_matches_fine_step(benchmark_case, reference, integrator, dt_s, amp_rel, freq_rel):
    r = simulate(benchmark_case.replace(dt_s=dt_s, integrator=integrator))
    assert not r.fell and not reference.fell
    amp, ref = r.summary()["alpha_amplitude_deg"], reference.summary()["alpha_amplitude_deg"]
    assert amp == pytest.approx(ref, rel=amp_rel)
    assert r.summary()["alpha_frequency_hz"] == pytest.approx(reference.summary()["alpha_frequency_hz"], rel=freq_rel)


def test_rk4_unstable_where_etd2_is_not(benchmark_case):
    # 10 ms is beyond RK4's stability limit for the -333 1/s mode (about 8 ms); etd2 takes it exactly
    assert simulate(benchmark_case.replace(dt_s=1e-2, integrator="rk4")).fell
    assert not simulate(benchmark_case.replace(dt_s=1e-2, integrator="etd2")).fell


# largest state error over the whole run, transient included (alpha peaks near 12 deg, beta_dot
# near 34 deg/s), in deg and deg/s: seen rk4 4e-4 at 2 ms, 8e-3 at 5 ms; etd2 2.5e-3 at 2 ms,
# 1.7e-2 at 5 ms, 0.42 at 20 ms (the angles alone 0.09 deg there)
@pytest.mark.parametrize("integrator, dt_s, tol_deg", [
    ("rk4", 2e-3, 1e-3), ("rk4", 5e-3, 2e-2), ("etd2", 2e-3, 5e-3), ("etd2", 5e-3, 4e-2), ("etd2", 2e-2, 1.0),
], ids=["rk4-2ms", "rk4-5ms", "etd2-2ms", "etd2-5ms", "etd2-20ms"])
def test_trajectory_matches_fine_step(benchmark_case, reference, integrator, dt_s, tol_deg):
    r = simulate(benchmark_case.replace(dt_s=dt_s, integrator=integrator))
    k = int(round(dt_s / reference.dt_s))
    np.testing.assert_allclose(np.degrees(r.x), np.degrees(reference.x[::k]), rtol=0, atol=tol_deg)
    if dt_s == 2e-2:
        np.testing.assert_allclose(np.degrees(r.x[:, [0, 2]]), np.degrees(reference.x[::k][:, [0, 2]]),
                                   rtol=0, atol=0.2)


@pytest.mark.parametrize("integrator, dt_s", [("rk4", 5e-3), ("etd2", 2e-2)])
def test_batch_matches_scalar_at_a_coarse_step(benchmark_case, integrator, dt_s):
    c = benchmark_case.replace(dt_s=dt_s, t_end_s=3.0, integrator=integrator)
    b = simulate_batch(c, deadzone_fraction=[0.0, 0.01, 0.05])
    for i, ci in enumerate(b.configs):
        np.testing.assert_allclose(b.result(i).x, simulate(ci).x, rtol=1e-9, atol=1e-13)
