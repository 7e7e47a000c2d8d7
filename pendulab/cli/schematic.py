"""``pendulab schematic CIRCUIT|all [--config FILE] [--out FILE.svg|.png|.pdf | DIR]``."""
from __future__ import annotations

__all__ = ["register"]


def register(sub):
    p = sub.add_parser("schematic", help="draw circuits' schematics (checked against their decks)",
                       description="Draw the schematic of a circuit, or of all of them, from the same parts "
                                   "its deck is rendered from: designators, values as a bench writes them, "
                                   "the op-amp's DIP-8 pins, supplies, test points. With --config, the "
                                   "boards of that configuration's whole controller (one sheet per board). "
                                   "Every sheet's connectivity is compared with its deck before it is written.")
    p.add_argument("circuit", help="a circuit name (bridge, differentiator, summer, ...) or 'all'")
    p.add_argument("--config", metavar="FILE", default=None,
                   help="a rig configuration (TOML), e.g. balance's chosen.toml: its controller's boards")
    p.add_argument("--out", default="schematics",
                   help="FILE.svg, FILE.png or FILE.pdf (a PDF takes many sheets, a page each), or a folder "
                        "(each board's .svg and .png; default ./schematics)")
    p.set_defaults(func=run)


def run(args) -> int:
    from pendulab.schematic.write import sheets, write_sheets

    config = None
    if args.config is not None:
        from pendulab.cosim.config import read_config

        config = read_config(args.config)
    from pathlib import Path

    from pendulab.schematic.write import _check_out

    _check_out(Path(args.out), 2 if args.circuit == "all" else 1)
    drawn = sheets(args.circuit, config, source=args.config or "")
    for path in write_sheets(drawn, args.out):
        print(f"wrote {path}")
    return 0
