"""Sizer output composes (issue 23 item 6) and a design is its parts (item 2).

Every sizer's ``--toml`` concatenated is one valid configuration; one value, one name, unit and
format everywhere; what a sizer shows is what it writes; ``design --toml`` and ``size summer``
write the summer as live parts, the poles or gains it was sized for as comments."""
import tomllib

import pytest

from pendulab.cli.main import main
from pendulab.cosim.config import read_config

SIZERS = ("diffamp", "bridge-balance", "bridge-slope", "differentiator", "summer", "deadzone", "range-reference")


def _out(capsys, argv) -> str:
    assert main(argv) == 0
    return capsys.readouterr().out


def test_every_sizers_toml_concatenated_loads(tmp_path, capsys):
    text = "".join(_out(capsys, ["size", kind, "--toml"]) for kind in SIZERS)
    path = tmp_path / "all.toml"
    path.write_text(text)
    cfg = read_config(path)        # no "Cannot declare twice", no unknown key
    assert set(cfg.circuits) == {"bridge", "differentiator", "summer", "deadzone", "range_limit"}
    # the bridge sizings' shared parts: the later one (bridge-slope) is used, and each choice is one line
    slope = tomllib.loads(_out(capsys, ["size", "bridge-slope", "--toml"]))["circuits"]["bridge"]["slope"]
    assert cfg.circuit_designs()["bridge"].R11 == slope["R11"]
    assert any("R11" in n and "the later one, [circuits.bridge.slope], is used" in n for n in cfg.notes)
    # two sizings that touch different parts merge without a word
    path.write_text(_out(capsys, ["size", "diffamp", "--gain", "12", "--toml"])
                    + _out(capsys, ["size", "bridge-balance", "--beta0", "5", "--toml"]))
    cfg = read_config(path)
    b = cfg.circuit_designs()["bridge"]
    assert cfg.notes == () and b.R11 / b.R10 == pytest.approx(12, rel=0.02)


def test_the_r8_wiper_is_one_name_unit_and_format(capsys):
    text = _out(capsys, ["size", "bridge-balance"])
    toml = _out(capsys, ["size", "bridge-balance", "--toml"])
    import json

    js = json.loads(_out(capsys, ["size", "bridge-balance", "--json"]))
    w = js["parts"]["R8_wiper"]
    shown = next(line.split()[1] for line in text.splitlines() if line.strip().startswith("R8_wiper"))
    written = tomllib.loads(toml)["circuits"]["bridge"]["balance"]["R8_wiper"]
    assert shown == f"{w:.4f}" and written == round(w, 4)        # a fraction, 4 decimals, no "ohm"
    slope_text = _out(capsys, ["size", "bridge-slope"])
    assert "m ohm" not in slope_text and "R8_wiper           0.4" in slope_text


def test_size_deadzone_shows_what_it_writes(capsys):
    text = _out(capsys, ["size", "deadzone"])
    written = tomllib.loads(_out(capsys, ["size", "deadzone", "--toml"]))["circuits"]["deadzone"]
    line = next(x for x in text.splitlines() if x.startswith("--toml writes"))
    assert f"offset_pos_v = {written['offset_pos_v']:.6g}" in line
    assert f"offset_neg_v = {written['offset_neg_v']:.6g}" in line


def test_design_toml_is_the_summer_as_parts(tmp_path, capsys):
    text = _out(capsys, ["design", "--toml", "--set", "b=0.003"])
    data = tomllib.loads(text)
    assert "poles" not in data["design"] and "# poles = " in text       # a comment: what it was sized for
    assert {"Rf", "R1", "w4"} <= set(data["circuits"]["summer"])
    path = tmp_path / "d.toml"
    path.write_text(text)
    cfg = read_config(path)
    assert cfg.controller_source == "parts" and cfg.rig.b == 0.003
    kz = _out(capsys, ["design", "--set", "b=0.003", "--json"])
    import json

    assert list(cfg.kz_sys) == pytest.approx(json.loads(kz)["kz_sys"], rel=2e-4)  # wipers to 4 decimals
    summer = tomllib.loads(_out(capsys, ["size", "summer", "--toml"]))["circuits"]["summer"]
    assert "gains" not in summer and "R1" in summer


def test_balances_chosen_config_is_its_parts_and_runs_them_on_a_changed_rig():
    """chosen.toml's writer (pendulab.cosim.balance.outputs.chosen_config), on a candidate of its own."""
    import dataclasses

    from pendulab.cosim.balance.outputs import chosen_config
    from pendulab.cosim.balance.structures import Candidate
    from pendulab.cosim.config import THESIS_CONFIG, config_from_toml

    cand = Candidate("thesis", "thesis", THESIS_CONFIG.design.K)
    text = chosen_config(cand, THESIS_CONFIG.rig).to_toml(poles_as_comment=True)
    cfg = config_from_toml(text, source="chosen.toml")
    assert cfg.controller_source == "parts"
    changed = config_from_toml(text.replace("b = 0.004", "b = 0.002", 1), source="chosen_b.toml")
    assert changed.rig.b == 0.002
    assert changed.kz_sys == pytest.approx(cfg.kz_sys, rel=1e-12, abs=0)
    assert changed.controller_gains == pytest.approx(cfg.controller_gains, rel=1e-12, abs=0)
    assert dataclasses.replace(changed.rig, b=0.004) == cfg.rig
