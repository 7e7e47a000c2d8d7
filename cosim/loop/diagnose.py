"""Why a run fell, and what to do: the checks a lab can make on the chain the loop ran.

:func:`why_it_fell` names what failed (the range limit, the pendulum past its angle, a divergence),
then checks the likeliest causes against the run's own configuration and chain, and names the flag
or the procedure that addresses each:

* the design's closed loop on the plant it runs (K placed on another model is unstable there);
* ``measured``/``spice``: the bridge's measured slope against the K_bp K_b the design divided by
  (the loaded bridge reads about 6 % low: ``--calibrate``), and the differentiator's K_d;
* the op-amps' untrimmed DC offsets (the default datasheet 741): the servo-input offset they add
  and the rest point it moves the linear loop to (``pendulab trim``; or the error-free model).
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["why_it_fell", "SLOPE_RTOL"]

#: a measured sensor gain this far from the design's is worth naming (a 4 % low beta path is unstable)
SLOPE_RTOL = 0.02
_WHAT = {"range_limit": "the range limit cut the servo input (alpha past its trip angle, Appendix A.1)",
         "theta": "the pendulum fell (|theta| past 90 deg)",
         "diverged": "the loop diverged (a state past its bound: the run is numerically unstable or unbounded)"}


def _rest_shift_deg(config, design, servo_v: float) -> float:
    """|alpha| [deg] of the linear loop's rest point under a servo-input offset ``servo_v`` [V]."""
    A, B, K = np.asarray(design.A), np.asarray(design.B).reshape(4), np.asarray(design.K)
    p = config.params
    try:
        x = np.linalg.solve(A - np.outer(B, K), -B * p.Ka * p.Km * servo_v)
    except np.linalg.LinAlgError:
        return math.nan
    return abs(math.degrees(float(x[0])))


def why_it_fell(config, result) -> list[str]:
    """Lines for a user: what failed, each likely cause found (with its figure), and the remedy.

    Empty if the run stayed up.
    """
    if not result.fell:
        return []
    from pendulab.cosim.controller.design import closed_loop_poles, linear_model
    from pendulab.cosim.loop.blocks import make_chain, make_design

    s = result.summary()
    lines = [f"why it fell: {_WHAT.get(s['fell_reason'], s['fell_reason'])} at {s['fall_time_s']:.3g} s"]
    d = make_design(config)
    lin = linear_model(config.model, config.params)
    worst = max(p.real for p in closed_loop_poles(lin.A, lin.B, d.K))
    if worst >= 0:
        lines.append(f"  cause: K (placed on the {config.design_model or config.model} model) is unstable on the "
                     f"{config.model} plant (a closed-loop pole at {worst:+.3g} 1/s): place it on that plant "
                     f"(--design-model {config.model})")
    if config.fidelity == "ideal":
        if len(lines) == 1:
            lines.append("  the linear loop is stable: the dead zone or the initial tilt carried it out "
                         "(try a smaller --alpha0-deg, or --friction none to see)")
        return lines
    try:
        chain = make_chain(config)
    except Exception as exc:  # noqa: BLE001 - a diagnosis never hides the run's own result
        lines.append(f"  (the chain could not be read for a diagnosis: {exc})")
        return lines
    p = config.params
    design_slope = p.Kbp * p.Kb * math.pi / 180.0
    ratio = chain.bridge_gain_v_per_deg / design_slope
    kd = chain.kd_s / p.Kd
    if abs(ratio - 1) > SLOPE_RTOL or abs(kd - 1) > SLOPE_RTOL:
        lines.append(f"  cause: the bridge's measured slope {chain.bridge_gain_v_per_deg:.5g} V/deg is "
                     f"{100 * (ratio - 1):+.1f} % from the design's K_bp K_b = {design_slope:.5g} V/deg "
                     f"(K_d {100 * (kd - 1):+.1f} %): K_sys was divided by gains the chain does not have; "
                     "run with --calibrate (K_sys from the measured bridge and differentiator)")
    g = chain.summer_gains
    # the servo input's offset: the summer's own, and the bridge's and differentiator's through their gains
    bridge0 = float(np.interp(0.0, chain.bridge_beta_deg, chain.bridge_v))
    parts = {"summer": chain.summer_offset_v, "bridge": g[2] * bridge0, "differentiator": g[3] * chain.diff_offset_v}
    servo = sum(abs(v) for v in parts.values())
    if servo > 1e-3:
        shift = _rest_shift_deg(config, d, servo)
        each = ", ".join(f"{k} {1e3 * v:+.3g} mV" for k, v in parts.items() if abs(v) > 1e-5)
        lines.append(f"  cause: the op-amps' untrimmed DC errors put up to {1e3 * servo:.3g} mV on the servo input "
                     f"({each}), which moves the loop's rest point by up to {shift:.3g} deg of alpha: trim the "
                     "chain as on the bench (pendulab trim --simulate shows the procedure and the rest point it "
                     "leaves), or compare with the error-free model (--opamp ua741_ideal)")
    if len(lines) == 1:
        lines.append("  no checked cause found (sensor gains within 2 %, offsets under 1 mV); see the run's "
                     "trace (cosim.png) and the dead zone's level (--deadzone-fraction)")
    return lines
