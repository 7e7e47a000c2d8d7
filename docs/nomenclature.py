"""Draw docs/nomenclature.png: the rig's angles alpha, beta, theta and their signs (Figure 2-2).

The thesis's conventions (Sections 2.2-2.4): the motor axis Q at the origin, x to the right and y
up as the rig is drawn; the pivot P at (R sin alpha, R cos alpha) (eqs. 2.5-2.6), the pendulum's
mass at P + (L sin theta, L cos theta) (eqs. 2.11-2.12). alpha and theta are measured from the
vertical and are positive clockwise; beta = theta - alpha is the pendulum's angle relative to the
base (Section 2.5.1); the motor torque T is positive in +alpha (Section 2.4.2).

    python docs/nomenclature.py [OUT.png]
"""
from __future__ import annotations

import math
import sys
from pathlib import Path


def draw(out: Path) -> Path:
    """Draw the figure into ``out`` (PNG) and return the path."""
    import matplotlib

    matplotlib.use("Agg")  # a script, run on its own: no window
    import matplotlib.pyplot as plt
    from matplotlib.patches import Arc, FancyArrowPatch

    alpha, theta = math.radians(25.0), math.radians(50.0)
    R, L = 1.0, 1.6
    px, py = R * math.sin(alpha), R * math.cos(alpha)
    mx, my = px + L * math.sin(theta), py + L * math.cos(theta)

    fig, ax = plt.subplots(figsize=(6.0, 5.6), dpi=110)
    ax.set_aspect("equal")
    ax.axis("off")
    # the verticals the angles are measured from, through Q and through P
    ax.plot([0, 0], [0, 1.5], ls=":", color="0.45", lw=1)
    ax.plot([px, px], [py, py + 1.6], ls=":", color="0.45", lw=1)
    ax.plot([px, px + 1.3 * math.sin(alpha)], [py, py + 1.3 * math.cos(alpha)], ls="--", color="0.6", lw=1)
    # the base's arc about Q, the base arm Q-P and the pendulum P-mass
    ax.add_patch(Arc((0, 0), 2 * R, 2 * R, theta1=40, theta2=140, color="0.7", lw=1))
    ax.plot([0, px], [0, py], color="tab:blue", lw=4, solid_capstyle="round")
    ax.plot([px, mx], [py, my], color="tab:red", lw=2.5)
    ax.plot([mx], [my], "o", color="tab:red", ms=14)
    ax.plot([0], [0], "o", color="k", ms=9)
    ax.plot([px], [py], "o", color="tab:blue", ms=8)
    ax.annotate("Q (motor axis)", (0, 0), (-0.3, -0.12), ha="right")
    ax.annotate("P (hinge, the β pot)", (px, py), (px + 0.12, py - 0.22))
    ax.annotate("m", (mx, my), (mx + 0.12, my + 0.05))
    ax.annotate("R", (px / 2, py / 2), (px / 2 + 0.08, py / 2 - 0.12))
    ax.annotate("L", ((px + mx) / 2, (py + my) / 2), ((px + mx) / 2 + 0.1, (py + my) / 2 - 0.25))

    def angle(cx, cy, r, frm, to, label, color, dy=0.0):
        # an angle from the direction ``frm`` to ``to`` (radians clockwise from vertical), arrowed
        a0, a1 = math.pi / 2 - frm, math.pi / 2 - to
        ax.add_patch(Arc((cx, cy), 2 * r, 2 * r, theta1=math.degrees(a1), theta2=math.degrees(a0),
                         color=color, lw=1.6))
        tip = (cx + r * math.cos(a1), cy + r * math.sin(a1))
        back = (cx + r * math.cos(a1 + 0.12), cy + r * math.sin(a1 + 0.12))
        ax.add_patch(FancyArrowPatch(back, tip, arrowstyle="-|>", mutation_scale=14, color=color))
        mid = (a0 + a1) / 2
        ax.text(cx + (r + 0.14) * math.cos(mid), cy + (r + 0.14) * math.sin(mid) + dy, label,
                color=color, ha="center", va="center", fontsize=13)

    angle(0, 0, 0.55, 0.0, alpha, "α", "tab:blue")
    angle(px, py, 0.95, 0.0, theta, "θ", "tab:red", dy=0.05)
    angle(px, py, 0.55, alpha, theta, "β", "tab:green", dy=0.1)
    # the torque's positive sense: +alpha, clockwise
    ax.add_patch(Arc((0, 0), 0.5, 0.5, theta1=200, theta2=330, color="k", lw=1.4))
    ax.add_patch(FancyArrowPatch((0.25 * math.cos(math.radians(205)), 0.25 * math.sin(math.radians(205))),
                                 (0.25 * math.cos(math.radians(198)), 0.25 * math.sin(math.radians(198))),
                                 arrowstyle="-|>", mutation_scale=12, color="k"))
    ax.text(0.0, -0.5, "T > 0 turns the base toward +α", ha="center", fontsize=9)
    ax.text(-2.45, 2.45, "positive: clockwise, from the vertical\n"
            "α: base arm Q→P    θ: pendulum P→m\n"
            "β = θ − α: pendulum relative to the base\n"
            "state x = [α, α̇, β, β̇]  (eq. 2.65)", va="top", fontsize=9)
    ax.set_xlim(-2.5, 2.4)
    ax.set_ylim(-0.6, 2.6)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, bbox_inches="tight")
    plt.close(fig)
    return out


if __name__ == "__main__":
    print(draw(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).with_suffix(".png")))
