"""The conventions of a Python tool: --version, python -m pendulab, common options after the name."""
from __future__ import annotations

import subprocess
import sys

import pytest

from pendulab import __version__
from pendulab.cli import main


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"pendulab {__version__}"


def test_python_dash_m():
    r = subprocess.run([sys.executable, "-m", "pendulab", "--version"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == f"pendulab {__version__}"


@pytest.mark.parametrize("argv", [["-v", "design"], ["design", "-v"], ["design", "--verbose"],
                                  ["--quiet", "design"], ["design", "-q"], ["-v", "design", "--quiet"]],
                         ids=lambda a: " ".join(a))
def test_common_options_before_or_after_the_command(argv, capsys):
    from pendulab.cli.main import build_parser

    args = build_parser().parse_args(argv)
    assert args.verbose == ("-v" in argv or "--verbose" in argv)
    assert args.quiet == ("-q" in argv or "--quiet" in argv)
    assert main(argv) == 0
    capsys.readouterr()


def test_a_nested_command_takes_them_too():
    from pendulab.cli.main import build_parser

    args = build_parser().parse_args(["config", "show", "-v"])
    assert args.verbose is True
