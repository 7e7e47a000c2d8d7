"""DC sensitivity of the balance point: how far an offset at each node, or a torque bias, moves it.

The loop's DC stiffness is tiny (the base held off-centre by the pendulum's reaction needs
K_alpha - K_beta just below (M + m) g R, :mod:`pendulab.cosim.loop.measured`), so a small bias
moves the rest point a long way. From the linearised chain and plant
(:meth:`MeasuredChain.closed_loop_matrix`), the rest point under a constant torque bias T is
x* = -M^-1 B T; an offset at a node reaches the servo input through the gains after it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pendulab.circuits.protocol import Result, figure_for

__all__ = ["DCSensitivity", "dc_sensitivity"]

#: node -> what an offset there is, in the order the chain meets them
NODES = ("alpha_pot", "bridge", "differentiator", "summer", "servo_input")


@dataclass(frozen=True)
class DCSensitivity(Result):
    """Balance-point shift [deg of alpha] per mV of offset at each node and per mN m of torque bias."""

    deg_per_mnm: float
    deg_per_mv: dict

    def rest_alpha_deg(self, offsets_v: dict) -> float:
        """The rest point [deg] that offsets [V] at named nodes give together (superposition)."""
        unknown = set(offsets_v) - set(NODES)
        if unknown:
            raise ValueError(f"unknown node(s) {', '.join(sorted(unknown))}; known: {', '.join(NODES)}")
        return sum(self.deg_per_mv[n] * v * 1e3 for n, v in offsets_v.items())

    def summary(self) -> dict:
        """``deg_per_mnm`` and ``deg_per_mv.<node>`` for each node [deg of alpha]."""
        return {"deg_per_mnm": float(self.deg_per_mnm),
                **{f"deg_per_mv.{n}": float(v) for n, v in self.deg_per_mv.items()}}

    def text(self) -> str:
        rows = ", ".join(f"{n} {v:+.3g}" for n, v in self.deg_per_mv.items())
        return f"balance point: {self.deg_per_mnm:+.3g} deg per mN m of torque bias; deg per mV at {rows}"

    def __repr__(self) -> str:
        return (f"DCSensitivity({self.deg_per_mnm:+.3g} deg per mN m, "
                f"{self.deg_per_mv.get('servo_input', float('nan')):+.3g} deg per mV at the servo input)")

    def to_dict(self) -> dict:
        return {"deg_per_mnm": self.deg_per_mnm, "deg_per_mv": dict(self.deg_per_mv)}

    def _frame(self):
        return {"node": list(self.deg_per_mv), "deg_per_mv": [float(v) for v in self.deg_per_mv.values()]}

    def plot(self, ax=None):
        """The shift per mV at each node (:func:`pendulab.cosim.studies.figures.plot_sensitivity`)."""
        from pendulab.cosim.studies.figures import plot_sensitivity

        return plot_sensitivity(self, fig=figure_for(ax))


def dc_sensitivity(config) -> DCSensitivity:
    """The sensitivities for a ``measured`` :class:`pendulab.cosim.loop.LoopConfig` (its chain and design)."""
    from pendulab.cosim.controller.design import linear_model
    from pendulab.cosim.loop.blocks import make_chain, make_design

    chain = make_chain(config)
    design = make_design(config)
    lin = linear_model(config.model, config.params)
    A, B = np.asarray(lin.A, float), np.asarray(lin.B, float).reshape(4)
    M = chain.closed_loop_matrix(A, B, design.kz_sys, config.params, config.beta_dot_as_wired)
    b6 = np.zeros(6)
    b6[:4] = B
    per_nm = -np.linalg.solve(M, b6)[0]          # rad of alpha per N m
    deg_per_mnm = math.degrees(per_nm) * 1e-3
    g = chain.servo_gains(design.kz_sys, config.beta_dot_as_wired)
    to_servo = config.params.Ka * config.params.Km * chain.enabled_gain   # N m per V at the servo input
    per_v = {"alpha_pot": g[0], "bridge": g[2], "differentiator": g[3], "summer": 1.0,
             "servo_input": 1.0 / chain.enabled_gain}
    # deg per mV: (deg per N m) x (N m per V at the servo input) x (V there per V at the node) x 1e-3
    deg_per_mv = {n: deg_per_mnm * 1e3 * to_servo * k * 1e-3 for n, k in per_v.items()}
    return DCSensitivity(deg_per_mnm, deg_per_mv)
