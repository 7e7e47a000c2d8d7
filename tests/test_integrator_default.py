"""The default integrator (issue 29, item 5): its error at 10 s and 100 s on the benchmark's
loop, and the measured reason it is etd2 and not RK4 (``LoopConfig.scheme``'s docstring)."""
from __future__ import annotations

import numpy as np
import pytest

from pendulab.cosim.loop import LoopConfig, simulate

#: benchmarks/cosim.py's case (section A): derived plant, K at the thesis's poles, dead zone 1 % of T_f
CASE = LoopConfig(model="derived", friction="deadzone", deadzone_fraction=0.01, x0=(0.02, 0, 0, 0), t_end_s=10.0)


def _alpha_error_deg(run, ref) -> float:
    return float(np.degrees(np.abs(run.x[:, 0] - np.interp(run.t, ref.t, ref.x[:, 0]))).max())


def test_auto_is_etd2_for_the_ideal_and_measured_loops_and_rk4_where_etd2_cannot_go():
    assert CASE.scheme == "etd2" and CASE.replace(fidelity="measured").scheme == "etd2"
    assert CASE.replace(friction="coulomb").scheme == "rk4" and CASE.replace(fidelity="spice").scheme == "rk4"
    assert CASE.replace(integrator="rk4").scheme == "rk4"


@pytest.mark.parametrize("t_end, budget_deg", [(10.0, 0.05), (100.0, 0.5)])
def test_the_defaults_error_budget_at_10_and_100_s(t_end, budget_deg):
    # against RK4 at 1 ms (its error at 10 ms is 6e-4 deg: at 1 ms four orders below the budget)
    c = CASE.replace(t_end_s=t_end)
    ref = simulate(c.replace(integrator="rk4", dt_s=0.001))
    run = simulate(c)
    assert run.dt_s == 0.02 and not run.fell
    err = _alpha_error_deg(run, ref)
    # the stated budget (0.031 deg at 10 s, 0.30 deg at 100 s), and the error grows with the run
    assert 0.2 * budget_deg < err < budget_deg
    rk4_20 = _alpha_error_deg(simulate(c.replace(integrator="rk4", dt_s=0.02)), ref)
    assert rk4_20 < err   # on the ideal loop RK4 at the same step is the closer


def test_rk4_at_the_defaults_step_is_unstable_on_the_measured_loop(characteristics):
    # the measured reason the default stays etd2: RK4 at 20 ms (and 10 ms) falls where etd2 stays up
    from pendulab.cosim.controller.calibrate import calibrated_params

    m = CASE.replace(fidelity="measured", characteristics=characteristics,
                     params=calibrated_params(CASE.params, characteristics))
    ref = simulate(m.replace(integrator="rk4", dt_s=0.0005))
    default = simulate(m)
    assert default.dt_s == 0.02 and not default.fell and _alpha_error_deg(default, ref) < 0.15
    for dt in (0.02, 0.01):
        assert simulate(m.replace(integrator="rk4", dt_s=dt)).fell
    auto = simulate(m.replace(integrator="rk4"))
    assert auto.dt_s <= 0.005 and not auto.fell   # RK4's own step on it: four times the steps
