"""The measured loop's integration: coarse steps against a fine-step reference of the same kernel.

The six states (plant and the differentiator's filter) are integrated by one classical RK4; the
fast modes of the filter closed through the plant (about -333 and -163 rad/s) are well damped and
inside RK4's stability region up to about 8 ms, so steps well above the 0.5 ms default still give
the limit cycle. Each tolerance is far above the error seen (stated beside it) and far below what
the former integrating-factor scheme gave (30 % at 2 ms, a fall at 5 ms).
"""
import numpy as np
import pytest

from cosim.loop import LoopConfig, simulate, simulate_batch


@pytest.fixture(scope="module")
def characteristics_file(tmp_path_factory):
    """The chain's characteristics measured in ngspice now, saved as `pendulab analyze --json` does."""
    from analysis.jsonio import write_json
    from cosim.measured import measured_characteristics

    path = tmp_path_factory.mktemp("chars") / "analysis.json"
    write_json(path, measured_characteristics())
    return path


@pytest.fixture(scope="module")
def benchmark_case(characteristics_file):
    """The case of benchmarks/cosim.py: derived plant, dead zone 1 % T_f, K_sys calibrated."""
    from analysis.jsonio import read_json
    from cosim.calibrate import calibrated_params

    base = LoopConfig(model="derived", friction="deadzone", deadzone_fraction=0.01, x0=(0.02, 0, 0, 0),
                      t_end_s=10.0)
    return base.replace(fidelity="measured", characteristics=str(characteristics_file),
                        params=calibrated_params(base.params, read_json(characteristics_file)))


@pytest.fixture(scope="module")
def reference(benchmark_case):
    return simulate(benchmark_case.replace(dt_s=1e-4))


# error in the alpha amplitude seen: 2e-6 relative at 1 ms, 1e-6 at 2 ms, 3e-6 at 5 ms
@pytest.mark.parametrize("dt_s", [1e-3, 2e-3, 5e-3], ids=["1ms", "2ms", "5ms"])
def test_limit_cycle_amplitude_matches_fine_step(benchmark_case, reference, dt_s):
    r = simulate(benchmark_case.replace(dt_s=dt_s))
    assert not r.fell and not reference.fell
    amp, ref = r.summary()["alpha_amplitude_deg"], reference.summary()["alpha_amplitude_deg"]
    assert amp == pytest.approx(ref, rel=1e-4)
    assert r.summary()["alpha_frequency_hz"] == pytest.approx(reference.summary()["alpha_frequency_hz"], rel=1e-3)


# largest state error over the whole run, transient included (alpha peaks near 12 deg):
# seen 4e-4 deg at 2 ms, 8e-3 deg at 5 ms
@pytest.mark.parametrize("dt_s, tol_deg", [(2e-3, 1e-3), (5e-3, 2e-2)], ids=["2ms", "5ms"])
def test_trajectory_matches_fine_step(benchmark_case, reference, dt_s, tol_deg):
    r = simulate(benchmark_case.replace(dt_s=dt_s))
    k = int(round(dt_s / reference.dt_s))
    np.testing.assert_allclose(np.degrees(r.x), np.degrees(reference.x[::k]), rtol=0, atol=tol_deg)


def test_batch_matches_scalar_at_a_coarse_step(benchmark_case):
    c = benchmark_case.replace(dt_s=5e-3, t_end_s=3.0)
    b = simulate_batch(c, deadzone_fraction=[0.0, 0.01, 0.05])
    for i, ci in enumerate(b.configs):
        np.testing.assert_allclose(b.result(i).x, simulate(ci).x, rtol=1e-10, atol=1e-14)
