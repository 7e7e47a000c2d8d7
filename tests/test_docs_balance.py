"""``docs/balance/`` as committed, whatever design the search chose there: its files are one design.

Its ``chosen.toml`` is the design every command reads; its decks are that design's, every part of
them is in its ``bom.csv`` with the same value (which is what ``pendulab bom --config chosen.toml
--csv`` prints), its KiCad netlists read back to the decks' connectivity, its schematics cover
every board and the trim handout names only test points the schematics carry. Tests of a
particular structure (the integrator's board, R5) build their design themselves
(``integral_config`` in tests/conftest.py).
"""
from __future__ import annotations

import csv
import io
import json
import re
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parent.parent / "docs" / "balance"


class _Deck:
    """A deck file's ``.subckt name`` where :func:`missing_from_bom` reads a design's."""

    def __init__(self, name, text):
        self.name, self._text = name, text

    def netlist(self):
        return self._text


@pytest.fixture(scope="module")
def docs():
    from pendulab.cosim.boards import controller_boards, controller_designs
    from pendulab.cosim.config import read_config

    config = read_config(DOCS / "chosen.toml")
    structure = json.loads((DOCS / "balance.json").read_text())["chosen"]["structure"]
    rows = list(csv.DictReader(io.StringIO((DOCS / "bom.csv").read_text())))
    # each board's deck as committed: the chain's blocks in chain.cir, the stages in their own files
    # (a cascade's stages are decks/cascade_<stage>.cir)
    decks = {}
    for path in sorted((DOCS / "decks").glob("*.cir")):
        if path.stem.startswith("cascade_") and structure != "cascade":
            continue
        text = path.read_text()
        for name in re.findall(r"^\.subckt (\w+)", text, flags=re.M | re.I):
            decks.setdefault(name, text)
    return dict(config=config, structure=structure, designs=controller_designs(config),
                boards=controller_boards(config), rows=rows, decks=decks)


def _lab_boards(docs):
    """The boards chosen.toml describes that balance's BOM holds as they are (a cascade's position
    stages are its candidate's, which a configuration cannot express)."""
    skip = {"position_controller", "position_command"} if docs["structure"] == "cascade" else set()
    return [b for b in docs["boards"] if b not in skip]


def test_its_decks_are_the_designs_chosen_toml_gives(docs):
    from pendulab.circuits.connectivity import parse_subckt

    shared = [b for b in _lab_boards(docs) if b in docs["decks"]]
    assert {"summer", "bridge", "differentiator"} <= set(shared)
    for name in shared:
        design = docs["designs"][name]
        assert parse_subckt(docs["decks"][name], name) == parse_subckt(design.netlist(), design.name), name


def test_every_part_of_its_decks_is_in_its_bom(docs):
    from pendulab.circuits.bom import missing_from_bom

    boards_in_bom = {r["board"] for r in docs["rows"]} - {"all"}
    decks = {n: _Deck(n, t) for n, t in docs["decks"].items() if n in boards_in_bom}
    assert set(decks) >= set(docs["decks"]) & set(docs["boards"])
    assert missing_from_bom(docs["rows"], decks) == []
    # and the boards without a deck of their own there (the position controller used while mounting)
    others = {n: docs["designs"][n] for n in _lab_boards(docs) if n not in decks}
    assert missing_from_bom(docs["rows"], others) == []


def test_its_bom_is_what_pendulab_bom_prints_for_chosen_toml(docs, capsys):
    from pendulab.cli import main

    assert main(["bom", "--config", str(DOCS / "chosen.toml"), "--csv"]) == 0
    printed = list(csv.DictReader(io.StringIO(capsys.readouterr().out)))
    keep = set(_lab_boards(docs))
    assert [r for r in printed if r["board"] in keep] == [r for r in docs["rows"] if r["board"] in keep]


def test_its_kicad_netlists_read_back_to_the_decks(docs):
    from pendulab.circuits.kicad import INDEX, kicad_differences

    nets = {p.stem: p.read_text() for p in (DOCS / "kicad").glob("*.net")}
    assert set(nets) == set(docs["boards"]) or docs["structure"] == "cascade"
    index = (DOCS / "kicad" / INDEX).read_text()
    for name in _lab_boards(docs):
        deck = docs["decks"].get(name) or docs["designs"][name].netlist()
        assert kicad_differences(nets[name], docs["boards"][name], deck) == [], name
        assert f"{name}.net: read back" in index


def test_its_schematics_cover_every_board_and_the_handouts_test_points(docs):
    from pendulab.circuits.board import TEST_POINTS

    sheets = DOCS / "schematics"
    index = (sheets / "schematics.txt").read_text()
    on_sheets = set()
    for name in docs["boards"]:
        assert (sheets / f"{name}.png").read_bytes()[:4] == b"\x89PNG", name
        assert (sheets / f"{name}.svg").read_text().lstrip().startswith("<?xml"), name
        line = next(ln for ln in index.splitlines() if ln.startswith(f"{name}:"))
        assert "connectivity equal to its deck" in line
        tps = re.findall(r"(TP\d+) \((\w+)\)", line)
        assert {tp: net for tp, net in tps} == {tp: net for tp, net, _ in TEST_POINTS.get(name, ())}, name
        on_sheets |= {tp for tp, _ in tps}
    named = set(re.findall(r"\bTP\d+\b", (DOCS / "trim.md").read_text()))
    assert named and named <= on_sheets
