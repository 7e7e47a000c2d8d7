"""The servo amplifier's limits a lab states (``[motor] I_max, V_max, R_a``): every fidelity clips
the motor's torque at them, the summaries report the peak current, and the ceiling's limited bound
takes the same value (issue 24, item 5)."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pendulab.cosim.config import THESIS_CONFIG, config_from_toml
from pendulab.cosim.loop import simulate
from pendulab.cosim.plant.params import THESIS_RIG

#: a current limit well below what the thesis's design asks from a 3 deg release (0.24 A ideal,
#: 0.38 A measured and spice): the run that would exceed it
LOW_I_MAX = 0.15


def _run(fidelity, rig, t_end=1.0):
    c = THESIS_CONFIG.loop_config(params=rig, fidelity=fidelity, x0=(math.radians(3.0), 0.0, 0.0, 0.0),
                                  t_end_s=t_end, friction="none")
    return simulate(c)


def test_the_default_limits_are_stated_as_assumptions():
    assert THESIS_RIG.I_max == 4.0 and THESIS_RIG.torque_limit_nm == pytest.approx(4.0 * 0.1697)
    lines = THESIS_RIG.assumed_motor_limits()
    assert len(lines) == 3 and all(t.startswith("ASSUMED") for t in lines)
    cfg = config_from_toml("[motor]\nI_max = 2.5\nV_max = 24.0\n")
    assert cfg.rig.I_max == 2.5 and cfg.rig.V_max == 24.0
    assert [t.split()[1] for t in cfg.rig.assumed_motor_limits()] == ["2"]   # R_a's 2 ohm is still assumed
    text = THESIS_CONFIG.to_toml()
    assert "I_max = 4.0" in text and "ASSUMPTION" in text
    assert config_from_toml(text) == THESIS_CONFIG


def test_torque_bounds_follow_the_compliance_and_the_back_emf():
    r = dataclasses.replace(THESIS_RIG, I_max=4.0, V_max=4.0, R_a=2.0)
    # at rest the compliance allows 2 A < 4 A; moving at 10 rad/s the back EMF 1.7 V leaves 1.15 A
    # forward and 2.85 A braking
    assert r.torque_bounds(0.0) == pytest.approx((-2.0 * r.Km, 2.0 * r.Km))
    lo, hi = r.torque_bounds(10.0)
    assert hi == pytest.approx(r.Km * (4.0 - r.Km * 10.0) / 2.0)
    assert lo == pytest.approx(r.Km * (-4.0 - r.Km * 10.0) / 2.0)
    assert dataclasses.replace(r, V_max=400.0).torque_bounds(10.0) == pytest.approx((-4 * r.Km, 4 * r.Km))


@pytest.mark.parametrize("fidelity", ["ideal", "measured", "spice"])
def test_every_fidelity_clips_at_the_current_limit(fidelity):
    free = _run(fidelity, THESIS_RIG).summary()
    assert free["peak_current_a"] > 1.5 * LOW_I_MAX and not free["current_limited"]
    assert free["peak_current_a"] == pytest.approx(free["peak_torque_nm"] / THESIS_RIG.Km)
    rig = dataclasses.replace(THESIS_RIG, I_max=LOW_I_MAX)
    r = _run(fidelity, rig)
    s = r.summary()
    assert s["current_limited"] and s["current_limit_a"] == LOW_I_MAX
    assert s["peak_current_a"] == pytest.approx(LOW_I_MAX, rel=1e-9)
    assert np.max(np.abs(r.torque_nm)) <= rig.torque_limit_nm * (1 + 1e-12)
    assert "peak current 0.15 A (at the amplifier's limit)" in repr(r)


def test_the_ceiling_takes_the_rigs_limit():
    from pendulab.cosim.balance.ceiling import ceiling

    rig = dataclasses.replace(THESIS_RIG, I_max=3.0)
    c = ceiling(rig, (0.0036, 0.0044), n_b=3)
    assert c.torque_limit_nm == pytest.approx(3.0 * THESIS_RIG.Km)
    assert "I_max = 3 A" in c.torque_limit_source and not c.torque_limit_source.startswith("ASSUMED")
    assert ceiling(THESIS_RIG, (0.0036, 0.0044), n_b=3).torque_limit_source.startswith("ASSUMED")
