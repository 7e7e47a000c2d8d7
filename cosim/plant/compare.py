"""The thesis's linear model (eq. 2.66) beside the one derived from first principles, entry by entry.

This module holds the plant's side of the comparison: each entry of A and B as a formula of both
models (:class:`EntryComparison`, the symbolic derivation kept in the generated
:mod:`pendulab.cosim.plant.equations`). :func:`pendulab.cosim.controller.compare.compare_models`
adds the controller's side (the thesis's poles placed on each model) above it. Together they compare
A and B entry by entry, numerically for a rig and symbolically
(formula against formula), explains every difference by its physical cause, and checks that
explanation by re-deriving the plant with the suspected omission made on purpose
(:func:`pendulab.cosim.plant.derived.derive` with ``hinge_reaction_on_base=False``): if that reproduces eq. (2.66)
exactly, the omission accounts for every difference.

What it finds on the thesis's rig: 14 of the 16 entries of A and all of B agree formula for
formula. The two that differ are the alpha_ddot and beta_ddot responses to beta_dot: the thesis's
torque balance about the motor axis (eqs. 2.44, 2.57) leaves out the hinge's damping torque
acting back on the base, +b beta_dot. That torque enters the base exactly as the motor's does, so
A_derived = A_thesis + b B e4^T: the thesis's model is the derived one with a hidden +b beta_dot in
the control law, and the gain placing the same poles differs by b in its beta_dot entry only.
"""
from __future__ import annotations

from dataclasses import dataclass

from pendulab.cosim.plant.derived import PARAM_NAMES, STATE_NAMES, derive
from pendulab.cosim.plant.thesis_model import thesis_matrices

__all__ = ["EntryComparison", "COMPARE_SCHEMA_VERSION"]

COMPARE_SCHEMA_VERSION = 1

# What each non-trivial entry means physically, for the table.
_MEANING = {
    ("A", 1, 0): "gravity on the base mass M tips the base (tau_g, eq. 2.55)",
    ("A", 1, 1): "motor viscous friction c",
    ("A", 1, 2): "the leaning pendulum pushes the base back (m g R)",
    ("A", 1, 3): "hinge damping, as felt by the base",
    ("A", 3, 0): "base tilt seen in beta = theta - alpha (a coordinate effect, Section 2.6)",
    ("A", 3, 1): "motor viscous friction, seen in beta",
    ("A", 3, 2): "the inverted pendulum's gravity (the unstable mode)",
    ("A", 3, 3): "hinge damping on the relative rate beta_dot",
    ("B", 1, 0): "motor torque accelerates the base: 1/(M R^2 + I)",
    ("B", 3, 0): "motor torque tips the pendulum back relative to the base",
}

_EXPLAIN = {
    ("A", 1, 3): (
        "The derived entry is larger by b/(M R^2 + I). That is the hinge's damping torque acting "
        "back on the base: the beta pot and its coupling exert -b beta_dot on the pendulum "
        "(eq. 2.33) and, by Newton's third law, +b beta_dot on the base bracket, which is fixed "
        "to the motor. The thesis's torque balance about Q (eqs. 2.44, 2.57) lists the motor, "
        "motor friction, the pendulum's force and gravity, but not this couple, so only the share "
        "b R / L that reaches the base through the pendulum's inertia (eliminating theta_ddot "
        "with eq. 2.41) survives."
    ),
    ("A", 3, 3): (
        "The derived entry is more negative by b (R + L)/(L (M R^2 + I)): the same missing "
        "reaction torque, seen in beta_ddot = theta_ddot - alpha_ddot. It speeds the base up in "
        "the direction of beta_dot (+b/(M R^2 + I) in alpha_ddot) and, through the coupling, "
        "slows the pendulum (-b R/(L (M R^2 + I)) in theta_ddot), so the relative motion is "
        "damped harder than the thesis's model says."
    ),
}


@dataclass(frozen=True)
class EntryComparison:
    """One entry of A or B in both models.

    Attributes
    ----------
    matrix : str
        ``"A"`` or ``"B"``.
    row, col : int
        Position (``col`` 0 for B).
    label : str
        ``"A[beta_ddot, beta_dot]"``-style name.
    thesis, derived : float
        Values for the rig.
    thesis_formula, derived_formula, difference_formula : str
        sympy text of each model's formula and of derived minus thesis.
    same_formula : bool
        True if the formulas are identical (difference simplifies to 0).
    meaning : str
        What the entry is, physically.
    explanation : str
        Why the models differ here (empty when they agree).
    """

    matrix: str
    row: int
    col: int
    label: str
    thesis: float
    derived: float
    thesis_formula: str
    derived_formula: str
    difference_formula: str
    same_formula: bool
    meaning: str
    explanation: str

    @property
    def abs_difference(self) -> float:
        """derived - thesis."""
        return self.derived - self.thesis

    @property
    def rel_difference(self) -> float | None:
        """(derived - thesis) / |thesis|, None where the thesis's entry is 0."""
        return None if self.thesis == 0 else (self.derived - self.thesis) / abs(self.thesis)

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["abs_difference"] = self.abs_difference
        d["rel_difference"] = self.rel_difference
        return d


_RATES = ("alpha_dot", "alpha_ddot", "beta_dot", "beta_ddot")


def _label(matrix: str, i: int, j: int) -> str:
    row = _RATES[i]
    if matrix == "B":
        return f"B[{row}]"
    return f"A[{row}, {STATE_NAMES[j]}]"


def _symbolic_now() -> dict:
    """Formula against formula, by sympy: for each entry of A and B, the thesis's, the derived
    and their difference (simplified, as text) and whether they agree; and whether the derived
    plant with the hinge reaction left out reproduces eq. (2.66) in every entry. Takes about
    2.5 s (both derivations and 40 simplifications); a rig's numbers play no part."""
    import sympy as sp

    d = derive(True)
    d0 = derive(False)
    # eq. (2.66) is the point-mass pendulum's: compared with the derivation at I_cm = 0
    syms = [d.symbols[n] for n in PARAM_NAMES if n != "I_cm"]
    point = {d.symbols["I_cm"]: 0}
    At_s, Bt_s = thesis_matrices(*syms)
    At_s = sp.Matrix(At_s)
    Bt_s = sp.Matrix(Bt_s)

    def simp(e):
        return sp.factor(sp.cancel(sp.sympify(e)))

    entries = []
    reproduces = True
    for matrix, sym_d, sym_0, sym_t in (("A", d.A.subs(point), d0.A.subs(point), At_s),
                                        ("B", d.B.subs(point), d0.B.subs(point), Bt_s)):
        rows, cols = sym_t.shape
        for i in range(rows):
            for j in range(cols):
                diff = simp(sym_d[i, j] - sym_t[i, j])
                if simp(sym_0[i, j] - sym_t[i, j]) != 0:
                    reproduces = False
                entries.append({"matrix": matrix, "row": i, "col": j,
                                "thesis": sp.sstr(simp(sym_t[i, j])), "derived": sp.sstr(simp(sym_d[i, j])),
                                "difference": sp.sstr(diff), "same": bool(diff == 0)})
    return {"entries": entries, "omission_reproduces_thesis": reproduces}


def _symbolic() -> dict:
    """:func:`_symbolic_now`'s result, as generated into the committed module
    :mod:`pendulab.cosim.plant.equations` (``pendulab equations`` regenerates it)."""
    from pendulab.cosim.plant.equations import SYMBOLIC_COMPARISON

    return SYMBOLIC_COMPARISON
