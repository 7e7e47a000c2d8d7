"""Connectivity: a deck's subcircuit parsed back from its text, and compared with the parts as drawn.

:func:`parse_subckt` reads one ``.subckt`` block of a deck (the text ngspice runs) into
:class:`Element` rows: name, kind letter, nodes and value. :func:`part_elements` gives the same
rows for a :class:`pendulab.circuits.board.Part` whose nets were found some other way (a
schematic's wires, a KiCad file); :func:`compare` says where the two disagree, comparing the graphs
of elements and nets up to the names of internal nets (a drawing or an export need not name
them; ports, ground and the rails must carry their names).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from pendulab.circuits.board import Part

__all__ = ["Element", "parse_subckt", "part_elements", "board_elements", "compare", "ConnectivityError"]

#: kinds whose pins are interchangeable (compared as an unordered pair)
SYMMETRIC = ("R", "C", "S")


class ConnectivityError(ValueError):
    """A drawing or an export whose connectivity is not the deck's."""


@dataclass(frozen=True)
class Element:
    """One deck element: name, kind letter (R C X Q S), nodes, value [SI] (None: computed by the
    deck, a behavioural resistor) and model (subcircuit or device model)."""

    name: str
    kind: str
    nodes: tuple
    value: float | None = None
    model: str = ""

    def same_value(self, other: "Element") -> bool:
        if self.value is None or other.value is None:
            return self.value is other.value
        return math.isclose(self.value, other.value, rel_tol=1e-6, abs_tol=1e-12)


def _subckt_lines(text: str, name: str) -> list[str]:
    lines, inside, found = [], False, False
    for raw in text.splitlines():
        line = raw.strip()
        low = line.lower()
        if low.startswith(".subckt "):
            inside = line.split()[1] == name
            found = found or inside
            if inside:
                lines.append(line)
            continue
        if low.startswith(".ends"):
            inside = False
            continue
        if inside:
            lines.append(line)
    if not found:
        raise ConnectivityError(f"the deck has no .subckt {name}")
    return lines


def parse_subckt(text: str, name: str) -> tuple[tuple, list[Element]]:
    """``(ports, elements)`` of the ``.subckt name`` block of deck ``text``."""
    lines = _subckt_lines(text, name)
    ports = tuple(lines[0].split()[2:])
    out = []
    for line in lines[1:]:
        if not line or line[0] in "*.+":
            continue
        tok = line.split()
        head = tok[0][0].upper()
        if head in ("R", "C"):
            rest = " ".join(tok[3:])
            value = None if rest.replace(" ", "").upper().startswith("R={") else float(tok[3])
            out.append(Element(tok[0], head, (tok[1], tok[2]), value))
        elif head == "X":
            plain = [t for t in tok[1:] if "=" not in t]
            out.append(Element(tok[0], "X", tuple(plain[:-1]), None, plain[-1]))
        elif head == "Q":
            out.append(Element(tok[0], "Q", tuple(tok[1:4]), None, tok[4]))
        elif head == "S":
            # a voltage-controlled switch: the contact pair; its control pair is the deck's stimulus
            out.append(Element(tok[0], "S", (tok[1], tok[2]), None, tok[5] if len(tok) > 5 else ""))
        else:
            raise ConnectivityError(f".subckt {name}: no reading for element {tok[0]!r} ({line!r})")
    return ports, out


def part_elements(p: Part) -> list[Element]:
    """The deck elements ``p`` stands for, from its nets (``p.nets``) and values alone."""
    if not p.simulated:
        return []
    n = p.nets
    if p.kind in ("R", "C"):
        return [Element(p.ref, p.kind, n, None if p.detail == "sensor" else p.value)]
    if p.kind == "pot":
        w, v = p.setting, p.value
        behavioural = p.detail == "sensor"
        if p.rheostat:
            if w * v <= 0:
                return []
            name = p.ref if p.ref.startswith("R") else f"R{p.ref}"
            return [Element(name, "R", (n[0], n[1]), None if behavioural else w * v)]
        return [Element(f"{p.ref}a", "R", (n[2], n[1]), None if behavioural else max(v * (1 - w), 1e-3)),
                Element(f"{p.ref}b", "R", (n[1], n[0]), None if behavioural else max(v * w, 1e-3))]
    if p.kind in ("opamp", "relay"):
        return [Element(p.deck_ref, "X", tuple(n), None, p.model)]
    if p.kind == "npn":
        return [Element(p.ref, "Q", tuple(n), None, p.model)]
    if p.kind == "switch":
        return [Element(p.deck_ref, "S", tuple(n), None, p.model)]
    raise ConnectivityError(f"part {p.ref}: no deck element for a {p.kind}")


def board_elements(parts) -> list[Element]:
    out = []
    for p in parts:
        out += part_elements(p)
    return out


def _graph(elements, named):
    import networkx as nx

    g = nx.MultiGraph()
    for e in elements:
        g.add_node(("E", e.name), element=e)
        for i, node in enumerate(e.nodes):
            g.add_node(("N", node), net=node if named(node) else None)
            g.add_edge(("E", e.name), ("N", node), pin="s" if e.kind in SYMMETRIC else i)
    return g


def compare(drawn: list[Element], deck: list[Element], fixed_nets) -> list[str]:
    """The differences between ``drawn`` and ``deck`` (empty: the same circuit).

    Elements are matched by name, kind, model and value; nets by the graph, except those in
    ``fixed_nets`` (ports, ground, the rails), which must carry the same name on both sides. A
    net of ``drawn`` whose name starts with ``?`` is unnamed (a drawing's internal wire).
    """
    import networkx as nx
    from networkx.algorithms.isomorphism import categorical_multiedge_match

    fixed = set(fixed_nets)
    problems = []
    a, b = {e.name: e for e in drawn}, {e.name: e for e in deck}
    problems += [f"{n}: drawn but not in the deck" for n in sorted(set(a) - set(b))]
    problems += [f"{n}: in the deck but not drawn" for n in sorted(set(b) - set(a))]
    for n in sorted(set(a) & set(b)):
        x, y = a[n], b[n]
        if (x.kind, x.model) != (y.kind, y.model) or not x.same_value(y) or len(x.nodes) != len(y.nodes):
            problems.append(f"{n}: drawn {x.kind} {x.model or ''} {x.value!r}, deck {y.kind} {y.model or ''} {y.value!r}")
        for i, (u, v) in enumerate(zip(x.nodes, y.nodes)):
            if (u in fixed or v in fixed) and x.kind not in SYMMETRIC and u != v:
                problems.append(f"{n} pin {i + 1}: drawn on {u}, deck on {v}")
        if x.kind in SYMMETRIC and ({u for u in x.nodes if u in fixed} != {v for v in y.nodes if v in fixed}):
            problems.append(f"{n}: drawn between {' and '.join(x.nodes)}, deck between {' and '.join(y.nodes)}")
    if problems:
        return problems
    g1 = _graph(drawn, lambda s: not s.startswith("?"))
    g2 = _graph(deck, lambda s: True)

    def node_match(p, q):
        if "element" in p:
            return "element" in q and p["element"].name == q["element"].name
        if "net" not in q:
            return False
        if p["net"] is None:
            return q["net"] not in fixed
        return p["net"] == q["net"]

    if not nx.is_isomorphic(g1, g2, node_match=node_match, edge_match=categorical_multiedge_match("pin", None)):
        problems.append("the nets differ: " + "; ".join(
            f"{n} drawn {'/'.join(a[n].nodes)} deck {'/'.join(b[n].nodes)}" for n in sorted(a)
            if tuple(a[n].nodes) != tuple(b[n].nodes)))
    return problems
