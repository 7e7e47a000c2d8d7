"""``pendulab export kicad [--config FILE] --out DIR``: every board as a KiCad netlist."""
from __future__ import annotations

__all__ = ["register"]


def register(sub):
    p = sub.add_parser("export", help="export the controller's boards for a CAD tool (KiCad)",
                       description="Export every board of a configuration's controller (the thesis's rig by "
                                   "default; balance's chosen.toml is one).")
    formats = p.add_subparsers(dest="format", metavar="FORMAT")
    k = formats.add_parser("kicad", help="one KiCad 6+ netlist (.net) per board",
                           description="Write each board as a KiCad 6+ netlist (s-expression, version E): standard "
                                       "symbols, through-hole footprints, the op-amps' DIP-8 pins, a header J1 for "
                                       "the board's terminals and one per off-board part. Each file is read back and "
                                       "compared with the board's deck before the folder is written (whole).")
    k.add_argument("--config", metavar="FILE", default=None, help="a rig configuration (TOML)")
    k.add_argument("--out", required=True, help="the folder to write (new, empty, or an earlier export)")
    k.set_defaults(func=run, out_kind="kicad.txt")
    p.set_defaults(func=_no_format)


def _no_format(args) -> int:
    raise ValueError("export needs a format: pendulab export kicad --out DIR")


def run(args) -> int:
    from pendulab.circuits.kicad import write_kicad
    from pendulab.cosim.boards import controller_boards, controller_designs
    from pendulab.cosim.config import THESIS_CONFIG, read_config

    config = THESIS_CONFIG if args.config is None else read_config(args.config)
    paths = write_kicad(controller_boards(config), controller_designs(config), args.out,
                        source=f"pendulab export kicad ({args.config or 'the thesis rig'})")
    for path in paths:
        print(f"wrote {path}")
    return 0
