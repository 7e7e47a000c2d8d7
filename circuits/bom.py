"""The bill of materials of a set of boards: every part a lab orders, with what it orders it by.

:func:`bill_of_materials` reads the boards (:mod:`pendulab.circuits.board`, the parts the decks
are rendered from) and gives one row per designator: board, designator, the deck's element, kind,
value as a bench writes it and in SI, its E-series, tolerance, power or voltage rating, package,
part number, a pot's type and the setting to start from, quantity, notes; then the parts every
board shares: an 8-pin DIP socket per op-amp, and the supplies. :func:`order_list` groups the rows
into what is ordered (one line per distinct part, its quantity and designators).

Choices where the thesis is silent (``docs/build.md``): 1 % metal-film resistors in an axial 0207
body rated 0.25 W, 0.5 W (0309) where the bound on its dissipation passes half of that (the bound:
12 V across it, 4.94 V on the bridge's regulator side); film capacitors for the circuits' values,
63 V; 100 nF X7R ceramic, 50 V, for decoupling; 25-turn cermet trimmers (3/8", top adjust) where
the trim needs a fine setting (the bridge's R8, the summer's gain pots, the offset nulls), else
single-turn; each op-amp in a socket.
"""
from __future__ import annotations

import csv
import io
import math

from pendulab.circuits import eseries
from pendulab.circuits.board import Board, bench_value

__all__ = ["missing_from_bom", "bill_of_materials", "order_list", "bom_csv", "bom_text", "COLUMNS", "supply_rows"]

COLUMNS = ("board", "designator", "deck_ref", "kind", "value", "value_si", "series", "tolerance", "rating",
           "package", "part", "pot_type", "setting", "setting_si", "quantity", "note")

#: the bound on a resistor's voltage for its power rating [V]: a rail or an op-amp's output to a
#: grounded or virtual-ground node; the bridge's regulator side sees 4.94 V
V_BOUND = 12.0
V_BRIDGE = 4.94
_BRIDGE_LOW = ("R6", "R7", "R8")


def _series(value: float, series) -> str:
    return next((s for s in series if eseries.is_member(value, s)), "-")


def _resistor(board: str, p, tol) -> dict:
    v = V_BRIDGE if board == "bridge" and p.ref in _BRIDGE_LOW else V_BOUND
    bound = v * v / p.value
    rating, package = ("0.25 W", "axial 0207 (THT, 10.16 mm pitch)") if bound <= 0.125 else \
        ("0.5 W", "axial 0309 (THT, 12.7 mm pitch)")
    series = _series(p.value, ("E96", "E24", "E12"))
    note = p.note or ("" if series != "-" else "not a preferred value: as built in the thesis")
    return {"kind": "resistor", "value": bench_value(p.value), "value_si": p.value, "series": series,
            "tolerance": tol.R, "rating": f"{rating} (bound {bound * 1e3:.3g} mW)", "package": package,
            "part": "metal film, 1 %" if tol.R <= 0.01 else f"metal film, {tol.R:.0%}", "note": note}


def _capacitor(p, tol) -> dict:
    if not p.simulated:  # decoupling
        return {"kind": "capacitor", "value": bench_value(p.value, "F"), "value_si": p.value,
                "series": _series(p.value, ("E6", "E12")), "tolerance": 0.1, "rating": "50 V",
                "package": "radial ceramic, 5.08 mm pitch", "part": "X7R ceramic", "note": p.note}
    return {"kind": "capacitor", "value": bench_value(p.value, "F"), "value_si": p.value,
            "series": _series(p.value, ("E6", "E12")), "tolerance": tol.C, "rating": "63 V",
            "package": "radial film box, 5.08 mm pitch" if p.value <= 1e-6 else "radial film box, 15 mm pitch",
            "part": "polyester (PET) film", "note": p.note}


def _pot(p, tol) -> dict:
    if p.detail == "sensor":
        return {"kind": "pot (sensor)", "value": bench_value(p.value), "value_si": p.value, "series": "-",
                "tolerance": tol.pot, "rating": "-", "package": "on the rig", "part": "Bourns 6639S-1-103",
                "pot_type": "sensor, single-turn servo mount", "setting": "-", "setting_si": None,
                "note": p.note}
    if p.rheostat:
        setting = (f"{bench_value(p.setting * p.value)} between pin 1 and the wiper (wiper tied to pin 3), "
                   "set with a meter out of circuit")
        setting_si = p.setting * p.value
    elif not p.simulated:
        setting, setting_si = "mid-travel; trimmed on the bench", None
    else:
        setting = (f"{bench_value(p.setting * p.value)} between pin 1 and the wiper "
                   f"({p.setting:.3f} of the track)")
        setting_si = p.setting * p.value
    multi = p.detail == "multiturn"
    return {"kind": "pot", "value": bench_value(p.value), "value_si": p.value, "series": "-",
            "tolerance": tol.pot, "rating": "0.5 W",
            "package": "3/8 in square trimmer, top adjust (THT)" if multi else "6 mm trimmer (THT)",
            "part": "25-turn cermet trimmer (e.g. Bourns 3296W)" if multi else "single-turn cermet trimmer",
            "pot_type": "multi-turn (25)" if multi else "single-turn", "setting": setting,
            "setting_si": setting_si, "note": p.note}


def _other(p) -> dict:
    if p.kind == "opamp":
        return {"kind": "op-amp", "value": "-", "part": p.detail, "package": "DIP-8 (in a socket)",
                "rating": "+/-18 V max", "note": f"the deck's {p.deck_ref} ({p.model})"}
    table = {"npn": ("NPN transistor", "TO-92", "40 V, 200 mA"), "relay": ("relay", "PCB relay, THT", "12 V coil"),
             "D": ("diode", "DO-35", "100 V, 200 mA"), "switch": ("toggle switch", "panel mount", "1 A")}
    kind, package, rating = table[p.kind]
    return {"kind": kind, "value": "-", "part": p.detail, "package": package, "rating": rating, "note": p.note}


def _row(board: str, p, tol) -> dict:
    if p.kind == "R":
        row = _resistor(board, p, tol)
    elif p.kind == "C":
        row = _capacitor(p, tol)
    elif p.kind == "pot":
        row = _pot(p, tol)
    else:
        row = _other(p)
    quantity = 0 if p.detail == "external" or p.detail == "sensor" else 1
    if p.detail == "external":
        row["note"] = (row.get("note") or "") + "; not ordered (it stands for the servo amplifier in the deck)"
    return {"board": board, "designator": p.ref, "deck_ref": p.deck_ref if p.simulated else "-",
            "quantity": quantity, **row}


def supply_rows(boards: dict, designs: dict | None = None) -> list[dict]:
    """Sockets for the op-amps, the +/-12 V supply (its current from the parts) and the regulator."""
    rows = []
    n_op = 0
    i_supply = 0.0
    for name, board in boards.items():
        ops = [p for p in board.parts if p.kind == "opamp"]
        n_op += len(ops)
        for p in ops:
            opamp = getattr((designs or {}).get(name), "opamp", None)
            i_supply += getattr(opamp, "i_supply_a", 1.7e-3) * (2.8 / 1.7 if getattr(opamp, "part", "ua741").startswith("ua741") else 1.5)
        if any(p.kind == "relay" for p in board.parts):
            relay = getattr((designs or {}).get(name), "relay", None)
            i_supply += 12.0 / (relay.coil_ohm if relay is not None else 400.0)
    rows.append({"board": "all", "designator": "-", "deck_ref": "-", "kind": "socket", "value": "-",
                 "part": "DIP-8 IC socket, 7.62 mm", "package": "DIP-8", "quantity": n_op,
                 "note": "one per op-amp"})
    rows.append({"board": "all", "designator": "-", "deck_ref": "VCC, VEE", "kind": "supply", "value": "+/-12 V",
                 "value_si": 12.0, "rating": f">= {max(100, round(2 * i_supply * 1e3, -1)):.0f} mA per rail "
                 f"(the parts draw about {i_supply * 1e3:.0f} mA at most)", "part": "dual bench supply",
                 "quantity": 1, "note": "Appendix A.1, A.5: +/-12 V"})
    if "bridge" in boards:
        rows.append({"board": "bridge", "designator": "-", "deck_ref": "VREG", "kind": "regulator",
                     "value": "4.94 V", "value_si": 4.94, "part": "adjustable regulator (e.g. LM317) set to 4.94 V",
                     "package": "TO-220", "quantity": 1,
                     "note": "feeds the beta pot and the bridge's reference leg (Appendix A.3)"})
    return rows


def bill_of_materials(boards: dict, tolerances=None, designs: dict | None = None) -> list[dict]:
    """One row per part of every board in ``boards`` (name -> Board), then the shared parts.

    ``tolerances`` (``pendulab.cosim.config.Tolerances``-like: ``R``, ``C``, ``pot`` fractions;
    default 1 %, 5 %, 10 %); ``designs`` (name -> design) gives the supply-current estimate its
    op-amps and relay.
    """
    tol = tolerances or _Tol()
    rows = []
    for name, board in boards.items():
        if not isinstance(board, Board):
            raise ValueError(f"boards[{name!r}] must be a Board, got {board!r}")
        rows += [_row(name, p, tol) for p in board.parts]
    rows += supply_rows(boards, designs)
    return [{c: r.get(c, "") for c in COLUMNS} for r in rows]


class _Tol:
    R, C, pot = 0.01, 0.05, 0.10


def order_list(rows) -> list[dict]:
    """The rows grouped into what a lab orders: kind, value, part, package -> quantity, designators."""
    groups: dict = {}
    for r in rows:
        if not r["quantity"]:
            continue
        key = (r["kind"], r["value"], r["part"], r["package"], r["rating"].split(" (")[0] if r["rating"] else "")
        g = groups.setdefault(key, {"kind": r["kind"], "value": r["value"], "part": r["part"],
                                    "package": r["package"], "rating": key[4], "quantity": 0, "designators": []})
        g["quantity"] += int(r["quantity"])
        if r["designator"] != "-":
            g["designators"].append(f"{r['board']}:{r['designator']}")
    return list(groups.values())


def bom_csv(rows) -> str:
    """The rows as CSV (:data:`COLUMNS`)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in COLUMNS})
    return buf.getvalue()


def bom_text(rows) -> str:
    """The order list as a plain-text table, then the pots' starting settings."""
    out = [f"{'qty':>4}  {'kind':<14} {'value':<8} {'part':<44} {'package':<36} designators"]
    for g in order_list(rows):
        des = ", ".join(g["designators"])
        out.append(f"{g['quantity']:>4}  {g['kind']:<14} {g['value']:<8} {g['part'][:44]:<44} "
                   f"{g['package'][:36]:<36} {des}")
    pots = [r for r in rows if r["kind"] == "pot"]
    if pots:
        out += ["", "pots: type and the setting to start from"]
        out += [f"  {r['board']}:{r['designator']} {r['value']} {r['pot_type']}: {r['setting']}" for r in pots]
    return "\n".join(out) + "\n"


def missing_from_bom(rows, designs) -> list[str]:
    """Every element of every board's deck, looked up in the BOM ``rows`` by the deck's names (a pot's
    halves ``<ref>a``/``<ref>b`` and a rheostat ``R<ref>`` by their pot); the mismatches."""
    from pendulab.circuits.connectivity import parse_subckt

    bad = []
    for name, design in designs.items():
        mine = [r for r in rows if r["board"] == name]
        by_ref = {r["designator"]: r for r in mine}
        by_deck = {r["deck_ref"]: r for r in mine}
        _, elements = parse_subckt(design.netlist(), design.name)  # the deck as ngspice reads it
        for e in elements:
            where = f"{name}:{e.name}"
            if e.kind in ("X", "S", "Q"):
                if e.name not in by_deck:
                    bad.append(f"{where} not in the BOM")
                elif e.kind == "X" and e.model.startswith("opamp") and by_deck[e.name]["kind"] != "op-amp":
                    bad.append(f"{where} is not an op-amp row")
                continue
            if e.name in by_ref and by_ref[e.name]["kind"] in ("resistor", "capacitor"):
                v = float(by_ref[e.name]["value_si"])
                if e.value is None or not math.isclose(v, e.value, rel_tol=1e-8):
                    bad.append(f"{where}: deck {e.value}, BOM {v}")
                continue
            pot = by_ref.get(e.name[1:]) if e.name.startswith("R") and e.name[1:] in by_ref else None
            half = by_ref.get(e.name[:-1]) if e.name[-1] in "ab" else None
            if pot is not None and pot["kind"] == "pot":        # a rheostat: the deck holds its setting
                if not math.isclose(float(pot["setting_si"]), e.value, rel_tol=1e-8):
                    bad.append(f"{where}: deck {e.value}, BOM setting {pot['setting_si']}")
            elif half is not None and half["kind"].startswith("pot"):
                if e.value is None:                              # the sensor pot's halves follow beta
                    if half["kind"] != "pot (sensor)":
                        bad.append(f"{where}: behavioural, but {half['kind']} in the BOM")
                    continue
                w = float(half["setting_si"])
                want = w if e.name.endswith("b") else float(half["value_si"]) - w
                if not math.isclose(max(want, 1e-3), e.value, rel_tol=1e-8):
                    bad.append(f"{where}: deck {e.value}, BOM {want}")
            else:
                bad.append(f"{where} not in the BOM")
    return bad
