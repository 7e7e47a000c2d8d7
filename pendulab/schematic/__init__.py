"""Schematics drawn from the boards the decks are rendered from (schemdraw on matplotlib's Agg).

:func:`draw_board` lays out one board (:mod:`pendulab.schematic.layouts`) and returns a
:class:`Schematic`: the drawing, the parts as drawn with the nets their pins reach
(:meth:`Schematic.connections`), and :meth:`Schematic.check`, which compares those with the deck's
own subcircuit text. :mod:`pendulab.schematic.write` writes sheets to files.
"""
from __future__ import annotations

from dataclasses import dataclass

from pendulab.circuits.board import Board
from pendulab.circuits.protocol import Result
from pendulab.circuits.connectivity import ConnectivityError, board_elements, compare, parse_subckt

__all__ = ["Schematic", "draw_board", "draw_design", "ConnectivityError"]


@dataclass(repr=False)
class Schematic(Result):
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

    def summary(self) -> dict:
        """The board, its part count and its test points."""
        return {"board": self.board.name, "title": self.board.title, "parts": len(self.board.parts),
                "test_points": len(self.test_points())}

    def text(self) -> str:
        s = self.summary()
        return f"{s['board']}: {s['parts']} parts, {s['test_points']} test points"

    def __repr__(self) -> str:
        return f"Schematic({self.text()})"

    def to_dict(self) -> dict:
        """The board and, for each part as drawn, its kind, value and the nets its pins reach."""
        return {**self.summary(), "subtitle": self.subtitle, "test_point_nets": self.test_points(),
                "connections": [{"ref": p.ref, "kind": p.kind, "value": p.value, "nets": list(p.nets)}
                                for p in self.connections()]}

    def _frame(self):
        return [{"ref": p.ref, "kind": p.kind, "value": p.value, "nets": " ".join(p.nets)} for p in self.connections()]

    def plot(self, ax=None):
        """The sheet (:meth:`figure`); with ``ax``, drawn into that axes' figure (cleared first)."""
        if ax is None:
            return self.figure()
        from pendulab.circuits.protocol import figure_for

        fig = figure_for(ax)
        self.sheet.d.draw(show=False, canvas=fig.add_subplot(1, 1, 1))
        fig.suptitle(f"{self.board.name}: {self.board.title}", fontsize=12, x=0.0, ha="left")
        return fig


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
