"""``pendulab equations [--check]``: regenerate (or check) the plant's committed generated code."""
from __future__ import annotations

import sys

__all__ = ["register"]


def register(sub):
    p = sub.add_parser("equations", help="regenerate the plant's generated code (or --check it)",
                       description="Derive the pendulum's equations of motion (sympy) and write them as "
                                   "the committed module pendulab/cosim/plant/equations.py. With --check, "
                                   "write nothing and exit 1 if the module differs from the derivation.")
    p.add_argument("--check", action="store_true", help="exit 1 if the committed module is stale")
    p.set_defaults(func=run)


def run(args) -> int:
    from pendulab.cosim.plant.codegen import MODULE_PATH, check_equations, write_equations

    if args.check:
        if not check_equations():
            print(f"pendulab equations --check: {MODULE_PATH} differs from the derivation; "
                  "run `pendulab equations` to regenerate", file=sys.stderr)
            return 1
        print(f"{MODULE_PATH} matches the derivation")
        return 0
    print(f"wrote {write_equations()}")
    return 0
