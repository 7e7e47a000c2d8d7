"""A first use that must compile says so: one message and a progress line on standard error.

The loop's kernel and the lock step's exchange are compiled by numba once a machine and loaded
from numba's on-disk cache afterwards (``pendulab precompile``, which ``make install`` runs, does
it ahead). Where a run finds no cached code, numba compiles it on the spot, for seconds to
minutes of CPU; :func:`compile_notice` around the run listens for numba's own compile events
(they fire only on a cache miss) and then writes::

    pendulab: compiling the closed loop's kernel for this machine (once; `pendulab precompile` does it ahead)
      compiled 14 functions in 23.1 s

the second line redrawn as each function is done where standard error is a terminal, written once
at the end elsewhere. A run whose code is cached writes nothing.
"""
from __future__ import annotations

import sys
import threading
import time
from contextlib import contextmanager

from numba.core import event

__all__ = ["compile_notice"]

_LOCK = threading.Lock()
_DEPTH = [0]


class _Notice(event.Listener):
    """numba's ``numba:compile`` listener: the message at the first compile, then the count."""

    def __init__(self, what: str, stream, hint: bool = True):
        self.what, self.stream, self.hint = what, stream, hint
        self.t0 = None
        self.done = 0
        self.tty = bool(getattr(stream, "isatty", lambda: False)())

    def on_start(self, ev):
        if self.t0 is None:
            self.t0 = time.perf_counter()
            ahead = "; `pendulab precompile` does it ahead" if self.hint else ""
            self._write(f"pendulab: compiling {self.what} for this machine (once{ahead})\n")

    def on_end(self, ev):
        self.done += 1
        if self.tty:
            self._write(f"\r  compiled {self.done} functions, {time.perf_counter() - self.t0:.0f} s")

    def finish(self):
        if self.t0 is not None:
            elapsed = time.perf_counter() - self.t0
            self._write(("\r" if self.tty else "") + f"  compiled {self.done} functions in {elapsed:.1f} s\n")

    def _write(self, text):
        try:
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):  # a closed or broken stream: the run matters more
            pass


@contextmanager
def compile_notice(what: str, stream=None, hint: bool = True):
    """Within it, a numba compile (a cache miss) writes one message naming ``what`` and a
    progress line on ``stream`` (standard error); ``hint``: the message names ``pendulab
    precompile``. Nested uses write one notice, the outermost's."""
    with _LOCK:
        outer = _DEPTH[0] == 0
        _DEPTH[0] += 1
    notice = None
    if outer:
        notice = _Notice(what, sys.stderr if stream is None else stream, hint)
        event.register("numba:compile", notice)
    try:
        yield notice
    finally:
        if outer:
            event.unregister("numba:compile", notice)
            notice.finish()
        with _LOCK:
            _DEPTH[0] -= 1
