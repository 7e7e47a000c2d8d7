"""``pendulab bom [--config FILE] [--csv]``: the bill of materials of a configuration's controller."""
from __future__ import annotations

__all__ = ["register"]


def register(sub):
    p = sub.add_parser("bom", help="the bill of materials of a configuration's whole controller",
                       description="Every part of every board of the controller a configuration builds (the "
                                   "thesis's rig by default; balance's chosen.toml is one): designator, value, "
                                   "E-series, tolerance, rating, package, quantity; pots with their type and "
                                   "the setting to start from; op-amps with the part and a socket; supplies and "
                                   "decoupling. Printed as an order list, or with --csv one row per designator.")
    p.add_argument("--config", metavar="FILE", default=None, help="a rig configuration (TOML)")
    p.add_argument("--csv", action="store_true", help="one CSV row per designator (what balance --out writes)")
    p.add_argument("--out", metavar="FILE", default=None,
                   help="write it to FILE (whole: a temporary file, then a rename) instead of printing it")
    p.set_defaults(func=run)


def run(args) -> int:
    from pendulab.circuits.bom import bom_csv, bom_text
    from pendulab.cosim.boards import controller_bom, controller_designs
    from pendulab.cosim.config import THESIS_CONFIG, read_config

    if args.out is not None:
        _check_file(args.out)
    config = THESIS_CONFIG if args.config is None else read_config(args.config)
    rows = controller_bom(controller_designs(config), config)
    text = bom_csv(rows) if args.csv else bom_text(rows)
    if args.out is None:
        print(text, end="")
        return 0
    from pendulab.circuits.atomic import atomic_write_bytes

    atomic_write_bytes(args.out, text.encode("utf-8"))
    print(f"wrote {args.out}")
    return 0


def _check_file(out: str):
    from pathlib import Path

    from pendulab.circuits.atomic import check_output_dir

    if Path(out).is_dir():
        raise ValueError(f"--out {out!r} is a folder; the bill of materials is one file (e.g. bom.csv)")
    check_output_dir(Path(out).parent if str(Path(out).parent) else ".")
