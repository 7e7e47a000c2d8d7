"""A deck that ends or corrupts the ngspice session never poisons the next run: refused before it
runs, and a quit that still reaches ngspice ends its worker, which is replaced (issue 28 item 2)."""
import os
import subprocess
import sys

import pytest

from pendulab.analysis.deckcheck import check_deck
from pendulab.analysis.ngspice import NetlistError
from pendulab.analysis.runner import Runner

VALID = "valid\nV1 in 0 1\nR1 in 0 1k\n.op\n.end\n"


def _deck(control=None, body=""):
    text = "hostile\nV1 in 0 1\nR1 in 0 1k\n" + body
    if control is not None:
        text += ".control\n" + control + "\n.endc\n"
    return text + ".op\n.end\n"


def _routes(tmp_path):
    quit_file = tmp_path / "quit.cir"
    quit_file.write_text("* a file of commands\n.control\nquit\n.endc\n")
    nested = tmp_path / "nested.cir"
    nested.write_text(f"* includes another\n.include {quit_file}\n")
    fifo = tmp_path / "fifo.cir"
    os.mkfifo(fifo)
    return {
        "alias": (_deck("alias bye quit\nbye"), "alias"),
        "alias-exit": (_deck("alias leave exit\nleave"), "alias"),
        "include": (_deck(body=f".include {quit_file}\n"), "included"),
        "nested-include": (_deck(body=f".inc {nested}\n"), "included"),
        "lib": (_deck(body=f".lib {quit_file}\n"), "included"),
        "include-fifo": (_deck(body=f".include {fifo}\n"), "not a regular file"),
        "source": (_deck(f"source {quit_file}"), "source"),
        "if-quit": (_deck("if 1\n  quit\nend"), "quit"),
        "while-exit": (_deck("let i = 0\nwhile i < 1\n  exit\nend"), "exit"),
        "semicolon": (_deck("echo hi ; quit"), "quit"),
        "variable": (_deck("set q = quit\n$q"), "variable"),
        "backquote": (_deck("echo `quit`"), "backquote"),
        "shell": (_deck("shell kill -9 $PPID"), "shell"),
    }


def test_every_route_to_quit_is_refused_before_it_runs(tmp_path):
    for name, (deck, says) in _routes(tmp_path).items():
        with pytest.raises(NetlistError, match=says):
            check_deck(deck)


def test_a_hostile_deck_then_a_valid_one_on_the_same_runner(tmp_path):
    with Runner(timeout_s=60) as r:
        for name, (deck, says) in _routes(tmp_path).items():
            with pytest.raises(NetlistError, match=says):
                r.simulate(deck)
            data = r.simulate(VALID)                   # the innocent next deck runs
            assert data.plots[0].value("in") == pytest.approx(1.0), name


def test_an_ordinary_control_block_still_runs():
    deck = _deck("set noaskquit\nlet x = 2\necho done")
    assert check_deck(deck) == deck


_BYPASS = """
import json
from pendulab.analysis import ngspice
s = ngspice.session()   # the session itself does not check (the runner does): a route it does not know of
try:
    s.simulate({deck!r})
    said = "ran"
except ngspice.SimulationError as exc:
    said = str(exc)
print(json.dumps([said, s.ended, s.poisoned]))
"""


def test_a_quit_that_reaches_ngspice_marks_the_session_ended():
    import json

    code = _BYPASS.format(deck=_deck("alias bye quit\nbye"))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    said, ended, poisoned = json.loads(out.stdout.strip().splitlines()[-1])
    assert "ended the ngspice session" in said and ended and poisoned
    # and the runner replaces a worker whose session is poisoned (the reply's flag), as after a
    # netlist error: tests/test_hardened_runner.py
