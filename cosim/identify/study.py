"""Why it matters: the closed loop's verdict across the identified b and T_f.

A design is placed at the identified values (K on the config's design model with b and T_f as
identified); the plant it then meets has some b and T_f within, and beyond, their confidence
intervals. :func:`identification_study` runs the ideal loop (:func:`pendulab.cosim.loop.simulate_batch`)
on that grid, with the config's friction model and dead-zone fraction, and says where the
design still balances: not fallen, and alpha within the range limit (+/-45 deg, Appendix A.1).
It also gives the interval of plant b over which the nominal K leaves the linear loop stable.

The loop is the config's own (:meth:`pendulab.cosim.config.RigConfig.loop_config`), ideal, with
its gain row K held fixed as the plant's b and T_f vary: the summer's K where the config gives
its controller as parts, else K placed at its poles on the identified rig. Its integral action,
if any, is left out: the stable interval is the state feedback's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pendulab.cosim.config import THESIS_CONFIG, RigConfig
from pendulab.cosim.controller.design import closed_loop_poles, design_controller, linear_model
from pendulab.cosim.loop import simulate_batch
from pendulab.circuits.protocol import Result, figure_for
from .fitting import Estimate

__all__ = ["IdentificationStudy", "identification_study", "RANGE_LIMIT_DEG"]

RANGE_LIMIT_DEG = 45.0  # Appendix A.1, Section 5.1: the motor is shut off beyond about 45 deg


@dataclass(frozen=True, eq=False)
class IdentificationStudy(Result):
    """The verdict grid. ``rows``: one dict per (b, T_f) with ``b``, ``tf``, ``tf_index``,
    ``alpha_amplitude_deg``, ``fell``, ``balances``."""

    b: Estimate
    tf: Estimate
    b_values: tuple
    tf_values: tuple
    rows: tuple
    stable_b_range: tuple        # (low, high) [N m s/rad] of plant b with the nominal K linearly stable
    design_K: tuple
    model: str
    friction: str
    deadzone_fraction: float
    range_limit_deg: float = RANGE_LIMIT_DEG
    controller: str = "poles"    # RigConfig.controller_source: "poles" (K placed at b), "parts" or "gains"

    def _in_ci(self, r):
        tol = 1e-9 * abs(self.b.value)
        return self.b.ci_low - tol <= r["b"] <= self.b.ci_high + tol

    @property
    def balances_across_ci(self) -> bool:
        """True if every run with b inside its CI (and T_f at its CI's ends and centre) balances."""
        inside = [r for r in self.rows if self._in_ci(r)]
        return bool(inside) and all(r["balances"] for r in inside)

    def verdict(self) -> str:
        lo, hi = self.stable_b_range
        ci = f"{self.b.ci_low:.3g} .. {self.b.ci_high:.3g}"
        span = f"{lo:.3g} .. {hi:.3g}" if math.isfinite(hi) else f"{lo:.3g} and above"
        held = f"K placed at b = {self.b.value:.3g} N m s/rad" if self.controller == "poles" else \
            f"The summer's K (its {self.controller})"
        lin = (f"{held} keeps the linear loop stable for plant b in {span} "
               f"N m s/rad; the identified interval is {ci}"
               + (" (inside)." if lo <= self.b.ci_low and self.b.ci_high <= hi else " (NOT inside)."))
        ok = sum(r["balances"] for r in self.rows)
        dz = (f"with the {self.friction} at {100 * self.deadzone_fraction:g} % of T_f = {self.tf.ci_low:.3g} .. "
              f"{self.tf.ci_high:.3g} N m")
        return (lin + f" Closed loop {dz}: {ok} of {len(self.rows)} runs balance (do not fall, alpha within "
                f"+/-{self.range_limit_deg:g} deg); across the identified b and T_f "
                + ("every run balances." if self.balances_across_ci else "some runs do not balance."))

    def summary(self) -> dict:
        """The key figures (the result protocol)."""
        lo, hi = self.stable_b_range
        return {"b": self.b.value, "b_low": self.b.ci_low, "b_high": self.b.ci_high, "Tf": self.tf.value,
                "stable_b_low": lo, "stable_b_high": hi if math.isfinite(hi) else None, "runs": len(self.rows),
                "balanced": sum(bool(r["balances"]) for r in self.rows), "balances_across_ci": self.balances_across_ci,
                "controller": self.controller}

    def text(self) -> str:
        head = f"{'b [N m s/rad]':>14} " + " ".join(f"{'Tf=' + format(t, '.3g'):>14}" for t in self.tf_values)
        lines = ["closed loop against the identified b and T_f (alpha amplitude deg; 'fell'; * = inside b's CI)",
                 head]
        for b in self.b_values:
            cells = []
            for j in range(len(self.tf_values)):
                r = next(r for r in self.rows if r["b"] == b and r["tf_index"] == j)
                cells.append(f"{('fell' if r['fell'] else format(r['alpha_amplitude_deg'], '.3g')):>14}")
            mark = "*" if self._in_ci({"b": b}) else " "
            lines.append(f"{b:>13.4g}{mark} " + " ".join(cells))
        lines.append(self.verdict())
        return "\n".join(lines)

    __str__ = text

    def __repr__(self):
        return (f"IdentificationStudy(b={self.b.value:.4g}, {len(self.rows)} runs, balances across the CI: "
                f"{self.balances_across_ci})")

    def to_dict(self) -> dict:
        hi = self.stable_b_range[1]
        return {"b": self.b.to_dict(), "tf": self.tf.to_dict(), "b_values": list(self.b_values),
                "tf_values": list(self.tf_values), "rows": [dict(r) for r in self.rows],
                "stable_b_range": [self.stable_b_range[0], hi if math.isfinite(hi) else None],
                "design_K": list(self.design_K), "model": self.model, "friction": self.friction,
                "deadzone_fraction": self.deadzone_fraction, "range_limit_deg": self.range_limit_deg,
                "balances_across_ci": self.balances_across_ci, "verdict": self.verdict(),
                "controller": self.controller}

    def plot(self, ax=None, **kwargs):
        from pendulab.cosim.identify.figures import plot_study

        return plot_study(self, fig=kwargs.pop("fig", None) or figure_for(ax), **kwargs)


def _stable_range(model, rig, K, b_nom, b_max):
    """The interval of plant b around ``b_nom`` with eig(A(b) - B K) in the left half-plane."""
    def max_re(b):
        lin = linear_model(model, rig.with_overrides(b=float(b)))
        return float(np.max(closed_loop_poles(lin.A, lin.B, K).real))

    grid = np.linspace(0.0, b_max, 201)
    re = np.array([max_re(b) for b in grid])
    if max_re(b_nom) >= 0:
        return (math.nan, math.nan)

    def edge(a, b):  # bisection between a stable a and an unstable b
        for _ in range(40):
            m = 0.5 * (a + b)
            a, b = (m, b) if max_re(m) < 0 else (a, m)
        return 0.5 * (a + b)

    i = int(np.searchsorted(grid, b_nom))
    lo_idx = [j for j in range(min(i, grid.size - 1), -1, -1) if re[j] >= 0 and grid[j] < b_nom]
    hi_idx = [j for j in range(i, grid.size) if re[j] >= 0 and grid[j] > b_nom]
    lo = edge(b_nom, grid[lo_idx[0]]) if lo_idx else 0.0
    hi = edge(b_nom, grid[hi_idx[0]]) if hi_idx else math.inf
    return (float(lo), float(hi))


def identification_study(b: Estimate, tf: Estimate, config: RigConfig = THESIS_CONFIG, *, n_b: int = 9,
                         b_span: float = 3.0, t_end_s: float = 20.0,
                         deadzone_fraction: float | None = None) -> IdentificationStudy:
    """The closed loop's verdict over plant b and T_f around the identified values (module docstring).

    Parameters
    ----------
    b, tf : Estimate
        The identified hinge damping [N m s/rad] and Coulomb torque [N m] with their CIs.
    config : RigConfig
        The rig, its design model and poles, and its friction model.
    n_b : int
        Plant b values from 0 to ``b_span`` times the identified b (the CI's ends added).
    t_end_s : float
        Run length [s]; amplitudes are over its second half.
    deadzone_fraction : float, optional
        Fraction of T_f applied (default: the config's, 1 % for the thesis's rig, as Figure 6-2a).

    Returns
    -------
    IdentificationStudy
    """
    if not isinstance(b, Estimate) or not isinstance(tf, Estimate):
        raise ValueError("b and tf must be Estimates (from fit_swing and fit_ramp)")
    if not isinstance(config, RigConfig):
        raise ValueError(f"config must be a RigConfig, got {config!r}")
    if isinstance(n_b, bool) or not isinstance(n_b, int) or n_b < 2:
        raise ValueError(f"n_b must be an integer of at least 2, got {n_b!r}")
    if b.value <= 0 or tf.value < 0:
        raise ValueError(f"the identified b must be positive and T_f non-negative, got {b.value} and {tf.value}")
    frac = config.deadzone_fraction if deadzone_fraction is None else float(deadzone_fraction)
    model = config.design_model
    nominal = config.rig.with_overrides(b=b.value, Tf=tf.value)
    base = config.loop_config(fidelity="ideal", model=model, params=nominal, deadzone_fraction=frac,
                              t_end_s=float(t_end_s), circuits=None, integral_gain=0.0)
    if base.gains is None:   # the config's poles, placed on the identified rig
        base = base.replace(gains=tuple(design_controller(model, poles=list(config.poles), params=nominal,
                                                          summer=False).K))
    K = np.array(base.gains)
    bs = sorted(set(np.round(np.concatenate([np.linspace(0.0, b_span * b.value, n_b),
                                               [max(b.ci_low, 0.0), b.value, b.ci_high]]), 12).tolist()))
    tfs = (max(tf.ci_low, 0.0), tf.value, tf.ci_high)
    params, meta = [], []
    for bv in bs:
        for j, tv in enumerate(tfs):
            params.append(config.rig.with_overrides(b=float(bv), Tf=float(tv)))
            meta.append((float(bv), float(tv), j))
    batch = simulate_batch(base, params=params)
    rows = []
    for i, (bv, tv, j) in enumerate(meta):
        s = batch.result(i).summary()
        amp = s["alpha_amplitude_deg"]
        fell = bool(s["fell"])
        rows.append({"b": bv, "tf": tv, "tf_index": j, "alpha_amplitude_deg": None if fell else amp,
                     "fell": fell, "balances": (not fell) and amp is not None and amp < RANGE_LIMIT_DEG})
    stable = _stable_range(model, config.rig, K, b.value, max(b_span, 10.0) * b.value)
    return IdentificationStudy(b, tf, tuple(bs), tfs, tuple(rows), stable, tuple(float(k) for k in K), model,
                               config.friction_model, frac, controller=config.controller_source)
