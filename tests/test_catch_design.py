"""The catch design (cosim/balance/structures.py, catch_gains): the gains for the lab's largest
release caught within its alpha limit with the torque clipped at the servo amplifier's current
limit (issue 24: the limit the fast designs reach, which the linear cost cannot see)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from pendulab.cosim.balance import structures as st
from pendulab.cosim.plant.params import THESIS_RIG

B_RANGE = (0.0036, 0.0044)
K_COST = np.array([17.32, 2.075, 19.69, 0.797])   # the cost design of the 2x differentiator at 470 V/V there


@pytest.mark.parametrize("tmax", [1e6, 0.15], ids=["unclipped", "clipped"])
def test_the_clipped_peaks_are_the_ode_solvers(tmax):
    # ideal state feedback (no chain) on two plants and two loop-gain factors
    mats = st._mats(THESIS_RIG, (0.0036, 0.0044))
    gains = (0.85, 1.2)
    a0 = math.radians(1.5)
    got = st.catch_peaks(K_COST, mats, None, THESIS_RIG, gains, a0, tmax, dt_s=5e-4)
    want = [_brute_peak(A, B, n, a0, tmax) for A, B in mats for n in gains]
    np.testing.assert_allclose(got, want, rtol=0.01)
    if tmax < 1:   # the clip binds: the peaks are above the linear loop's
        lin = st.catch_peaks(K_COST, mats, None, THESIS_RIG, gains, a0, 1e6, dt_s=5e-4)
        assert np.all(got > 1.02 * lin)


def _brute_peak(A, B, n, a0, tmax):
    """Peak |alpha| of x' = A x + B clip(-n K x, +/-tmax) from (a0, 0, 0, 0) by scipy's ODE solver (the
    loop gain n before the clip: the amplifier clips the torque it is asked for)."""
    from scipy.integrate import solve_ivp

    def f(_t, x):
        return A @ x + B * float(np.clip(-n * (K_COST @ x), -tmax, tmax))

    r = solve_ivp(f, (0.0, 1.5), [a0, 0.0, 0.0, 0.0], method="LSODA", rtol=1e-9, atol=1e-12, max_step=1e-3)
    return float(np.max(np.abs(r.y[0])))


def test_the_catch_design_lowers_the_worst_clipped_peak_and_keeps_its_budget_and_decay():
    # a small grid and a short search (a few seconds): the search's own is 7 b by 3 gains, 300 steps
    mats = st._mats(THESIS_RIG, np.geomspace(*B_RANGE, 3))
    gains = (1.0,)
    budget = 470.0
    tmax = THESIS_RIG.torque_limit_nm
    K, f = st.catch_gains(THESIS_RIG, B_RANGE, None, gains, start=K_COST, alpha0_deg=1.5, alpha_limit_deg=5.0,
                          max_gain=budget, n_b=3, maxiter=12)
    a0 = math.radians(1.5)
    before = st.catch_peaks(K_COST, mats, None, THESIS_RIG, gains, a0, tmax).max()
    after = st.catch_peaks(K, mats, None, THESIS_RIG, gains, a0, tmax).max()
    assert after < before
    assert np.sum(np.abs(st.system_gains(K, THESIS_RIG))) <= budget
    decay = min(st.CATCH_MIN_DECAY_1_S, 0.8 * -st._abscissa(K_COST, mats, None, THESIS_RIG, gains, max_gain=budget))
    assert st._abscissa(K, mats, None, THESIS_RIG, gains, max_gain=budget) <= -decay
    assert f <= st._catch_objective(K_COST, mats, None, THESIS_RIG, gains, a0, math.radians(5.0), tmax, budget, decay)


def test_an_option_names_its_objective_and_refuses_an_unknown_one():
    from pendulab.cosim.balance import codesign as cd

    assert cd.CircuitOption(2.0, 470.0, "catch").name == "codesign_d2x_g470_catch"
    assert cd.CircuitOption(2.0, 470.0).name == "codesign_d2x_g470"
    assert not cd.CircuitOption(1.0, 300.0, "catch").is_baseline
    assert {o.objective for o in cd.OPTIONS} == {"cost", "catch"}
    with pytest.raises(ValueError, match="objective must be one of"):
        cd.CircuitOption(2.0, 470.0, "fast")


def test_the_batched_exponential_is_scipys():
    from scipy.linalg import expm

    rng = np.random.default_rng(3)
    X = rng.normal(size=(5, 7, 7)) * np.array([0.01, 1.0, 3.0, 8.0, 0.0])[:, None, None]
    np.testing.assert_allclose(st._expm_stack(X), [expm(x) for x in X], rtol=1e-10, atol=1e-12)
