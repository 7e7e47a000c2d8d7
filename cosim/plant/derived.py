"""The pendulum on its arcing base, derived from first principles, and linear plant models.

The derivation (:func:`derive`) is symbolic, in sympy, by Lagrange's equations in the
generalised coordinates alpha (base angle) and theta (pendulum angle from vertical), with the
thesis's conventions (Sections 2.2-2.4, Figure 2-2):

* alpha and theta positive clockwise, measured from vertical; the pivot P is at
  (R sin alpha, R cos alpha) from the motor axis Q (eqs. 2.5-2.6), the pendulum's mass at
  P + (L sin theta, L cos theta) (eqs. 2.11-2.12); beta = theta - alpha is the pendulum's angle
  relative to the base (Section 2.5.1);
* the base is a point mass M at R plus the motor-and-clamp inertia I = J + M_clamp R_clamp^2;
  the pendulum a rigid body of mass m with its centre of mass at L and a moment of inertia I_cm
  about that centre (0: the thesis's point mass), so its kinetic energy is that of its centre of
  mass plus I_cm theta_dot^2 / 2;
* the motor torque T is positive in +alpha (Section 2.4.2);
* losses by a Rayleigh function D = b beta_dot^2 / 2 + c alpha_dot^2 / 2: hinge damping b acts
  *between* pendulum and base (a torque -b beta_dot on the pendulum, +b beta_dot on the base),
  motor viscous friction c on the base alone.

The equations of motion are solved for the accelerations and generated into numpy code (common
subexpressions eliminated) kept in the tree as :mod:`pendulab.cosim.plant.equations`
(``pendulab equations`` regenerates it, ``--check`` finds it stale), and wrapped
by :class:`DerivedPlant`, whose :meth:`~DerivedPlant.rhs` maps (x, T) to x_dot on the state
x = [alpha, alpha_dot, beta, beta_dot] (eq. 2.65), broadcasting over leading batch axes.
The linearisation at the upright equilibrium is the symbolic Jacobian of the same expressions
(:func:`derived_linear_model`). No sympy runs in the integration loop.

:class:`LinearModel` is the common form of a linear plant (this module's linearisation and the
thesis's eq. 2.66, :mod:`pendulab.cosim.plant.thesis_model`); it has the same ``rhs``/``hold_torque`` interface
as :class:`DerivedPlant`, so the closed loop can take either.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any, NamedTuple, Sequence

import numpy as np

from pendulab.cosim.plant.params import THESIS_RIG, RigParams

__all__ = [
    "STATE_NAMES",
    "ALPHA",
    "ALPHA_DOT",
    "BETA",
    "BETA_DOT",
    "PARAM_NAMES",
    "Derivation",
    "derive",
    "DerivedPlant",
    "LinearModel",
    "derived_linear_model",
    "plant_coefficients",
]

STATE_NAMES = ("alpha", "alpha_dot", "beta", "beta_dot")  # eq. (2.65)
ALPHA, ALPHA_DOT, BETA, BETA_DOT = range(4)

# The parameters the equations of motion depend on, in the order of the compiled functions.
PARAM_NAMES = ("L", "m", "R", "g", "b", "c", "M", "I", "I_cm")


def plant_coefficients(params: RigParams | Sequence[RigParams]) -> tuple:
    """The values of :data:`PARAM_NAMES` for one rig (floats) or a batch (arrays of shape (n,)).

    Parameters
    ----------
    params : RigParams or sequence of RigParams
        One rig, or the variants of a batch.

    Returns
    -------
    tuple
        ``(L, m, R, g, b, c, M, I, I_cm)`` in SI units.
    """
    if isinstance(params, RigParams):
        return tuple(getattr(params, n) for n in PARAM_NAMES)
    seq = list(params)
    if not seq or not all(isinstance(p, RigParams) for p in seq):
        raise ValueError(
            f"params must be a RigParams or a non-empty sequence of RigParams, got {params!r}"
        )
    return tuple(np.array([getattr(p, n) for p in seq], dtype=float) for n in PARAM_NAMES)


class Derivation(NamedTuple):
    """The symbolic results of :func:`derive` (sympy objects).

    Attributes
    ----------
    symbols : dict
        Name -> sympy symbol: the state (``alpha``, ``alpha_dot``, ``beta``, ``beta_dot``), the
        torque ``T`` and the parameters of :data:`PARAM_NAMES`.
    lagrangian : sympy.Expr
        Kinetic minus potential energy, in alpha, theta and their rates.
    equations : tuple of sympy.Expr
        The Lagrange equations (alpha, theta), each ``= 0``, in the (alpha, beta) state.
    alpha_ddot, beta_ddot : sympy.Expr
        The accelerations solved from the equations, functions of state, T and parameters.
    energy : sympy.Expr
        Total mechanical energy (zero of potential at the motor axis' height) [J].
    A, B : sympy.Matrix
        Jacobians of x_dot with respect to x (4x4) and T (4x1) at x = 0, T = 0.
    """

    symbols: dict
    lagrangian: Any
    equations: tuple
    alpha_ddot: Any
    beta_ddot: Any
    energy: Any
    A: Any
    B: Any


@functools.lru_cache(maxsize=None)
def derive(hinge_reaction_on_base: bool = True) -> Derivation:
    """Derive the equations of motion symbolically (Lagrange), once per process.

    Parameters
    ----------
    hinge_reaction_on_base : bool
        True (the physics): the hinge's damping torque acts on pendulum and base, equal and
        opposite. False drops its reaction on the base, as the thesis's torque balance about Q
        (eqs. 2.44, 2.57) does; :mod:`pendulab.cosim.plant.compare` uses this to show that the one omission
        accounts for every difference between eq. (2.66) and the derived model.

    Returns
    -------
    Derivation
    """
    import sympy as sp

    t = sp.symbols("t")
    L, m, R, g, b, c, M, I = sp.symbols("L m R g b c M I", positive=True)
    I_cm = sp.symbols("I_cm", nonnegative=True)
    T = sp.symbols("T", real=True)
    al = sp.Function("alpha")(t)
    th = sp.Function("theta")(t)
    ald, thd = al.diff(t), th.diff(t)

    # Positions of the pivot and the pendulum mass, eqs. (2.5)-(2.6), (2.11)-(2.12). Only the
    # small speed-squared terms are trig-simplified (cos(alpha)cos(theta) + sin sin = cos(beta));
    # the rest stays unsimplified, as lambdify's common-subexpression pass takes care of it.
    xp, yp = R * sp.sin(al), R * sp.cos(al)
    x, y = xp + L * sp.sin(th), yp + L * sp.cos(th)
    v2_base = sp.trigsimp(sp.expand(sp.diff(xp, t) ** 2 + sp.diff(yp, t) ** 2))
    v2_mass = sp.trigsimp(sp.expand(sp.diff(x, t) ** 2 + sp.diff(y, t) ** 2))
    half = sp.Rational(1, 2)
    # the pendulum: its centre of mass's motion, and its spin about it (theta is the absolute angle)
    kinetic = half * I * ald**2 + half * M * v2_base + half * m * v2_mass + half * I_cm * thd**2
    potential = M * g * yp + m * g * y
    lag = kinetic - potential

    # Generalised forces: motor torque on alpha; hinge damping on beta_dot = theta_dot - alpha_dot
    # (on theta, and its reaction on alpha); motor viscous friction on alpha.
    beta_dot = thd - ald
    q_alpha = T - c * ald + (b * beta_dot if hinge_reaction_on_base else 0)
    q_theta = -b * beta_dot
    eqs_q = []
    for q, qd, force in ((al, ald, q_alpha), (th, thd, q_theta)):
        eqs_q.append(sp.diff(sp.diff(lag, qd), t) - sp.diff(lag, q) - force)

    # Into plain symbols of the (alpha, beta) state; theta = alpha + beta
    a, ad, be, bd = sp.symbols("alpha alpha_dot beta beta_dot", real=True)
    add_s, tdd_s = sp.symbols("alpha_ddot theta_ddot", real=True)
    subs = [
        (al.diff(t, 2), add_s),
        (th.diff(t, 2), tdd_s),
        (ald, ad),
        (thd, ad + bd),
        (al, a),
        (th, a + be),
    ]
    eqs = tuple(sp.expand(e.subs(subs)) for e in eqs_q)

    # The equations are linear in the accelerations: mass matrix and right-hand side, solved by
    # Cramer's rule (sympy's solve + simplify takes half a minute on the same expressions).
    mass, rhs = sp.linear_eq_to_matrix(eqs, [add_s, tdd_s])
    det = mass[0, 0] * mass[1, 1] - mass[0, 1] * mass[1, 0]
    alpha_ddot = (mass[1, 1] * rhs[0] - mass[0, 1] * rhs[1]) / det
    theta_ddot = (mass[0, 0] * rhs[1] - mass[1, 0] * rhs[0]) / det
    beta_ddot = theta_ddot - alpha_ddot

    energy = (kinetic + potential).subs(subs)

    # Linearisation at the upright equilibrium by the same expressions; at x = 0 the trig
    # functions are numbers, and each entry a rational function of the parameters.
    xs = sp.Matrix([a, ad, be, bd])
    f = sp.Matrix([ad, alpha_ddot, bd, beta_ddot])
    at0 = {a: 0, ad: 0, be: 0, bd: 0, T: 0}
    A = f.jacobian(xs).subs(at0).applyfunc(lambda e: sp.factor(sp.cancel(e)))
    B = f.diff(T).subs(at0).applyfunc(lambda e: sp.factor(sp.cancel(e)))

    symbols = {
        "alpha": a, "alpha_dot": ad, "beta": be, "beta_dot": bd, "T": T,
        "L": L, "m": m, "R": R, "g": g, "b": b, "c": c, "M": M, "I": I, "I_cm": I_cm,
    }
    return Derivation(symbols, lag, eqs, alpha_ddot, beta_ddot, energy, A, B)


class _Compiled(NamedTuple):
    accel_np: Any  # (alpha, alpha_dot, beta, beta_dot, T, *params) -> (alpha_ddot, beta_ddot)
    accel_math: Any  # the same for Python floats (a tuple)
    accel_math_for: Any  # (*params) -> accel_math specialised to one rig: (alpha, ..., T) -> tuple
    hold_np: Any  # (alpha, alpha_dot, beta, beta_dot, *params) -> holding torque
    energy_np: Any  # (alpha, alpha_dot, beta, beta_dot, *params) -> energy
    linear_np: Any  # (*params) -> (A entries, B entries)


@functools.lru_cache(maxsize=None)
def _compiled(hinge_reaction_on_base: bool = True) -> _Compiled:
    """The equations as code: the committed module :mod:`pendulab.cosim.plant.equations`, generated
    from :func:`derive` by ``pendulab equations`` (:mod:`pendulab.cosim.plant.codegen`)."""
    from pendulab.cosim.plant import equations

    suffix = "" if hinge_reaction_on_base else "_without_reaction"
    return _Compiled(**{n: getattr(equations, n + suffix) for n in _Compiled._fields})


def _check_state(x) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim == 0 or x.shape[-1] != 4:
        raise ValueError(
            f"x must be a state [alpha, alpha_dot, beta, beta_dot] with last axis of length 4, "
            f"got shape {x.shape}"
        )
    return x


@dataclass(frozen=True, eq=False)
class DerivedPlant:
    """The nonlinear plant of :func:`derive`, compiled to numpy.

    Parameters
    ----------
    params : RigParams or sequence of RigParams
        One rig, or the variants of a batch (then the leading axis of ``x`` is the variant).
    hinge_reaction_on_base : bool
        Keep True; False reproduces the thesis's omission (see :func:`derive`).

    Examples
    --------
    >>> plant = DerivedPlant()
    >>> xdot = plant.rhs([0.0, 0.0, 0.01, 0.0], 0.0)
    >>> xdot.shape, bool(xdot[3] > 0)   # the upright pendulum falls away
    ((4,), True)
    """

    params: RigParams | tuple = THESIS_RIG
    hinge_reaction_on_base: bool = True
    name: str = field(default="derived", init=False)

    def __post_init__(self):
        if not isinstance(self.params, RigParams):
            object.__setattr__(self, "params", tuple(self.params))
        if not isinstance(self.hinge_reaction_on_base, bool):
            raise ValueError(
                f"hinge_reaction_on_base must be True or False, got {self.hinge_reaction_on_base!r}"
            )
        coef = plant_coefficients(self.params)
        object.__setattr__(self, "_coef", coef)
        object.__setattr__(self, "_fns", _compiled(self.hinge_reaction_on_base))

    @property
    def batch_size(self) -> int | None:
        """Number of parameter variants, or None for a single rig."""
        return None if isinstance(self.params, RigParams) else len(self.params)

    def accelerations(self, x, torque):
        """Angular accelerations (alpha_ddot, beta_ddot) [rad/s^2] at state ``x`` under ``torque``.

        Parameters
        ----------
        x : array_like, shape (..., 4)
            State [alpha (rad), alpha_dot (rad/s), beta (rad), beta_dot (rad/s)].
        torque : array_like, shape (...)
            Net torque on the base in +alpha, motor minus Coulomb friction [N m].
        """
        x = _check_state(x)
        return self._fns.accel_np(x[..., 0], x[..., 1], x[..., 2], x[..., 3], torque, *self._coef)

    def rhs(self, x, torque) -> np.ndarray:
        """State derivative x_dot = f(x, T).

        Parameters
        ----------
        x : array_like, shape (..., 4)
            State [alpha (rad), alpha_dot (rad/s), beta (rad), beta_dot (rad/s)].
        torque : array_like, shape (...) broadcastable against ``x[..., 0]``
            Net torque on the base in +alpha [N m] (the motor's, after any friction model).

        Returns
        -------
        numpy.ndarray, shape (..., 4)
            [alpha_dot, alpha_ddot, beta_dot, beta_ddot].
        """
        if isinstance(x, np.ndarray) and x.shape == (4,) and self.batch_size is None and np.ndim(torque) == 0:
            # single state: plain-float code, no array temporaries
            a, ad, be, bd = x.tolist()
            add, bdd = self._fns.accel_math(a, ad, be, bd, float(torque), *self._coef)
            return np.array((ad, add, bd, bdd))
        x = _check_state(x)
        add, bdd = self._fns.accel_np(x[..., 0], x[..., 1], x[..., 2], x[..., 3], torque, *self._coef)
        add, bdd = np.broadcast_arrays(add, bdd)
        out = np.empty(add.shape + (4,))
        out[..., 0] = x[..., 1]
        out[..., 1] = add
        out[..., 2] = x[..., 3]
        out[..., 3] = bdd
        return out

    def hold_torque(self, x) -> np.ndarray:
        """The net base torque [N m] that gives alpha_ddot = 0 at state ``x`` (for stiction)."""
        x = _check_state(x)
        return np.asarray(
            self._fns.hold_np(x[..., 0], x[..., 1], x[..., 2], x[..., 3], *self._coef), dtype=float
        ) * np.ones(x.shape[:-1])

    def energy(self, x) -> np.ndarray:
        """Total mechanical energy [J] at state ``x`` (shape (..., 4)); potential zero at Q's height."""
        x = _check_state(x)
        return np.asarray(
            self._fns.energy_np(x[..., 0], x[..., 1], x[..., 2], x[..., 3], *self._coef), dtype=float
        ) * np.ones(x.shape[:-1])

    def linearize(self) -> "LinearModel":
        """The linear model at the upright equilibrium (symbolic Jacobian, evaluated)."""
        if self.batch_size is not None:
            return LinearModel.stack([derived_linear_model(p, self.hinge_reaction_on_base) for p in self.params])
        return derived_linear_model(self.params, self.hinge_reaction_on_base)


@dataclass(frozen=True, eq=False)
class LinearModel:
    """A linear plant x_dot = A x + B T on the state [alpha, alpha_dot, beta, beta_dot].

    Parameters
    ----------
    name : str
        ``"thesis"`` (eq. 2.66) or ``"derived"`` (linearised :func:`derive`), or another label.
    A : array_like, shape (..., 4, 4)
        State matrix [1/s, 1/s^2]; leading axes for a batch of variants.
    B : array_like, shape (..., 4)
        Input vector [rad/(s^2 N m)].
    params : RigParams or tuple of RigParams, optional
        The rig(s) the matrices were computed from.
    """

    name: str
    A: np.ndarray
    B: np.ndarray
    params: Any = None

    def __post_init__(self):
        A = np.array(self.A, dtype=float) + 0.0  # + 0.0 turns -0.0 (from -c/den, c = 0) into 0.0
        B = np.array(self.B, dtype=float) + 0.0
        if B.ndim >= 2 and B.shape[-1] == 1 and A.ndim == B.ndim:  # a column vector
            B = B[..., 0]
        if A.ndim < 2 or A.shape[-2:] != (4, 4):
            raise ValueError(f"A must have shape (..., 4, 4), got {A.shape}")
        if B.shape[-1:] != (4,) or B.shape[:-1] != A.shape[:-2]:
            raise ValueError(f"B must have shape {A.shape[:-2] + (4,)} to match A, got {B.shape}")
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
            raise ValueError("A and B must be finite")
        A.setflags(write=False)
        B.setflags(write=False)
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)

    @classmethod
    def stack(cls, models: Sequence["LinearModel"]) -> "LinearModel":
        """One batched model from several (leading axis = variant)."""
        models = list(models)
        if not models:
            raise ValueError("models must be a non-empty sequence of LinearModel")
        return cls(
            models[0].name,
            np.stack([mo.A for mo in models]),
            np.stack([mo.B for mo in models]),
            tuple(mo.params for mo in models),
        )

    @property
    def batch_size(self) -> int | None:
        """Number of variants, or None for a single model."""
        return None if self.A.ndim == 2 else int(np.prod(self.A.shape[:-2]))

    def rhs(self, x, torque) -> np.ndarray:
        """x_dot = A x + B T; ``x`` shape (..., 4), ``torque`` shape (...) [N m]."""
        x = np.asarray(x, dtype=float)
        return np.einsum("...ij,...j->...i", self.A, x) + np.asarray(torque, dtype=float)[..., None] * self.B

    def hold_torque(self, x) -> np.ndarray:
        """The torque [N m] that gives alpha_ddot = 0 at ``x``: -(A[1] . x) / B[1]."""
        x = np.asarray(x, dtype=float)
        return -np.einsum("...j,...j->...", self.A[..., 1, :], x) / self.B[..., 1]

    def eigenvalues(self) -> np.ndarray:
        """Open-loop poles [1/s]."""
        return np.linalg.eigvals(self.A)

    def to_dict(self) -> dict:
        """JSON-ready form: name, A (nested lists), B (list)."""
        return {"name": self.name, "A": self.A.tolist(), "B": self.B.tolist()}


def derived_linear_model(params: RigParams = THESIS_RIG, hinge_reaction_on_base: bool = True) -> LinearModel:
    """The derived plant linearised at upright (x = 0, T = 0), by the symbolic Jacobian.

    Parameters
    ----------
    params : RigParams
        The rig.
    hinge_reaction_on_base : bool
        See :func:`derive`.

    Returns
    -------
    LinearModel
        Named ``"derived"``.

    Examples
    --------
    >>> lin = derived_linear_model()
    >>> round(float(lin.A[1, 0]), 3)   # M g R / (M R^2 + I), as eq. (2.66)
    24.124
    """
    if not isinstance(params, RigParams):
        raise ValueError(f"params must be a RigParams, got {params!r}")
    a_entries, b_entries = _compiled(hinge_reaction_on_base).linear_np(*plant_coefficients(params))
    A = np.array([float(v) for v in a_entries]).reshape(4, 4)
    B = np.array([float(v) for v in b_entries])
    label = "derived" if hinge_reaction_on_base else "derived-without-hinge-reaction"
    return LinearModel(label, A, B, params)

