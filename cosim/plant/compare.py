"""The thesis's linear model (eq. 2.66) beside the one derived from first principles.

:func:`compare_models` compares A and B entry by entry, numerically for a rig and symbolically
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

import json
from dataclasses import dataclass, field

import numpy as np

from pendulab.cosim.plant.params import THESIS_RIG, RigParams
from pendulab.cosim.plant.derived import PARAM_NAMES, STATE_NAMES, derive, derived_linear_model
from pendulab.cosim.plant.thesis_model import THESIS_POLES, thesis_linear_model, thesis_matrices

__all__ = ["EntryComparison", "ModelComparison", "compare_models", "COMPARE_SCHEMA_VERSION"]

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


@dataclass(frozen=True, eq=False)
class ModelComparison:
    """Result of :func:`compare_models`.

    Attributes
    ----------
    params : RigParams
    entries : tuple of EntryComparison
        All 16 entries of A, then the 4 of B.
    omission_reproduces_thesis : bool
        True if the derivation without the hinge's reaction on the base gives eq. (2.66) exactly.
    delta_is_b_times_B : bool
        True if A_derived - A_thesis = b B e4^T (the missing torque enters like motor torque).
    K_thesis, K_derived : numpy.ndarray
        Ackermann gains placing ``poles`` on each model.
    poles : numpy.ndarray
        The poles placed.
    derived_poles_with_thesis_K : numpy.ndarray
        eig(A_derived - B K_thesis): the thesis's controller on the derived plant.
    open_loop_thesis, open_loop_derived : numpy.ndarray
        Open-loop poles.
    """

    params: RigParams
    entries: tuple
    omission_reproduces_thesis: bool
    delta_is_b_times_B: bool
    K_thesis: np.ndarray
    K_derived: np.ndarray
    poles: np.ndarray
    derived_poles_with_thesis_K: np.ndarray
    open_loop_thesis: np.ndarray
    open_loop_derived: np.ndarray
    schema_version: int = field(default=COMPARE_SCHEMA_VERSION, init=False)

    @property
    def differing(self) -> tuple:
        """The entries whose formulas differ."""
        return tuple(e for e in self.entries if not e.same_formula)

    def findings(self) -> list[str]:
        """The comparison's conclusions in a few plain sentences."""
        n_a = sum(1 for e in self.entries if e.matrix == "A" and e.same_formula)
        n_b = sum(1 for e in self.entries if e.matrix == "B" and e.same_formula)
        labels = ", ".join(e.label for e in self.differing) or "none"
        out = [
            f"{n_a} of 16 entries of A and {n_b} of 4 of B have the same formula in both models; "
            f"the differing entries are {labels}.",
        ]
        if self.omission_reproduces_thesis:
            out.append(
                "Every difference comes from one omission: the thesis's torque balance about the "
                "motor axis (eqs. 2.44, 2.57) leaves out the hinge's damping torque acting back on "
                "the base (+b beta_dot); deriving with that torque removed reproduces eq. (2.66) exactly."
            )
        else:
            out.append("The derivation without the hinge's reaction does NOT reproduce eq. (2.66): "
                       "some difference is unexplained.")
        if self.delta_is_b_times_B:
            out.append(
                "The missing torque enters like motor torque (A_derived = A_thesis + b B e4^T), so "
                "the gain placing the same poles differs by b only in its beta_dot entry "
                f"(K_derived - K_thesis = {_g(self.K_derived[3] - self.K_thesis[3])} N m s/rad), and the "
                "thesis's K on the derived plant acts as a beta_dot gain short by b."
            )
        out.append(
            "Both models share the denominator M R^2 + I: the pendulum's inertia m R^2 cancels when "
            "theta_ddot is eliminated, so the thesis's use of M (not M + m) there is right; gravity, "
            "motor and coordinate terms agree."
        )
        cl = ", ".join(_c(z) for z in self.derived_poles_with_thesis_K)
        stable = np.max(self.derived_poles_with_thesis_K.real) < 0
        out.append(
            f"With b = {_g(self.params.b)} N m s/rad, the thesis's K on the derived plant puts the "
            f"poles at {cl} instead of {', '.join(_c(z) for z in self.poles)} "
            f"({'still stable' if stable else 'UNSTABLE'}); with b = 0 the models coincide."
        )
        return out

    def text(self) -> str:
        """A text table of every entry, the explanations of the differences, and the findings."""
        head = f"{'entry':<26} {'thesis':>12} {'derived':>12} {'derived-thesis':>15}  same  meaning"
        lines = [
            "Thesis eq. (2.66) vs derived (Lagrange) linear model, "
            f"rig: m = {_g(self.params.m)} kg, b = {_g(self.params.b)} N m s/rad, c = {_g(self.params.c)} N m s/rad",
            "",
            head,
            "-" * len(head),
        ]
        for e in self.entries:
            lines.append(
                f"{e.label:<26} {e.thesis:>12.6g} {e.derived:>12.6g} {e.abs_difference:>15.6g}  "
                f"{'yes ' if e.same_formula else 'NO  '}  {e.meaning}"
            )
        lines.append("")
        for e in self.differing:
            lines.append(f"{e.label}:")
            lines.append(f"  thesis:  {e.thesis_formula}")
            lines.append(f"  derived: {e.derived_formula}")
            lines.append(f"  derived - thesis = {e.difference_formula}")
            lines.append(f"  {e.explanation}")
            lines.append("")
        lines.append("Findings:")
        for f_ in self.findings():
            lines.append(f"  - {f_}")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """JSON-ready form with ``schema_version``."""
        return {
            "schema_version": self.schema_version,
            "params": self.params.to_dict(),
            "entries": [e.to_dict() for e in self.entries],
            "differing": [e.label for e in self.differing],
            "omission_reproduces_thesis": self.omission_reproduces_thesis,
            "delta_is_b_times_B": self.delta_is_b_times_B,
            "poles": [[float(z.real), float(z.imag)] for z in self.poles],
            "K_thesis": self.K_thesis.tolist(),
            "K_derived": self.K_derived.tolist(),
            "derived_poles_with_thesis_K": [[float(z.real), float(z.imag)] for z in self.derived_poles_with_thesis_K],
            "open_loop_thesis": [[float(z.real), float(z.imag)] for z in self.open_loop_thesis],
            "open_loop_derived": [[float(z.real), float(z.imag)] for z in self.open_loop_derived],
            "findings": self.findings(),
        }

    def to_json(self, **kwargs) -> str:
        return json.dumps(self.to_dict(), **kwargs)


def _g(v: float) -> str:
    return f"{v:.4g}"


def _c(z: complex) -> str:
    z = complex(z)
    if abs(z.imag) < 1e-9 * max(1.0, abs(z)):
        return _g(z.real)
    return f"{_g(z.real)}{'+' if z.imag > 0 else '-'}{_g(abs(z.imag))}j"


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


def compare_models(params: RigParams = THESIS_RIG, poles=THESIS_POLES) -> ModelComparison:
    """Compare eq. (2.66) with the derived linearisation, entry by entry.

    Parameters
    ----------
    params : RigParams
        One parameter set feeds both models (the thesis's rig by default). Eq. (2.66) is the
        point-mass pendulum's, so the comparison is made at ``I_cm = 0`` (a rig's ``I_cm`` is
        set to zero here; the derived plant elsewhere uses it).
    poles : sequence of complex
        Poles for the closed-loop part of the comparison (the thesis's by default).

    Returns
    -------
    ModelComparison

    Examples
    --------
    >>> cmp = compare_models()
    >>> [e.label for e in cmp.differing]
    ['A[alpha_ddot, beta_dot]', 'A[beta_ddot, beta_dot]']
    >>> cmp.omission_reproduces_thesis
    True
    """
    from pendulab.cosim.controller.design import acker, validate_poles

    if not isinstance(params, RigParams):
        raise ValueError(f"params must be a RigParams, got {params!r}")
    poles = validate_poles(poles)
    if params.I_cm != 0:
        params = params.with_overrides(I_cm=0.0)
    thesis = thesis_linear_model(params)
    derived = derived_linear_model(params)
    symbolic = _symbolic()

    entries = []
    for e in symbolic["entries"]:
        matrix, i, j = e["matrix"], e["row"], e["col"]
        num_d, num_t = ((derived.A, thesis.A) if matrix == "A"
                        else (derived.B.reshape(4, 1), thesis.B.reshape(4, 1)))
        key = (matrix, i, j)
        if e["same"]:
            explanation = ""
        elif key in _EXPLAIN:
            explanation = _EXPLAIN[key]
        else:  # pragma: no cover - only if the thesis's formulas were changed
            explanation = f"unexplained difference: derived - thesis = {e['difference']}"
        meaning = _MEANING.get(key, "kinematics (the rates are states)"
                               if matrix == "A" and i in (0, 2) else "no torque enters here")
        entries.append(
            EntryComparison(
                matrix=matrix,
                row=i,
                col=j,
                label=_label(matrix, i, j),
                thesis=float(num_t[i, j]) + 0.0,  # no "-0"
                derived=float(num_d[i, j]) + 0.0,
                thesis_formula=e["thesis"],
                derived_formula=e["derived"],
                difference_formula=e["difference"],
                same_formula=bool(e["same"]),
                meaning=meaning,
                explanation=explanation,
            )
        )
    reproduces = bool(symbolic["omission_reproduces_thesis"])

    e4 = np.array([0.0, 0.0, 0.0, 1.0])
    delta = derived.A - thesis.A
    scale = max(1.0, float(np.max(np.abs(thesis.A))))
    delta_is_bB = bool(
        np.allclose(derived.B, thesis.B, rtol=1e-12, atol=0)
        and np.allclose(delta, params.b * np.outer(thesis.B, e4), rtol=0, atol=1e-12 * scale)
    )
    K_t = acker(thesis.A, thesis.B, poles)
    K_d = acker(derived.A, derived.B, poles)
    cl = np.sort_complex(np.linalg.eigvals(derived.A - np.outer(derived.B, K_t)))
    return ModelComparison(
        params=params,
        entries=tuple(entries),
        omission_reproduces_thesis=reproduces,
        delta_is_b_times_B=delta_is_bB,
        K_thesis=K_t,
        K_derived=K_d,
        poles=poles,
        derived_poles_with_thesis_K=cl,
        open_loop_thesis=np.sort_complex(thesis.eigenvalues()),
        open_loop_derived=np.sort_complex(derived.eigenvalues()),
    )
