"""Issue 16: no name or string reaches a deck unless it is a plain SPICE name or a one-line text."""
import dataclasses

import pytest

from pendulab.circuits import CIRCUITS, DC, NPN, Chain, Deck, default_design
from pendulab.circuits.validation import SPICE_NAME, check_deck_text, check_name, check_text

HOSTILE = [
    "x\n.control\nshell touch M\n.endc",
    "abc\n",              # `$` would accept it; `\Z` does not
    "abc\r",
    "a b",
    "a;shell rm",
    ".control",
    "a\x00b",
    "a\tb",
    "a\u2028b",
    "é",
    "",
    "1abc",
    "x" * 65,
    None,
    42,
    b"abc",
]


def _designs():
    """Every design that carries a name: the catalog's circuits, the chain, the NPN model."""
    out = [(name, default_design(name)) for name in CIRCUITS]
    out.append(("chain", Chain.default()))
    out.append(("npn", NPN()))
    return out


@pytest.mark.parametrize("label,design", _designs(), ids=[d[0] for d in _designs()])
@pytest.mark.parametrize("bad", HOSTILE, ids=[repr(h)[:20] for h in HOSTILE])
def test_every_design_refuses_a_hostile_name(label, design, bad):
    with pytest.raises(ValueError, match="name must contain only letters"):
        dataclasses.replace(design, name=bad)


@pytest.mark.parametrize("label,design", _designs(), ids=[d[0] for d in _designs()])
def test_every_design_renders_without_control_blocks(label, design):
    text = design.model() if label == "npn" else design.netlist()
    assert check_deck_text(text) == text
    assert ".control" not in text.lower()


def test_the_injection_of_the_issue_is_refused_at_construction(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    base = Chain.default()
    with pytest.raises(ValueError, match="Chain.name"):
        Chain(bridge=base.bridge, differentiator=base.differentiator, summer=base.summer,
              deadzone=base.deadzone, range_limit=base.range_limit,
              name="x\n.control\nshell touch M\n.endc")
    assert not (tmp_path / "M").exists()


def test_a_name_smuggled_past_construction_is_refused_by_the_renderer():
    chain = Chain.default()
    object.__setattr__(chain, "name", "x\n.control\nshell touch M\n.endc")  # bypassing the check
    with pytest.raises(ValueError, match="control"):
        chain.netlist()


def test_the_deck_renderer_refuses_control_text_in_any_field():
    for kw in ({"title": "t\n.control"}, {"title": "t\x1b[2J"}, {"comments": ("ok", ".endc")},
               {"body": ("R1 a 0 1k", ".control", "shell touch M", ".endc")},
               {"body": ("R1 a 0 1k\r",)}):
        fields = {"title": "t", "body": ("R1 a 0 1k",), **kw}
        with pytest.raises(ValueError):
            Deck(**fields).text()


def test_check_name_is_anchored_at_both_ends():
    assert SPICE_NAME.match("abc") and not SPICE_NAME.match("abc\n")
    with pytest.raises(ValueError):
        check_name("n", "abc\n")
    assert check_name("n", "Abc_9") == "Abc_9"


def test_dc_source_and_text_checks():
    with pytest.raises(ValueError, match="DC.source"):
        DC("v1\n.control", 0, 1, 0.1)
    with pytest.raises(ValueError, match="one line"):
        check_text("title", "a\nb")
    with pytest.raises(ValueError, match=".control"):
        check_text("title", "see .control here")


def test_a_datasheet_models_citation_cannot_carry_a_control_block():
    """Found by the fuzz suite: the citation text reaches the subcircuit as a comment line."""
    import dataclasses

    from pendulab.circuits.opamps import PARTS

    with pytest.raises(ValueError, match="source"):
        dataclasses.replace(PARTS["op07"], source="x\n.control\nshell touch M\n.endc")
