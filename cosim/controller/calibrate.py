"""Calibrate the system gains to the circuits as measured, not as the thesis assumed.

Appendix B.3 divides K by the *nominal* sensor gains: K_bp = 4.94 V / 340° (the unloaded pot,
eq. A.1), K_b = 9.8147, K_d = 0.0105 s. The bridge as built is loaded by its differential
amplifier, and its overall slope comes out about 6 % below K_bp·K_b. The loop is that sensitive:
with the α path exact, a β path 4 % low already puts a closed-loop pole in the right half plane.
:func:`calibrated_params` returns rig parameters whose K_bp, K_b and K_d are the measured ones,
so that K_sys (and the summer sized from it) restore the designed loop gains.
"""
from __future__ import annotations

import math
from collections.abc import Mapping

from pendulab.cosim.plant.params import RigParams

__all__ = ["calibrated_params"]


def _figure(ch, circuit: str, key: str) -> float:
    try:
        block = ch[circuit]
        value = block[key] if isinstance(block, Mapping) else block.figures[key]
    except (KeyError, TypeError, AttributeError):
        raise ValueError(f"the characteristics have no {circuit}.{key}; run `pendulab analyze`") from None
    try:
        v = float(value) if not isinstance(value, (bool, str)) else math.nan
    except (TypeError, ValueError, OverflowError):  # null, a list, an integer of 400 digits
        v = math.nan
    if not (math.isfinite(v) and 1e-24 <= v <= 1e24):
        raise ValueError(f"{circuit}.{key} must be a positive measured figure, got {value!r}")
    return v


def calibrated_params(params: RigParams, characteristics) -> RigParams:
    """``params`` with K_b, K_bp and K_d set from measured characteristics.

    Parameters
    ----------
    params : RigParams
    characteristics : mapping
        ``pendulab analyze --json``'s object (or ``pendulab.analysis.characteristics.measure_all()``'s).

    Returns
    -------
    RigParams
        K_b = the measured diff-amp gain [V/V], K_bp = measured bridge slope / K_b [V/rad],
        K_d = the fitted differentiator gain [s]; everything else unchanged.
    """
    slope = _figure(characteristics, "bridge", "gain_v_per_deg")
    kb = _figure(characteristics, "bridge", "diffamp_gain")
    kd = _figure(characteristics, "differentiator", "kd_s")
    return params.with_overrides(Kb=kb, Kbp=slope * 180.0 / math.pi / kb, Kd=kd)
