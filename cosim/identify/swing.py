"""The swing experiment: the hinge damping b (and L) from the hanging pendulum's free motion.

The base is held still and the pendulum released from an angle, to swing and come to rest
hanging down. The thesis's model of the pendulum is a point mass m at L on a viscous hinge
(eq. 2.1 with the pivot fixed; Section 5.2's b). About the hanging position, with phi the angle
from hanging,

    m L^2 phi'' = -m g L sin(phi) - b phi' - tau_c sign(phi')            (tau_c = 0 in the thesis)

The fit is an output-error least-squares fit of the pot voltage ``Kbp phi + offset`` with the
parameters L, b (and tau_c), the state at the first fitted sample and the offset all free; m,
g and the pot gain come from the rig. The moment of release need not be in the file: the fit
starts after the pendulum leaves its largest deflection. Confidence intervals come from the
Jacobian at the optimum. Two checks say whether the model's structure is right: the residuals'
whiteness (Ljung-Box), and the nested comparison with joint Coulomb friction (F-test).

With the thesis's b = 0.004 N m s/rad and m = 0.0636 kg the hinge is damped to zeta = 0.82:
released from 30 deg the pendulum overshoots by about 1 % and is at rest within a second, so
the "swing" is a single decay, which the fit handles as well as a long ring-down.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from pendulab.cosim.plant.params import THESIS_RIG, RigParams
from pendulab.circuits.tomltext import comment_text
from .fitting import Estimate, covariance_from_jacobian, derived, ljung_box, nested_f_test
from .recording import FitRefused, Recording

__all__ = ["SwingResult", "fit_swing", "JOINT_MODELS", "simulate_pendulum"]

JOINT_MODELS = ("auto", "viscous", "coulomb")
_WHITE_P = 1e-3  # below this Ljung-Box p-value the residuals are called structured
_F_P = 1e-3      # below this the Coulomb term is called real


def simulate_pendulum(p, t_eval, g, m, dt):
    """phi at ``t_eval`` (from 0) for parameter rows ``p`` = [L, b, phi0, phidot0, tau_c] (shape (k, 5)).

    A batched fixed-step RK4 with stick-slip for the Coulomb term (rows with tau_c = 0 have none).
    """
    p = np.atleast_2d(np.asarray(p, dtype=float))
    L, b, x, v, tc = (p[:, i].copy() for i in range(5))
    w2 = g / L
    d = b / (m * L * L)
    fa = tc / (m * L * L)
    coul = fa > 0
    n = int(math.ceil(t_eval[-1] / dt)) + 1
    xs = np.empty((n, p.shape[0]))
    dirn = np.sign(v)
    h = dt
    for i in range(n):
        xs[i] = x
        a0 = -w2 * np.sin(x)
        stuck = coul & (dirn == 0)
        go = stuck & (np.abs(a0) > fa)
        dirn = np.where(go, np.sign(a0), dirn)
        hold = stuck & ~go
        f = np.where(coul, fa * dirn, 0.0)
        k1x, k1v = v, a0 - d * v - f
        x2, v2 = x + 0.5 * h * k1x, v + 0.5 * h * k1v
        k2x, k2v = v2, -w2 * np.sin(x2) - d * v2 - f
        x3, v3 = x + 0.5 * h * k2x, v + 0.5 * h * k2v
        k3x, k3v = v3, -w2 * np.sin(x3) - d * v3 - f
        x4, v4 = x + h * k3x, v + h * k3v
        k4x, k4v = v4, -w2 * np.sin(x4) - d * v4 - f
        xn = x + h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        vn = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        cross = coul & (dirn != 0) & (vn * dirn <= 0)
        # a turning point (gravity overcomes the friction) or a stop; after the crossing the friction's
        # sign is the other one, corrected for the rest of the step
        theta = np.where(v != vn, v / np.where(v != vn, v - vn, 1.0), 1.0)
        vr = vn + dirn * 2 * fa * (1 - theta) * h
        turn = cross & (w2 * np.abs(np.sin(xn)) > fa) & (vr * dirn < 0)
        stop = cross & ~turn
        vn = np.where(stop | hold, 0.0, np.where(turn, vr, vn))
        xn = np.where(hold, x, xn)
        dirn = np.where(stop, 0.0, np.where(turn, -dirn, np.where(coul, dirn, np.sign(vn))))
        x, v = xn, vn
    tg = np.arange(n) * dt
    return np.stack([np.interp(t_eval, tg, xs[:, j]) for j in range(p.shape[0])])


@dataclass(frozen=True, eq=False)
class SwingResult:
    """What the swing experiment found (build with :func:`fit_swing`).

    Attributes
    ----------
    source : str
    joint_model : {"viscous", "coulomb"}
        The model reported (``auto`` picks Coulomb only when the data demand it).
    b, L : Estimate
        Hinge damping [N m s/rad] and the pivot-to-mass length [m] the period implies.
    tau_c : Estimate or None
        Joint Coulomb friction [N m], with the ``coulomb`` model.
    zeta, natural_frequency_hz : float
        The hanging pendulum's damping ratio and natural frequency (derived).
    rig : RigParams
    t_s, y_v, fit_v : numpy.ndarray
        The fitted samples (binned), the recording and the model [V].
    white_p : float
        Ljung-Box p-value of the reported model's residuals.
    viscous_white_p, coulomb_f_p : float
        Ljung-Box p-value of the viscous model's residuals; F-test p-value of adding tau_c (None
        when not tried: ``auto`` tries it only when the viscous residuals are structured).
    flags : tuple of str
        Warnings: structured residuals, L unlike the rig's, base not held.
    notes : tuple of str
        What cleaning and window selection did.
    """

    source: str
    joint_model: str
    b: Estimate
    L: Estimate
    tau_c: Estimate | None
    zeta: float
    natural_frequency_hz: float
    rig: RigParams
    t_s: np.ndarray
    y_v: np.ndarray
    fit_v: np.ndarray
    white_p: float
    viscous_white_p: float
    coulomb_f_p: float | None
    flags: tuple = ()
    notes: tuple = ()
    experiment: str = field(default="swing", init=False)

    @property
    def residual_v(self) -> np.ndarray:
        return self.y_v - self.fit_v

    @property
    def structure_ok(self) -> bool:
        """True when the residuals are white: the model's structure explains the recording."""
        return self.white_p >= _WHITE_P

    def estimates(self) -> dict:
        out = {"b": self.b, "L": self.L}
        if self.tau_c is not None:
            out["tau_c"] = self.tau_c
        return out

    def toml(self) -> str:
        """The configuration section to paste into the rig's TOML."""
        lines = ["# from 'pendulab identify swing' on " + comment_text(self.source),
                 "[friction]", f"b = {self.b.value:.4g}  # N m s/rad, 95 % CI {self.b.ci_low:.4g} .. {self.b.ci_high:.4g}"]
        if not self.L.contains(self.rig.L):
            lines += ["[pendulum]", f"L = {self.L.value:.4g}  # m, from the swing period (the config has "
                                    f"{self.rig.L:.4g})"]
        if self.tau_c is not None:
            lines.append(f"# joint Coulomb friction tau_c = {self.tau_c.value:.3g} N m: the rig's model has no "
                         f"such term")
        return "\n".join(lines) + "\n"

    def summary(self) -> str:
        lines = [f"swing experiment on {self.source} ({self.joint_model} hinge, {self.t_s.size} samples fitted)",
                 f"  {self.b}", f"  {self.L}  (rig: {self.rig.L:.4g} m)"]
        if self.tau_c is not None:
            lines.append(f"  {self.tau_c}")
        lines.append(f"  damping ratio zeta = {self.zeta:.3g}, natural frequency {self.natural_frequency_hz:.4g} Hz")
        lines.append(f"  residuals: rms {1e3 * float(np.sqrt(np.mean(self.residual_v ** 2))):.3g} mV, "
                     f"Ljung-Box p = {self.white_p:.3g} ({'white' if self.structure_ok else 'STRUCTURED'}); "
                     + ("joint Coulomb term not tried (residuals white)" if self.coulomb_f_p is None
                        else f"joint Coulomb term F-test p = {self.coulomb_f_p:.3g}"))
        lines += [f"  ! {f}" for f in self.flags]
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)

    __str__ = summary

    def __repr__(self):
        return f"SwingResult(b={self.b.value:.4g}, L={self.L.value:.4g}, model={self.joint_model!r})"

    def to_dict(self) -> dict:
        return {"experiment": "swing", "source": self.source, "joint_model": self.joint_model,
                "estimates": {k: e.to_dict() for k, e in self.estimates().items()},
                "zeta": self.zeta, "natural_frequency_hz": self.natural_frequency_hz,
                "rig_L_m": self.rig.L,
                "residual_rms_v": float(np.sqrt(np.mean(self.residual_v ** 2))),
                "white_p": self.white_p, "viscous_white_p": self.viscous_white_p,
                "coulomb_f_p": self.coulomb_f_p, "structure_ok": self.structure_ok,
                "flags": list(self.flags), "notes": list(self.notes), "toml": self.toml()}

    def plot(self, **kwargs):
        from pendulab.plots.identify import plot_fit

        return plot_fit(self, **kwargs)


def _noise_sigma(y):
    """Noise standard deviation from second differences (robust to the signal's own motion)."""
    d2 = np.diff(y, 2)
    return float(np.median(np.abs(d2 - np.median(d2))) / 0.6745 / math.sqrt(6.0))


def fit_swing(rec: Recording, rig: RigParams = THESIS_RIG, joint: str = "auto") -> SwingResult:
    """Fit the swing experiment (module docstring).

    Parameters
    ----------
    rec : Recording
        Columns ``t_s`` and ``beta_pot_v`` (or ``beta_v``, the bridge output, if the wiper was not
        recorded); ``alpha_v`` if present is checked to be still.
    rig : RigParams
        m, g and the pot gains (Kbp, or Kb Kbp for ``beta_v``); L is the starting value.
    joint : {"auto", "viscous", "coulomb"}
        The hinge model: the thesis's viscous one, with Coulomb friction added, or ``auto``
        (viscous unless the Coulomb term is significant).

    Raises
    ------
    RecordingError
        No beta column.
    FitRefused
        Too short, saturated, or no swing.
    """
    if joint not in JOINT_MODELS:
        raise ValueError(f"joint must be one of {', '.join(JOINT_MODELS)}, got {joint!r}")
    if not isinstance(rig, RigParams):
        raise ValueError(f"rig must be a RigParams, got {rig!r}")
    col = "beta_pot_v" if "beta_pot_v" in rec.columns else "beta_v" if "beta_v" in rec.columns else None
    if col is None:
        rec.require(["beta_pot_v"], "swing")
    gain = rig.Kbp if col == "beta_pot_v" else rig.Kbp * rig.Kb
    rec.check_length("swing", 50, 1.0)
    rec.check_saturation([col])
    notes = list(rec.notes)
    if col == "beta_v":
        notes.append("beta_pot_v not recorded: fitted the bridge output beta_v (gain Kb Kbp)")
    flags = []
    if "alpha_v" in rec.columns:
        _, ab, _ = rec.binned(["alpha_v"], 0.02)  # 20 ms means: the pot's noise is not motion
        moved = float(np.ptp(ab["alpha_v"])) / rig.Kp
        if moved > math.radians(2.0):
            flags.append(f"the base moved by {math.degrees(moved):.3g} deg during the swing: hold it still "
                         f"(the model assumes a fixed pivot)")

    dt_bin = max(2e-3, 0.5 / rec.rate_hz)
    t, yb, _ = rec.binned([col], dt_bin)
    y = yb[col]
    if t.size < 20:
        raise FitRefused(f"{rec.source}: too short for the swing experiment: {t.size} distinct samples")
    sigma = max(_noise_sigma(y), 1e-6)
    tail = y[int(0.8 * y.size):]
    rest = float(np.median(tail))
    dev = np.abs(y - rest)
    amp = float(dev.max())
    if amp < max(30 * sigma, gain * math.radians(2.0)):
        raise FitRefused(f"{rec.source}: no swing in column {col}: it moves by {1e3 * amp:.3g} mV at most "
                         f"(noise {1e3 * sigma:.2g} mV); release the pendulum from 20-40 deg")
    # the fit starts where the pendulum has left its largest deflection (the release, or a turning point)
    i_peak = int(np.argmax(dev))
    # (the largest sample sits some 4 sigma above a held plateau: leave the plateau by 10 sigma)
    below = np.flatnonzero(dev[i_peak:] < amp - 10 * sigma)
    i0 = i_peak + int(below[0]) if below.size else i_peak
    i0 = max(0, i0 - 1)
    moving = np.flatnonzero(dev > 6 * sigma)
    t_end = min(float(t[moving[-1]]) + 0.5 + 0.2 * (float(t[moving[-1]]) - float(t[i0])), float(t[-1]))
    win = (t >= t[i0]) & (t <= t_end)
    tw, yw = t[win] - t[i0], y[win]
    if tw.size < 20:
        raise FitRefused(f"{rec.source}: too short for the swing experiment: {tw.size} samples of motion after "
                         f"the release; record at least 100 Hz and until the pendulum is at rest")
    if float(np.std(tail)) > 10 * sigma:
        flags.append("the pendulum is still moving at the end of the recording: record until it hangs still")
    if i0 > 0:
        notes.append(f"fit from t = {t[i0]:.3f} s (the largest deflection) to {t_end:.3f} s")

    m, g = rig.m, rig.g
    # starting values: an equation-error fit on smoothed derivatives, the rig's values if that fails
    L0, b0 = rig.L, max(rig.b, 1e-5)
    phi = (yw - rest) / gain
    if tw.size >= 15:
        tu = np.arange(0.0, tw[-1], dt_bin)
        pu = np.interp(tu, tw, phi)
        wl = max(7, int(0.04 / dt_bin) | 1)
        if pu.size > wl + 2:
            from scipy.signal import savgol_filter  # at call: scipy.signal's import is heavy

            pd = savgol_filter(pu, wl, 3, deriv=1, delta=dt_bin)
            pdd = savgol_filter(pu, wl, 3, deriv=2, delta=dt_bin)
            X = np.column_stack([np.sin(pu), pd])
            c, *_ = np.linalg.lstsq(X, pdd, rcond=None)
            if c[0] < 0 and c[1] < 0 and 0.1 * rig.L < g / -c[0] < 10 * rig.L:
                L0 = g / -c[0]
                b0 = -c[1] * m * L0 * L0
            phid0 = float(pd[min(2, pd.size - 1)])
        else:
            phid0 = 0.0
    else:
        phid0 = 0.0
    phi0 = float(phi[0])
    dt_int = min(2e-3, 2 * math.pi * math.sqrt(L0 / g) / 100)

    def model(prows, with_tc):
        P = np.array(prows, dtype=float)
        rows = np.column_stack([P[:, 0], P[:, 1], P[:, 2], P[:, 3], P[:, 5] if with_tc else np.zeros(len(P))])
        return P[:, 4][:, None] + gain * simulate_pendulum(rows, tw, g, m, dt_int)

    def fit(with_tc, p_start):
        scale = np.array([L0, max(b0, 1e-4), max(abs(phi0), 0.05), max(abs(phi0) * 5, 0.1), gain * 0.05]
                         + ([0.01 * m * g * L0] if with_tc else []))

        def fun(p):
            return model([p], with_tc)[0] - yw

        def jac(p):
            h = 1e-5 * np.maximum(np.abs(p), scale)
            rows = [p] + [p + h[i] * np.eye(p.size)[i] for i in range(p.size)]
            out = model(rows, with_tc)
            return ((out[1:] - out[0]) / h[:, None]).T

        lo = [0.1 * L0, 0.0, -np.inf, -np.inf, -np.inf] + ([0.0] if with_tc else [])
        hi = [10 * L0, np.inf, np.inf, np.inf, np.inf] + ([np.inf] if with_tc else [])
        p_start = np.clip(p_start, np.array(lo) + 1e-12 * scale, hi)
        sol = least_squares(fun, p_start, jac=jac, bounds=(lo, hi), x_scale=scale, xtol=1e-8, ftol=1e-10,
                            max_nfev=30 if with_tc else 60)
        cov, dof = covariance_from_jacobian(sol.jac, sol.fun, sol.x.size)
        return sol, cov, dof

    p0 = np.array([L0, b0, phi0, phid0, rest])
    visc, cov_v, dof_v = fit(False, p0)
    rss_v = float(visc.fun @ visc.fun)
    white_v = ljung_box(visc.fun)[1]
    coul = None
    f_p = None  # the nested comparison runs when asked for, or when the viscous residuals are structured
    if joint == "coulomb" or (joint == "auto" and white_v < _WHITE_P):
        # the viscous fit's b has absorbed the friction: start from a few splits of the two, keep the best
        starts = [np.concatenate([visc.x * [1, share, 1, 1, 1], [level * m * g * visc.x[0]]])
                  for share, level in ((1.0, 0.02), (0.5, 0.01))]
        coul = min((fit(True, p) for p in starts), key=lambda f: float(f[0].fun @ f[0].fun))
        f_p = nested_f_test(rss_v, 5, float(coul[0].fun @ coul[0].fun), 6, tw.size)[1]
    use_c = joint == "coulomb" or (joint == "auto" and f_p is not None and f_p < _F_P and coul[0].x[5] > 0)
    sol, cov, dof = coul if use_c else (visc, cov_v, dof_v)
    x = sol.x
    b = Estimate.from_std("b", x[1], math.sqrt(max(cov[1, 1], 0)), "N m s/rad", dof)
    L = Estimate.from_std("L", x[0], math.sqrt(max(cov[0, 0], 0)), "m", dof)
    tau = Estimate.from_std("tau_c", x[5], math.sqrt(max(cov[5, 5], 0)), "N m", dof) if use_c else None
    zeta = derived("zeta", lambda q: q[1] / (2 * m * q[0] ** 2 * math.sqrt(g / q[0])), x, cov, "", dof).value
    white = ljung_box(sol.fun)[1]
    if white < _WHITE_P:
        flags.append(f"the residuals are not white (Ljung-Box p = {white:.2g}): the {'coulomb' if use_c else 'viscous'} "
                     f"hinge model misses structure in the recording"
                     + (f"; adding joint Coulomb friction improves the fit (F-test p = {f_p:.2g}), try --joint coulomb"
                        if not use_c and f_p is not None and f_p < _F_P else ""))
    if joint == "auto" and use_c:
        flags.append(f"the recording shows Coulomb friction in the joint (F-test p = {f_p:.2g}), "
                     f"which the rig's model (a viscous hinge, Section 5.2) does not have")
    if not L.contains(rig.L) and abs(L.value / rig.L - 1) > 0.02:
        flags.append(f"the swing period implies L = {L.value:.4g} m, the rig config has {rig.L:.4g} m")
    fit_v = sol.fun + yw
    return SwingResult(rec.source, "coulomb" if use_c else "viscous", b, L, tau, zeta,
                       math.sqrt(g / L.value) / (2 * math.pi), rig, tw + float(t[i0]), yw, fit_v, white, white_v,
                       f_p, tuple(flags), tuple(notes))
