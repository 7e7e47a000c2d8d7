"""Schematics drawn from the boards the decks are rendered from (schemdraw on matplotlib's Agg).

:func:`draw_board` lays out one board (:mod:`pendulab.schematic.layouts`) and returns a
:class:`Schematic`: the drawing, the parts as drawn with the nets their pins reach
(:meth:`Schematic.connections`), and :meth:`Schematic.check`, which compares those with the deck's
own subcircuit text. :mod:`pendulab.schematic.write` writes sheets to files.
"""
from __future__ import annotations

from dataclasses import dataclass

from pendulab.circuits.board import Board
from pendulab.circuits.connectivity import ConnectivityError, board_elements, compare, parse_subckt

__all__ = ["Schematic", "draw_board", "draw_design", "ConnectivityError"]


@dataclass
class Schematic:
    """One board's sheet."""

    board: Board
    sheet: object          # pendulab.schematic.sheet.Sheet
    subtitle: str = ""

    def connections(self):
        """The board's parts with the nets the drawing joins their pins to."""
        return self.sheet.drawn_parts()

    def test_points(self) -> dict[str, str]:
        """Test point -> the net it sits on, as drawn."""
        return self.sheet.test_point_nets()

    def differences(self, deck_text: str) -> list[str]:
        """Where the drawing and the deck's ``.subckt`` of this board disagree (empty: nowhere)."""
        ports, deck = parse_subckt(deck_text, self.board.name)
        fixed = set(ports) | {"0", "vcc", "vee", "vreg"}
        problems = compare(board_elements(self.connections()), deck, fixed)
        if tuple(ports) != self.board.port_nets:
            problems.append(f"ports: drawn {self.board.port_nets}, deck {ports}")
        return problems

    def check(self, deck_text: str) -> "Schematic":
        problems = self.differences(deck_text)
        if problems:
            raise ConnectivityError(f"the schematic of {self.board.name} is not its deck: " + "; ".join(problems))
        return self

    def figure(self):
        """The matplotlib figure of the sheet (titled)."""
        mfig = self.sheet.d.draw(show=False).getfig()
        title = f"{self.board.name}: {self.board.title}"
        if self.subtitle:
            title += f"\n{self.subtitle}"
        mfig.suptitle(title, fontsize=12, x=0.0, ha="left", y=1.0, va="bottom")
        return mfig

    def summary(self) -> str:
        n = len(self.board.parts)
        return f"{self.board.name}: {n} parts, {len(self.test_points())} test points"

    def plot(self):
        return self.figure()


def draw_board(board: Board, subtitle: str = "") -> Schematic:
    """The sheet of ``board`` (a ValueError if no layout exists for it)."""
    from pendulab.schematic.layouts import LAYOUTS
    from pendulab.schematic.sheet import Sheet

    if board.name not in LAYOUTS:
        raise ValueError(f"no schematic layout for board {board.name!r}; known: {', '.join(LAYOUTS)}")
    sheet = Sheet(board)
    LAYOUTS[board.name](sheet, board)
    return Schematic(board, sheet, subtitle)


def draw_design(design, subtitle: str = "") -> Schematic:
    """The sheet of a circuit design (its :meth:`board`), checked against its own deck."""
    return draw_board(design.board(), subtitle).check(design.netlist())
