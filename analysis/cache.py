"""Each distinct circuit design measured once per process, keyed by its parts.

The key of a design is a content hash of its test-bench netlist (:func:`design_key`): two designs
with the same parts, op-amp and bench render the same deck, whatever object holds them. The
cache is small (:data:`CACHE_SIZE` entries, least recently used dropped) and holds the
:class:`pendulab.analysis.characteristics.Characteristic` measured against the design's own
figures; other targets re-judge it without running ngspice again.
"""
from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict

__all__ = ["design_key", "get_or_measure", "clear_cache", "cache_info", "CACHE_SIZE"]

CACHE_SIZE = 64
_CACHE: "OrderedDict[tuple[str, str], object]" = OrderedDict()
_LOCK = threading.Lock()
_STATS = {"hits": 0, "misses": 0}


def design_key(design) -> str:
    """A short content hash [16 hex digits] of ``design``'s netlist (its parts, op-amp and bench).

    Examples
    --------
    >>> from pendulab.circuits.differentiator import Differentiator
    >>> design_key(Differentiator()) == design_key(Differentiator())
    True
    >>> design_key(Differentiator()) == design_key(Differentiator(R1=10e3))
    False
    """
    return hashlib.sha256(design.netlist().encode("utf-8")).hexdigest()[:16]


def get_or_measure(name: str, design, measure):
    """The characteristic of ``design`` (circuit ``name``): cached, or ``measure()`` now and kept.

    ``measure`` is a callable of no arguments that runs ngspice
    (:func:`pendulab.analysis.characteristics.measure_cached` passes one). Under ``--verbose``
    the cache is passed by, so that ngspice's console output shows.
    """
    from pendulab.analysis import runner as _runner

    key = (name, design_key(design))
    with _LOCK:
        ch = None if _runner.VERBOSE else _CACHE.get(key)
        if ch is not None:
            _CACHE.move_to_end(key)
            _STATS["hits"] += 1
    if ch is None:
        ch = measure()
        with _LOCK:
            _STATS["misses"] += 1
            _CACHE[key] = ch
            while len(_CACHE) > CACHE_SIZE:
                _CACHE.popitem(last=False)
    return ch


def clear_cache() -> None:
    """Forget every measurement (the next call runs ngspice again)."""
    with _LOCK:
        _CACHE.clear()
        _STATS.update(hits=0, misses=0)


def cache_info() -> dict:
    """``{"hits", "misses", "size"}`` since the last :func:`clear_cache`."""
    with _LOCK:
        return {**_STATS, "size": len(_CACHE)}
