"""The etd2 integrator: its matrices, exactness on a linear loop, the dead zone's open regime, choices."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.linalg import expm

from pendulab.cli.main import main
from pendulab.cosim.loop import LoopConfig, etd2_matrices, make_design, simulate, simulate_batch
from pendulab.cosim.plant.thesis_model import thesis_linear_model


def test_matrices_of_a_scalar_mode_match_the_closed_forms():
    lam, h = -333.0, 0.02          # the measured chain's fastest mode, at the default step
    G1, G2, Q = etd2_matrices(np.array([[lam]]), h)
    z = lam * h
    assert G1[0, 0] == pytest.approx(h * math.expm1(z) / z, rel=1e-12)
    assert G2[0, 0] == pytest.approx(h * (math.expm1(z) - z) / z**2, rel=1e-12)
    assert Q[0, 0] == pytest.approx(G1[0, 0] - G2[0, 0] - G2[0, 0] * lam * G1[0, 0], rel=1e-12)
    # a step of x' = lam x (N = 0) is the exponential, whatever lam h
    x = 1.0
    k1 = lam * x
    p = x + G1[0, 0] * k1
    nxt = x + Q[0, 0] * k1 + G2[0, 0] * lam * p
    assert nxt == pytest.approx(math.exp(z), rel=1e-9, abs=1e-300)


def test_matrices_stack():
    rng = np.random.default_rng(0)
    J = rng.normal(size=(3, 4, 4))
    stacked = etd2_matrices(J, 0.01)
    for i in range(3):
        for a, b in zip(stacked, etd2_matrices(J[i], 0.01)):
            np.testing.assert_allclose(a[i], b, rtol=1e-12, atol=1e-15)


def test_linear_loop_is_integrated_exactly():
    # thesis model (linear), no friction, ideal gains: the loop is x' = (A - B K) x, and etd2 is
    # its exponential at any step; rk4 at the same 20 ms step is not
    c = LoopConfig(friction="none", t_end_s=5.0, dt_s=0.02, integrator="etd2")
    m, d = thesis_linear_model(c.params), make_design(c)
    M = np.asarray(m.A) - np.outer(np.asarray(m.B).ravel(), d.K)
    r = simulate(c)
    exact = np.array([expm(M * t) @ np.array(c.x0) for t in r.t])
    np.testing.assert_allclose(r.x, exact, rtol=0, atol=1e-12)
    rk = simulate(c.replace(integrator="rk4"))
    assert np.abs(rk.x - exact).max() > 1e3 * np.abs(r.x - exact).max()


def test_inside_the_dead_zone_the_plant_runs_open_loop():
    # the full dead zone (T_f) and a tiny start: the demanded torque stays inside it for a while, so
    # no torque reaches the plant and each step must be the open plant's exponential
    c = LoopConfig(deadzone_fraction=1.0, x0=(1e-4, 0, 0, 0), t_end_s=1.0, dt_s=0.02, integrator="etd2")
    A = np.asarray(thesis_linear_model(c.params).A)
    r = simulate(c)
    inside = np.nonzero(np.abs(r.torque_nm) < c.params.Tf)[0]
    n = int(np.argmax(np.diff(inside) > 1)) if np.any(np.diff(inside) > 1) else inside.size
    assert n > 10                                           # the case is what it says
    assert np.all(r.torque_net_nm[:n] == 0.0)
    exact = np.array([expm(A * t) @ np.array(c.x0) for t in r.t[:n]])
    np.testing.assert_allclose(r.x[:n], exact, rtol=1e-9, atol=1e-16)


def test_auto_resolves_and_choices_are_checked():
    assert LoopConfig().scheme == "etd2"
    assert LoopConfig(friction="coulomb").scheme == "rk4"
    assert LoopConfig(fidelity="spice").scheme == "rk4"
    assert LoopConfig(integrator="rk4").scheme == "rk4"
    with pytest.raises(ValueError, match="integrator must be one of auto, etd2, rk4, got 'euler'"):
        LoopConfig(integrator="euler")
    with pytest.raises(ValueError, match="does not take friction 'coulomb'"):
        LoopConfig(friction="coulomb", integrator="etd2")
    with pytest.raises(ValueError, match="spice advances the plant by RK4"):
        LoopConfig(fidelity="spice", integrator="etd2")
    with pytest.raises(ValueError, match="must share integrator"):
        simulate_batch([LoopConfig(integrator="rk4"), LoopConfig(integrator="etd2")])


def test_coulomb_friction_still_runs_by_rk4():
    r = simulate(LoopConfig(friction="coulomb", deadzone_fraction=0.01, t_end_s=2.0))
    assert r.summary()["integrator"] == "rk4" and not r.fell


def test_cli_integrator_option(tmp_path, capsys):
    argv = ["cosim", "--json", "--no-animation", "--t-end", "4", "--out", str(tmp_path)]
    assert main(argv + ["--integrator", "rk4"]) == 0
    rk = json.loads(capsys.readouterr().out)
    assert main(argv) == 0
    auto = json.loads(capsys.readouterr().out)
    assert (rk["integrator"], rk["dt_s"]) == ("rk4", 0.01)
    assert (auto["integrator"], auto["dt_s"]) == ("etd2", 0.02)
    assert auto["alpha_amplitude_deg"] == pytest.approx(rk["alpha_amplitude_deg"], rel=2e-3)
    with pytest.raises(SystemExit) as exc:
        main(argv + ["--integrator", "euler"])
    assert exc.value.code == 2
    assert "invalid choice: 'euler'" in capsys.readouterr().err


# -- the asymmetric dead zone of Appendix A.5 ---------------------------------------------------------

def test_asymmetric_deadzone_reaches_the_loop():
    c = LoopConfig(deadzone_fraction=0.5, asymmetric_deadzone=True)
    from pendulab.cosim.loop import make_friction

    fr = make_friction(c)
    k = c.params.Ka * c.params.Km
    assert (fr.threshold_pos, fr.threshold_neg) == pytest.approx((0.5 * 0.12 * k, 0.5 * 0.08 * k))
    assert LoopConfig().to_dict()["asymmetric_deadzone"] is False
    with pytest.raises(ValueError, match="asymmetric_deadzone must be True or False"):
        LoopConfig(asymmetric_deadzone="yes")


def test_matched_compensator_cancels_the_asymmetric_dead_zone():
    # ideal loop: the A.5 compensator adds exactly the A.5 thresholds, so the full asymmetric dead
    # zone is cancelled and the loop settles as Figure 6-1; against the symmetric T_f it cannot
    full = LoopConfig(deadzone_fraction=1.0, compensator=True, t_end_s=10.0)
    matched = simulate(full.replace(asymmetric_deadzone=True))
    assert not matched.fell and np.abs(np.degrees(matched.x[matched.t >= 5.0, 0])).max() < 0.01
    mismatched = simulate(full)
    assert mismatched.summary()["alpha_amplitude_deg"] > 10.0


def test_asymmetric_deadzone_same_by_both_integrators():
    c = LoopConfig(deadzone_fraction=0.05, asymmetric_deadzone=True, t_end_s=20.0)
    a = simulate(c).summary()
    b = simulate(c.replace(integrator="rk4", dt_s=1e-3)).summary()
    assert not a["fell"] and a["settling_time_s"] is None
    assert a["alpha_amplitude_deg"] == pytest.approx(b["alpha_amplitude_deg"], rel=2e-3)


def test_asymmetric_deadzone_from_config_and_cli(tmp_path, capsys):
    from pendulab.cosim.config import THESIS_CONFIG, ConfigError, config_from_toml

    text = THESIS_CONFIG.to_toml()
    assert "asymmetric = false" in text
    lab = config_from_toml(text.replace("asymmetric = false", "asymmetric = true"))
    assert lab.asymmetric_deadzone is True
    with pytest.raises(ConfigError, match=r"\[friction\] asymmetric must be true or false, got 1"):
        config_from_toml(text.replace("asymmetric = false", "asymmetric = 1"))
    path = tmp_path / "lab.toml"
    path.write_text(lab.to_toml())
    argv = ["cosim", "--json", "--no-animation", "--t-end", "6", "--deadzone-fraction", "0.05", "--out", str(tmp_path / "out")]
    assert main(argv) == 0
    sym = json.loads(capsys.readouterr().out)
    assert main(argv + ["--asymmetric-deadzone"]) == 0
    flag = json.loads(capsys.readouterr().out)
    assert main(argv + ["--config", str(path)]) == 0
    conf = json.loads(capsys.readouterr().out)
    assert flag == conf
    assert flag["alpha_amplitude_deg"] != pytest.approx(sym["alpha_amplitude_deg"], rel=1e-3)


def test_describing_function_takes_the_mean_threshold():
    from pendulab.cosim.studies.describing import predict_for_config

    c = LoopConfig(deadzone_fraction=0.1, asymmetric_deadzone=True)
    ka_km = c.params.Ka * c.params.Km
    assert predict_for_config(c).threshold_nm == pytest.approx(0.1 * 0.5 * (0.12 + 0.08) * ka_km)
    assert predict_for_config(c.replace(asymmetric_deadzone=False)).threshold_nm == pytest.approx(0.1 * c.params.Tf)


def test_etd2_matrices_are_computed_once_per_design_and_match_a_direct_exponential():
    from scipy.linalg import expm

    from pendulab.cosim.loop import etd2_matrices

    rng = np.random.default_rng(4)
    J = rng.normal(size=(4, 4))
    h = 0.02
    first = etd2_matrices(J, h)
    again = etd2_matrices(J.copy(), h)
    assert all(a is b for a, b in zip(first, again)) and not first[0].flags.writeable
    Z = np.zeros((12, 12))
    Z[:4, :4], Z[:4, 4:8], Z[4:8, 8:] = h * J, np.eye(4), np.eye(4)
    E = expm(Z)
    np.testing.assert_array_equal(first[0], h * E[:4, 4:8])
    stacked = etd2_matrices(np.stack([J, 2 * J]), h)
    np.testing.assert_array_equal(stacked[2][0], first[2])
    np.testing.assert_array_equal(stacked[1][1], etd2_matrices(2 * J, h)[1])
