"""The bill of materials: every resistor, capacitor, pot and op-amp of a design's decks is in it
with the same value; pots with their type and setting, op-amps with their part and socket,
decoupling and supplies; ``pendulab bom``."""
from __future__ import annotations

import csv
import io
import pytest

from pendulab.circuits.bom import COLUMNS, bom_csv, missing_from_bom as deck_parts_missing_from, order_list



def _design(path):
    """The configuration at ``path``, its controller's designs and their BOM rows (``integral_config``:
    an integral design written as ``balance`` writes its chosen.toml, tests/conftest.py)."""
    from pendulab.cosim.boards import controller_bom, controller_designs
    from pendulab.cosim.config import read_config

    config = read_config(path)
    designs = controller_designs(config)
    return config, designs, controller_bom(designs, config)


def test_every_part_of_an_integral_designs_decks_is_in_its_bom(integral_config):
    _, designs, rows = _design(integral_config)
    assert set(designs) >= {"bridge", "differentiator", "summer", "integrator", "deadzone", "range_limit",
                            "position_controller"}
    assert deck_parts_missing_from(rows, designs) == []


def test_the_thesis_controller_and_the_catalog_are_covered():
    from pendulab.circuits.catalog import CIRCUITS, CONTROLLER_STAGES, default_design
    from pendulab.cosim.boards import controller_bom, controller_designs
    from pendulab.cosim.config import THESIS_CONFIG

    designs = controller_designs(THESIS_CONFIG)
    assert deck_parts_missing_from(controller_bom(designs, THESIS_CONFIG), designs) == []
    catalog = {n: default_design(n) for n in [*CIRCUITS, *CONTROLLER_STAGES]}
    assert deck_parts_missing_from(controller_bom(catalog), catalog) == []


def test_a_summer_given_by_its_parts_is_built_from_them(integral_config):
    # chosen.toml gives the summer's parts (the design is its parts, issue 23): the BOM lists those,
    # not a summer sized again from [design] poles
    config, designs, rows = _design(integral_config)
    given = config.circuits["summer"]
    assert config.controller_source == "parts"
    bom = {r["designator"]: r for r in rows if r["board"] == "summer"}
    for k in ("Rf", "R1", "R2", "R3", "R4"):
        assert float(bom[k]["value_si"]) == given[k], k
    for i in range(1, 5):
        assert float(bom[f"P{i}"]["setting_si"]) == pytest.approx(given[f"w{i}"] * given[f"P{i}"], rel=1e-12)
    # and it applies the configuration's K_sys, beta_dot through the inverter that undoes the differentiator
    g = designs["summer"].gains
    assert designs["summer"].invert4 and (-g[0], -g[1], -g[2], g[3]) == pytest.approx(config.kz_sys, rel=1e-12)


def test_a_part_left_out_is_found(integral_config):
    _, designs, rows = _design(integral_config)
    rows = [r for r in rows if not (r["board"] == "differentiator" and r["designator"] == "C2")]
    assert deck_parts_missing_from(rows, designs) == ["differentiator:C2 not in the BOM"]


def test_the_rows_say_what_a_lab_orders(integral_config):
    config, designs, rows = _design(integral_config)
    ops = [r for r in rows if r["kind"] == "op-amp"]
    n_ops = sum(p.kind == "opamp" for d in designs.values() for p in d.board().parts)
    assert len(ops) == n_ops and all(r["part"].startswith("LM741") and "DIP-8" in r["package"] for r in ops)
    socket = next(r for r in rows if r["kind"] == "socket")
    assert socket["quantity"] == n_ops
    # decoupling: 0.1 uF from each op-amp's V+ and V- to ground
    caps = [r for r in rows if r["kind"] == "capacitor" and "decoupling" in r["note"]]
    assert len(caps) == 2 * n_ops and {r["value_si"] for r in caps} == {100e-9}
    pots = {f"{r['board']}:{r['designator']}": r for r in rows if r["kind"] == "pot"}
    assert pots["bridge:R8"]["pot_type"].startswith("multi-turn")
    assert pots["summer:PN1"]["pot_type"].startswith("multi-turn") and "offset null" in pots["summer:PN1"]["note"]
    assert all(r["setting"] for r in pots.values())
    r5 = next(r for r in rows if r["board"] == "summer" and r["designator"] == "R5")
    assert r5["series"] == "E96" and "integrator" in r5["note"]
    assert any(r["kind"] == "supply" and r["value"] == "+/-12 V" for r in rows)
    rs = next(r for r in rows if r["board"] == "range_limit" and r["designator"] == "Rs")
    assert rs["rating"].startswith("0.5 W")      # 12 V across 470 ohm: 306 mW, over half a 0.25 W part
    for r in rows:
        if r["kind"] == "resistor":
            assert r["series"] in ("E96", "E24", "E12") or "not a preferred value" in r["note"], r
            assert r["tolerance"] == config.tolerances.R
    groups = order_list(rows)
    assert sum(g["quantity"] for g in groups if g["kind"] == "op-amp") == n_ops


def test_csv_and_cli(capsys, integral_config):
    from pendulab.cli import main

    assert main(["bom", "--config", str(integral_config), "--csv"]) == 0
    text = capsys.readouterr().out
    rows = list(csv.DictReader(io.StringIO(text)))
    assert tuple(rows[0]) == COLUMNS and text == bom_csv(_design(integral_config)[2])
    assert main(["bom"]) == 0
    out = capsys.readouterr().out
    assert "LM741CN" in out and "pots: type and the setting to start from" in out
    assert main(["bom", "--config", "/nonexistent.toml"]) == 2
    assert "nonexistent" in capsys.readouterr().err


def test_out_writes_the_file_whole_and_refuses_a_bad_path(tmp_path, capsys):
    from pendulab.cli import main

    out = tmp_path / "bom.csv"
    assert main(["bom", "--csv", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["bom", "--csv"]) == 0
    assert out.read_text() == capsys.readouterr().out
    assert [p.name for p in tmp_path.iterdir()] == ["bom.csv"]       # no temporary file left beside it
    (tmp_path / "afile").write_text("x")
    for bad, message in ((tmp_path, "is a folder"), (tmp_path / "afile" / "bom.csv", "is not a folder")):
        assert main(["bom", "--out", str(bad)]) == 2
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1, err
