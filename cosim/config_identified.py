"""What the bench measured: a rig configuration's identified values, each with its 95 % interval and source.

``pendulab identify swing|ramp|step`` print a section to paste into the rig's TOML; besides the
rig's nominal keys (``[friction] b``, ``[motor] Tf`` ...) it holds one ``[identified.<key>]`` table
per value the recording told, with its interval and where it came from::

    [identified.b]
    value = 0.00502
    ci95 = [0.00489, 0.00515]     # N m s/rad
    source = "pendulab identify swing swing.csv"

The keys (:data:`IDENTIFIED_KEYS`): ``b`` and ``I_cm`` (the swing), ``Tf``, ``c``,
``threshold_pos_v``, ``threshold_neg_v`` (the ramp or the step). ``pendulab balance`` draws the
hinge damping within ``b``'s interval and the dead zone's level within ``Tf``'s (the thresholds'
when Tf was not given); the report and ``config show`` list each with its interval and source.

A value whose interval does not hold the rig's nominal key (``[friction] b`` outside
``[identified.b]``) reads, with a note: the design's nominal is then not what was measured.

Examples
--------
>>> from pendulab.cosim.config import config_from_toml
>>> cfg = config_from_toml('[identified.b]\\nvalue = 0.005\\nci95 = [0.0048, 0.0052]\\nsource = "swing.csv"\\n')
>>> cfg.identified["b"].interval, cfg.notes[0].split(":")[1].strip()[:27]
((0.0048, 0.0052), "[identified] b's 95 % inter")
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

from pendulab.circuits.tomltext import comment_text, toml_string
from pendulab.cosim.config_keys import ConfigError, shown_key

__all__ = ["Identified", "IDENTIFIED_KEYS", "identified_from_tables", "identified_toml", "nominal_notes",
           "read_identified"]

#: key -> (unit, the rig key it is the interval of or None, sign: +1 positive, -1 negative, 0 either)
IDENTIFIED_KEYS: Mapping[str, tuple] = {
    "b": ("N m s/rad", "friction.b", 1),
    "I_cm": ("kg m^2", "pendulum.I_cm", 0),
    "Tf": ("N m", "motor.Tf", 1),
    "c": ("N m s/rad", "motor.c", 0),
    "threshold_pos_v": ("V", None, 1),
    "threshold_neg_v": ("V", None, -1),
}
_FIELDS = ("value", "ci95", "source")


@dataclass(frozen=True)
class Identified:
    """One identified value: ``value`` and its 95 % interval ``low .. high`` (SI, :data:`IDENTIFIED_KEYS`'s
    unit), measured by ``source`` (the command and the recording)."""

    key: str
    value: float
    low: float
    high: float
    source: str

    def __post_init__(self):
        if self.key not in IDENTIFIED_KEYS:
            raise ConfigError(f"[identified] unknown key {shown_key(self.key)}; known keys: {', '.join(IDENTIFIED_KEYS)}")
        v, lo, hi = (float(x) for x in (self.value, self.low, self.high))
        if not all(math.isfinite(x) for x in (v, lo, hi)) or not lo <= v <= hi or not lo < hi:
            raise ConfigError(f"[identified.{self.key}] needs low <= value <= high with low < high, finite, got "
                              f"value = {self.value!r}, ci95 = [{self.low!r}, {self.high!r}]")
        sign = IDENTIFIED_KEYS[self.key][2]
        if (sign > 0 and lo <= 0) or (sign < 0 and hi >= 0):
            raise ConfigError(f"[identified.{self.key}] is {'positive' if sign > 0 else 'negative'}: its ci95 must "
                              f"lie {'above' if sign > 0 else 'below'} 0, got [{self.low!r}, {self.high!r}]")
        if not isinstance(self.source, str) or not self.source.strip() or len(self.source) > 500:
            raise ConfigError(f"[identified.{self.key}] source must be a non-empty string (what measured it, at most "
                              f"500 characters), got {self.source!r:.80}")
        object.__setattr__(self, "value", v)
        object.__setattr__(self, "low", lo)
        object.__setattr__(self, "high", hi)

    @property
    def unit(self) -> str:
        return IDENTIFIED_KEYS[self.key][0]

    @property
    def interval(self) -> tuple:
        return (self.low, self.high)

    def contains(self, x) -> bool:
        return self.low <= x <= self.high

    def to_dict(self) -> dict:
        return {"value": self.value, "ci95": [self.low, self.high], "source": self.source}

    def text(self) -> str:
        return f"{self.key} = {self.value:.4g} {self.unit} (95 % CI {self.low:.4g} .. {self.high:.4g}), from {self.source}"

    def toml(self) -> str:
        return identified_toml(self.key, self.value, self.low, self.high, self.source)


def identified_toml(key: str, value: float, low: float, high: float, source: str) -> str:
    """The ``[identified.<key>]`` table for one value (what the identify commands print to paste)."""
    unit = IDENTIFIED_KEYS[key][0]
    v, lo, hi = (float(x) for x in (value, low, high))
    short = [float(f"{x:.6g}") for x in (v, lo, hi)]
    if short[0] >= short[1] and short[0] <= short[2] and short[1] < short[2]:   # six digits keep the order
        v, lo, hi = short
    return (f"[identified.{key}]\nvalue = {v!r}\nci95 = [{lo!r}, {hi!r}]  # {unit}, 95 %\n"
            f"source = {toml_string(source)}\n")


def identified_from_tables(data, where: str) -> dict:
    """``{key: Identified}`` from a file's ``[identified]`` table (each key a table of value, ci95, source)."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: [identified] must hold one table per identified value ({', '.join(IDENTIFIED_KEYS)}), "
                          f"got {data!r:.80}")
    out = {}
    for key, table in data.items():
        if key not in IDENTIFIED_KEYS:
            raise ConfigError(f"{where}: unknown key [identified] {shown_key(key)}; known keys: {', '.join(IDENTIFIED_KEYS)}")
        if not isinstance(table, Mapping):
            raise ConfigError(f"{where}: [identified.{key}] must be a table of value, ci95 = [lo, hi] and source, "
                              f"got {table!r:.80}")
        for k in table:
            if k not in _FIELDS:
                raise ConfigError(f"{where}: unknown key [identified.{key}] {shown_key(k)}; known keys: {', '.join(_FIELDS)}")
        missing = [k for k in _FIELDS if k not in table]
        if missing:
            raise ConfigError(f"{where}: [identified.{key}] needs {', '.join(missing)} (value, ci95 = [lo, hi], source)")
        ci = table["ci95"]
        nums = [table["value"]] + (list(ci) if isinstance(ci, list) else [])
        if not isinstance(ci, list) or len(ci) != 2 or any(isinstance(x, bool) or not isinstance(x, (int, float))
                                                            or abs(x) > 1e24 for x in nums):
            raise ConfigError(f"{where}: [identified.{key}] value must be a number and ci95 two numbers [lo, hi], got "
                              f"value = {table['value']!r:.40}, ci95 = {ci!r:.60}")
        try:
            out[key] = Identified(key, table["value"], ci[0], ci[1], table["source"])
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
    return out


def nominal_notes(identified: Mapping, rig) -> list[str]:
    """One line for each identified value whose interval does not hold the rig's nominal key."""
    notes = []
    for key, ident in identified.items():
        rig_key = IDENTIFIED_KEYS[key][1]
        if rig_key is None:
            continue
        nominal = getattr(rig, rig_key.split(".")[1])
        if not ident.contains(nominal):
            notes.append(f"[identified] {key}'s 95 % interval {ident.low:.4g} .. {ident.high:.4g} {ident.unit} does not "
                         f"hold [{rig_key.replace('.', '] ')} = {nominal:.4g}: the design's nominal is not what "
                         f"{comment_text(ident.source)} measured; paste its value")
    return notes


def read_identified(data, where: str, rig) -> tuple[dict, tuple]:
    """A file's ``[identified]``: ``({key: Identified}, notes)``, the notes where a nominal key of ``rig``
    lies outside its identified interval."""
    identified = identified_from_tables(data, where)
    return identified, tuple(f"{where}: {n}" for n in nominal_notes(identified, rig))
