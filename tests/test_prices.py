"""The cost column (circuits/prices.py, cosim/balance/outputs.part_cost_usd): a BOM's rows priced at
ASSUMED typical catalogue unit prices, a candidate's controller stages summed."""
from __future__ import annotations

import dataclasses

import pytest

from pendulab.circuits import prices


def test_a_rows_price_follows_its_kind_and_for_op_amps_and_pots_its_part():
    op = {"kind": "op-amp", "part": "LM741CN (uA741)"}
    assert prices.unit_price_usd({"kind": "op-amp", "part": "OP07CP"}) > 3 * prices.unit_price_usd(op)
    assert prices.unit_price_usd({"kind": "op-amp", "part": "TL081CP"}) > prices.unit_price_usd(op)
    assert prices.unit_price_usd({"kind": "pot", "pot_type": "multi-turn (25)"}) > \
        prices.unit_price_usd({"kind": "pot", "pot_type": "single-turn"})
    assert prices.unit_price_usd({"kind": "supply", "part": "dual bench supply"}) is None
    assert "ASSUMED" in prices.PRICE_SOURCE


def test_a_boms_cost_is_quantity_times_price_without_the_rigs_own_parts():
    rows = [{"kind": "resistor", "quantity": 3}, {"kind": "op-amp", "part": "OP07CP", "quantity": 1},
            {"kind": "pot (sensor)", "quantity": 0}, {"kind": "supply", "quantity": 1}]
    total, unpriced = prices.bom_cost_usd(rows)
    assert total == pytest.approx(3 * prices.KIND_PRICES_USD["resistor"] + prices.OPAMP_PRICES_USD["OP07CP"])
    assert unpriced == 1


def test_a_candidates_cost_is_its_stages_bom_priced_and_the_dither_adds_its_astable():
    from pendulab.cosim.balance.outputs import _stage_rows, part_cost_usd, part_count
    from pendulab.cosim.balance.search import thesis_candidate
    from pendulab.cosim.config import THESIS_CONFIG

    c = thesis_candidate(THESIS_CONFIG.rig)
    rows = _stage_rows(c)
    by_hand = sum(int(r["quantity"] or 0) * (prices.unit_price_usd(r) or 0.0) for r in rows)
    assert part_cost_usd(c) == pytest.approx(by_hand, abs=0.01)
    assert sum(int(r["quantity"] or 0) for r in rows) == part_count(c)
    assert any(r["kind"] == "op-amp" for r in rows)     # the summer's op-amps are priced, not left out
    d = dataclasses.replace(c, dither=(0.3, 50.0))
    astable = prices.OPAMP_PRICES_USD["LM741CN (uA741)"] + 3 * prices.KIND_PRICES_USD["resistor"] \
        + 2 * prices.KIND_PRICES_USD["capacitor"]
    assert part_cost_usd(d) == pytest.approx(part_cost_usd(c) + astable, abs=0.01)
