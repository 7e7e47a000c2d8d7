"""The thesis's own linear model: A and B of eq. (2.66)/(2.67), exactly as ``thesis_init.m``.

The formulas are those of Appendix B.1, typed as written there (the MATLAB line is quoted beside
each entry). :func:`thesis_matrices` is plain arithmetic, so it takes floats or sympy symbols
alike; :mod:`pendulab.cosim.plant.compare` feeds it symbols to compare the thesis's model with the derivation of
:mod:`pendulab.cosim.plant.derived` formula by formula.
"""
from __future__ import annotations

from pendulab.cosim.plant.params import THESIS_RIG, RigParams
from pendulab.cosim.plant.derived import LinearModel

__all__ = ["thesis_matrices", "thesis_linear_model", "THESIS_POLES"]

THESIS_POLES = (-2 + 1.5j, -2 - 1.5j, -10.0, -10.0)
"""The closed-loop poles of the thesis's design [1/s] (Section 3.1, Appendix B.2)."""


def thesis_matrices(L, m, R, g, b, c, M, I):
    """A (4 rows of 4) and B (4) of ``thesis_init.m`` (Appendix B.1), eqs. (2.66)-(2.67).

    Parameters
    ----------
    L, m, R, g, b, c, M, I
        The rig's parameters (SI units, see :class:`pendulab.cosim.plant.params.RigParams`); floats or sympy
        expressions.

    Returns
    -------
    A : list of 4 lists of 4
    B : list of 4
    """
    den = M * R**2 + I  # "den=M*R^2+I; %The common denominator of all terms"
    A = [
        [0, 1, 0, 0],
        # M*g*R/den  -c/den  -m*g*R/den  b*R/(L*den)
        [M * g * R / den, -c / den, -m * g * R / den, b * R / (L * den)],
        [0, 0, 0, 1],
        # g*(I-M*R*L)/(L*den)  c*(R+L)/(L*den)  g*((M+m)*R^2+I+m*L*R)/(L*den)
        # -b*(((M+m)*R^2+I)/(m*L)+R)/(L*den)
        [
            g * (I - M * R * L) / (L * den),
            c * (R + L) / (L * den),
            g * ((M + m) * R**2 + I + m * L * R) / (L * den),
            -b * (((M + m) * R**2 + I) / (m * L) + R) / (L * den),
        ],
    ]
    B = [0, 1 / den, 0, -(R + L) / (L * den)]  # B_arc=[0; 1/den; 0; -(R+L)/(L*den)]
    return A, B


def thesis_linear_model(params: RigParams = THESIS_RIG) -> LinearModel:
    """The thesis's linear plant (eq. 2.66), as simulated in Figures 3-4, 6-1 and 6-2.

    Parameters
    ----------
    params : RigParams
        The rig; the thesis's by default (m = 0.0636 kg as in ``thesis_init.m``). Eq. (2.66) is
        the point-mass pendulum's (Section 2.2): a rig's ``I_cm`` is not in it (the derived
        plant, :mod:`pendulab.cosim.plant.derived`, has it; a design on this model says so in
        its notes).

    Returns
    -------
    LinearModel
        Named ``"thesis"``.

    Examples
    --------
    >>> model = thesis_linear_model()
    >>> [round(float(v), 3) for v in model.B]
    [0.0, 635.431, 0.0, -1501.385]
    """
    if not isinstance(params, RigParams):
        raise ValueError(f"params must be a RigParams, got {params!r}")
    A, B = thesis_matrices(params.L, params.m, params.R, params.g, params.b, params.c, params.M, params.I)
    return LinearModel("thesis", A, B, params)
