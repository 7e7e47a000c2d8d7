"""Synthetic bench recordings of the rig, to rehearse the procedure and to test the fits.

Each function runs the rig's own model through an experiment and returns the
:class:`~pendulab.cosim.identify.recording.Recording` a logger would have written: sensor voltages with
Gaussian noise, offsets, an unknown start time, and optionally dropped and repeated samples.

The integrator here is deliberately not the fits' own: a scalar RK4 at 0.5 ms with explicit
stick-slip (a friction level holds the motion at rest until the applied torque exceeds the
static level; a velocity that crosses zero sticks), so a fit recovers the parameters only if its
model is right, not because it shares the generator's discretisation.

Sensor models (gains from the rig, :class:`pendulab.cosim.plant.params.RigParams`): ``beta_pot_v = Kbp phi +
offset`` (phi the pendulum's angle from hanging), ``alpha_v = Kp alpha + offset``,
``tach_v = Kt alpha_dot + offset``; ``servo_v`` is the commanded input.
"""
from __future__ import annotations

import math

import numpy as np

from pendulab.cosim.plant.motor import DEADZONE_V_NEG, DEADZONE_V_POS
from pendulab.cosim.plant.params import THESIS_RIG, RigParams
from .recording import Recording

__all__ = ["simulate_swing", "simulate_ramp", "simulate_step", "stick_slip", "SIMULATORS", "ramp_wave",
           "step_wave"]

_DT_SIM = 5e-4  # s


def stick_slip(applied, x0, v0, inertia, visc, levels, t_end_s, dt_s=_DT_SIM, u=None):
    """Integrate ``inertia x'' = applied(x, u(t)) - visc x' - friction`` with stick-slip.

    Parameters
    ----------
    applied : callable (x, u) -> float
        Torque apart from friction and the viscous term [N m], at angle x and input u.
    u : callable, optional
        The input against time (vectorised; evaluated once on the half-step grid); 0 if None.
    x0, v0 : float
        Initial angle [rad] and rate [rad/s].
    inertia : float
        [kg m^2].
    visc : float
        Viscous coefficient [N m s/rad].
    levels : 4 floats
        Kinetic friction opposing + and - motion, static (break-away) levels in + and - [N m];
        all zero: no Coulomb friction (no sticking).
    t_end_s, dt_s : float
        Duration and step [s].

    Returns
    -------
    t, x, v : numpy.ndarray
    """
    kp, kn, sp, sn = (float(v) for v in levels)
    coulomb = max(kp, kn, sp, sn) > 0
    n = int(math.ceil(t_end_s / dt_s)) + 1
    t = np.arange(n) * dt_s
    xs = np.empty(n)
    vs = np.empty(n)
    x, v = float(x0), float(v0)
    direction = (v > 0) - (v < 0)
    h = dt_s
    uu = (np.zeros(2 * n + 1) if u is None else np.asarray(u(np.arange(2 * n + 1) * (h / 2)), dtype=float)).tolist()
    for i in range(n):
        xs[i], vs[i] = x, v
        u0, uh, u1 = uu[2 * i], uu[2 * i + 1], uu[2 * i + 2]
        if coulomb and direction == 0:
            a0 = applied(x, u0)
            if a0 > sp:
                direction = 1
            elif a0 < -sn:
                direction = -1
            else:
                continue
        fr = (kp if direction > 0 else -kn) if coulomb else 0.0

        def acc(uk, xx, vv):
            return (applied(xx, uk) - visc * vv - fr) / inertia

        k1x, k1v = v, acc(u0, x, v)
        k2x, k2v = v + 0.5 * h * k1v, acc(uh, x + 0.5 * h * k1x, v + 0.5 * h * k1v)
        k3x, k3v = v + 0.5 * h * k2v, acc(uh, x + 0.5 * h * k2x, v + 0.5 * h * k2v)
        k4x, k4v = v + h * k3v, acc(u1, x + h * k3x, v + h * k3v)
        xn = x + h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        vn = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        if coulomb and vn * direction <= 0:
            # the velocity crossed zero within the step: a turning point if the applied torque overcomes
            # the static level the other way (the part of the step after the crossing corrected for the
            # friction's sign), else the motion sticks
            theta = v / (v - vn) if v != vn else 1.0
            vr = vn + direction * (kp + kn) / inertia * (1.0 - theta) * h
            a1 = applied(xn, u1)
            turns = (a1 < -sn) if direction > 0 else (a1 > sp)
            if turns and vr * direction < 0:
                vn, direction = vr, -direction
            else:
                vn, direction = 0.0, 0
        x, v = xn, vn
    return t, xs, vs


def _sample(source, t_sim, signals, rate_hz, t_end_s, noise_v, t0_s, drop, repeat, seed):
    """Sample ``signals`` (name -> values on ``t_sim``) at ``rate_hz`` as a logger would."""
    rng = np.random.default_rng(seed)
    ts = np.arange(0.0, t_end_s, 1.0 / rate_hz)
    cols = {}
    for name, y in signals.items():
        sd = noise_v.get(name, 0.0) if isinstance(noise_v, dict) else noise_v
        cols[name] = np.interp(ts, t_sim, y) + (rng.normal(0.0, sd, ts.size) if sd > 0 else 0.0)
    keep = np.ones(ts.size, dtype=bool)
    if drop > 0:
        keep[1:-1] = rng.random(ts.size - 2) >= drop
    idx = np.flatnonzero(keep)
    if repeat > 0:  # a logger that writes some rows twice
        rep = idx[rng.random(idx.size) < repeat]
        idx = np.sort(np.concatenate([idx, rep]))
    return Recording.from_arrays(ts[idx] + t0_s, source=source, **{k: v[idx] for k, v in cols.items()})


def _check(name, value, positive=False, nonnegative=False):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or not math.isfinite(value) \
            or (positive and value <= 0) or (nonnegative and value < 0):
        kind = "positive " if positive else "non-negative " if nonnegative else ""
        raise ValueError(f"{name} must be a {kind}finite number, got {value!r}")
    return float(value)


#: the simulated logger's bounds: a sampling rate [Hz], a noise std [V], a start time's size [s]
MAX_RATE_HZ, MAX_NOISE_V, MAX_T0_S = 100e3, 10.0, 1e10


def _common(rate_hz, noise_v, t0_s, drop, repeat):
    if not 0 < _check("rate_hz", rate_hz, positive=True) <= MAX_RATE_HZ:
        raise ValueError(f"rate_hz must be a sampling rate in (0, {MAX_RATE_HZ:g}] Hz, got {rate_hz!r}")
    if not _check("noise_v", noise_v, nonnegative=True) <= MAX_NOISE_V:
        raise ValueError(f"noise_v must be a noise std in [0, {MAX_NOISE_V:g}] V, got {noise_v!r}")
    if not abs(_check("t0_s", t0_s)) <= MAX_T0_S:
        raise ValueError(f"t0_s must be a start time in [-{MAX_T0_S:g}, {MAX_T0_S:g}] s, got {t0_s!r}")
    if not 0 <= drop < 0.5 or not 0 <= repeat < 0.5:
        raise ValueError(f"drop and repeat must be fractions in [0, 0.5), got {drop!r} and {repeat!r}")


def simulate_swing(params: RigParams = THESIS_RIG, *, b=None, L=None, I_cm=None, tau_c_nm=0.0, angle0_deg=30.0, hold_s=0.5,
                   t_end_s=6.0, rate_hz=1000.0, noise_v=1e-3, offset_v=2.5, t0_s=0.0, drop=0.0, repeat=0.0,
                   seed=0, source="<simulated swing>") -> Recording:
    """The swing experiment: base held, pendulum released from ``angle0_deg`` and left to hang.

    Parameters
    ----------
    params : RigParams
        The rig (m, g, Kbp, Kp; L and b unless given).
    b : float, optional
        Hinge damping [N m s/rad] (default ``params.b``).
    L : float, optional
        Pivot to the centre of mass [m] (default ``params.L``).
    I_cm : float, optional
        The pendulum's inertia about its centre of mass [kg m^2] (default ``params.I_cm``; a
        uniform rod hinged at its end has m L^2 / 3).
    tau_c_nm : float
        Coulomb friction in the joint [N m] (the thesis's model has none).
    angle0_deg : float
        Release angle from hanging [deg].
    hold_s : float
        Time the pendulum is held at the release angle before it is let go [s].
    t_end_s, rate_hz : float
        Recording length [s] and sampling rate [Hz].
    noise_v, offset_v : float
        Noise standard deviation and the pot's offset [V].
    t0_s : float
        The logger's time of the first sample [s].
    drop, repeat : float
        Fractions of samples dropped and written twice.
    seed : int
    """
    _common(rate_hz, noise_v, t0_s, drop, repeat)
    b = params.b if b is None else _check("b", b, nonnegative=True)
    L = params.L if L is None else _check("L", L, positive=True)
    I_cm = params.I_cm if I_cm is None else _check("I_cm", I_cm, nonnegative=True)
    tau = _check("tau_c_nm", tau_c_nm, nonnegative=True)
    m, g = params.m, params.g
    phi0 = math.radians(_check("angle0_deg", angle0_deg))
    hold = _check("hold_s", hold_s, nonnegative=True)
    t_sim, phi, _ = stick_slip(lambda x, u: -m * g * L * math.sin(x), phi0, 0.0, m * L * L + I_cm, b,
                               (tau, tau, tau, tau), max(t_end_s - hold, _DT_SIM))
    t_sim = np.concatenate([[0.0], t_sim + hold]) if hold > 0 else t_sim
    phi = np.concatenate([[phi0], phi]) if hold > 0 else phi
    signals = {"beta_pot_v": offset_v + params.Kbp * phi, "alpha_v": np.full(phi.size, 0.05)}
    return _sample(source, t_sim, signals, rate_hz, t_end_s, noise_v, t0_s, drop, repeat, seed)


def ramp_wave(t, amplitude_v, rate_v_s):
    """A triangle 0 -> +A -> -A -> 0 ..., slope ``rate_v_s`` [V]."""
    period = 4 * amplitude_v / rate_v_s
    ph = (np.asarray(t) / period) % 1.0
    return amplitude_v * np.where(ph < 0.25, 4 * ph, np.where(ph < 0.75, 2 - 4 * ph, 4 * ph - 4))


def step_wave(t, amplitude_v, on_s, period_s):
    """Rest, +A for ``on_s``, rest, -A for ``on_s``, rest: one cycle per ``period_s`` [V]."""
    ph = np.asarray(t) % period_s
    half = period_s / 2
    start = 0.25 * half
    return np.where((ph >= start) & (ph < start + on_s), amplitude_v,
                    np.where((ph >= half + start) & (ph < half + start + on_s), -amplitude_v, 0.0))


def _base(params, wave, threshold_pos_v, threshold_neg_v, static_pos_v, static_neg_v, c, t_end_s, alpha0):
    k = params.Ka * params.Km
    tp = _check("threshold_pos_v", threshold_pos_v, nonnegative=True)
    tn = -_check("threshold_neg_v", threshold_neg_v)
    if tn < 0:
        raise ValueError(f"threshold_neg_v must be zero or negative (Appendix A.5: -0.08 V), got {threshold_neg_v!r}")
    sp = tp if static_pos_v is None else _check("static_pos_v", static_pos_v, nonnegative=True)
    sn = tn if static_neg_v is None else -_check("static_neg_v", static_neg_v)
    if sp < tp or sn < tn:
        raise ValueError("the static (break-away) levels must be at least the kinetic thresholds")
    c = params.c if c is None else _check("c", c, nonnegative=True)
    mgr = params.M * params.g * params.R
    inertia = params.I + params.M * params.R**2

    def applied(a, v):  # motor torque and the bracket's gravity, M g R sin(alpha) (eq. 2.57, m = 0)
        return k * v + mgr * math.sin(a)

    t_sim, a, ad = stick_slip(applied, alpha0, 0.0, inertia, c, (k * tp, k * tn, k * sp, k * sn), t_end_s, u=wave)
    return t_sim, a, ad, wave(t_sim)


def _base_recording(params, t_sim, a, ad, v, rate_hz, t_end_s, noise_v, alpha_offset_v, tach_offset_v, t0_s,
                    drop, repeat, seed, source):
    signals = {"servo_v": v, "alpha_v": alpha_offset_v + params.Kp * a, "tach_v": tach_offset_v + params.Kt * ad}
    noise = {"servo_v": noise_v / 4, "alpha_v": noise_v, "tach_v": noise_v}
    return _sample(source, t_sim, signals, rate_hz, t_end_s, noise, t0_s, drop, repeat, seed)


def simulate_ramp(params: RigParams = THESIS_RIG, *, threshold_pos_v=DEADZONE_V_POS, threshold_neg_v=DEADZONE_V_NEG,
                  static_pos_v=None, static_neg_v=None, c=None, amplitude_v=0.18, rate_v_s=0.06, t_end_s=24.0,
                  rate_hz=500.0, noise_v=1e-3, alpha_offset_v=-0.5, tach_offset_v=0.01, t0_s=0.0, drop=0.0,
                  repeat=0.0, seed=0, source="<simulated ramp>") -> Recording:
    """The ramp experiment: pendulum removed, bracket hanging down, servo input a slow triangle.

    Parameters
    ----------
    params : RigParams
        The rig (Ka, Km, I, M, R, g, Kp, Kt; c unless given).
    threshold_pos_v, threshold_neg_v : float
        The dead zone at the servo input [V]: the kinetic Coulomb levels over K_a K_m (Appendix A.5:
        +0.12 V, -0.08 V).
    static_pos_v, static_neg_v : float, optional
        Break-away levels [V] (default: the thresholds, as the thesis's model has).
    c : float, optional
        Motor viscous friction [N m s/rad] (default ``params.c``).
    amplitude_v, rate_v_s : float
        The triangle's amplitude [V] and slope [V/s].
    Other parameters as :func:`simulate_swing`.
    """
    _common(rate_hz, noise_v, t0_s, drop, repeat)
    A = _check("amplitude_v", amplitude_v, positive=True)
    r = _check("rate_v_s", rate_v_s, positive=True)
    sim = _base(params, lambda t: ramp_wave(t, A, r), threshold_pos_v, threshold_neg_v, static_pos_v,
                static_neg_v, c, t_end_s, math.pi)
    return _base_recording(params, *sim, rate_hz, t_end_s, noise_v, alpha_offset_v, tach_offset_v, t0_s, drop,
                           repeat, seed, source)


def simulate_step(params: RigParams = THESIS_RIG, *, threshold_pos_v=DEADZONE_V_POS,
                  threshold_neg_v=DEADZONE_V_NEG, c=None, amplitude_v=0.35, on_s=0.4, period_s=6.0, t_end_s=12.0,
                  rate_hz=500.0, noise_v=1e-3, alpha_offset_v=-0.5, tach_offset_v=0.01, t0_s=0.0, drop=0.0,
                  repeat=0.0, seed=0, ka_km_scale=1.0, source="<simulated step>") -> Recording:
    """The step experiment: pendulum removed, bracket hanging down, servo input pulses of +/- ``amplitude_v``.

    ``ka_km_scale`` scales the motor's true K_a K_m against the rig's (a rig whose amplifier gain
    is not what its config says), to test that the step finds it. Other parameters as
    :func:`simulate_ramp`; ``on_s`` is each pulse's length, ``period_s`` one +/- cycle [s].
    """
    _common(rate_hz, noise_v, t0_s, drop, repeat)
    A = _check("amplitude_v", amplitude_v, positive=True)
    true = params.with_overrides(Ka=params.Ka * _check("ka_km_scale", ka_km_scale, positive=True))
    on = _check("on_s", on_s, positive=True)
    per = _check("period_s", period_s, positive=True)
    # the thresholds are torques: the same torque at the scaled gain is a smaller voltage
    s = 1.0 / true.Ka * params.Ka
    sim = _base(true, lambda t: step_wave(t, A, on, per), threshold_pos_v * s, threshold_neg_v * s, None, None, c,
                t_end_s, math.pi)
    return _base_recording(params, *sim, rate_hz, t_end_s, noise_v, alpha_offset_v, tach_offset_v, t0_s, drop,
                           repeat, seed, source)


SIMULATORS = {"swing": simulate_swing, "ramp": simulate_ramp, "step": simulate_step}
