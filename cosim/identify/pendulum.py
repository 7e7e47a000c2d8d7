"""The swing fit's model of the pendulum: a compiled fixed-step RK4 with the hinge's stick-slip.

``J_p phi'' = -m g L sin(phi) - b phi' - tau_c sign(phi')`` from a state (phi0, phidot0), for a
batch of parameter rows, sampled at the recording's times. The fit calls it for every residual
and every column of its finite-difference Jacobian, so it is compiled (numba, cached on disk the
trusted way: :mod:`pendulab.cosim.loop.numbacache`): a row of 4,000 steps costs microseconds, where
the same loop written over numpy arrays cost a millisecond a step's worth of calls (issue 26: the
coverage grid's cost).

The Coulomb term follows the physics of a hinge with dry friction, as the recordings' simulator
(:func:`pendulab.cosim.identify.simulate.stick_slip`) does: at rest the pendulum stays stuck while
gravity's torque is within tau_c; moving, the friction opposes the motion; where the velocity
crosses zero within a step the motion turns if gravity overcomes the friction the other way (the
rest of the step corrected for the friction's new sign, in velocity and angle) and sticks otherwise,
where it stopped. The corrections make the model continuous in its parameters where a turn or a
stop moves from one step to the next (the simulator's step-grid stop moved the angle by fa h^2,
which a finite-difference Jacobian read as a huge sensitivity: intervals ten times too narrow in
the coverage study's joint-friction cells). Both converge to the same motion as their steps
shrink (a test).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from pendulab.cosim.loop import numbacache

__all__ = ["simulate_pendulum"]


@njit(error_model="numpy", cache=False)
def _row(J, b, x, v, tc, mgl, h, n, xs):
    """One row's angle on the step grid, into ``xs[:n]``."""
    w2 = mgl / J
    d = b / J
    fa = tc / J
    coul = fa > 0
    dirn = 0.0 if v == 0 else math.copysign(1.0, v)
    hh, h6 = 0.5 * h, h / 6
    for i in range(n):
        xs[i] = x
        a0 = -w2 * math.sin(x)
        if coul and dirn == 0:
            if abs(a0) > fa:
                dirn = math.copysign(1.0, a0)
            else:            # stuck: gravity within the friction
                v = 0.0
                continue
        f = fa * dirn if coul else 0.0
        k1v = a0 - d * v - f
        x2, v2 = x + hh * v, v + hh * k1v
        k2v = -w2 * math.sin(x2) - d * v2 - f
        x3, v3 = x + hh * v2, v + hh * k2v
        k3v = -w2 * math.sin(x3) - d * v3 - f
        x4, v4 = x + h * v3, v + h * k3v
        k4v = -w2 * math.sin(x4) - d * v4 - f
        xn = x + h6 * (v + 2 * v2 + 2 * v3 + v4)
        vn = v + h6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        if coul and vn * dirn <= 0:
            # the velocity crossed zero within the step, at theta h: a turning point if gravity
            # overcomes the friction the other way (the rest of the step, tau, corrected for the
            # friction's new sign: 2 fa tau on the velocity, fa tau^2 on the angle), else the motion
            # sticks where it stopped (the step's cubic Hermite at theta). Both are continuous in the
            # parameters as the crossing moves from one step to the next: the fit's Jacobian by
            # finite differences sees the physics, not the step grid.
            theta = v / (v - vn) if v != vn else 1.0
            tau = (1 - theta) * h
            vr = vn + dirn * 2 * fa * tau
            if w2 * abs(math.sin(xn)) > fa and vr * dirn < 0:
                xn += dirn * fa * tau * tau
                vn, dirn = vr, -dirn
            else:
                t2 = theta * theta
                t3 = t2 * theta
                xn = ((2 * t3 - 3 * t2 + 1) * x + (t3 - 2 * t2 + theta) * h * v + (3 * t2 - 2 * t3) * xn
                      + (t3 - t2) * h * vn)
                vn, dirn = 0.0, 0.0
        x, v = xn, vn


@njit(error_model="numpy", cache=False)
def _batch(P, t_eval, mgl, h, out):
    n = int(math.ceil(t_eval[-1] / h)) + 1
    xs = np.empty(n)
    for j in range(P.shape[0]):
        _row(P[j, 0], P[j, 1], P[j, 2], P[j, 3], P[j, 4], mgl, h, n, xs)
        for k in range(t_eval.size):   # linear interpolation on the step grid (np.interp's, clamped)
            s = t_eval[k] / h
            i = int(math.floor(s))
            if i < 0:
                out[j, k] = xs[0]
            elif i >= n - 1:
                out[j, k] = xs[n - 1]
            else:
                a = s - i
                out[j, k] = xs[i] + a * (xs[i + 1] - xs[i])


_batch_cached = numbacache.cached(_batch)


def simulate_pendulum(p, t_eval, mgl, dt):
    """phi at ``t_eval`` (from 0, ascending) for parameter rows ``p`` = [J_p, b, phi0, phidot0, tau_c]
    (shape (k, 5)), the gravity torque's amplitude ``mgl`` = m g L [N m], the step ``dt`` [s].
    Rows with tau_c = 0 are viscous (no sticking)."""
    P = np.ascontiguousarray(np.atleast_2d(np.asarray(p, dtype=float)))
    t = np.ascontiguousarray(np.asarray(t_eval, dtype=float))
    out = np.empty((P.shape[0], t.size))
    if t.size:
        numbacache.configure()
        _batch_cached(P, t, float(mgl), float(dt), out)
    return out
