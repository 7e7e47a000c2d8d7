"""The KiCad export: each board's netlist, parsed back with sexpdata, has the deck's connectivity."""
from __future__ import annotations

import pytest
import sexpdata

from pendulab.circuits.catalog import CIRCUITS, CONTROLLER_STAGES, default_design
from pendulab.circuits.kicad import FOOTPRINTS, kicad_differences, kicad_netlist



def _sym(x):
    return x.value() if isinstance(x, sexpdata.Symbol) else x


def _nodes(text):
    """{(ref, pin): net} and {ref: footprint} read straight from the s-expression."""
    root = sexpdata.loads(text)
    assert _sym(root[0]) == "export" and root[1] == [sexpdata.Symbol("version"), "E"]
    sect = {_sym(x[0]): x for x in root[1:] if isinstance(x, list)}
    fps = {}
    for comp in sect["components"][1:]:
        f = {_sym(x[0]): x[1] for x in comp[1:] if isinstance(x, list) and len(x) == 2}
        fps[f["ref"]] = f["footprint"]
    pins = {}
    for net in sect["nets"][1:]:
        name = next(x[1] for x in net[1:] if _sym(x[0]) == "name")
        for node in (x for x in net[1:] if _sym(x[0]) == "node"):
            d = {_sym(x[0]): x[1] for x in node[1:]}
            pins[(d["ref"], d["pin"])] = name
    return pins, fps


@pytest.mark.parametrize("name", [*CIRCUITS, *CONTROLLER_STAGES])
def test_every_board_exports_its_decks_connectivity(name):
    d = default_design(name)
    text = kicad_netlist(d.board())
    assert kicad_differences(text, d.board(), d.netlist()) == []


def test_an_integral_design_exports_its_decks_connectivity(integral_config):
    from pendulab.cosim.boards import controller_boards, controller_designs
    from pendulab.cosim.config import read_config

    config = read_config(integral_config)
    designs, boards = controller_designs(config), controller_boards(config)
    for name, board in boards.items():
        assert kicad_differences(kicad_netlist(board), board, designs[name].netlist()) == [], name
    pins, _ = _nodes(kicad_netlist(boards["summer"]))
    assert pins[("R5", "1")] == "in5" and ("J1", "5") in pins   # the integrator's input is a terminal


def test_the_741_is_pinned_as_its_dip8_and_parts_have_through_hole_footprints():
    d = default_design("summer")
    pins, fps = _nodes(kicad_netlist(d.board()))
    assert (pins[("U1", "3")], pins[("U1", "2")], pins[("U1", "6")], pins[("U1", "7")], pins[("U1", "4")]) == \
        ("GND", "sum", "out", "+12V", "-12V")
    assert pins[("U1", "1")] == "u1_null1" and pins[("U1", "5")] == "u1_null5" and pins[("PN1", "2")] == "-12V"
    assert fps["U1"].startswith("Package_DIP:DIP-8") and fps["R1"] == FOOTPRINTS["R"]
    assert fps["P1"] == FOOTPRINTS["pot_multiturn"] and fps["CD1"] == FOOTPRINTS["C_ceramic"]


def test_a_miswired_export_is_caught():
    d = default_design("differentiator")
    text = kicad_netlist(d.board())
    # move U1's output pin onto the inverting input's net
    bad = text.replace('(node (ref "U1") (pin "6")', '(node (ref "U1") (pin "9")')
    assert kicad_differences(bad, d.board(), d.netlist())
    bad = text.replace('(property (name "Value_SI") (value "10500"))', '(property (name "Value_SI") (value "10000"))', 1)
    assert any(p.startswith("R1:") for p in kicad_differences(bad, d.board(), d.netlist()))


def test_cli_export(tmp_path, capsys, integral_config):
    from pendulab.cli import main

    out = tmp_path / "kicad"
    assert main(["export", "kicad", "--config", str(integral_config), "--out", str(out)]) == 0
    assert {p.name for p in out.iterdir()} >= {"summer.net", "bridge.net", "integrator.net", "kicad.txt"}
    sexpdata.loads((out / "range_limit.net").read_text())
    assert main(["export", "kicad", "--config", "/nonexistent.toml", "--out", str(tmp_path / "k2")]) == 2
    assert not (tmp_path / "k2").exists()
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "mine.txt").write_text("x")
    assert main(["export", "kicad", "--out", str(tmp_path / "busy")]) == 2
    assert (tmp_path / "busy" / "mine.txt").read_text() == "x"
