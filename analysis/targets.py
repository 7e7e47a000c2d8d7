"""Each circuit judged against its own targets: the rows of ``pendulab analyze``.

A circuit's targets come, in this order, from

1. the rig configuration's target keys of ``[circuits.<name>]`` (``kd_s`` for the
   differentiator, ``slope_v_per_deg``/``gain``/``beta0_deg`` for the bridge,
   ``angle_limit_deg`` for the range limit, ``offset_pos_v``/``offset_neg_v`` for the dead zone);
2. else the design's own figures, computed from its parts (``R2*C1`` for K_d, the loaded
   bridge's slope, the divider's V_off, ...),

never silently from the thesis. Where the design is the thesis's own (the default design of the
catalog), each row also carries the thesis's figure (``thesis``) and its source, so the thesis
comparison stays in view for the thesis's rig.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

from pendulab.circuits.differentiator import THESIS_KD_S, THESIS_W1_RAD_S, THESIS_W2_RAD_S

__all__ = ["Comparison", "THESIS_REFERENCES", "judge", "is_thesis_design"]


@dataclass(frozen=True)
class Comparison:
    """One measured figure beside its target.

    Parameters
    ----------
    quantity, unit : str
    target : float
        What the circuit should give [unit].
    measured : float
        What ngspice gave [unit].
    tolerance : float
        Allowed error: a fraction of the target (``tolerance_kind="rel"``) or in ``unit`` (``"abs"``).
    source : str
        Where the target comes from (``config [circuits.differentiator] kd_s``, ``design: R2*C1``,
        ``thesis, Table 4.3``).
    thesis_measured : float or None
        The thesis's own measurement, where it gives one (the diff amp's 9.8147).
    thesis : float or None
        The thesis's figure, when the design is the thesis's.
    thesis_source : str
    """

    quantity: str
    unit: str
    target: float
    measured: float
    tolerance: float
    tolerance_kind: str = "rel"   # "rel" (fraction of target) or "abs" (in ``unit``)
    source: str = ""
    thesis_measured: float | None = None
    thesis: float | None = None
    thesis_source: str = ""

    @property
    def error(self) -> float:
        return self.measured - self.target

    @property
    def error_pct(self) -> float:
        return 100.0 * self.error / abs(self.target) if self.target else float("nan")

    @property
    def limit(self) -> float:
        """The allowed |error| [unit]."""
        return self.tolerance * abs(self.target) if self.tolerance_kind == "rel" else self.tolerance

    @property
    def ok(self) -> bool:
        return bool(math.isfinite(self.measured) and abs(self.error) <= self.limit)

    def to_dict(self) -> dict:
        return {"quantity": self.quantity, "unit": self.unit, "target": self.target,
                "thesis_measured": self.thesis_measured, "measured": self.measured,
                "error": self.error, "error_pct": self.error_pct, "tolerance": self.tolerance,
                "tolerance_kind": self.tolerance_kind, "ok": self.ok, "source": self.source,
                "thesis": self.thesis, "thesis_source": self.thesis_source}


#: quantity -> (thesis figure, thesis measurement or None, source)
THESIS_REFERENCES = {
    "diffamp_gain": (9.81, 9.8147, "eq. (A.2); measured 9.8147, Figure A-4"),
    "bridge_gain_v_per_deg": (0.014529 * 9.81, 0.014529 * 9.8147, "K_bp * K_b, eq. (A.1), Table 4.3"),
    "kd_s": (THESIS_KD_S, None, "R2*C1, Table 4.3"),
    "w1_rad_s": (THESIS_W1_RAD_S, None, "1/(R1*C1), Appendix A.4"),
    "w2_rad_s": (THESIS_W2_RAD_S, None, "1/(R2*C2), Appendix A.4"),
    "offset_pos_v": (0.12, None, "dead zone, +alpha direction, Appendix A.5"),
    "offset_neg_v": (-0.08, None, "dead zone, -alpha direction, Appendix A.5"),
    "trip_pos_deg": (45.0, None, "Appendix A.1, section 5.1"),
    "trip_neg_deg": (-45.0, None, "Appendix A.1, section 5.1"),
}


def is_thesis_design(name: str, design) -> bool:
    """True if ``design`` is the catalog's default (the thesis's) design of circuit ``name``."""
    from pendulab.circuits import catalog

    try:
        return design == catalog.default_design(name)
    except ValueError:
        return False


class _Rows:
    """Builds one circuit's rows: config target if given, else the design's own figure."""

    def __init__(self, name, design, figures, targets):
        self.name, self.figures, self.targets = name, figures, dict(targets or {})
        self.thesis = is_thesis_design(name, design)
        self.rows = []

    def add(self, quantity, unit, tol, kind, own, own_source, key=None, scale=1.0, measured=None):
        """A row: ``targets[key] * scale`` from the config if given, else ``own`` (the design's)."""
        if key is not None and key in self.targets:
            target = float(self.targets[key]) * scale
            source = f"config [circuits.{self.name}] {key}"
        else:
            target, source = float(own), f"design: {own_source}"
        ref = THESIS_REFERENCES.get(quantity)
        value = self.figures.get(quantity) if measured is None else measured
        value = float("nan") if value is None else float(value)
        self.rows.append(Comparison(
            quantity, unit, target, value, tol, kind, source,
            thesis_measured=ref[1] if (ref and self.thesis) else None,
            thesis=ref[0] if (ref and self.thesis) else None,
            thesis_source=ref[2] if (ref and self.thesis) else ""))


def judge(name: str, design, figures: Mapping, targets: Mapping | None = None) -> tuple:
    """The comparison rows of circuit ``name``'s measured ``figures``.

    Parameters
    ----------
    name : str
        A circuit of :data:`pendulab.circuits.catalog.CIRCUITS`.
    design
        The design that was measured (its own figures are the default targets).
    figures : mapping
        The measured figures (:attr:`pendulab.analysis.characteristics.Characteristic.figures`).
    targets : mapping, optional
        The configuration's target keys for this circuit (``RigConfig.circuit_targets()[name]``).

    Returns
    -------
    tuple of Comparison
    """
    r = _Rows(name, design, figures, targets)
    if name == "bridge":
        r.add("diffamp_gain", "V/V", 0.005, "rel", design.diffamp_gain, "R11/R10", key="gain")
        # the loaded slope; ngspice's 741 and the fit over the linear range differ by ~0.3 %
        r.add("bridge_gain_v_per_deg", "V/deg", 0.02, "rel", design.slope_v_per_deg,
              "slope of the loaded bridge (ideal op-amp)", key="slope_v_per_deg",
              measured=figures.get("gain_v_per_deg"))
        if "beta0_deg" in r.targets:
            r.add("zero_deg", "deg", 0.5, "abs", 0.0, "", key="beta0_deg")
        else:
            own = design.output_v(0.0)
            r.add("offset_v", "V", 0.005, "abs", 0.0 if abs(own) < 1e-9 else own,
                  "output at beta = 0 (R8 zeroes it)")
    elif name == "differentiator":
        r.add("kd_s", "s", 0.02, "rel", design.kd_s, "R2*C1", key="kd_s")
        r.add("w1_rad_s", "rad/s", 0.02, "rel", design.w1_rad_s, "1/(R1*C1)", key="w1_rad_s")
        r.add("w2_rad_s", "rad/s", 0.02, "rel", design.w2_rad_s, "1/(R2*C2)", key="w2_rad_s")
    elif name == "summer":
        gains = figures.get("gains") or [float("nan")] * 4
        wanted = r.targets.get("gains")
        for i, q in enumerate(("alpha", "alpha_dot", "beta", "beta_dot")):
            own = design.gains[i]
            if wanted is not None:
                r.targets[f"gain_{q}"] = wanted[i]
            r.add(f"gain_{q}", "V/V", 0.02, "rel", own, "the gains its parts give (section 4.3.3)",
                  key=f"gain_{q}", measured=gains[i])
    elif name == "range_limit":
        r.add("trip_pos_deg", "deg", 2.0, "abs", design.design_limit_deg, "V_ref / (amp gain x pot gain)",
              key="angle_limit_deg")
        r.add("trip_neg_deg", "deg", 2.0, "abs", -design.design_limit_deg, "-V_ref / (amp gain x pot gain)",
              key="angle_limit_deg", scale=-1.0)
    elif name == "deadzone":
        gain = design.Rf3 / design.R_in
        vs = float(r.targets.get("vs_v", 10.5))
        r.add("offset_pos_v", "V", 0.010, "abs", design.v_off(vs) / gain, "V_off(+V_s) / 10", key="offset_pos_v")
        r.add("offset_neg_v", "V", 0.010, "abs", design.v_off(-vs) / gain, "V_off(-V_s) / 10", key="offset_neg_v")
        r.add("slope_pos", "V/V", 0.01, "rel", 1.0, "unity slope (Appendix A.5)")
        r.add("slope_neg", "V/V", 0.01, "rel", 1.0, "unity slope (Appendix A.5)")
        r.add("saturation_pos_v_in", "V", 0.1, "rel", 1.0, "x10 stage saturates near 1 V (footnote to A.5)")
    elif name == "position_controller":
        gp, gd = design.gains
        r.add("gp", "V/V", 0.02, "rel", -gp, "-Rf/R1", measured=figures.get("gp_v_per_v"))
        r.add("gd", "V/V", 0.02, "rel", -gd, "-Rf/R2", measured=figures.get("gd_v_per_v"))
    return tuple(r.rows)
