"""The environment variables the closed loop reads, each with its range, checked where they are read
and by the command line before any command runs (:func:`check_environment`).

* ``PENDULAB_BATCH_THREADS``: threads a large batch runs on, an integer 1-256 (default: the cores
  this process may use, at most 8).

(Whether a batch runs on a kernel specialised to its options is ``simulate_batch``'s
``specialise`` argument, not a variable.)

A bad value is a ValueError naming the variable and what it takes (the command line's exit 2),
whether or not the command would have used it.
"""
from __future__ import annotations

import os

__all__ = ["MAX_BATCH_THREADS", "batch_threads", "check_environment"]

MAX_BATCH_THREADS = 256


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


def check_environment() -> None:
    """Check every variable above (ValueError naming the first that is bad)."""
    batch_threads()
