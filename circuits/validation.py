"""Boundary checks for design parameters.

Every value that reaches a netlist passes through one of these first: a SPICE deck can carry
``.control`` blocks and ngspice's ``shell`` runs programs, so nothing unvalidated is written.
"""
from __future__ import annotations

import math
import re

__all__ = ["check_positive", "check_fraction", "check_name", "check_finite", "check_choice",
           "check_number", "check_int", "check_text", "check_deck_text", "parse_number", "parse_int",
           "SPICE_NAME", "MAGNITUDE"]

#: the one pattern of a SPICE name this package writes: anchored at both ends (``\Z``, not ``$``,
#: which also matches before a final newline), letters, digits and ``_``, at most 64 characters
SPICE_NAME = re.compile(r"\A[A-Za-z_][A-Za-z0-9_]{0,63}\Z")
_NAME = SPICE_NAME
#: a positive SI value's magnitude bounds: every product, quotient and square of two part values
#: stays finite and non-zero (5e-324 or 1e308 would overflow or divide by zero downstream)
MAGNITUDE = (1e-24, 1e24)
# text that may not appear in anything generated: a newline or control character starts a new
# deck line, and ``.control`` opens a block in which ngspice's ``shell`` runs programs
_CONTROL_CHAR = re.compile(r"[\x00-\x08\x0b-\x1f\x7f\u0085\u2028\u2029]")
_CONTROL_CARD = re.compile(r"^\s*\.(control|endc)\b", re.I | re.M)


def _as_float(name: str, value, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        try:
            import numpy as np

            if isinstance(value, np.generic) and not isinstance(value, (np.bool_, np.complexfloating)) \
                    and np.issubdtype(type(value), np.number):
                return float(value)
        except (ImportError, OverflowError):  # pragma: no cover
            pass
        raise ValueError(f"{name} must be {what}, got {_show(value)}")
    try:
        return float(value)
    except OverflowError:  # an integer of hundreds of digits
        raise ValueError(f"{name} must be {what}, got an integer of {len(str(abs(value)))} digits") from None


def _show(value) -> str:
    """``repr`` of a value, cut short (an error message quotes it, never a megabyte of it)."""
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _range_text(lo, hi, unit="") -> str:
    u = f" {unit}" if unit else ""
    if lo is not None and hi is not None:
        return f"between {lo:g} and {hi:g}{u}"
    if lo is not None:
        return f"at least {lo:g}{u}"
    return f"at most {hi:g}{u}"


def check_number(name: str, value, lo: float | None = None, hi: float | None = None, unit: str = "",
                 *, lo_open: bool = False) -> float:
    """Return ``value`` as a float if it is a finite number in ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``).

    The one numeric check of the boundary: wrong type (a string, a bool, None), non-finite and
    out-of-range values all raise ValueError naming ``name``, the value and the expected range.

    Examples
    --------
    >>> check_number("t_end_s", 10, 0, 3600, "s", lo_open=True)
    10.0
    >>> check_number("t_end_s", 1e7, 0, 3600, "s", lo_open=True)
    Traceback (most recent call last):
    ...
    ValueError: t_end_s must be a finite number above 0 and at most 3600 s, got 10000000.0
    """
    if lo_open and lo is not None:
        rng = f"above {lo:g}" + (f" and at most {hi:g}" if hi is not None else "") + (f" {unit}" if unit else "")
    elif lo is None and hi is None:
        rng = f"in {unit}" if unit else ""
    else:
        rng = _range_text(lo, hi, unit)
    what = "a finite number" + (f" {rng}" if rng else "")
    v = _as_float(name, value, what)
    if not math.isfinite(v) or (lo is not None and (v <= lo if lo_open else v < lo)) \
            or (hi is not None and v > hi):
        raise ValueError(f"{name} must be {what}, got {_show(value)}")
    return v


def check_int(name: str, value, lo: int | None = None, hi: int | None = None) -> int:
    """Return ``value`` as an int if it is an integer in ``[lo, hi]`` (an integral float is accepted)."""
    rng = _range_text(lo, hi) if lo is not None or hi is not None else ""
    what = "an integer" + (f" {rng}" if rng else "")
    try:
        import numpy as np

        integer_types = (int, np.integer)
    except ImportError:  # pragma: no cover
        integer_types = (int,)
    if isinstance(value, bool):
        raise ValueError(f"{name} must be {what}, got {_show(value)}")
    if isinstance(value, integer_types):
        v = int(value)
    elif isinstance(value, float) and math.isfinite(value) and value.is_integer():
        v = int(value)
    else:
        raise ValueError(f"{name} must be {what}, got {_show(value)}")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        shown = _show(value) if abs(v) < 10 ** 30 else f"an integer of {len(str(abs(v)))} digits"
        raise ValueError(f"{name} must be {what}, got {shown}")
    return v


def parse_number(name: str, text, lo: float | None = None, hi: float | None = None, unit: str = "",
                 *, lo_open: bool = False) -> float:
    """A command-line value (text) as a float checked by :func:`check_number`."""
    if isinstance(text, str):
        t = text.strip()
        try:
            value = float(t) if len(t) <= 64 else None
        except ValueError:
            value = None
        if value is None:
            check_number(name, text, lo, hi, unit, lo_open=lo_open)  # raises, naming the range
        return check_number(name, value, lo, hi, unit, lo_open=lo_open)
    return check_number(name, text, lo, hi, unit, lo_open=lo_open)


def parse_int(name: str, text, lo: int | None = None, hi: int | None = None) -> int:
    """A command-line value (text) as an int checked by :func:`check_int` (``1e3`` is accepted)."""
    if isinstance(text, str):
        t = text.strip()
        value = None
        if len(t) <= 64:
            try:
                value = int(t)
            except ValueError:
                try:
                    f = float(t)
                    value = f if math.isfinite(f) else None
                except ValueError:
                    value = None
        if value is None:
            check_int(name, text, lo, hi)  # raises
        return check_int(name, value, lo, hi)
    return check_int(name, text, lo, hi)


def _is_number(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and (not isinstance(v, int) or abs(v) <= 10 ** 24)


def like_default(name: str, value, default) -> str | None:
    """``None`` if ``value`` has the type of ``default`` (a number, a word, a list of numbers; ``pot``
    may be one number), else what was wrong, naming ``name``: the config reader's check of a target."""
    if isinstance(default, str):
        ok, what = isinstance(value, str) and len(value) <= 16, 'a series name such as "E96"'
    elif isinstance(default, (tuple, list)):
        ok = isinstance(value, (tuple, list)) and all(_is_number(x) for x in value)
        what = f"a list of {len(default)} numbers"
        if name == "pot":
            ok, what = ok or _is_number(value), what + " (or one number)"
    elif isinstance(default, (int, float)):
        ok, what = _is_number(value), "a number"
    else:
        return None
    return None if ok else f"{name} must be {what}, got {_show(value)}"


def check_text(name: str, value, max_len: int = 200) -> str:
    """Return ``value`` if it is a string fit for a deck's comment or title line.

    No newline or other control character (it would start a new deck line), no ``.control`` or
    ``.endc`` card, at most ``max_len`` characters.
    """
    if not isinstance(value, str):
        raise ValueError(f"{name} must be text, got {_show(value)}")
    if len(value) > max_len:
        raise ValueError(f"{name} must be at most {max_len} characters, got {len(value)}")
    if _CONTROL_CHAR.search(value) or "\n" in value or "\r" in value:
        raise ValueError(f"{name} must be one line without control characters, got {_show(value)}")
    if re.search(r"\.(control|endc)\b", value, re.I):
        raise ValueError(f"{name} may not contain a .control or .endc card, got {_show(value)}")
    return value


def check_deck_text(text: str) -> str:
    """The renderer's last check: generated deck text carries no control block or control character.

    Raises
    ------
    ValueError
        Naming the offending line.
    """
    if not isinstance(text, str):
        raise ValueError(f"a deck must be text, got {_show(text)}")
    m = _CONTROL_CHAR.search(text.replace("\n", ""))
    if m or "\r" in text:
        raise ValueError(f"generated deck text holds a control character {m.group() if m else chr(13)!r}; "
                         "refusing to write it")
    m = _CONTROL_CARD.search(text)
    if m:
        line = text[m.start():].splitlines()[0].strip()
        raise ValueError(f"generated deck text holds a control block ({line!r}); refusing to write it")
    return text


def check_finite(name: str, value, unit: str = "") -> float:
    """Return ``value`` as a float, or raise ValueError naming ``name`` unless finite."""
    what = f"a finite number{' in ' + unit if unit else ''}"
    v = _as_float(name, value, what)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be {what}, got {_show(value)}")
    lo, hi = MAGNITUDE
    if abs(v) > hi or 0 < abs(v) < lo:  # its square, or its reciprocal, would overflow
        raise ValueError(f"{name} must be {what}, 0 or of magnitude between {lo:g} and {hi:g}, got {_show(value)}")
    return v


def check_positive(name: str, value, unit: str = "", magnitude: tuple[float, float] = MAGNITUDE) -> float:
    """Return ``value`` as a float, or raise ValueError unless it is positive, finite and within
    ``magnitude`` (default :data:`MAGNITUDE`, 1e-24 to 1e24).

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
        raise ValueError(f"{name} must be {what}, got {_show(value)}")
    lo, hi = magnitude
    if not lo <= v <= hi:
        raise ValueError(f"{name} must be {what} between {lo:g} and {hi:g}, got {_show(value)}")
    return v


def check_fraction(name: str, value) -> float:
    """Return a wiper position in [0, 1], or raise ValueError naming ``name``."""
    what = "a wiper position between 0 and 1"
    v = _as_float(name, value, what)
    if not (math.isfinite(v) and 0.0 <= v <= 1.0):
        raise ValueError(f"{name} must be {what}, got {_show(value)}")
    return v


def check_name(name: str, value) -> str:
    """Return ``value`` if it is a safe SPICE identifier (:data:`SPICE_NAME`: letters, digits, ``_``).

    Examples
    --------
    >>> check_name("name", "abc\\n")
    Traceback (most recent call last):
    ...
    ValueError: name must contain only letters, digits and '_' (and not start with a digit, at most 64 characters), got 'abc\\n'
    """
    if not isinstance(value, str) or not SPICE_NAME.match(value):
        raise ValueError(
            f"{name} must contain only letters, digits and '_' (and not start with a digit, at most 64 "
            f"characters), got {_show(value)}"
        )
    return value


def check_choice(name: str, value, choices) -> str:
    """Return ``value`` if it is one of ``choices``; otherwise name them all."""
    ok = isinstance(value, (str, int, float, bool, type(None))) and value in choices
    if not ok:
        raise ValueError(f"{name} must be one of {', '.join(map(str, choices))}; got {_show(value)}")
    return value
