"""The swing experiment on a pendulum that is not a point mass (issue 26): the inertia is fitted (or
taken from the config), b is right, and the printed config holds the inertia, never another L."""
from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from pendulab.cli import main
from pendulab.cosim.config import config_from_toml
from pendulab.cosim.identify import fit_swing, simulate_swing
from pendulab.cosim.plant.params import THESIS_RIG

ROD_I_CM = THESIS_RIG.m * THESIS_RIG.L**2 / 3   # a uniform rod of length 2 L hinged at its end


def test_a_rod_swing_gives_b_and_the_inertia_the_config_then_holds(tmp_path, capsys):
    csv = tmp_path / "rod.csv"
    assert main(["identify", "simulate", "swing", "--out", str(csv), "--seed", "5", "--b", "0.005",
                 "--i-cm", repr(ROD_I_CM)]) == 0
    capsys.readouterr()
    # the lab gives m and L only (the thesis's): the inertia is identified from the period
    assert main(["identify", "swing", str(csv), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    b = d["estimates"]["b"]
    assert b["ci95"][0] <= 0.005 <= b["ci95"][1] and abs(b["value"] / 0.005 - 1) < 0.05
    i_cm = d["estimates"]["I_cm"]
    assert i_cm["ci95"][0] <= ROD_I_CM <= i_cm["ci95"][1] and abs(i_cm["value"] / ROD_I_CM - 1) < 0.05
    assert d["inertia_source"] == "fit"
    # the section to paste holds the inertia and b, and no L
    section = tomllib.loads(d["toml"])
    assert "L" not in section["pendulum"] and section["pendulum"]["I_cm"] == pytest.approx(i_cm["value"], rel=1e-3)
    pasted = config_from_toml(d["toml"], source="pasted.toml")
    assert pasted.rig.L == THESIS_RIG.L and pasted.rig.I_cm == pytest.approx(ROD_I_CM, rel=0.05)
    assert pasted.rig.b == pytest.approx(0.005, rel=0.05)
    # with that config the inertia is the config's (auto), and b still right
    cfg = tmp_path / "rod.toml"
    cfg.write_text(d["toml"])
    assert main(["identify", "swing", str(csv), "--config", str(cfg), "--json"]) == 0
    d2 = json.loads(capsys.readouterr().out)
    assert d2["inertia_source"] == "config" and "I_cm" not in d2["estimates"]
    b2 = d2["estimates"]["b"]
    assert b2["ci95"][0] <= 0.005 <= b2["ci95"][1] and abs(b2["value"] / 0.005 - 1) < 0.05
    assert not d2["flags"]


def test_the_point_mass_fit_of_a_rod_would_have_been_wrong():
    # what the issue saw: the rod fitted as a point mass gives b off by a third; with the inertia it is right
    rec = simulate_swing(b=0.005, I_cm=ROD_I_CM, seed=2)
    wrong = fit_swing(rec, THESIS_RIG, inertia="config")     # the config says point mass
    assert not wrong.b.contains(0.005)
    assert any("period implies a pivot inertia" in f for f in wrong.flags)
    right = fit_swing(rec, THESIS_RIG, inertia="fit")
    assert right.b.contains(0.005) and right.I_cm.contains(ROD_I_CM)


def test_a_period_shorter_than_the_point_masss_is_flagged_not_pasted():
    # a config whose L is too long for the recording: the period implies J_p < m L^2
    rig = THESIS_RIG.with_overrides(L=0.07)
    r = fit_swing(simulate_swing(seed=3), rig)
    assert any("m or L in the config is too large" in f for f in r.flags)
    assert "I_cm" not in r.toml() and "L =" not in r.toml()


# -- recordings that cannot decide say so (issue 26 item 3) ------------------------------------------

def test_a_noise_dominated_overdamped_swing_is_refused_not_estimated(tmp_path, capsys):
    from pendulab.cosim.identify import Recording

    rec = simulate_swing(seed=1, b=0.01, I_cm=ROD_I_CM, noise_v=5e-3, rate_hz=100.0, angle0_deg=10.0)
    r = fit_swing(rec, THESIS_RIG)
    assert "b" in r.undecided and not r.decided
    assert r.b.ci_low >= 0 and r.I_cm.ci_low < r.I_cm.ci_high   # no negative bound on the positive b
    assert any(f.startswith("CANNOT TELL b") and "overdamped" in f for f in r.flags)
    assert "# b not written" in r.toml() and "\nb =" not in r.toml()
    csv = tmp_path / "bad.csv"
    rec.to_csv(csv)
    assert main(["identify", "swing", str(csv)]) == 0            # printed, as a lab would read it
    assert "CANNOT TELL" in capsys.readouterr().out
    assert main(["identify", "swing", str(csv), "--strict"]) == 1
    assert "--strict" in capsys.readouterr().err
    # an overdamped swing with its period unseen: the inertia is not told, and the config's is the way out
    od = fit_swing(simulate_swing(seed=0, b=0.008, noise_v=5e-3, rate_hz=100.0), THESIS_RIG)
    assert "J_p" in od.undecided and "I_cm" not in od.toml().split("[friction]")[0].replace("# I_cm not", "")
    assert any("--inertia config" in f for f in od.flags)
    assert fit_swing(simulate_swing(seed=0, b=0.008, noise_v=5e-3, rate_hz=100.0), THESIS_RIG,
                     inertia="config").b.contains(0.008)


@pytest.mark.parametrize("kw", [dict(noise_v=3e-3, rate_hz=100.0), dict(noise_v=5e-3, rate_hz=100.0, b=0.002),
                                dict(noise_v=5e-4, rate_hz=1000.0, I_cm=ROD_I_CM)],
                         ids=["3mV-100Hz", "5mV-100Hz", "rod-0.5mV-1kHz"])
def test_a_clean_recording_at_the_grids_noise_raises_no_flag(kw, tmp_path):
    r = fit_swing(simulate_swing(seed=4, **kw), THESIS_RIG)
    assert r.decided and not r.flags, r.flags
    csv = tmp_path / "clean.csv"
    simulate_swing(seed=4, **kw).to_csv(csv)
    assert main(["identify", "swing", str(csv), "--strict", "--json"]) == 0


def test_a_drifting_base_is_flagged():
    from pendulab.cosim.identify import Recording

    rec = simulate_swing(seed=2, noise_v=3e-3, rate_hz=100.0)
    drift = THESIS_RIG.Kp * np.radians(4.0) * rec.t_s / rec.t_s[-1]    # 4 deg over the recording
    moved = Recording.from_arrays(rec.t_s, beta_pot_v=rec.column("beta_pot_v"),
                                  alpha_v=rec.column("alpha_v") + drift, source="drift.csv")
    assert any("the base moved by" in f for f in fit_swing(moved, THESIS_RIG).flags)


def test_balance_takes_b_from_a_swing_only_with_its_inertia_and_when_b_was_told(tmp_path, capsys):
    from pendulab.cosim.balance.uncertainty import b_range_from_identify, check_identified_inertia

    r = fit_swing(simulate_swing(b=0.005, I_cm=ROD_I_CM, seed=5), THESIS_RIG)
    d = r.to_dict()
    lo, hi = b_range_from_identify(d)
    assert lo < 0.005 < hi and lo > 0
    with pytest.raises(ValueError, match="the config has 0: b was measured with that inertia"):
        check_identified_inertia(d, THESIS_RIG)                  # the point-mass config: refused
    check_identified_inertia(d, THESIS_RIG.with_overrides(I_cm=ROD_I_CM))   # the rod's config: taken
    with pytest.raises(ValueError, match="could not tell b"):
        b_range_from_identify({**d, "undecided": ["b"]})
    # through the command: bad input, one line, status 2, before any search
    path = tmp_path / "swing.json"
    path.write_text(json.dumps(d))
    assert main(["balance", "--b-from", str(path), "--samples", "4"]) == 2
    assert "b was measured with that inertia" in capsys.readouterr().err


@pytest.mark.parametrize("noise_v", [3e-3, 5e-3])
def test_a_clean_ramp_at_the_grids_noise_reads_the_tachometer_right(noise_v):
    from pendulab.cosim.identify import fit_ramp, simulate_ramp

    r = fit_ramp(simulate_ramp(seed=1, noise_v=noise_v))
    assert abs(r.tach_over_pot - 1) < 0.02          # was 0.93 at 3 mV: the pot's noisy derivative as regressor
    assert not any("tachometer reads" in f for f in r.flags)
