"""``pendulab precompile``: compile the closed loop's kernel and the lock step's exchange now.

numba compiles them once a machine and keeps them in its on-disk cache; ``make install`` runs
this, and after a wheel install (``pip install``) it is the one step that keeps the compiler out
of the first ``cosim``, ``montecarlo`` or ``balance``. Run again, it loads what is cached and
says so in a second or two.
"""
from __future__ import annotations

import time

__all__ = ["register", "run"]


def register(sub) -> None:
    p = sub.add_parser("precompile", help="compile the loop's kernel and the lock step's exchange now (once a machine)",
                       description="Compile (or load from numba's on-disk cache) every compiled entry point the "
                                   "default commands use, so that no command waits for the compiler. Once a "
                                   "machine; make install runs it.")
    p.set_defaults(func=run)


def run(args) -> int:
    from pendulab.cosim.loop.precompile import STEPS, precompile

    quiet = getattr(args, "quiet", False)

    def progress(i, n, name):
        if not quiet:
            print(f"[{i + 1}/{n}] {name}: {dict(STEPS)[name]}", flush=True)

    t0 = time.perf_counter()
    done = precompile(progress=progress)
    total = time.perf_counter() - t0
    if not quiet:
        for name, seconds in done:
            print(f"  {name:<22} {seconds:6.2f} s")
    print(f"precompile: {len(done)} steps ready in {total:.1f} s (numba's cache; a later run loads them)")
    return 0
