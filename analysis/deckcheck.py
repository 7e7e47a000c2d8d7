"""What a deck may ask of ngspice: nothing that ends or corrupts the session it runs in.

A deck's control block may end the ngspice session (``quit``/``exit``) directly or through a
command that runs other text as commands: an alias, a sourced file, a variable or a backquote
expanded into a command, a shell. Such decks are refused before they run (:func:`check_deck`,
called by the runner on every deck it sends); an included file may not hold a control block at
all. Whatever still reaches quit ends the session, which the session notices (ngspice's
ControlledExit: :attr:`pendulab.analysis.ngspice.NgspiceSession.ended`) and the runner answers by
replacing its worker, so that the next deck runs on a fresh ngspice.
"""
from __future__ import annotations

import os
import re

from pendulab.analysis.ngspice import NetlistError

__all__ = ["check_deck"]

_CONTROL_START = re.compile(r"^\s*\.control\b", re.I)
_CONTROL_END = re.compile(r"^\s*\.endc\b", re.I)
_SESSION_END = re.compile(r"^\s*(quit|exit)\b", re.I)
_INDIRECT = re.compile(r"^\s*(alias|unalias|source|shell|rusage|cd|load|codemodel|bg|stop\s+when)\b|^\s*[$!<]", re.I)
_INCLUDE = re.compile(r"^\s*\.(include|inc|lib)\s+(\S+)", re.I)


def check_deck(text: str, _depth: int = 0) -> str:
    """Refuse a deck whose control block ends or may end the ngspice session: ``quit``, ``exit``,
    or a command that runs other text as commands (``alias``, ``source``, ``shell``, a ``$variable``
    or a backquote as a command); and a deck that includes a file holding a control block.

    Raises
    ------
    NetlistError
        Naming the offending line.
    """
    in_control = False
    for n, line in enumerate(text.splitlines(), 1):
        if _CONTROL_START.match(line):
            if _depth:
                raise NetlistError(f"its line {n} opens a .control block, which an included file may not "
                                   "hold; put the commands in the deck", line.strip())
            in_control = True
        elif _CONTROL_END.match(line):
            in_control = False
        elif in_control:
            if "`" in line:
                raise NetlistError(f"line {n}: a .control block may not substitute commands (backquote); "
                                   "remove it", line.strip())
            for cmd in line.split(";"):
                if _SESSION_END.match(cmd):
                    raise NetlistError(f"line {n}: a .control block may not end the ngspice session "
                                       f"({cmd.strip().split()[0]}); remove it", line.strip())
                if _INDIRECT.match(cmd):
                    raise NetlistError(f"line {n}: a .control block may not run commands from elsewhere "
                                       f"({cmd.strip().split()[0]}: an alias, a file, a variable or a shell); "
                                       "remove it", line.strip())
        else:
            m = _INCLUDE.match(line)
            if m and _depth < 8:
                _check_included(m.group(2).strip("\"'"), n, line, _depth)
    return text


def _check_included(name: str, n: int, line: str, depth: int) -> None:
    if not os.path.exists(name):
        return   # ngspice reports a file it cannot find as a netlist error
    if not os.path.isfile(name):   # a FIFO or a device would hang the check (and ngspice)
        raise NetlistError(f"line {n}: the included {name!r} is not a regular file", line.strip())
    try:
        with open(name, encoding="utf-8", errors="replace") as f:
            body = f.read(1 << 22)
    except OSError:
        return
    try:
        check_deck(body, depth + 1)
    except NetlistError as exc:
        raise NetlistError(f"line {n}: the included {name!r} is refused: {exc.message}", line.strip()) from None
