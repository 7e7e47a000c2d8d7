"""The ``[circuits.<name>]`` tables of a rig configuration: the keys each circuit takes, their
checks, and the design a table builds (:func:`build_circuit`). See :mod:`pendulab.cosim.config`."""
from __future__ import annotations

import dataclasses
import functools
import inspect
from types import MappingProxyType
from typing import Any, Mapping

from pendulab.cosim.config_keys import ConfigError, shown_key

__all__ = ["circuit_keys", "circuit_switches", "build_circuit", "merge_sizer_tables", "summer_parts", "SIZER_TABLES"]

#: the summer's parts that set its gains: given any of them, the table is the circuit on the board
#: (the controller), not a sizing target (``Rf`` or a pot alone still sizes the rest for the design)
SUMMER_GAIN_PARTS = tuple(f"{p}{i}" for p in ("R", "w") for i in range(1, 5))

#: circuit -> the sub-tables its sizers write (``size diffamp --toml`` writes ``[circuits.bridge.diffamp]``):
#: several sizings of one circuit concatenate into one valid file, merged here
SIZER_TABLES = {"bridge": ("diffamp", "balance", "slope")}


def _catalog():
    from pendulab.circuits import catalog

    return catalog


def _classes() -> dict:
    """Every circuit a configuration may give: the thesis's chain and the controller stages (an integrator)."""
    c = _catalog()
    return {**c.CIRCUITS, **c.CONTROLLER_STAGES}


def _ctor(cls):
    for name in ("from_targets", "from_gains"):
        if hasattr(cls, name):
            return getattr(cls, name)
    return None


@functools.lru_cache(maxsize=None)
def circuit_keys(name: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """``(targets, parts)``: the keys ``[circuits.<name>]`` accepts.

    Examples
    --------
    >>> circuit_keys("differentiator")[0]
    ('kd_s', 'w1_rad_s', 'w2_rad_s', 'r_series', 'c_series')
    """
    cls = _classes()[name]
    targets = ()
    ctor = _ctor(cls)
    if ctor is not None:
        targets = tuple(p.name for p in inspect.signature(ctor).parameters.values()
                        if p.kind is p.POSITIONAL_OR_KEYWORD and p.name not in ("cls", "self"))
    parts = tuple(f.name for f in dataclasses.fields(cls) if f.metadata.get("unit"))
    return targets, parts


@functools.lru_cache(maxsize=None)
def circuit_switches(name: str) -> tuple[str, ...]:
    """The boolean options of circuit ``name`` (e.g. the bridge's ``buffered``) a config may set."""
    cls = _classes()[name]
    return tuple(f.name for f in dataclasses.fields(cls) if f.type in (bool, "bool"))


def _plain_value(v):
    """A TOML value as an immutable plain value (lists to tuples)."""
    if isinstance(v, list):
        return tuple(_plain_value(x) for x in v)
    return v


def _check_circuit_table(name: str, table, where) -> Mapping[str, Any]:
    if name not in _classes():
        raise ConfigError(f"{where}: unknown circuit [circuits.{name}]; known circuits: "
                          f"{', '.join(_classes())}")
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: [circuits.{name}] must be a table of targets and parts, got {table!r}")
    table = dict(table)
    targets, parts = circuit_keys(name)
    switches = circuit_switches(name)
    known = targets + parts + switches + ("opamp",)
    for key, value in table.items():
        if key not in known:
            raise ConfigError(f"{where}: unknown key [circuits.{name}] {shown_key(key)}; known keys: {', '.join(known)}")
        if key == "opamp":
            from pendulab.circuits.opamps import ALIASES, opamp_names

            if not isinstance(value, str) or (value not in opamp_names() and value not in ALIASES):
                raise ConfigError(f"{where}: [circuits.{name}] opamp must be one of "
                                  f"{', '.join(opamp_names())}, got {value!r}")
        elif key in parts:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f"{where}: [circuits.{name}] {key} must be a number in SI units, got {value!r}")
        elif key in switches and not isinstance(value, bool):
            raise ConfigError(f"{where}: [circuits.{name}] {key} must be true or false, got {value!r}")
        elif key in targets:
            _check_target(where, name, key, value)
    return MappingProxyType({k: _plain_value(v) for k, v in table.items()})


def _check_target(where, circuit: str, key: str, value):
    """A sizing target of the type its calculator's default has (a number, a word, a list of numbers)."""
    from pendulab.circuits.validation import like_default

    default = inspect.signature(_ctor(_classes()[circuit])).parameters[key].default
    problem = like_default(key, value, default)
    if problem:
        raise ConfigError(f"{where}: [circuits.{circuit}] {problem}")


def build_circuit(name: str, overrides: Mapping[str, Any] | None = None, summer_gains=None):
    """The design of circuit ``name`` with a configuration's ``overrides`` applied.

    Parameters
    ----------
    name : str
        A circuit of :data:`pendulab.circuits.catalog.CIRCUITS`.
    overrides : mapping, optional
        Targets, parts and ``opamp`` (see the module docstring).
    summer_gains : sequence of 4 floats, optional
        The summer's target gains [V/V] when ``overrides`` gives none.
    """
    catalog = _catalog()
    from pendulab.circuits.bridge import Bridge
    from pendulab.circuits.opamps import opamp_from_name

    overrides = dict(overrides or {})
    targets_keys, part_keys = circuit_keys(name)
    cls = _classes()[name]
    targets = {k: (list(v) if isinstance(v, tuple) else v) for k, v in overrides.items() if k in targets_keys}
    parts = {k: v for k, v in overrides.items() if k in part_keys or k in circuit_switches(name)}
    kw = {"opamp": opamp_from_name(overrides["opamp"])} if "opamp" in overrides else {}
    if name == "summer" and "gains" not in targets and summer_gains is not None:
        targets["gains"] = tuple(float(g) for g in summer_gains)
    if "gains" in targets:
        if not isinstance(targets["gains"], (list, tuple)):
            raise ValueError(f"gains must be a list of 4 gains in V/V (alpha, alpha_dot, beta, beta_dot), "
                             f"got {targets['gains']!r}")
        targets["gains"] = tuple(targets["gains"])
    if cls is Bridge and not targets:
        design = Bridge(**kw).balanced()
    elif name == "summer" and any(k in SUMMER_GAIN_PARTS for k in parts) and "gains" not in overrides:
        design = cls(**kw)  # the parts on the board: nothing is sized (the rest are the thesis's)
    elif targets or kw:
        design = _ctor(cls)(**targets, **kw)
    else:
        design = catalog.default_design(name)
    if parts:
        design = design.replace(**parts)
        if cls is Bridge and "R8_wiper" not in parts:
            design = design.balanced()
    return design


def merge_sizer_tables(name: str, table: Mapping, where, notes: list | None = None) -> dict:
    """``[circuits.<name>]`` with its sizers' sub-tables (:data:`SIZER_TABLES`) merged into it.

    A key that two of them (or the table itself) give with different values takes the later one
    in the file (the sizing pasted last), and ``notes`` gets one line naming both: any sizers'
    ``--toml`` concatenated is a valid configuration, and no choice is silent.
    """
    out: dict = {}
    origin: dict = {}
    subs = {k: v for k, v in table.items() if isinstance(v, Mapping)}
    allowed = SIZER_TABLES.get(name, ())
    for sub in subs:
        if sub not in allowed:
            known = ", ".join(f"[circuits.{name}.{a}]" for a in allowed) or "none"
            raise ConfigError(f"{where}: unknown table [circuits.{name}.{sub}]; the sizers' tables of "
                              f"{name}: {known}")
    rows = [(f"[circuits.{name}.{k}]" if k in subs else f"[circuits.{name}]", k, v) for k, v in table.items()]
    flat = []
    for place, k, v in rows:  # in the file's order (tomllib keeps it)
        flat += [(place, kk, vv) for kk, vv in v.items()] if k in subs else [(place, k, v)]
    for place, k, v in flat:
        if isinstance(v, Mapping):
            raise ConfigError(f"{where}: {place} {k} must be a value, not a table")
        if k in out and out[k] != v and notes is not None:
            notes.append(f"{origin[k]} {k} = {out[k]!r} and {place} {k} = {v!r}: two sizings of the same "
                         f"part; the later one, {place}, is used")
        out[k] = v
        origin[k] = place
    return out


def summer_parts(summer) -> dict:
    """The parts a lab builds of ``summer`` as ``[circuits.summer]`` keys (wipers to 4 decimals, as
    set with a multimeter; the unity inverters' switches only where used)."""
    keys = ["Rf"] + [f"{p}{i}" for i in range(1, 5) for p in ("R", "P", "w")]
    out = {k: (round(float(getattr(summer, k)), 4) if k.startswith("w") else float(getattr(summer, k))) for k in keys}
    out.update({f"invert{i}": True for i in range(1, 5) if getattr(summer, f"invert{i}")})
    if any(getattr(summer, f"invert{i}") for i in range(1, 5)):
        out["R_inv"] = float(summer.R_inv)
    return out
