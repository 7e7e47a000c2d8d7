"""What a bill of materials costs: a catalogue's typical unit price per part, ASSUMED.

The thesis gives no prices, and no catalogue is consulted here: each figure below is an assumed
typical single-unit price in US dollars for the part as the bill of materials names it
(:mod:`pendulab.circuits.bom`), of the order a distributor's catalogue lists for one piece
(through-hole, not bulk). They are for comparing candidates (an OP07 costs several 741s; a
25-turn trimmer costs more than the resistors around it), not for a purchase order: a lab should
put its own catalogue's prices in their place.

:func:`unit_price_usd` prices one BOM row by its kind (and, for op-amps and pots, its part);
:func:`bom_cost_usd` sums quantity times unit price over rows; rows without a price here (the rig's
own sensor pots, the bench supply) are left out and counted in ``unpriced``.
"""
from __future__ import annotations

__all__ = ["PRICE_SOURCE", "OPAMP_PRICES_USD", "KIND_PRICES_USD", "unit_price_usd", "bom_cost_usd"]

PRICE_SOURCE = ("ASSUMED typical catalogue unit prices (one piece, through-hole, USD); the thesis gives none and "
                "no catalogue was consulted: put your own catalogue's in their place")

#: an op-amp by the BOM's part name (circuits/board.py's parts) [USD]: ASSUMED
OPAMP_PRICES_USD = {"LM741CN (uA741)": 0.60, "TL081CP": 0.70, "OP07CP": 2.50}
#: the other parts by the BOM's kind [USD]: ASSUMED; a pot by its type (a 25-turn cermet trimmer
#: against a single-turn one)
KIND_PRICES_USD = {"resistor": 0.10, "capacitor": 0.25, "diode": 0.10, "NPN transistor": 0.20,
                   "regulator": 0.80, "relay": 2.50, "socket": 0.30, "toggle switch": 1.50}
_POT_MULTI_TURN_USD = 1.80
_POT_SINGLE_TURN_USD = 0.60


def unit_price_usd(row: dict) -> float | None:
    """The assumed unit price [USD] of a BOM ``row`` (a dict with ``kind`` and ``part``, and
    ``pot_type`` for a pot), or None where this table has none (a sensor on the rig, the supply)."""
    kind = row.get("kind")
    if kind == "op-amp":
        return OPAMP_PRICES_USD.get(row.get("part"))
    if kind == "pot":
        return _POT_MULTI_TURN_USD if "multi-turn" in str(row.get("pot_type", "")) else _POT_SINGLE_TURN_USD
    return KIND_PRICES_USD.get(kind)


def bom_cost_usd(rows) -> tuple[float, int]:
    """(the rows' cost [USD], how many rows with a quantity had no price): quantity times
    :func:`unit_price_usd` over the rows (a row without a quantity, a part on the rig, costs 0)."""
    total, unpriced = 0.0, 0
    for r in rows:
        q = int(r.get("quantity") or 0)
        if q <= 0:
            continue
        p = unit_price_usd(r)
        if p is None:
            unpriced += 1
            continue
        total += q * p
    return round(total, 2), unpriced
