"""SPICE text: number formatting, analysis specs, and the test-bench deck.

Everything here renders text; nothing runs ngspice. A design's netlist exists in full as text
before the simulator sees it, so golden tests can check it without ngspice.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field

from pendulab.circuits.validation import (check_choice, check_deck_text, check_finite, check_int, check_name,
                                          check_positive, check_text)

#: the most output points an analysis may ask for (ngspice keeps every vector in memory)
MAX_POINTS = 10_000_000
#: the most body lines a deck may hold (the largest generated one, the whole chain, has about 200)
MAX_BODY_LINES = 100_000
_VECTOR = re.compile(r"[A-Za-z]+\([A-Za-z0-9_.#:,]+\)|[A-Za-z0-9_.#:]+")

__all__ = ["fmt", "OP", "DC", "AC", "TRAN", "Analysis", "Deck"]


def fmt(value: float) -> str:
    """Render a number for a netlist: plain, locale-free, reproducible (9 significant digits).

    >>> fmt(98.1e3), fmt(1e-6), fmt(-0.8)
    ('98100', '1e-06', '-0.8')
    """
    v = check_finite("value", value)
    text = f"{v:.9g}"
    return "0" if text == "-0" else text


@dataclass(frozen=True)
class OP:
    """Operating point."""

    kind = "op"

    def line(self) -> str:
        return ".op"


@dataclass(frozen=True)
class DC:
    """DC sweep of an independent source ``source`` from ``start`` to ``stop`` in ``step`` [V]."""

    source: str
    start: float
    stop: float
    step: float
    kind = "dc"

    def __post_init__(self):
        check_name("DC.source", self.source)
        check_finite("DC.start", self.start, "volts")
        check_finite("DC.stop", self.stop, "volts")
        check_positive("DC.step", self.step, "volts")
        if self.stop == self.start:
            raise ValueError(f"DC sweep needs start != stop, got {self.start} and {self.stop}")
        if abs(self.stop - self.start) / self.step > MAX_POINTS:
            raise ValueError(f"DC sweep asks for {abs(self.stop - self.start) / self.step:.3g} points; "
                             f"at most {MAX_POINTS:g}")

    def line(self) -> str:
        step = self.step if self.stop > self.start else -self.step
        return f".dc {self.source} {fmt(self.start)} {fmt(self.stop)} {fmt(step)}"


@dataclass(frozen=True)
class AC:
    """Small-signal AC sweep, ``points`` per decade/octave (or in all, for ``lin``) [Hz]."""

    fstart_hz: float
    fstop_hz: float
    points: int = 50
    variation: str = "dec"
    kind = "ac"

    def __post_init__(self):
        check_choice("AC.variation", self.variation, ("dec", "oct", "lin"))
        check_positive("AC.fstart_hz", self.fstart_hz, "Hz")
        check_positive("AC.fstop_hz", self.fstop_hz, "Hz")
        if not self.fstop_hz > self.fstart_hz:
            raise ValueError(f"AC sweep needs fstop_hz > fstart_hz, got {self.fstart_hz} .. {self.fstop_hz}")
        check_int("AC.points", self.points, 1, 100_000)

    def line(self) -> str:
        return f".ac {self.variation} {self.points} {fmt(self.fstart_hz)} {fmt(self.fstop_hz)}"


@dataclass(frozen=True)
class TRAN:
    """Transient analysis to ``stop_s`` with output step ``step_s`` (and an optional max step) [s]."""

    step_s: float
    stop_s: float
    max_step_s: float | None = None
    kind = "tran"

    def __post_init__(self):
        check_positive("TRAN.step_s", self.step_s, "seconds")
        check_positive("TRAN.stop_s", self.stop_s, "seconds")
        if self.max_step_s is not None:
            check_positive("TRAN.max_step_s", self.max_step_s, "seconds")
        if self.step_s > self.stop_s:
            raise ValueError(f"TRAN.step_s must not exceed stop_s, got {self.step_s} > {self.stop_s}")
        if self.stop_s / self.step_s > MAX_POINTS:
            raise ValueError(f"TRAN asks for {self.stop_s / self.step_s:.3g} points (stop_s / step_s); "
                             f"at most {MAX_POINTS:g} fit in memory")

    def line(self) -> str:
        tail = f" 0 {fmt(self.max_step_s)}" if self.max_step_s is not None else ""
        return f".tran {fmt(self.step_s)} {fmt(self.stop_s)}{tail}"


Analysis = OP | DC | AC | TRAN


@dataclass(frozen=True)
class Deck:
    """A complete, self-contained test bench: title, body lines, models, analyses.

    ``text()`` is what ``netlists/*.cir`` holds and what the runner loads; ``ngspice -b`` runs
    the same file on its own.
    """

    title: str
    body: tuple[str, ...]
    analyses: tuple = ()
    options: tuple[str, ...] = ()
    comments: tuple[str, ...] = field(default=())
    #: vectors ``ngspice -b`` prints for each analysis kind (batch mode runs nothing without them)
    prints: tuple[str, ...] = ("v(out)",)

    def __post_init__(self):
        # every field checked here, as the circuits' own constructors do: a Deck built by hand
        # (a str for body, a number for an analysis) is one clear ValueError, not a failure later
        check_text("Deck.title", self.title, 400)
        fields = {"body": (MAX_BODY_LINES, 2000), "options": (100, 400), "comments": (100, 400), "prints": (100, 200)}
        for name, (most, width) in fields.items():
            value = getattr(self, name)
            if isinstance(value, (str, bytes)) or not isinstance(value, (tuple, list)):
                raise ValueError(f"Deck.{name} must be a tuple of text lines, got {type(value).__name__}")
            if len(value) > most:
                raise ValueError(f"Deck.{name} must hold at most {most} lines, got {len(value)}")
            for i, line in enumerate(value):
                if name == "body":   # an element, or a block of lines (a subcircuit)
                    if not isinstance(line, str) or len(line) > 200_000:
                        raise ValueError(f"Deck.body[{i}] must be netlist text of at most 200000 characters, "
                                         f"got {type(line).__name__} {line!r:.80}")
                    try:
                        check_deck_text(line)
                    except ValueError as exc:
                        raise ValueError(f"Deck.body[{i}]: {exc}") from None
                else:
                    check_text(f"Deck.{name}[{i}]", line, width)
            object.__setattr__(self, name, tuple(value))
        for i, v in enumerate(self.prints):
            if not _VECTOR.fullmatch(v):
                raise ValueError(f"Deck.prints[{i}] must name a vector such as v(out) or i(vsupply), got {v!r}")
        for i, line in enumerate(self.options):
            if not line.lower().startswith((".option", ".options", ".temp", ".ic", ".nodeset", ".func", ".param")):
                raise ValueError(f"Deck.options[{i}] must be a .options, .temp, .ic, .nodeset, .func or .param card, "
                                 f"got {line!r}")
        if isinstance(self.analyses, (str, bytes)) or not isinstance(self.analyses, (tuple, list)) or \
                not all(isinstance(a, (OP, DC, AC, TRAN)) for a in self.analyses):
            raise ValueError(f"Deck.analyses must be a tuple of OP, DC, AC and TRAN specs, got {self.analyses!r:.200}")
        if len(self.analyses) > 100:
            raise ValueError(f"Deck.analyses must hold at most 100 analyses, got {len(self.analyses)}")
        object.__setattr__(self, "analyses", tuple(self.analyses))

    def text(self) -> str:
        """The deck as text; refused (ValueError) if anything in it could open a control block."""
        check_text("Deck.title", self.title, 400)
        for c in self.comments:
            check_text("Deck comment", c, 400)
        out = [f"* {self.title}"]
        out += [f"* {c}" if c else "*" for c in self.comments]
        out += list(self.body)
        out += list(self.options)
        # ngspice 39 in batch mode (-b) runs an analysis only if a .print asks for it, and then
        # refuses ("no data saved ... analysis not run") every analysis whose .print saves the same
        # nodes as an earlier one, or all but .op when an .op is present; `.save all` avoids both.
        out.append(".save all")
        out += [a.line() for a in self.analyses]
        kinds = []
        for a in self.analyses:
            if a.kind not in kinds:
                kinds.append(a.kind)
        for kind in kinds:
            vecs = [f"vdb({v[2:-1]}) vp({v[2:-1]})" if kind == "ac" and v.startswith("v(") else v
                    for v in self.prints]
            out.append(f".print {kind} {' '.join(vecs)}")
        out.append(".end")
        return check_deck_text("\n".join(out) + "\n")
