"""Describing-function prediction of the dead-zone limit cycle (Figure 6-2).

The loop is a linear part and one static nonlinearity, the motor's dead zone on the torque:
the plant x' = A x + B T_net, the controller's torque u = -C y (ideal: y = x, C = K), and
T_net = DZ(u). With a sinusoid of amplitude U at the dead zone's input, its output's fundamental
is N(U) U with (a dead zone of threshold delta and unit slope is one minus a saturation at delta)::

    N(U) = 1 - (2/pi) [asin(delta/U) + (delta/U) sqrt(1 - (delta/U)^2)],   U > delta
    N(U) = 0,                                                               U <= delta

Harmonic balance, 1 + N(U) G(jw) = 0 with the loop G(s) = C (sI - A)^-1 B, needs G(jw) real and
at most -1 (N is between 0 and 1): the frequency w where G crosses the negative real axis
beyond -1, then N = -1/G(jw), U from N, and the alpha amplitude
|e1^T (jwI - A)^-1 B| N U (the plant driven by the fundamental N U of the net torque).

What it predicts: N depends on U/delta only, so the limit cycle's amplitudes are proportional
to the threshold T_f and its frequency does not depend on it - on a linear plant exactly so for
the simulation as well (the loop is then homogeneous in x and T_f). With the thesis's model,
design and b = 0.004 the crossing is at 3.68 rad/s (0.586 Hz), G = -1.126, N = 0.888, and
alpha's amplitude 5.3 deg per mN m of T_f: 1.62 deg at 1 % of T_f, 16.2 deg at 10 %. The
simulation gives 1.835 and 18.35 deg at 0.549 Hz (Figure 6-2: "about 2" and "about 20"): the DF
is 11.5 % low and 7 % fast, as expected where the dead zone flattens the torque's waveform.
The limit cycle is stable: for U below the cycle's, N is smaller, the loop has less gain than at
the crossing and the motion grows (the open loop is unstable); above, it decays toward it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

__all__ = ["deadzone_df", "saturation_df", "loop_response", "DFPrediction", "predict_limit_cycle",
           "predict_for_config"]


def saturation_df(amplitude, threshold):
    """Describing function of a unit-slope saturation at ``threshold`` for input ``amplitude``."""
    a = np.asarray(amplitude, dtype=float)
    r = np.clip(np.divide(threshold, a, out=np.full_like(a, np.inf), where=a > 0), 0.0, 1.0)
    return (2 / math.pi) * (np.arcsin(r) + r * np.sqrt(1 - r * r))


def deadzone_df(amplitude, threshold):
    """Describing function of a unit-slope dead zone of half-width ``threshold`` (1 - saturation's).

    Examples
    --------
    >>> float(deadzone_df(1.0, 1.0)), round(float(deadzone_df(1e6, 1.0)), 5)
    (0.0, 1.0)
    """
    return 1.0 - saturation_df(amplitude, threshold)


def loop_response(A, B, C, w, out=None):
    """G(jw) = C (jwI - A)^-1 B, and optionally ``out`` (rows) (jwI - A)^-1 B, at each w [rad/s]."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(-1)
    C = np.asarray(C, dtype=float).reshape(-1)
    w = np.atleast_1d(np.asarray(w, dtype=float))
    n = A.shape[0]
    eye = np.eye(n)
    X = np.linalg.solve(1j * w[:, None, None] * eye - A, np.broadcast_to(B, (w.size, n))[..., None])[..., 0]
    G = X @ C
    if out is None:
        return G
    return G, X @ np.asarray(out, dtype=float).T


@dataclass(frozen=True)
class DFPrediction:
    """The describing function's limit cycle.

    Attributes
    ----------
    exists : bool
        False when G(jw) never crosses the negative real axis at or beyond -1.
    omega_rad_s, frequency_hz : float
        Its frequency.
    loop_gain : float
        G(jw) there (real, <= -1).
    df_gain : float
        N = -1/G.
    torque_amplitude_nm : float
        Amplitude U of the torque demanded at the dead zone's input [N m].
    alpha_amplitude_deg, theta_amplitude_deg, beta_amplitude_deg : float
        Amplitudes of alpha, alpha + beta and beta [deg].
    threshold_nm : float
    """

    exists: bool
    omega_rad_s: float
    frequency_hz: float
    loop_gain: float
    df_gain: float
    torque_amplitude_nm: float
    alpha_amplitude_deg: float
    theta_amplitude_deg: float
    beta_amplitude_deg: float
    threshold_nm: float

    def to_dict(self) -> dict:
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in self.__dict__.items()}


def _none(threshold):
    nan = float("nan")
    return DFPrediction(False, nan, nan, nan, nan, nan, nan, nan, nan, float(threshold))


def predict_limit_cycle(A, B, C, threshold, w_range=(1e-2, 1e3)) -> DFPrediction:
    """Harmonic balance of the loop (A, B, C) with a dead zone of ``threshold`` [N m] (module docstring).

    The first four states of A are [alpha, alpha_dot, beta, beta_dot]; any further ones (a
    controller's filter) are carried along.
    """
    thr = float(threshold)
    if not math.isfinite(thr) or thr < 0:
        raise ValueError(f"threshold must be a non-negative finite torque in N m, got {threshold!r}")
    A = np.asarray(A, dtype=float)
    w = np.logspace(math.log10(w_range[0]), math.log10(w_range[1]), 4000)
    G = loop_response(A, B, C, w)
    im = G.imag
    idx = np.nonzero(np.sign(im[:-1]) != np.sign(im[1:]))[0]
    cands = []
    for i in idx:
        try:
            wc = brentq(lambda v: float(loop_response(A, B, C, v)[0].imag), w[i], w[i + 1], xtol=1e-12)
        except ValueError:  # pragma: no cover
            continue
        g = float(loop_response(A, B, C, wc)[0].real)
        if g <= -1.0:
            cands.append((wc, g))
    if not cands or thr == 0:
        if cands and thr == 0:
            wc, g = cands[0]
            n = A.shape[0]
            rows = np.zeros((3, n))
            return DFPrediction(True, wc, wc / (2 * math.pi), g, -1 / g, 0.0, 0.0, 0.0, 0.0, 0.0)
        return _none(thr)
    wc, g = cands[0]
    N = -1.0 / g
    # invert N(U) = 1 - sat(U): monotone in U/delta on (1, inf)
    ratio = brentq(lambda r: float(deadzone_df(r, 1.0)) - N, 1.0 + 1e-12, 1e12, xtol=1e-14, rtol=1e-14)
    U = ratio * thr
    n = A.shape[0]
    rows = np.zeros((3, n))
    rows[0, 0] = 1.0
    rows[1, 0] = rows[1, 2] = 1.0
    rows[2, 2] = 1.0
    _, X = loop_response(A, B, C, wc, out=rows)
    amp = np.abs(X[0]) * N * U
    deg = 180 / math.pi
    return DFPrediction(True, wc, wc / (2 * math.pi), g, N, U, float(amp[0] * deg), float(amp[1] * deg),
                        float(amp[2] * deg), thr)


def predict_for_config(config) -> DFPrediction:
    """The prediction for a :class:`pendulab.cosim.loop.LoopConfig` (``ideal``: K on the model's
    linearisation; ``measured``: the six-state linearised chain); its dead-zone threshold
    (``deadzone_fraction`` T_f; a Coulomb model is taken at the same level). An asymmetric dead
    zone (``asymmetric_deadzone``, Appendix A.5) is taken as the symmetric one of its mean
    threshold: the bias its asymmetry drives is not in a single-input describing function."""
    from pendulab.cosim.loop import make_chain, make_design, make_friction
    from pendulab.cosim.plant.thesis_model import thesis_linear_model

    d = make_design(config)
    if config.model == "thesis":
        lin = thesis_linear_model(config.params)
        A, B = np.asarray(lin.A), np.asarray(lin.B)
    else:
        A, B = np.asarray(d.A), np.asarray(d.B)
    fr = make_friction(config.replace(friction="deadzone"))
    thr = 0.5 * (fr.threshold_pos + fr.threshold_neg)     # T_f times the fraction when symmetric
    if config.fidelity == "measured":
        chain = make_chain(config)
        M = chain.closed_loop_matrix(A, B, d.kz_sys, config.params, config.beta_dot_as_wired)
        Bt = np.zeros(6)
        Bt[:4] = B
        # M = A_ol + B_ol row: recover the torque row from the coupling the chain adds
        A_ol = M.copy()
        Bn = B / np.dot(B, B)
        row = Bn @ (M[:4, :] - np.pad(A, ((0, 0), (0, 2))))
        A_ol[:4, :] -= np.outer(B, row)
        return predict_limit_cycle(A_ol, Bt, -row, thr)
    return predict_limit_cycle(A, B, d.K, thr)
