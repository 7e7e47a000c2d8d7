"""The balancing design's new stages: sizing, golden netlist text, and ngspice against hand calculation."""
import re
import shutil
import subprocess

import numpy as np
import pytest

from pendulab.circuits import CONTROLLER_STAGES, NETLIST_DIR, Integrator, OpAmp, PositionCommand, default_design, render_all
from pendulab.circuits.sizing.balance import size_integrator, size_position_command

GOLDEN_INTEGRATOR_SUBCKT = """\
.subckt integrator in out vcc vee
R1 in inv 100000
C1 inv out 1e-06
R2 inv out 10000000
Xop 0 inv out vcc vee opamp_ideal
.ends"""

GOLDEN_POSITION_COMMAND_SUBCKT = """\
.subckt position_command in1 in2 out vcc vee
R1 in1 sum 49900
* input 2 (beta_dot) through a unity inverter
Ri2a in2 ni2 10000
Ri2b ni2 inv2 10000
Xinv2 0 ni2 inv2 vcc vee opamp_ideal
R2 inv2 sum 402000
Rf sum out 100000
Xop 0 sum out vcc vee opamp_ideal
.ends"""


def test_integrator_subckt_golden():
    assert Integrator(opamp=OpAmp("ideal")).subckt() == GOLDEN_INTEGRATOR_SUBCKT


def test_position_command_subckt_golden():
    pc = PositionCommand.from_gains((-2.0, 0.25), opamp=OpAmp("ideal"))
    assert pc.subckt() == GOLDEN_POSITION_COMMAND_SUBCKT


@pytest.mark.parametrize("ki, wl", [(10.0, 0.1), (3.3, 0.05), (47.0, 1.0)], ids=["10", "3.3", "47"])
def test_integrator_sizing_meets_its_targets_with_series_parts(ki, wl):
    from pendulab.circuits.eseries import is_member

    s = size_integrator(ki, wl)
    assert is_member(s.parts["R1"], "E96") and is_member(s.parts["R2"], "E96") and is_member(s.parts["C1"], "E12")
    assert s.achieved["ki_per_s"] == pytest.approx(ki, rel=0.013)   # half an E96 step
    assert s.achieved["w_leak_rad_s"] == pytest.approx(wl, rel=0.013)
    i = Integrator.from_targets(ki, wl)
    assert i.ki_per_s == pytest.approx(s.achieved["ki_per_s"])


@pytest.mark.parametrize("gains", [(-2.0, 0.25), (0.8, -0.05), (-1.0, 0.0)], ids=["neg-pos", "pos-neg", "one-open"])
def test_position_command_sizing(gains):
    s = size_position_command(gains)
    for i, g in enumerate(gains, 1):
        assert s.achieved[f"gain{i}_v_per_v"] == pytest.approx(g, rel=0.013)
        assert s.parts[f"invert{i}"] == (1.0 if g > 0 else 0.0)
    if 0.0 not in gains:
        pc = PositionCommand.from_gains(gains)
        assert pc.gains == pytest.approx(gains, rel=0.013)


@pytest.mark.parametrize("call, message", [
    (lambda: size_integrator(1.0, 2.0), "w_leak_rad_s must be below ki_per_s"),
    (lambda: size_integrator(-1.0, 0.1), "ki_per_s"),
    (lambda: size_integrator(1e6, 0.1), "no E96/E12 parts"),
    (lambda: size_position_command((1.0,)), "gains must be 2 gains"),
    (lambda: size_position_command((0.0, 0.0)), "at least one nonzero"),
    (lambda: size_position_command((1e-6, 1.0)), "outside r_range"),
], ids=["leak-above", "negative", "unreachable", "count", "zeros", "range"])
def test_sizing_errors_name_the_argument(call, message):
    with pytest.raises(ValueError, match=message):
        call()


def test_stages_are_rendered_and_committed():
    decks = render_all()
    for name in CONTROLLER_STAGES:
        assert f"{name}.cir" in decks
        assert (NETLIST_DIR / f"{name}.cir").read_text() == decks[f"{name}.cir"]
        assert default_design(name).netlist() == decks[f"{name}.cir"]


def test_integrator_ac_matches_its_transfer_function(runner):
    i = Integrator(opamp=OpAmp("ideal"))
    ac = runner.simulate(i).ac
    s = 2j * np.pi * ac.scale
    num, den = i.transfer_function()
    np.testing.assert_allclose(ac["out"], np.polyval(num, s) / np.polyval(den, s), rtol=1e-3)


def test_integrator_step_ramps_at_minus_ki_times_step(runner):
    i = Integrator()
    tr = runner.simulate(i).tran
    t, v = tr.scale, tr["out"]
    sel = (t > 0.05) & (t < 0.3)
    slope = np.polyfit(t[sel], v[sel], 1)[0]
    # the leak (0.1 rad/s) bends the ramp by about 1 % over the window
    assert slope == pytest.approx(-i.ki_per_s * i.test_v, rel=0.03)


def test_position_command_gains_in_ngspice(runner):
    pc = PositionCommand.from_gains((-2.0, 0.25), opamp=OpAmp("ideal"))
    data = runner.simulate(pc)
    # the runner's plot order need not be the deck's: compare the two slopes as a set
    g = [np.polyfit(data.plot("dc", k).scale, data.plot("dc", k)["out"], 1)[0] for k in range(2)]
    assert sorted(g) == pytest.approx(sorted(pc.gains), rel=1e-4)


@pytest.mark.skipif(shutil.which("ngspice") is None, reason="the ngspice executable is not installed")
@pytest.mark.parametrize("name", list(CONTROLLER_STAGES), ids=list(CONTROLLER_STAGES))
def test_stage_decks_run_under_plain_ngspice_b(name):
    r = subprocess.run(["ngspice", "-b", str(NETLIST_DIR / f"{name}.cir")], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    assert not [ln for ln in (r.stdout + r.stderr).splitlines() if re.search(r"error|no data saved", ln, re.I)]
