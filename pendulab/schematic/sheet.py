"""A schematic sheet that records what it draws: every part's pins, every wire, every net label.

:class:`Sheet` wraps a ``schemdraw.Drawing``. Parts are placed through it (:meth:`Sheet.part`,
:meth:`Sheet.two`, :meth:`Sheet.opamp` ...), wires through :meth:`Sheet.wire`, and names through
:meth:`Sheet.label`, :meth:`Sheet.ground`, :meth:`Sheet.rail` and :meth:`Sheet.port`. From the
geometry alone (:meth:`Sheet.nets`) it then finds which pins are joined: points that coincide, a
wire's two ends, and a point that lies on a wire (a T junction; wires that cross are not joined);
labels of one name join their groups. :meth:`Sheet.drawn_parts` gives the board's parts with the
nets the drawing gave their pins, for :func:`pendulab.circuits.connectivity.compare`.
"""
from __future__ import annotations

import dataclasses

import schemdraw
import schemdraw.elements as elm

from pendulab.circuits.board import Board, Part, bench_value
from pendulab.circuits.connectivity import ConnectivityError

__all__ = ["Sheet", "part_text"]

_EPS = 1e-6


def _pt(p) -> tuple[float, float]:
    return (round(float(p[0]), 6), round(float(p[1]), 6))


def part_text(p: Part) -> str:
    """The text beside a part: designator and value as a bench writes it (a pot's setting too)."""
    if p.kind == "R":
        return f"{p.ref}\n{bench_value(p.value)}"
    if p.kind == "C":
        return f"{p.ref}\n{bench_value(p.value)}"
    if p.kind == "pot":
        if p.detail == "sensor":
            return f"{p.ref} {bench_value(p.value)}\nbeta pot\n(on the pendulum)"
        if p.rheostat:
            return f"{p.ref} {bench_value(p.value)}\nset {bench_value(p.setting * p.value)}"
        if not p.simulated:
            return f"{p.ref} {bench_value(p.value)}\nstart mid-travel"
        return f"{p.ref} {bench_value(p.value)}\nset {p.setting:.3f} from pin 1"
    return p.ref


class Sheet:
    """One board's drawing and the record of its connections."""

    def __init__(self, board: Board, unit: float = 2.2, fontsize: float = 9):
        self.board = board
        self.d = schemdraw.Drawing(show=False)
        self.d.config(unit=unit, fontsize=fontsize, lw=1.1)
        self.pins: dict[str, dict[str, tuple]] = {}
        self.segments: list[tuple] = []
        self.labels: list[tuple] = []   # (point, net)
        self.tps: list[tuple] = []      # (point, name)
        self.fontsize = fontsize

    # -- placing ------------------------------------------------------------------------------------------
    def part(self, ref: str, element, pins: dict[str, str]):
        """Add ``element`` as board part ``ref``; ``pins`` maps the part's pins to the element's anchors."""
        p = self.board.part(ref)
        if ref in self.pins:
            raise ConnectivityError(f"{ref} drawn twice")
        e = self.d.add(element)
        self.pins[ref] = {pin: _pt(e.absanchors[a]) for pin, a in pins.items()}
        missing = set(p.pin_nets()) - set(pins)
        if missing:
            raise ConnectivityError(f"{ref}: pins {sorted(missing)} not drawn")
        return e

    def two(self, ref: str, start, direction: str, length: float | None = None, flip_text: bool = False,
            reverse: bool = False):
        """A resistor, capacitor or pot from ``start`` towards ``direction``; returns its end point.
        ``reverse``: pin 2 (a pot's end 3) at ``start``."""
        p = self.board.part(ref)
        cls = {"R": elm.Resistor, "C": elm.Capacitor, "pot": elm.Potentiometer, "switch": elm.Switch,
               "D": elm.Diode}[p.kind]
        e = cls().at(start)
        e = getattr(e, direction)()
        if length is not None:
            e = e.length(length)
        loc = "bottom" if flip_text else "top"
        e = e.label(part_text(p) if p.kind != "switch" else f"{p.ref}\n{p.detail}", loc=loc,
                    fontsize=self.fontsize - 1)
        a, b = ("end", "start") if reverse else ("start", "end")
        if p.kind == "pot":
            e = self.part(ref, e, {"1": a, "2": "tap", "3": b})
            if p.rheostat:  # the wiper tied to end 3, over the top
                tap, end3 = self.pins[ref]["2"], self.pins[ref]["3"]
                c = _pt(e.absanchors["center"])
                dy = 0.3 if tap[1] >= c[1] else -0.3
                self.wire(tap, (tap[0], tap[1] + dy), (end3[0], tap[1] + dy), end3)
        elif p.kind == "D":
            e = self.part(ref, e, {"A": a, "K": b})
        else:
            e = self.part(ref, e, {"1": a, "2": b})
        return _pt(e.absanchors["end"])

    def opamp(self, ref: str, at, pin_numbers: bool = True, label_below: bool = False):
        """Op-amp ``ref`` with its inverting input at ``at`` (``-`` above ``+``), the chosen part's DIP
        pin numbers beside its pins; supplies drawn as rail symbols on stubs. Returns the element."""
        from pendulab.circuits.board import OPAMP_PACKAGES

        p = self.board.part(ref)
        e = elm.Opamp(leads=True).right().anchor("in1").at(at)
        e = self.part(ref, e, {"-": "in1", "+": "in2", "out": "out", "V+": "vd", "V-": "vs"})
        a = {k: _pt(v) for k, v in e.absanchors.items()}
        pkg = next(v for v in OPAMP_PACKAGES.values() if v["part"] == p.detail)
        num = dict(zip(("+", "-", "out", "V+", "V-"), pkg["pins"]))
        fs = self.fontsize - 2
        if pin_numbers:
            self.text((a["in1"][0] + 0.25, a["in1"][1] + 0.22), num["-"], fs)
            self.text((a["in2"][0] + 0.25, a["in2"][1] - 0.22), num["+"], fs)
            self.text((a["out"][0] - 0.3, a["out"][1] + 0.22), num["out"], fs)
        top = (a["vd"][0], a["vd"][1] + 0.45)
        bot = (a["vs"][0], a["vs"][1] - 0.45)
        self.wire(a["vd"], top)
        self.wire(a["vs"], bot)
        self.rail(top, p.nets[3], up=True)
        self.rail(bot, p.nets[4], up=False)
        if pin_numbers:
            self.text((a["vd"][0] + 0.22, a["vd"][1] + 0.2), num["V+"], fs)
            self.text((a["vs"][0] + 0.22, a["vs"][1] - 0.2), num["V-"], fs)
        where = (a["vd"][0] + 0.65, a["center"][1] + (-1.3 if label_below else 1.3))
        self.text(where, f"{p.ref} {p.detail.split(' ')[0]}", self.fontsize - 1, ha="left")
        return e

    # -- wires and names ----------------------------------------------------------------------------------
    def wire(self, *points, dot_end: bool = False):
        pts = [_pt(p) for p in points]
        for a, b in zip(pts, pts[1:]):
            if a != b:
                self.d.add(elm.Line().at(a).to(b))
                self.segments.append((a, b))
        if dot_end:
            self.dot(pts[-1])
        return pts[-1]

    def dot(self, at):
        self.d.add(elm.Dot(radius=0.07).at(_pt(at)))

    def text(self, at, s: str, fontsize=None, ha: str = "center", va: str = "center"):
        self.d.add(elm.Label().right().at(_pt(at)).label(s, fontsize=fontsize or self.fontsize, halign=ha, valign=va))

    def label(self, at, net: str, text: str | None = None, side: str = "left"):
        """A net label: ``net`` named at ``at`` (the text drawn beside it, ``text`` or the net's name)."""
        at = _pt(at)
        self.labels.append((at, net))
        self.d.add(elm.Dot(radius=0.05).at(at))
        ha = {"left": "right", "right": "left", "up": "center", "down": "center"}[side]
        dx = {"left": -0.2, "right": 0.2, "up": 0, "down": 0}[side]
        dy = {"left": 0, "right": 0, "up": 0.22, "down": -0.22}[side]
        self.text((at[0] + dx, at[1] + dy), text or net, self.fontsize - 1, ha=ha)

    def port(self, at, net: str, text: str, side: str = "left"):
        """A board terminal (an open circle) for port ``net``, with what it carries."""
        at = _pt(at)
        self.labels.append((at, net))
        self.d.add(elm.Dot(open=True, radius=0.1).at(at))
        ha = "right" if side == "left" else "left"
        self.text((at[0] + (-0.2 if side == "left" else 0.2), at[1]), text, self.fontsize, ha=ha)

    def ground(self, at):
        at = _pt(at)
        self.labels.append((at, "0"))
        self.d.add(elm.Ground().right().at(at))

    def rail(self, at, net: str, up: bool = True):
        """A supply symbol: ``vcc`` +12 V, ``vee`` -12 V, ``vreg`` +4.94 V, ``0`` ground."""
        at = _pt(at)
        if net == "0":
            return self.ground(at)
        self.labels.append((at, net))
        text = {"vcc": "+12 V", "vee": "-12 V", "vreg": "+4.94 V"}.get(net, net)
        cls = elm.Vdd if up else elm.Vss
        self.d.add(cls().right().at(at).label(text, fontsize=self.fontsize - 1))

    def test_point(self, at, name: str, text: str = ""):
        """A test point ``name`` (TP1 ...) on the wire at ``at``."""
        from pendulab.circuits.board import test_points

        at = _pt(at)
        self.tps.append((at, name))
        # the test point names its net: a test point on the wrong wire joins two names (an error)
        self.labels.append((at, {n: net for n, net, _ in test_points(self.board.name)}[name]))
        self.d.add(elm.Dot(radius=0.07).at(at))
        top = (at[0], at[1] + 0.5)
        self.d.add(elm.Line().at(at).to(top))
        self.d.add(elm.Dot(open=True, radius=0.12).at(top))
        self.text((top[0], top[1] + 0.35), name + (f" {text}" if text else ""), self.fontsize - 1)

    # -- what was drawn -----------------------------------------------------------------------------------
    def _groups(self) -> tuple[dict, dict]:
        parent: dict = {}

        def find(x):
            parent.setdefault(x, x)
            while parent[x] != x:
                parent[x] = parent[parent[x]]
                x = parent[x]
            return x

        def union(a, b):
            parent[find(a)] = find(b)

        points = {q for pins in self.pins.values() for q in pins.values()}
        points |= {q for q, _ in self.labels} | {q for q, _ in self.tps}
        points |= {q for s in self.segments for q in s}
        for a, b in self.segments:
            union(a, b)
        for q in points:
            find(q)
            for a, b in self.segments:
                if _on_segment(q, a, b):
                    union(q, a)
        names: dict = {}
        for q, net in self.labels:
            names.setdefault(find(q), set()).add(net)
        by_name: dict = {}
        for root, ns in names.items():
            for n in ns:
                if n in by_name:
                    union(root, by_name[n])
                by_name[n] = root
        final: dict = {}
        for q, net in self.labels:
            final.setdefault(find(q), set()).add(net)
        return find, final

    def drawn_parts(self) -> list[Part]:
        """The board's drawn parts, each with the nets its pins reach on the sheet (an unnamed net is
        ``?<n>``). A ConnectivityError if a group of wires carries two names or a part is missing."""
        find, names = self._groups()
        for root, ns in names.items():
            if len(ns) > 1:
                raise ConnectivityError(f"board {self.board.name}: nets {', '.join(sorted(ns))} are joined on the sheet")
        missing = [p.ref for p in self.board.parts if p.ref not in self.pins]
        if missing:
            raise ConnectivityError(f"board {self.board.name}: parts not drawn: {', '.join(missing)}")
        anon: dict = {}
        out = []
        for p in self.board.parts:
            nets = []
            for pin in p.pin_nets():
                root = find(self.pins[p.ref][pin])
                nets.append(next(iter(names[root])) if root in names else anon.setdefault(root, f"?{len(anon)}"))
            out.append(dataclasses.replace(p, nets=tuple(nets)))
        return out

    def test_point_nets(self) -> dict[str, str]:
        """Test point -> the net it sits on (by the drawing)."""
        find, names = self._groups()
        return {name: next(iter(names.get(find(q), {"?"}))) for q, name in self.tps}


def _on_segment(q, a, b) -> bool:
    (x, y), (x1, y1), (x2, y2) = q, a, b
    if q == a or q == b:
        return False
    cross = (x2 - x1) * (y - y1) - (y2 - y1) * (x - x1)
    if abs(cross) > _EPS:
        return False
    return min(x1, x2) - _EPS <= x <= max(x1, x2) + _EPS and min(y1, y2) - _EPS <= y <= max(y1, y2) + _EPS
