"""Boundary checks for design parameters.

Every value that reaches a netlist passes through one of these first: a SPICE deck can carry
``.control`` blocks and ngspice's ``shell`` runs programs, so nothing unvalidated is written.
"""
from __future__ import annotations

import math
import re

__all__ = ["check_positive", "check_fraction", "check_name", "check_finite", "check_choice"]

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def _as_float(name: str, value, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        try:
            import numpy as np

            if isinstance(value, np.generic):
                return float(value)
        except ImportError:  # pragma: no cover
            pass
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return float(value)


def check_finite(name: str, value, unit: str = "") -> float:
    """Return ``value`` as a float, or raise ValueError naming ``name`` unless finite."""
    what = f"a finite number{' in ' + unit if unit else ''}"
    v = _as_float(name, value, what)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return v


def check_positive(name: str, value, unit: str = "") -> float:
    """Return ``value`` as a float, or raise ValueError unless it is positive and finite.

    Examples
    --------
    >>> check_positive("R1", 10e3, "ohms")
    10000.0
    >>> check_positive("R1", -10, "ohms")
    Traceback (most recent call last):
    ...
    ValueError: R1 must be a positive finite value in ohms, got -10
    """
    what = f"a positive finite value{' in ' + unit if unit else ''}"
    v = _as_float(name, value, what)
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return v


def check_fraction(name: str, value) -> float:
    """Return a wiper position in [0, 1], or raise ValueError naming ``name``."""
    what = "a wiper position between 0 and 1"
    v = _as_float(name, value, what)
    if not (math.isfinite(v) and 0.0 <= v <= 1.0):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return v


def check_name(name: str, value) -> str:
    """Return ``value`` if it is a safe SPICE identifier (letters, digits, ``_``)."""
    if not isinstance(value, str) or not _NAME.match(value):
        raise ValueError(
            f"{name} must contain only letters, digits and '_' (and not start with a digit), got {value!r}"
        )
    return value


def check_choice(name: str, value, choices) -> str:
    """Return ``value`` if it is one of ``choices``; otherwise name them all."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(str, choices))}; got {value!r}")
    return value
