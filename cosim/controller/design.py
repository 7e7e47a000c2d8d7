"""State-feedback design for the pendulum: Ackermann's formula, LQR, and the system gains.

The thesis places the closed-loop poles of its linear model at -2 +/- 1.5i, -10, -10 by
Ackermann's formula (Section 3.1, Appendix B.2), then divides the gain row K by the gains of
the hardware each state's signal passes through, giving the summing amplifier's gains K_sys
(Appendix B.3, ``Kz_system.m``). This module does the same for any linear model and any
conjugate-closed set of poles (repeated poles included, which scipy's ``place_poles`` refuses
for a single input), offers LQR as a second method, and sizes the summer's resistors through
:func:`pendulab.circuits.sizing.size_summer`.

Sign convention: the control law is u = -K x (eq. 3.1), u the motor torque [N m], x the state
[alpha, alpha_dot, beta, beta_dot] (eq. 2.65).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from pendulab.circuits.protocol import Result, figure_for
from pendulab.cosim.plant.params import THESIS_RIG, RigParams
from pendulab.cosim.plant.derived import STATE_NAMES, LinearModel

__all__ = [
    "UncontrollableError",
    "controllability_matrix",
    "check_controllable",
    "validate_poles",
    "acker",
    "lqr",
    "closed_loop_poles",
    "system_gains",
    "size_summer_for",
    "Design",
    "design_controller",
    "linear_model",
    "MODELS",
    "DESIGN_SCHEMA_VERSION",
]

DESIGN_SCHEMA_VERSION = 1
MODELS = ("thesis", "derived")
_CONTROLLABILITY_RTOL = 1e-9


class UncontrollableError(ValueError):
    """The pair (A, B) is not completely state controllable."""


def _check_pair(A, B) -> tuple[np.ndarray, np.ndarray]:
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(-1)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"A must be a square matrix, got shape {A.shape}")
    if B.shape != (A.shape[0],):
        raise ValueError(f"B must be a vector of length {A.shape[0]} (one input), got shape {B.shape}")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise ValueError("A and B must be finite")
    return A, B


def controllability_matrix(A, B) -> np.ndarray:
    """Kalman's controllability matrix [B, AB, A^2 B, ..., A^(n-1) B] (as in Appendix B.2).

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n,) or (n, 1)

    Returns
    -------
    numpy.ndarray, shape (n, n)
    """
    A, B = _check_pair(A, B)
    cols = [B]
    for _ in range(A.shape[0] - 1):
        cols.append(A @ cols[-1])
    return np.column_stack(cols)


def check_controllable(A, B, rtol: float = _CONTROLLABILITY_RTOL) -> np.ndarray:
    """Return the controllability matrix, or raise :class:`UncontrollableError`.

    The rank is judged on the matrix with each column scaled to unit length (its columns grow
    like |A|^k, which would make an absolute tolerance meaningless): a singular value below
    ``rtol`` times the largest counts as zero.

    Raises
    ------
    UncontrollableError
        Naming the numerical rank and the smallest relative singular value.
    """
    W = controllability_matrix(A, B)
    norms = np.linalg.norm(W, axis=0)
    n = W.shape[0]
    # a column A^k B that is rounding next to |A|^k |B| vanishes (scaled to unit length, it would
    # count as a direction: R = 0, b = 0 leaves 3e-11 of 1e3 where the algebra has 0)
    reach = np.linalg.norm(np.asarray(A, dtype=float), 2) ** np.arange(n) * max(float(np.linalg.norm(W[:, 0])), 1e-300)
    vanishing = (norms == 0) | (norms < rtol * reach)
    W_scaled = np.where(vanishing, 0.0, W / np.where(vanishing, 1.0, norms))
    s = np.linalg.svd(W_scaled, compute_uv=False)
    rel = s / s[0] if s[0] > 0 else np.zeros_like(s)
    rank = int(np.count_nonzero(rel > rtol))
    if rank < n:
        raise UncontrollableError(
            f"the pair (A, B) is not controllable: the controllability matrix has rank {rank} of {n} "
            f"(smallest relative singular value {rel[-1]:.3g}); no state feedback can place all poles"
        )
    return W


#: the largest pole magnitude a design takes [1/s]: 1e4 is a 1.6 kHz loop, far past the op-amps'
#: bandwidth and the 1 ms co-simulation step
MAX_POLE = 1e4


def validate_poles(poles, n: int = 4, name: str = "poles") -> np.ndarray:
    """Check a set of desired poles: ``n`` finite numbers, closed under complex conjugation.

    Parameters
    ----------
    poles : sequence of complex
        Desired closed-loop poles [1/s]. Repeated poles are allowed.
    n : int
        The number of states.

    Returns
    -------
    numpy.ndarray of complex, shape (n,)
        The poles, imaginary parts below 1e-9 relative set to zero, sorted.

    Raises
    ------
    ValueError
        Wrong count, a non-number or non-finite value, or a complex pole without its conjugate.

    Examples
    --------
    >>> validate_poles([-2 + 1.5j, -2 - 1.5j, -10, -10]).tolist()
    [(-10+0j), (-10+0j), (-2-1.5j), (-2+1.5j)]
    >>> validate_poles([-2 + 1.5j, -2, -10, -10])
    Traceback (most recent call last):
    ...
    ValueError: poles must be closed under complex conjugation: (-2+1.5j) has no conjugate partner (-2-1.5j)
    """
    try:
        p = np.array(list(poles), dtype=complex).reshape(-1)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{name} must be a sequence of {n} numbers (real or complex), got {poles!r}") from None
    if p.size != n:
        raise ValueError(f"{name} must be {n} values, one per state, got {p.size}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{name} must be finite, got {p.tolist()}")
    if np.any(np.abs(p) > MAX_POLE):  # beyond it the gains overflow (and no circuit reaches them)
        raise ValueError(f"{name} must be at most {MAX_POLE:g} 1/s in magnitude, got {p.tolist()}")
    tol = 1e-9 * np.maximum(1.0, np.abs(p))
    p = np.where(np.abs(p.imag) <= tol, p.real + 0j, p)
    upper = [z for z in p if z.imag > 0]
    lower = [z for z in p if z.imag < 0]
    for z in upper:
        k = next((i for i, w in enumerate(lower) if abs(w - np.conj(z)) <= 1e-9 * max(1.0, abs(z))), None)
        if k is None:
            raise ValueError(
                f"{name} must be closed under complex conjugation: {complex(z)} has no conjugate partner "
                f"{complex(np.conj(z))}"
            )
        lower.pop(k)
    if lower:
        z = lower[0]
        raise ValueError(
            f"{name} must be closed under complex conjugation: {complex(z)} has no conjugate partner "
            f"{complex(np.conj(z))}"
        )
    return np.sort_complex(p)


def acker(A, B, poles) -> np.ndarray:
    """Ackermann's formula: K = [0 ... 0 1] W^-1 phi(A) (Appendix B.2).

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    B : array_like, shape (n,)
        Input vector (a single input).
    poles : sequence of complex
        Desired closed-loop poles [1/s], conjugate-closed; repeated poles allowed.

    Returns
    -------
    numpy.ndarray, shape (n,)
        The gain row K, so that eig(A - B K) = poles with u = -K x.

    Raises
    ------
    ValueError
        Invalid poles (:func:`validate_poles`), or an uncontrollable pair
        (:class:`UncontrollableError`).
    """
    A, B = _check_pair(A, B)
    n = A.shape[0]
    p = validate_poles(poles, n)
    W = check_controllable(A, B)
    coeffs = np.real(np.poly(p))  # s^n + a1 s^(n-1) + ... + an, real for a conjugate-closed set
    phi = np.zeros_like(A)
    for a in coeffs:  # Horner: polyvalm(poly(J), A)
        phi = phi @ A + a * np.eye(n)
    e_n = np.zeros(n)
    e_n[-1] = 1.0
    # [0 ... 0 1] W^-1 solved rather than inverted
    row = np.linalg.solve(W.T, e_n)
    return row @ phi


def lqr(A, B, Q, R) -> np.ndarray:
    """Linear-quadratic regulator gain K = R^-1 B^T P, P from the continuous Riccati equation.

    Parameters
    ----------
    A : array_like, shape (n, n)
    B : array_like, shape (n,)
    Q : array_like, shape (n,) or (n, n)
        State weight: its diagonal (n values) or a symmetric positive semi-definite matrix.
    R : float
        Input weight, positive [1/(N m)^2 in the cost's units].

    Returns
    -------
    numpy.ndarray, shape (n,)

    Raises
    ------
    ValueError
        Q not symmetric positive semi-definite of the right size, R not positive, an
        uncontrollable pair, or no stabilising solution (e.g. an unstable mode Q does not see).
    """
    import scipy.linalg

    A, B = _check_pair(A, B)
    n = A.shape[0]
    Qa = np.asarray(Q, dtype=float)
    if Qa.shape == (n,):
        Qa = np.diag(Qa)
    if Qa.shape != (n, n) or not np.all(np.isfinite(Qa)):
        raise ValueError(f"Q must be {n} finite diagonal weights or a {n}x{n} matrix, got shape {Qa.shape}")
    if not np.allclose(Qa, Qa.T, rtol=1e-12, atol=0):
        raise ValueError("Q must be symmetric")
    if np.min(np.linalg.eigvalsh(Qa)) < -1e-12 * max(1.0, np.max(np.abs(Qa))):
        raise ValueError(f"Q must be positive semi-definite, got eigenvalues {np.linalg.eigvalsh(Qa).tolist()}")
    if isinstance(R, bool) or not np.isscalar(R) or not np.isfinite(R) or float(R) <= 0:
        raise ValueError(f"R must be a positive finite scalar weight, got {R!r}")
    check_controllable(A, B)
    Bc = B.reshape(n, 1)
    try:
        P = scipy.linalg.solve_continuous_are(A, Bc, Qa, np.array([[float(R)]]))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(f"LQR has no stabilising solution for this Q and R: {exc}") from None
    K = (Bc.T @ P).reshape(n) / float(R)
    if np.max(np.linalg.eigvals(A - np.outer(B, K)).real) >= 0:
        raise ValueError(
            "LQR has no stabilising solution for this Q and R: a mode on or right of the imaginary axis "
            "is not weighted by Q"
        )
    return K


def closed_loop_poles(A, B, K) -> np.ndarray:
    """Eigenvalues of A - B K [1/s], sorted."""
    A, B = _check_pair(A, B)
    K = np.asarray(K, dtype=float).reshape(-1)
    return np.sort_complex(np.linalg.eigvals(A - np.outer(B, K)))


def system_gains(K, params: RigParams = THESIS_RIG) -> np.ndarray:
    """The summing amplifier's gains K_sys from K, exactly as ``Kz_system.m`` (Appendix B.3).

    Every signal passes through the servo amplifier and the motor (divide by Ka Km); then alpha
    is read by the pot (Kp), alpha_dot by the tachometer (Kt), beta by the pot and bridge
    (Kbp Kb), beta_dot by pot, bridge and differentiator (Kbp Kb Kd).

    Parameters
    ----------
    K : array_like, shape (..., 4)
        Gain row [N m/rad, N m s/rad, N m/rad, N m s/rad] (u = -K x).
    params : RigParams
        The rig's hardware gains.

    Returns
    -------
    numpy.ndarray, shape (..., 4)
        K_sys [V/V], so that the servo input is -K_sys . (sensor voltages).
    """
    if not isinstance(params, RigParams):
        raise ValueError(f"params must be a RigParams, got {params!r}")
    K = np.asarray(K, dtype=float)
    if K.shape[-1:] != (4,):
        raise ValueError(f"K must have 4 entries (one per state), got shape {K.shape}")
    p = params
    kz = K / p.Km / p.Ka  # the gains common to all inputs
    sensor = np.array([p.Kp, p.Kt, p.Kbp * p.Kb, p.Kbp * p.Kb * p.Kd])  # Appendix B.3
    return kz / sensor


def size_summer_for(kz_sys, **kwargs):
    """Size the summing amplifier's parts for the gains K_sys via :func:`pendulab.circuits.sizing.size_summer`.

    The servo input is -K_sys . (sensor voltages) (u = -K x), so the summer's target gains are
    -K_sys. Options not given default to the thesis summer's (``THESIS_TARGETS["summer"]``:
    Rf = 100 kOhm, E96, resistors 1 kOhm - 10 MOhm).

    Parameters
    ----------
    kz_sys : array_like, shape (4,)
        System gains [V/V] from :func:`system_gains`.
    **kwargs
        Passed to ``size_summer`` (``rf=``, ``series=``, ``pot=``, ``r_range=``).

    Returns
    -------
    pendulab.circuits.sizing.Sizing
        ``.parts`` (Rf, R1..R4, invert1..invert4, ...) and ``.achieved`` gains.

    Raises
    ------
    ValueError
        From the calculator, e.g. a gain out of reach of the resistor range.
    """
    from pendulab.circuits.sizing import THESIS_TARGETS, size_summer

    options = {k: v for k, v in THESIS_TARGETS["summer"].items() if k != "gains"}
    options.update(kwargs)
    gains = [-float(v) for v in np.asarray(kz_sys, dtype=float).reshape(-1)]
    return size_summer(gains, **options)


def linear_model(model: str | LinearModel = "thesis", params: RigParams = THESIS_RIG) -> LinearModel:
    """The named linear plant: ``"thesis"`` (eq. 2.66) or ``"derived"`` (linearised Lagrange)."""
    if isinstance(model, LinearModel):
        return model
    if model == "thesis":
        from pendulab.cosim.plant.thesis_model import thesis_linear_model

        return thesis_linear_model(params)
    if model == "derived":
        from pendulab.cosim.plant.derived import derived_linear_model

        return derived_linear_model(params)
    raise ValueError(f"model must be one of {', '.join(MODELS)}, got {model!r}")


def _fmt(v: float) -> str:
    return f"{v:.6g}"


@dataclass(frozen=True, eq=False)
class Design(Result):
    """A state-feedback design and what it implies for the hardware.

    Attributes
    ----------
    model : str
        The plant model's name (``"thesis"``, ``"derived"``).
    method : str
        ``"acker"`` or ``"lqr"``.
    A, B : numpy.ndarray
        The linear plant (4x4, 4).
    K : numpy.ndarray
        Gain row [N m/rad, N m s/rad, N m/rad, N m s/rad], u = -K x.
    kz_sys : numpy.ndarray
        Summer gains [V/V] (Appendix B.3).
    closed_loop_poles : numpy.ndarray
        eig(A - B K) [1/s].
    desired_poles : numpy.ndarray or None
        The poles asked for (Ackermann).
    Q, R : weights or None
        The LQR weights.
    params : RigParams
    summer : object or None
        The sizing calculator's result, None if it was not asked for.
    summer_error : str or None
        Why the summer could not be sized, if it could not.
    """

    model: str
    method: str
    A: np.ndarray
    B: np.ndarray
    K: np.ndarray
    kz_sys: np.ndarray
    closed_loop_poles: np.ndarray
    desired_poles: np.ndarray | None = None
    Q: Any = None
    R: Any = None
    params: RigParams = THESIS_RIG
    summer: Any = None
    summer_error: str | None = None
    schema_version: int = field(default=DESIGN_SCHEMA_VERSION, init=False)

    @property
    def stable(self) -> bool:
        """True if every closed-loop pole has a negative real part."""
        return bool(np.max(self.closed_loop_poles.real) < 0)

    def __repr__(self) -> str:
        K = ", ".join(f"{k:.4g}" for k in self.K)
        poles = ", ".join(f"{z.real:.3g}{z.imag:+.3g}j" if abs(z.imag) > 1e-9 else f"{z.real:.3g}"
                          for z in self.closed_loop_poles)
        return (f"Design({self.method} on the {self.model} model: K = [{K}], poles {poles}, "
                f"{'stable' if self.stable else 'UNSTABLE'})")

    def plot(self, ax=None):
        """The closed-loop poles in the s-plane; see :func:`pendulab.cosim.controller.figures.plot_design`."""
        from pendulab.cosim.controller.figures import plot_design

        return plot_design(self, fig=figure_for(ax))

    def summary(self) -> dict:
        """``model``, ``method``, ``stable``, the gains K and K_sys by state name and the slowest pole."""
        out = {"model": self.model, "method": self.method, "stable": self.stable}
        out.update({f"K_{n}": float(v) for n, v in zip(STATE_NAMES, self.K)})
        out.update({f"kz_sys_{n}": float(v) for n, v in zip(STATE_NAMES, self.kz_sys)})
        out["max_pole_real"] = float(np.max(self.closed_loop_poles.real))
        return out

    def _frame(self):
        return {"state": list(STATE_NAMES), "K": self.K, "kz_sys": self.kz_sys}

    def summer_dict(self) -> dict | None:
        """The summer's parts and achieved gains as plain data, or None."""
        if self.summer is None:
            return None
        parts = getattr(self.summer, "parts", {})
        achieved = getattr(self.summer, "achieved", None)
        out = {"parts": {k: _plain(v) for k, v in dict(parts).items()}}
        if achieved is not None:
            out["achieved"] = _plain(achieved)
        return out

    def to_dict(self) -> dict:
        """JSON-ready form; keys ``A``, ``B``, ``K``, ``kz_sys``, ``closed_loop_poles`` ([re, im])."""
        return {
            "schema_version": self.schema_version,
            "model": self.model,
            "method": self.method,
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "K": self.K.tolist(),
            "kz_sys": self.kz_sys.tolist(),
            "closed_loop_poles": pole_pairs(self.closed_loop_poles),
            "desired_poles": None if self.desired_poles is None else pole_pairs(self.desired_poles),
            "Q": _plain(self.Q),
            "R": _plain(self.R),
            "stable": self.stable,
            "params": self.params.to_dict(),
            "summer": self.summer_dict(),
            "summer_error": self.summer_error,
            "notes": list(self.notes),
        }


    @property
    def notes(self) -> tuple[str, ...]:
        """What the reader should know about the model: eq. (2.66) is the point mass's."""
        if self.model == "thesis" and self.params.I_cm != 0:
            return (f"eq. (2.66) is the thesis's point-mass pendulum: this rig's I_cm = {self.params.I_cm:.4g} kg m^2 "
                    f"is not in A and B; [design] model = \"derived\" (or --model derived) places the poles on "
                    f"the plant with it",)
        return ()

    def text(self) -> str:
        """A plain-text report: A, B, K, K_sys, closed-loop poles and the summer's parts."""
        lines = [f"model: {self.model}    method: {self.method}"]
        lines += [f"note: {n}" for n in self.notes]
        lines.append("A =")
        for row in self.A:
            lines.append("  [" + "  ".join(f"{v:>12.6g}" for v in row) + " ]")
        lines.append("B = [" + "  ".join(_fmt(v) for v in self.B) + " ]")
        if self.desired_poles is not None:
            lines.append("desired poles: " + ", ".join(pole_text(z) for z in self.desired_poles))
        if self.method == "lqr":
            lines.append(f"LQR weights: Q = {_plain(self.Q)}, R = {_plain(self.R)}")
        lines.append("K (u = -K x)   [N m/rad, N m s/rad, N m/rad, N m s/rad]:")
        for name, v in zip(STATE_NAMES, self.K):
            lines.append(f"  {name:<10} {v: .6g}")
        lines.append("K_sys (summer gains, Appendix B.3)   [V/V]:")
        for name, v in zip(STATE_NAMES, self.kz_sys):
            lines.append(f"  {name:<10} {v: .6g}")
        lines.append("closed-loop poles: " + ", ".join(pole_text(z) for z in self.closed_loop_poles)
                     + ("" if self.stable else "   (UNSTABLE)"))
        summer = self.summer_dict()
        if summer is not None:
            lines.append("summer parts:")
            for k, v in summer["parts"].items():
                lines.append(f"  {k:<10} {v}")
            ach = summer.get("achieved")
            if ach is not None:
                if isinstance(ach, dict):
                    ach = ", ".join(f"{k} {v:.6g}" for k, v in ach.items())
                lines.append(f"  achieved: {ach}")
        elif self.summer_error:
            lines.append(f"summer parts: not sized ({self.summer_error})")
        return "\n".join(lines)


def pole_text(z: complex, digits: int = 6) -> str:
    """A pole [1/s] as ``re+imj`` to ``digits`` significant digits (``re`` alone when its imaginary
    part is below 1e-9 of its size)."""
    z = complex(z)
    if abs(z.imag) < 1e-9 * max(1.0, abs(z)):
        return f"{z.real:.{digits}g}"
    return f"{z.real:.{digits}g}{'+' if z.imag > 0 else '-'}{abs(z.imag):.{digits}g}j"


def pole_pairs(poles) -> list:
    """Poles as JSON's ``[re, im]`` pairs."""
    return [[float(z.real), float(z.imag)] for z in poles]


def _plain(v):
    """Numbers, arrays, dicts and dataclasses as JSON-ready data."""
    import dataclasses

    if v is None or isinstance(v, (str, bool, int, float)):
        return v
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, complex):
        return [v.real, v.imag]
    from collections.abc import Mapping

    if isinstance(v, Mapping):  # dicts and the mappingproxies of a Sizing alike
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return {f.name: _plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
    if hasattr(v, "to_dict"):
        return _plain(v.to_dict())
    raise TypeError(f"cannot write {type(v).__name__} as JSON data: {v!r}")


def design_controller(
    model: str | LinearModel = "thesis",
    poles: Sequence[complex] | None = None,
    lqr_weights: tuple | None = None,
    params: RigParams = THESIS_RIG,
    summer: bool | dict = True,
) -> Design:
    """Design the state feedback for a plant model and size its summing amplifier.

    Parameters
    ----------
    model : {"thesis", "derived"} or LinearModel
        The linear plant: the thesis's eq. (2.66) or the derived linearisation.
    poles : sequence of complex, optional
        Desired closed-loop poles [1/s] for Ackermann's formula; the thesis's
        -2 +/- 1.5j, -10, -10 if neither ``poles`` nor ``lqr_weights`` is given.
    lqr_weights : (Q, R), optional
        Design by LQR instead: Q (4 diagonal weights or 4x4), R (positive scalar).
    params : RigParams
        The rig, for the model and for the system gains.
    summer : bool or dict
        Size the summer's parts (True), not (False), or a dict of keyword arguments for
        :func:`pendulab.circuits.sizing.size_summer` (``rf``, ``series``, ``r_range``, ``pot``). If the
        parts cannot be sized (a gain out of the resistors' reach), the design is still
        returned, with the reason in ``summer_error``.

    Returns
    -------
    Design

    Raises
    ------
    ValueError
        Bad poles or weights, both methods at once, an uncontrollable pair, bad params.

    Examples
    --------
    >>> d = design_controller("thesis", summer=False)
    >>> bool(d.stable), d.method
    (True, 'acker')
    """
    from pendulab.cosim.plant.thesis_model import THESIS_POLES

    if not isinstance(params, RigParams):
        raise ValueError(f"params must be a RigParams, got {params!r}")
    if poles is not None and lqr_weights is not None:
        raise ValueError("give either poles (Ackermann) or lqr_weights (LQR), not both")
    lin = linear_model(model, params)
    if lin.batch_size is not None:
        raise ValueError("design_controller takes a single (unbatched) linear model")
    if lqr_weights is not None:
        try:
            Q, R = lqr_weights
        except (TypeError, ValueError):
            raise ValueError(f"lqr_weights must be a pair (Q, R), got {lqr_weights!r}") from None
        K = lqr(lin.A, lin.B, Q, R)
        method, desired = "lqr", None
        Q = np.asarray(Q, dtype=float)
        R = float(R)
    else:
        desired = validate_poles(THESIS_POLES if poles is None else poles)
        K = acker(lin.A, lin.B, desired)
        method, Q, R = "acker", None, None
    kz = system_gains(K, params)
    cl = closed_loop_poles(lin.A, lin.B, K)
    sized, err = None, None
    if summer is not False:
        kwargs = summer if isinstance(summer, dict) else {}
        try:
            sized = size_summer_for(kz, **kwargs)
        except ImportError as exc:  # the circuits package without its sizing calculator
            err = f"sizing calculator not available ({exc})"
        except ValueError as exc:  # e.g. a gain beyond the resistor range: the design stands
            err = str(exc)
    return Design(model=lin.name, method=method, A=np.array(lin.A), B=np.array(lin.B), K=K, kz_sys=kz,
                  closed_loop_poles=cl, desired_poles=desired, Q=Q, R=R, params=params, summer=sized,
                  summer_error=err)
