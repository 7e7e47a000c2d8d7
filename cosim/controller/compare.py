"""The thesis's model against the derived one, under the thesis's pole placement (:func:`compare_models`).

The entries of A and B, formula against formula, come from :mod:`pendulab.cosim.plant.compare`; this
module, above the plant and beside the controller's Ackermann design, places the thesis's poles on
both models and puts the thesis's gain on the derived plant: with b = 0.004 N m s/rad that loop is
unstable (poles 0.114 +/- 1.81j).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pendulab.circuits.protocol import Result, figure_for
from pendulab.cosim.controller.design import acker, closed_loop_poles, pole_pairs, pole_text, validate_poles
from pendulab.cosim.plant.compare import (COMPARE_SCHEMA_VERSION, _EXPLAIN, _MEANING, EntryComparison, _label,
                                          _symbolic)
from pendulab.cosim.plant.derived import derived_linear_model
from pendulab.cosim.plant.params import THESIS_RIG, RigParams
from pendulab.cosim.plant.thesis_model import THESIS_POLES, thesis_linear_model

__all__ = ["ModelComparison", "compare_models", "COMPARE_SCHEMA_VERSION"]


@dataclass(frozen=True, eq=False)
class ModelComparison(Result):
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
            "poles": pole_pairs(self.poles),
            "K_thesis": self.K_thesis.tolist(),
            "K_derived": self.K_derived.tolist(),
            "derived_poles_with_thesis_K": pole_pairs(self.derived_poles_with_thesis_K),
            "open_loop_thesis": pole_pairs(self.open_loop_thesis),
            "open_loop_derived": pole_pairs(self.open_loop_derived),
            "findings": self.findings(),
        }

    def __repr__(self) -> str:
        s = self.summary()
        return (f"ModelComparison({s['differing']} of {s['entries']} entries differ"
                f"{', all explained by the hinge reaction' if s['omission_reproduces_thesis'] else ''}; "
                f"the thesis's K on the derived plant {'is stable' if s['thesis_K_on_derived_stable'] else 'is UNSTABLE'}"
                f", slowest pole {s['thesis_K_on_derived_max_pole_real']:.3g} 1/s)")

    def summary(self) -> dict:
        """How many entries differ, whether the omission explains them, and the thesis's K on the
        derived plant: its slowest pole's real part [1/s] and whether that loop is stable."""
        worst = float(np.max(self.derived_poles_with_thesis_K.real))
        return {"entries": len(self.entries), "differing": len(self.differing),
                "omission_reproduces_thesis": self.omission_reproduces_thesis,
                "delta_is_b_times_B": self.delta_is_b_times_B, "b_nm_s_rad": float(self.params.b),
                "thesis_K_on_derived_max_pole_real": worst, "thesis_K_on_derived_stable": worst < 0}

    def _frame(self):
        return [e.to_dict() for e in self.entries]

    def plot(self, ax=None):
        """The poles placed and the thesis's K on the derived plant; see
        :func:`pendulab.cosim.controller.figures.plot_comparison`."""
        from pendulab.cosim.controller.figures import plot_comparison

        return plot_comparison(self, fig=figure_for(ax))


def _g(v: float) -> str:
    return f"{v:.4g}"


def _c(z: complex) -> str:
    return pole_text(z, 4)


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
    return ModelComparison(params, tuple(entries), reproduces, delta_is_bB, K_thesis=K_t, K_derived=K_d, poles=poles,
                           derived_poles_with_thesis_K=closed_loop_poles(derived.A, derived.B, K_t),
                           open_loop_thesis=np.sort_complex(thesis.eigenvalues()),
                           open_loop_derived=np.sort_complex(derived.eigenvalues()))
