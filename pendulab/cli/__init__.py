"""The ``pendulab`` command line: :func:`main` and one module per sub-command."""
from pendulab.cli.main import COMMAND_MODULES, main

__all__ = ["main", "COMMAND_MODULES"]
