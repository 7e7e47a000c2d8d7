"""The ``pendulab`` command line: a thin dispatcher over the library.

Each command module exposes ``register(subparsers)``, which adds its sub-command(s) with
``set_defaults(func=handler)``; a handler takes the parsed ``args`` and returns an exit status.
User errors (``ValueError``, ``OSError``) become one line on stderr and exit status 2;
a simulator failure (``RuntimeError`` from the runner) one line and exit status 1.
"""
from __future__ import annotations

import argparse
import importlib
import os
import sys

__all__ = ["main", "COMMAND_MODULES"]

# Order is the order of ``pendulab --help``.
COMMAND_MODULES = (
    "analysis.cmd_netlists",
    "analysis.cmd_analyze",
    "analysis.cmd_size",
    "cosim.cmd_design",
    "cosim.cmd_cosim",
    "cosim.cmd_montecarlo",
    "cosim.cmd_identify",
    "cosim.cmd_report",
)


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse's own: usage + message, exit 2
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="pendulab", description=__doc__.splitlines()[0])
    parser.add_argument("--verbose", "-v", action="store_true", help="show ngspice's console output")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # a command not written yet
                continue
            raise
        module.register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    if args.verbose:
        from analysis.runner import set_verbose

        set_verbose(True)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("pendulab: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into `head` and closed: not an error of ours
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 0
    except (ValueError, OSError) as exc:
        print(f"pendulab: error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:
        print(f"pendulab: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
