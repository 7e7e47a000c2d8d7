"""The environment variables the closed loop reads, each with its range, checked where they are read
and by the command line before any command runs (:func:`check_environment`).

* ``PENDULAB_BATCH_THREADS``: threads a large batch runs on, an integer 1-256 (default: the cores
  this process may use, at most 8);
* ``PENDULAB_SPECIALISE``: ``auto`` (the default), ``always`` or ``never``: whether a set of runs
  gets a kernel compiled for its options (:mod:`pendulab.cosim.loop.kernels`).

A bad value is a ValueError naming the variable and what it takes (the command line's exit 2),
whether or not the command would have used it.
"""
from __future__ import annotations

import os

__all__ = ["MAX_BATCH_THREADS", "batch_threads", "specialise_mode", "check_environment"]

MAX_BATCH_THREADS = 256
_MODES = ("auto", "always", "never")


def batch_threads() -> int | None:
    """``PENDULAB_BATCH_THREADS`` as a count of threads, or None when unset."""
    env = os.environ.get("PENDULAB_BATCH_THREADS")
    if env is None or not env.strip():
        return None
    try:
        n = int(env.strip())
    except ValueError:
        n = 0
    if not 1 <= n <= MAX_BATCH_THREADS:
        shown = repr(env) if len(env) <= 40 else f"a value of {len(env)} characters"
        raise ValueError(f"PENDULAB_BATCH_THREADS must be an integer between 1 and {MAX_BATCH_THREADS} "
                         f"(threads), got {shown}")
    return n


def specialise_mode() -> str:
    """``PENDULAB_SPECIALISE``: ``auto`` (unset or empty), ``always`` or ``never``."""
    env = os.environ.get("PENDULAB_SPECIALISE", "")
    mode = env.strip().lower() or "auto"
    if mode not in _MODES:
        shown = repr(env) if len(env) <= 40 else f"a value of {len(env)} characters"
        raise ValueError(f"PENDULAB_SPECIALISE must be one of {', '.join(_MODES)}, got {shown}")
    return mode


def check_environment() -> None:
    """Check every variable above (ValueError naming the first that is bad)."""
    batch_threads()
    specialise_mode()
