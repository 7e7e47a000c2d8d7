"""The report's build section: each board's schematic and the bill of materials, as a lab builds.

:func:`build_section` draws the configuration's controller (:func:`pendulab.cosim.boards.controller_boards`),
checks every sheet against its deck, saves each as ``schematics/<board>.png`` and keeps the BOM's
rows; :func:`render_section` is its HTML, from ``report.json``'s data alone.
"""
from __future__ import annotations

import html
from pathlib import Path

__all__ = ["build_section", "render_section"]


def build_section(config, out: Path) -> dict:
    import matplotlib.pyplot as plt

    from pendulab.circuits.atomic import atomic_write_bytes
    from pendulab.circuits.bom import bill_of_materials
    from pendulab.cosim.boards import controller_boards, controller_designs
    from pendulab.schematic.write import board_sheets

    import io

    designs, boards = controller_designs(config), controller_boards(config)
    sheets = []
    for s in board_sheets(boards, designs):
        fig = s.figure()
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
        plt.close(fig)
        atomic_write_bytes(Path(out) / "schematics" / f"{s.board.name}.png", buf.getvalue())
        sheets.append({"board": s.board.name, "title": s.board.title, "figure": f"schematics/{s.board.name}.png",
                       "parts": len(s.board.parts), "test_points": s.test_points()})
    return {"sheets": sheets, "bom": bill_of_materials(boards, config.tolerances, designs)}


def render_section(d: dict, table) -> str:
    parts = ["<p>Each board drawn from the parts its deck is rendered from, and its connectivity (read back from "
             "the drawing's wires and labels) compared with the deck before it is drawn here: designators, values "
             "as a bench writes them, the op-amps' DIP-8 pins, test points TP1... (the handout's names). "
             "<code>pendulab schematic all --config FILE</code>, <code>pendulab bom --config FILE --csv</code> and "
             "<code>pendulab export kicad --config FILE --out DIR</code> write the same.</p>"]
    for s in d["sheets"]:
        tps = ", ".join(f"{k} ({v})" for k, v in s["test_points"].items()) or "none"
        alt = f"schematic: {s['board']}, {s['title']} ({s['parts']} parts; test points {tps})"
        parts.append(f'<figure class="wide"><img src="{html.escape(s["figure"])}" alt="{html.escape(alt)}">'
                     f"<figcaption>{html.escape(alt)}</figcaption></figure>")
    rows = [[html.escape(str(r[k])) for k in ("board", "designator", "kind", "value", "series", "tolerance",
                                              "rating", "package", "part", "pot_type", "setting", "quantity")]
            for r in d["bom"]]
    parts.append(table("bom", ["board", "designator", "kind", "value", "E-series", "tolerance", "rating", "package",
                               "part", "pot type", "setting to start from", "qty"], rows))
    return "\n".join(parts)
