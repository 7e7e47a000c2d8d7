"""A sizing as the ``[circuits.<name>]`` section of a rig configuration (``pendulab size --toml``).

The section holds the targets (so that ``pendulab analyze --config`` judges the circuit against
them) and the sized parts (so that the circuit built is the one sized, whatever later sizing
code would pick). A configuration may hold this section alone: the rest is the thesis's rig.
"""
from __future__ import annotations

import math
from typing import Mapping

from pendulab.circuits.sizing.result import Sizing, is_wiper
from pendulab.circuits.sizing.summer import summer_fields
from pendulab.circuits.tomltext import toml_string

__all__ = ["sizing_section", "config_rows", "SECTION_OF"]

#: sizing kind -> the circuit whose section it writes
SECTION_OF = {
    "diffamp": "bridge",
    "bridge_balance": "bridge",
    "bridge_slope": "bridge",
    "differentiator": "differentiator",
    "summer": "summer",
    "deadzone": "deadzone",
    "range_reference": "range_limit",
}

#: the sizings that share a circuit write a sub-table each, so that their outputs concatenate into
#: one valid configuration (the reader merges them: pendulab.cosim.config_circuits.merge_sizer_tables)
_SUB_TABLE = {"diffamp": "diffamp", "bridge_balance": "balance", "bridge_slope": "slope"}


def _table(kind: str) -> str:
    return SECTION_OF[kind] + (f".{_SUB_TABLE[kind]}" if kind in _SUB_TABLE else "")


_BRIDGE_GIVEN = ("v_reg", "r_pot", "travel_deg", "R9", "R10", "R11", "R12")


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return toml_string(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    v = float(v)
    if not math.isfinite(v):
        raise ValueError(f"cannot write a non-finite number to TOML: {v!r}")
    return repr(v)


def _rows(s: Sizing, kwargs: Mapping) -> tuple[dict, dict]:
    """(targets, parts) as the configuration's keys of the circuit."""
    p, k = dict(s.parts), dict(kwargs)
    if s.kind == "diffamp":
        return {"gain": k.get("gain", s.targets["gain_v_per_v"])}, {n: p[n] for n in ("R9", "R10", "R11", "R12")}
    if s.kind == "bridge_balance":
        parts = {"R6": p["R6"], "R7": p["R7"], "R8": p["R8"], "R8_wiper": p["R8_wiper"]}
        parts.update({n: k[n] for n in _BRIDGE_GIVEN if k.get(n) is not None})
        return {"beta0_deg": s.targets["beta0_deg"]}, parts
    if s.kind == "bridge_slope":
        targets = {"slope_v_per_deg": s.targets["slope_v_per_deg"]}
        if k.get("beta0_deg"):
            targets["beta0_deg"] = k["beta0_deg"]
        parts = {n: k[n] for n in ("v_reg", "r_pot", "travel_deg") if k.get(n) is not None}
        parts.update(p)
        return targets, parts
    if s.kind == "differentiator":
        return ({n: s.targets[n] for n in ("kd_s", "w1_rad_s", "w2_rad_s")},
                {n: p[n] for n in ("R1", "C1", "R2", "C2")})
    if s.kind == "summer":
        gains = [s.targets[f"gain{i}_v_per_v"] for i in range(1, 5)]
        parts = summer_fields(p)
        return {"gains": gains}, parts
    if s.kind == "deadzone":
        # the compensator's x10 stage: the output offsets are a tenth of V_off (Appendix A.5)
        targets = {"offset_pos_v": s.targets["v_off_pos_v"] / 10, "offset_neg_v": s.targets["v_off_neg_v"] / 10}
        if k.get("vs_high") is not None and k["vs_high"] != 10.5:
            targets["vs_v"] = k["vs_high"]
        return targets, {n: p[n] for n in ("R3", "R4", "R5")}
    if s.kind == "range_reference":
        targets = {"angle_limit_deg": s.targets["trip_pos_deg"]}
        if k.get("pot_gain_v_per_rad") is not None:
            targets["pot_gain_v_per_rad"] = k["pot_gain_v_per_rad"]
        if k.get("amp_gain") not in (None, 10.0):
            targets["amp_gain"] = k["amp_gain"]
        return targets, {"Rref_top": p["Rtop"], "Rref_bot": p["Rbot"]}
    raise ValueError(f"no configuration section for sizing kind {s.kind!r}; known: {', '.join(SECTION_OF)}")


def config_rows(s: Sizing, kwargs: Mapping | None = None) -> tuple[str, dict, dict]:
    """``(table, targets, parts)``: what :func:`sizing_section` writes, as values (wipers rounded as written)."""
    targets, parts = _rows(s, kwargs or {})
    parts = {n: (round(v, 4) if is_wiper(n) else v) for n, v in parts.items()}
    return _table(s.kind), targets, parts


def sizing_section(s: Sizing, kwargs: Mapping | None = None) -> str:
    """The TOML text of ``s`` as ``[circuits.<name>]``: its targets, then its parts.

    Parameters
    ----------
    s : Sizing
        A calculator's result.
    kwargs : mapping, optional
        The keyword arguments the calculator was called with (the parts it was given, such as
        the bridge's ``r_pot``, are written too).

    Examples
    --------
    >>> from pendulab.circuits.sizing import size_differentiator
    >>> print(sizing_section(size_differentiator(0.02, 50.0)).splitlines()[1])
    [circuits.differentiator]
    """
    table, targets, parts = config_rows(s, kwargs)
    worst = f"{100 * s.worst_error:.3g} %"
    lines = [f"# pendulab size {s.kind.replace('_', '-')}: worst error {worst}; paste into a rig configuration "
             "(the rest is the thesis's rig)",
             f"[circuits.{table}]", "# targets (what 'pendulab analyze --config' judges it against)"]
    if s.kind == "summer":
        # a controller is its parts: the gains it was sized for are a comment (the parts below are
        # what every command runs, on whatever rig the configuration describes)
        lines[-1] = "# sized for (not read: the parts below are the controller)"
        lines += [f"# {n} = {_value(v)}" for n, v in targets.items()]
    else:
        lines += [f"{n} = {_value(v)}" for n, v in targets.items()]
    lines.append("# parts, as sized")
    # a wiper is set to 4 decimals (0.1 ohm on a 1 kOhm pot), as the sizing's table shows it
    lines += [f"{n} = {_value(v)}" for n, v in parts.items()]
    return "\n".join(lines) + "\n"
