"""The analog chain as ngspice measured it: the blocks of ``pendulab analyze --json`` as a model.

:class:`MeasuredChain` reads the characteristics that :mod:`pendulab.analysis.characteristics` measured
(the JSON of ``pendulab analyze --json``, a file of it, or a fresh measurement) and keeps, per
block, what the closed loop needs:

* **bridge and diff amp** (Appendix A.3): the static map beta [deg] -> V, sampled (its slope is
  about 6 % below the thesis's K_bp K_b = 0.1426 V/deg: the diff amp loads the pot's wiper;
  the loop carries that);
* **differentiator** (Appendix A.4, eq. A.3): the fitted H(s) = -K_d s / ((s/w1 + 1)(s/w2 + 1)),
  a two-state filter on the bridge's output;
* **summer** (section 4.3.3): the four measured gains, as ratios to the gains the summer was
  sized for, so that they carry over to the gains of any design (the bandwidth, ~100 kHz, is
  far above the loop and is not modelled);
* **dead-zone compensator** (Appendix A.5): the static map V -> V, sampled;
* **range limit** (Appendix A.1): trip and release angles, as voltages of the range limit's own
  pot gain, and the divider gain of its series resistor into the servo input when enabled
  (``enabled_gain_v_per_v``: 0.995 with the current parts).

Sign of the beta_dot channel
----------------------------
The differentiator inverts (gain -K_d); the summer's gain for beta_dot is -K_sys[3] < 0
(Appendix B.3 assumes a *positive* beta_dot voltage, K_bp K_b K_d beta_dot). The inversion
must be undone between the two: ``pendulab.circuits.chain.Chain.default`` routes the summer's input 4
through a unity inverter (``invert4``). :meth:`MeasuredChain.servo_gains` models that connection
by default (``as_wired=False``); ``as_wired=True`` is the chain without the inverter (as first
wired), with which the thesis's design is unstable (poles at +5.97 and +0.135 1/s).

Calibration
-----------
K_sys divides K by the nominal sensor gains (Appendix B.3). The bridge reads about 6 % low, and
the thesis's design is so close to losing its slow mode (the base held off-centre by the
pendulum's reaction needs K_alpha - K_beta just below (M + m) g R) that the uncalibrated chain
drifts to the range limit. :func:`pendulab.cosim.controller.calibrate.calibrated_params` puts the measured K_bp K_b
and K_d into the rig, so that K_sys restores the designed loop gains.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from pendulab.cosim.plant.params import THESIS_RIG, RigParams

__all__ = ["MeasuredChain", "load_characteristics", "measured_characteristics", "CHAIN_BLOCKS"]

#: the circuits the measured loop reads
CHAIN_BLOCKS = ("bridge", "differentiator", "summer", "range_limit", "deadzone")

# The summer gains the analysis bench is sized for, when its JSON lacks the comparison rows:
# -K_sys of the thesis design.
from pendulab.circuits.summer import THESIS_GAINS as _THESIS_SUMMER_GAINS  # noqa: E402


def measured_characteristics(designs: Mapping | None = None) -> dict:
    """Measure the chain's circuits in ngspice now, as the analyze JSON dict.

    Parameters
    ----------
    designs : mapping, optional
        Circuit name -> design (a rig configuration's ``circuit_designs()``); the thesis's
        design for any block not given. Each distinct design is measured once per process
        (:mod:`pendulab.analysis.cache`, keyed by a hash of its netlist).
    """
    from pendulab.analysis.characteristics import analyze_to_dict, measure_all
    from pendulab.analysis.jsonio import to_jsonable

    designs = dict(designs or {})
    data = to_jsonable(analyze_to_dict(measure_all(list(CHAIN_BLOCKS), designs=designs)))
    data["source"] = describe_designs(designs)
    return data


def describe_designs(designs: Mapping | None) -> str:
    """``"measured now: bridge 1a2b3c4d, ..."``: which designs (by netlist hash) were measured."""
    from pendulab.analysis.cache import design_key
    from pendulab.circuits import catalog

    designs = designs or {}
    keys = []
    for name in CHAIN_BLOCKS:
        d = designs.get(name)
        own = d is not None and d != catalog.default_design(name)
        keys.append(f"{name} {design_key(d if d is not None else catalog.default_design(name))[:8]}"
                    + ("" if own else " (thesis)"))
    return "measured now: " + ", ".join(keys)


def load_characteristics(source=None, designs: Mapping | None = None) -> dict:
    """The analyze JSON as a dict: from a dict, a path to a file, or (None) measured now.

    ``designs``: the circuits to measure when ``source`` is None (the configuration's; see
    :func:`measured_characteristics`). A ``source`` given overrides them.

    Raises
    ------
    ValueError
        If the file is not valid JSON or has another schema version.
    OSError
        If the file cannot be read.
    """
    if source is None:
        return measured_characteristics(designs)
    if isinstance(source, Mapping):
        return dict(source)
    if isinstance(source, (str, Path)):
        from pendulab.analysis.jsonio import read_json

        return read_json(source)
    raise ValueError(
        f"characteristics must be a path to the JSON of 'pendulab analyze --json', its dict, or None, "
        f"got {type(source).__name__}"
    )


def _get(d: Mapping, block: str, key: str):
    try:
        return d[block][key]
    except (KeyError, TypeError):
        raise ValueError(
            f"characteristics: missing {block}.{key} (expected the JSON of 'pendulab analyze --json' "
            f"with the blocks {', '.join(CHAIN_BLOCKS)})"
        ) from None


def _table(d: Mapping, block: str) -> tuple[np.ndarray, np.ndarray]:
    tab = _get(d, block, "table")
    try:
        x = np.asarray(tab["x"], dtype=float)
        y = np.asarray(tab["y"], dtype=float)
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"characteristics: {block}.table must have numeric arrays x and y") from None
    if x.ndim != 1 or x.shape != y.shape or x.size < 2 or not np.all(np.isfinite(x)) or not np.all(np.isfinite(y)):
        raise ValueError(f"characteristics: {block}.table x and y must be finite 1-D arrays of one length >= 2")
    order = np.argsort(x, kind="stable")
    x, y = x[order], y[order]
    if np.any(np.diff(x) <= 0):
        keep = np.concatenate(([True], np.diff(x) > 0))
        x, y = x[keep], y[keep]
    x.setflags(write=False)
    y.setflags(write=False)
    return x, y


def _num(d, block, key, positive=False):
    v = _get(d, block, key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (positive and v <= 0):
        what = "a positive finite number" if positive else "a finite number"
        raise ValueError(f"characteristics: {block}.{key} must be {what}, got {v!r}")
    return float(v)


@dataclass(frozen=True, eq=False)
class MeasuredChain:
    """The measured analog chain, block by block (see the module docstring).

    Attributes
    ----------
    bridge_beta_deg, bridge_v : numpy.ndarray
        The bridge's static map, beta [deg] -> diff-amp output [V].
    bridge_gain_v_per_deg : float
        Its fitted slope [V/deg].
    kd_s, w1_rad_s, w2_rad_s : float
        The differentiator's fit, H(s) = -kd s / ((s/w1 + 1)(s/w2 + 1)) [s, rad/s, rad/s].
    summer_gains : tuple of 4 float
        Measured summer gains [V/V] (alpha, alpha_dot, beta, beta_dot).
    summer_ratios : tuple of 4 float
        Measured gain over the gain the bench's summer was sized for.
    summer_bandwidth_hz : float
    deadzone_v_in, deadzone_v_out : numpy.ndarray
        The compensator's static map [V] -> [V] (Appendix A.5).
    trip_pos_deg, release_pos_deg, trip_neg_deg, release_neg_deg : float
        Range-limit angles as measured with its bench's pot gain [deg].
    range_pot_gain_v_per_rad : float
        The range limit's bench pot gain [V/rad] (Appendix A.1: 0.2584); the trip voltages are
        these angles times this gain.
    enabled_gain : float
        Servo input over control signal with the relay released (its series resistor into the
        servo amplifier's input resistance).
    rail_v : float
        Op-amp output swing [V] (the bridge's saturation level), to clip the summer's output.
    diff_offset_v, summer_offset_v : float
        The differentiator's and the summer's output offsets [V] with their inputs at zero (the
        op-amps' offset voltages and bias currents; 0 with error-free models): every static map
        of the chain is affine, not a bare gain. The bridge's and the compensator's are in their
        tables.
    deadzone_switch_v : float or None
        The compensator's switching point [V at its input] (its comparator's offset); the map
        keeps its step there (:meth:`deadzone_branches`). None: the largest jump of the table.
    """

    bridge_beta_deg: np.ndarray
    bridge_v: np.ndarray
    bridge_gain_v_per_deg: float
    kd_s: float
    w1_rad_s: float
    w2_rad_s: float
    summer_gains: tuple
    summer_ratios: tuple
    summer_bandwidth_hz: float
    deadzone_v_in: np.ndarray
    deadzone_v_out: np.ndarray
    trip_pos_deg: float
    release_pos_deg: float
    trip_neg_deg: float
    release_neg_deg: float
    range_pot_gain_v_per_rad: float
    enabled_gain: float
    rail_v: float
    source: str = field(default="analyze")
    diff_offset_v: float = 0.0
    summer_offset_v: float = 0.0
    deadzone_switch_v: float | None = None

    @classmethod
    def from_analysis(cls, data: Mapping, source: str = "analyze") -> "MeasuredChain":
        """Build from the dict of ``pendulab analyze --json`` (raises ValueError naming a missing key)."""
        if not isinstance(data, Mapping):
            raise ValueError(f"characteristics must be a dict of the analyze JSON, got {type(data).__name__}")
        bx, by = _table(data, "bridge")
        dx, dy = _table(data, "deadzone")
        gains = _get(data, "summer", "gains")
        if not isinstance(gains, (list, tuple)) or len(gains) != 4:
            raise ValueError(f"characteristics: summer.gains must be 4 numbers, got {gains!r}")
        gains = tuple(float(g) for g in gains)
        targets = list(_THESIS_SUMMER_GAINS)
        for row in data["summer"].get("comparisons", []) or []:
            q = str(row.get("quantity", ""))
            names = ("gain_alpha", "gain_alpha_dot", "gain_beta", "gain_beta_dot")
            if q in names and row.get("target"):
                targets[names.index(q)] = float(row["target"])
        ratios = tuple(g / t for g, t in zip(gains, targets))
        parts = data["range_limit"].get("parts", {}) or {}
        pot = float(parts.get("pot_gain_v_per_rad", 0.2584))  # Appendix A.1
        enabled = data["range_limit"].get("enabled_gain_v_per_v")
        enabled = 1.0 if enabled is None else float(enabled)
        rail = data["bridge"].get("saturation_pos_v")

        def optional(block, key):
            v = data[block].get(key) if isinstance(data[block], Mapping) else None
            return None if v is None else _num(data, block, key)

        return cls(
            bridge_beta_deg=bx, bridge_v=by,
            bridge_gain_v_per_deg=_num(data, "bridge", "gain_v_per_deg", positive=True),
            kd_s=_num(data, "differentiator", "kd_s", positive=True),
            w1_rad_s=_num(data, "differentiator", "w1_rad_s", positive=True),
            w2_rad_s=_num(data, "differentiator", "w2_rad_s", positive=True),
            summer_gains=gains, summer_ratios=ratios,
            summer_bandwidth_hz=float(data["summer"].get("bandwidth_hz") or float("nan")),
            deadzone_v_in=dx, deadzone_v_out=dy,
            trip_pos_deg=_num(data, "range_limit", "trip_pos_deg"),
            release_pos_deg=_num(data, "range_limit", "release_pos_deg"),
            trip_neg_deg=_num(data, "range_limit", "trip_neg_deg"),
            release_neg_deg=_num(data, "range_limit", "release_neg_deg"),
            range_pot_gain_v_per_rad=pot, enabled_gain=enabled,
            rail_v=float(rail) if rail else 10.5,
            source=source,
            diff_offset_v=optional("differentiator", "offset_v") or 0.0,
            summer_offset_v=optional("summer", "offset_v") or 0.0,
            deadzone_switch_v=optional("deadzone", "switch_v"),
        )

    @classmethod
    def load(cls, source=None, designs: Mapping | None = None) -> "MeasuredChain":
        """From a dict, a JSON file of ``pendulab analyze --json``, or (None) a fresh measurement
        of ``designs`` (the configuration's circuits; the thesis's where not given)."""
        data = load_characteristics(source, designs)
        if source is None:
            label = data.get("source", "measured now")
        elif isinstance(source, (str, Path)):
            label = f"file {source}"
        else:
            # a mapping handed in (a report's own measurements): said in words, never as its type's name
            label = str(source.get("source", "measured characteristics passed in")) if isinstance(source, Mapping) \
                else f"characteristics of type {type(source).__name__}"
        return cls.from_analysis(data, label)

    # -- derived figures ---------------------------------------------------------------------

    def deadzone_branches(self):
        """The compensator's map as two branches either side of its switching point.

        Returns ``(x_switch, (x_left, y_left), (x_right, y_right))``: each branch is the table's
        samples on its side, extended to ``x_switch`` along its last segment, so that the map is
        interpolated within a branch and never across the step (interpolating the 5 mV table
        across it turned the preload's jump into a 40 V/V ramp).
        """
        x, y = self.deadzone_v_in, self.deadzone_v_out
        if self.deadzone_switch_v is None:
            j = int(np.argmax(np.abs(np.diff(y))))
            xs = float(x[j:j + 2].mean())
        else:
            xs = float(self.deadzone_switch_v)
        left, right = x < xs, x > xs
        if left.sum() < 2 or right.sum() < 2:
            raise ValueError(f"deadzone switching point {xs:g} V leaves fewer than two table points "
                             "on a side")
        xl, yl, xr, yr = x[left], y[left], x[right], y[right]
        yl_end = yl[-1] + (yl[-1] - yl[-2]) / (xl[-1] - xl[-2]) * (xs - xl[-1])
        yr_end = yr[0] + (yr[1] - yr[0]) / (xr[1] - xr[0]) * (xs - xr[0])
        return (xs, (np.append(xl, xs), np.append(yl, yl_end)),
                (np.insert(xr, 0, xs), np.insert(yr, 0, yr_end)))

    @property
    def trip_pos_v(self) -> float:
        """Alpha-pot voltage at which the relay trips in +alpha [V]."""
        return math.radians(self.trip_pos_deg) * self.range_pot_gain_v_per_rad

    @property
    def trip_neg_v(self) -> float:
        """Alpha-pot voltage at which the relay trips in -alpha [V] (negative)."""
        return math.radians(self.trip_neg_deg) * self.range_pot_gain_v_per_rad

    def trip_angles_deg(self, params: RigParams = THESIS_RIG) -> tuple[float, float]:
        """The trip angles for the rig's own alpha pot gain ``params.Kp`` [deg] (+, -)."""
        return (math.degrees(self.trip_pos_v / params.Kp), math.degrees(self.trip_neg_v / params.Kp))

    def servo_gains(self, kz_sys, as_wired: bool = False) -> np.ndarray:
        """Summer gains [V/V] for a design's ``kz_sys``: -K_sys times the measured ratios.

        ``as_wired=False`` (default) includes the inversion that undoes the differentiator's
        sign on input 4 (see the module docstring); ``True`` is the chain as wired.
        """
        g = -np.asarray(kz_sys, dtype=float) * np.asarray(self.summer_ratios)
        sign = np.ones(np.shape(g))
        if not as_wired:
            sign[..., 3] = -1.0  # the differentiator's -K_d, undone
        return g * sign

    def effective_K(self, kz_sys, params: RigParams = THESIS_RIG, as_wired: bool = False) -> np.ndarray:
        """The state-feedback row the chain implements near the origin, u = -K_eff x.

        The differentiator taken at low frequency (its -K_d s), the compensator and the dead zone
        left out; units as K [N m/rad, N m s/rad, N m/rad, N m s/rad].
        """
        g = self.servo_gains(kz_sys, as_wired)
        slope_rad = self.bridge_gain_v_per_deg * 180.0 / math.pi
        sensor = np.array([params.Kp, params.Kt, slope_rad, -self.kd_s * slope_rad])
        return -params.Ka * params.Km * self.enabled_gain * g * sensor

    def closed_loop_matrix(self, A, B, kz_sys, params: RigParams = THESIS_RIG, as_wired: bool = False) -> np.ndarray:
        """The chain and a linear plant (A, B) closed, linearised: 6 states (x, then the filter's).

        The filter is z1' = z2, z2' = -w1 w2 z1 - (w1 + w2) z2 + v_bridge, its output
        -K_d w1 w2 z2; the bridge at its fitted slope; no friction, compensator or relay.
        """
        A = np.asarray(A, dtype=float)
        B = np.asarray(B, dtype=float).reshape(4)
        g = self.servo_gains(kz_sys, as_wired)
        w1, w2, kd = self.w1_rad_s, self.w2_rad_s, self.kd_s
        sl = self.bridge_gain_v_per_deg * 180.0 / math.pi
        M = np.zeros((6, 6))
        M[:4, :4] = A
        M[4, 5] = 1.0
        M[5, 4], M[5, 5], M[5, 2] = -w1 * w2, -(w1 + w2), sl
        row = np.zeros(6)
        row[0], row[1], row[2] = g[0] * params.Kp, g[1] * params.Kt, g[2] * sl
        row[5] = g[3] * (-kd * w1 * w2)
        M[:4, :] += np.outer(B, params.Ka * params.Km * self.enabled_gain * row)
        return M

    def to_dict(self) -> dict:
        """The scalar figures (tables left out), JSON-ready."""
        return {
            "source": self.source,
            "bridge_gain_v_per_deg": self.bridge_gain_v_per_deg,
            "kd_s": self.kd_s, "w1_rad_s": self.w1_rad_s, "w2_rad_s": self.w2_rad_s,
            "summer_gains": list(self.summer_gains), "summer_ratios": list(self.summer_ratios),
            "summer_bandwidth_hz": self.summer_bandwidth_hz,
            "trip_pos_deg": self.trip_pos_deg, "release_pos_deg": self.release_pos_deg,
            "trip_neg_deg": self.trip_neg_deg, "release_neg_deg": self.release_neg_deg,
            "range_pot_gain_v_per_rad": self.range_pot_gain_v_per_rad,
            "enabled_gain": self.enabled_gain, "rail_v": self.rail_v,
            "diff_offset_v": self.diff_offset_v, "summer_offset_v": self.summer_offset_v,
            "deadzone_switch_v": self.deadzone_switch_v,
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict())


def _describe(obj: Any) -> str:  # pragma: no cover - debugging aid
    return json.dumps(obj.to_dict(), indent=2)
