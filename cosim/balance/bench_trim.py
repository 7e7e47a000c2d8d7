"""Scoring as the bench trims: the nulled blocks at the residual a real trim leaves, the rest untrimmed.

The design's trim handout (``pendulab balance --out``'s ``trim.md``, ``pendulab trim``) zeroes the
bridge with R8 with the pendulum locked upright, then nulls the summer's output with its op-amp's
offset-null pot: that null takes out, at the summer's output, everything that reaches it at the
bench's temperature, the bridge's, the differentiator's and the summer's own offsets and bias
currents alike. A part without a null range (the TL081 here: its null pins have no range in the
datasheet) has no null step, and then only the bridge is zeroed.

What a real trim leaves (:func:`servo_offset_v`):

* the null's resolution: the bench stops when the meter reads zero and the next hand-step of the
  trimmer would move it past zero, so the reading left is within +/- half the larger of one meter
  count and one hand-step at the test point (:func:`null_residual_v`, the rule of
  :mod:`pendulab.cosim.studies.trim_residual`'s bench: a 25-turn null trimmer sets to 0.05 % of its
  travel, a 3.5-digit DMM reads 0.1 mV a count); drawn uniform within it per sample;
* what the null cannot reach: an error at the summer's output beyond the null's range (the
  part's V_os adjustment times the summer's noise gain) is left as the excess;
* the drift: the rig runs within +/-10 deg C of the temperature it was trimmed at (drawn uniform
  per sample), and each op-amp's V_os moves by its temperature coefficient (drawn normal about
  zero with the datasheet's typical figure as its spread, :data:`TCVOS_V_PER_C`); bias currents'
  drift is left out (a 741's I_b through the summer's 10 kOhm inputs moves less than its V_os).

The blocks the handout does not null (the range limit's comparators, and the integrator, whose
errors enter its own input) are scored untrimmed, with their drawn errors.
"""
from __future__ import annotations

import math

import numpy as np

from pendulab.cosim.studies.trim_residual import DMM_3_5, MULTI_TURN
from pendulab.cosim.studies.trim_residual import null_residual_v as _handout_null_residual_v

__all__ = ["TCVOS_V_PER_C", "TRIM_DRIFT_C", "NULL_TRIMMER_SETTABLE", "METER_COUNT_V", "nulled_blocks",
           "null_residual_v", "draw_trim", "servo_offset_v", "trimmed_errors", "describe"]

#: typical input offset voltage drift [V/deg C]: LM741 (SNOSC25C: 15 uV/C, the LM741A's average
#: drift, the only 741 figure given), TL081C (SLOS081 alpha_VIO: 18 uV/C), OP07C (0.5 uV/C typ)
TCVOS_V_PER_C = {"ua741": 15e-6, "ua741_max": 15e-6, "tl081": 18e-6, "op07": 0.5e-6}
#: the rig's temperature within +/- this of the trim's [deg C]
TRIM_DRIFT_C = 10.0
#: one hand-step of the null trimmer [fraction of its travel] and one meter count [V]: the bench
#: the trim handout assumes (cosim/studies/trim_residual.py), so the scoring and the handout agree
NULL_TRIMMER_SETTABLE = MULTI_TURN.settable
METER_COUNT_V = DMM_3_5.count_v
#: the blocks whose errors reach the summer's output, which its null takes out
_NULL_REACHES = ("bridge", "differentiator", "summer")


def _adjust_v(part: str) -> float:
    from pendulab.circuits.opamps import datasheet_part

    return float(getattr(datasheet_part(part), "vos_adjust_v", 0.0) or 0.0)


def nulled_blocks(part: str) -> tuple:
    """The blocks the handout's trim takes out with op-amps ``part``: the bridge (R8), and with a
    null range the differentiator and the summer too (the summer's null)."""
    return _NULL_REACHES if _adjust_v(part) > 0 else ("bridge",)


def null_residual_v(step_v: float, count_v: float = METER_COUNT_V) -> float:
    """The half-width [V] of the reading a null is left at, the handout's rule
    (:func:`pendulab.cosim.studies.trim_residual.null_residual_v`) with this bench's meter count."""
    return _handout_null_residual_v(step_v, count_v)


def draw_trim(part: str, seed: int, index: int, rows) -> tuple:
    """Sample ``index``'s trim: (temperature offset [deg C], the null's reading as a fraction of its
    half-width, ((block, instance, V_os drift [V/deg C]), ...)), from
    ``SeedSequence(seed, spawn_key=(index, 2))`` (apart from the sample's other draws)."""
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(int(index), 2)))
    dt = float(rng.uniform(-TRIM_DRIFT_C, TRIM_DRIFT_C))
    frac = float(rng.uniform(-1.0, 1.0))
    tc = TCVOS_V_PER_C.get(part, 15e-6)
    return (dt, frac, tuple((b, i, float(rng.normal(0.0, tc))) for b, i, _ in rows))


def _coefs(offset_map) -> dict:
    return {(b, i): c for b, i, c in offset_map.rows}


def _null_reach(offset_map, part):
    """(the summer's V_os coefficient at the servo input, the null's reach there [V], its residual's
    half-width [V])."""
    c = _coefs(offset_map).get(("summer", "Xop"), (0.0, 0.0, 0.0))[0]
    adj = _adjust_v(part)
    step = abs(c) * 2 * adj * NULL_TRIMMER_SETTABLE   # one hand-step of the pot across the whole range
    return c, abs(c) * adj, null_residual_v(step)


def servo_offset_v(offset_map, errors, trim, part: str) -> float:
    """The servo-input offset [V] a sample's op-amp ``errors`` leave after the bench's trim ``trim``
    (:func:`draw_trim`), through ``offset_map``'s coefficients (module docstring)."""
    coef = _coefs(offset_map)
    nulled = nulled_blocks(part)
    left = 0.0
    at_null = 0.0
    for b, i, e in errors:
        c = coef.get((b, i))
        if c is None:
            continue
        v = c[0] * e.vos_v + c[1] * e.ib_a + c[2] * e.ios_a
        if b in nulled:
            if b != "bridge":      # the bridge's own is zeroed by R8 before the null
                at_null += v
        else:
            left += v
    dt, frac, tcs = trim if trim else (0.0, 0.0, ())
    if "summer" in nulled:
        _, reach, half = _null_reach(offset_map, part)
        left += math.copysign(max(0.0, abs(at_null) - reach), at_null) + frac * half
    for b, i, tc in tcs:
        if b in nulled and (b, i) in coef:
            left += coef[(b, i)][0] * tc * dt
    return float(left)


def trimmed_errors(offset_map, errors, trim, part: str) -> tuple:
    """The same trim as each op-amp's own errors (the ``spice`` fidelity's rows): a nulled block's
    errors become its drift's V_os, and the summer's carries the null's residual and excess referred
    to its input, so that ``offset_map`` maps them to :func:`servo_offset_v`'s offset."""
    from pendulab.circuits.opamps import OpAmpErrors

    coef = _coefs(offset_map)
    nulled = nulled_blocks(part)
    dt, frac, tcs = trim if trim else (0.0, 0.0, ())
    drift = {(b, i): tc * dt for b, i, tc in tcs}
    extra = 0.0
    if "summer" in nulled:
        c, reach, half = _null_reach(offset_map, part)
        at_null = sum(coef[(b, i)][0] * e.vos_v + coef[(b, i)][1] * e.ib_a + coef[(b, i)][2] * e.ios_a
                      for b, i, e in errors if b in nulled and b != "bridge" and (b, i) in coef)
        extra = (math.copysign(max(0.0, abs(at_null) - reach), at_null) + frac * half) / c if c else 0.0
    out = []
    for b, i, e in errors:
        if b in nulled:
            v = drift.get((b, i), 0.0) + (extra if (b, i) == ("summer", "Xop") else 0.0)
            out.append((b, i, OpAmpErrors(v, 0.0, 0.0)))
        else:
            out.append((b, i, e))
    return tuple(out)


def describe(part: str) -> str:
    """Which blocks the scores take as nulled, and with what."""
    n = nulled_blocks(part)
    if "summer" in n:
        how = ("the bridge zeroed by R8 and the summer's output nulled by its offset-null pot (the handout's null "
               "step, which takes the bridge's, differentiator's and summer's offsets with it), each left at the "
               f"null's resolution (a 25-turn trimmer, a 3.5-digit DMM), what lies beyond the null's range, and "
               f"+/-{TRIM_DRIFT_C:g} deg C of V_os drift ({1e6 * TCVOS_V_PER_C.get(part, 15e-6):g} uV/C typical)")
    else:
        how = (f"the bridge zeroed by R8 (with +/-{TRIM_DRIFT_C:g} deg C of its V_os drift); the {part} has no null "
               "range, so the differentiator's and summer's offsets are scored untrimmed")
    return how + "; the range limit's comparators and the integrator untrimmed"
