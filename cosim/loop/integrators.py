"""The fixed-step schemes: classical RK4 and ETD2RK on the loop linearised in its regime."""
from __future__ import annotations

import functools

import numpy as np


from pendulab.cosim.loop.stage import _make_stage

def _rk4_advance(P, stage):
    """advance(t, a, ad, b, bd, z1, z2, k1b, k1d, v1, act, na, nt, nb) -> the states after one
    classical RK4 step (stage 1 given: the accelerations and bridge output at t)."""
    h = P["h"]
    h2, h6 = 0.5 * h, h / 6.0
    measured = P["fidelity"] == "measured"
    W, S = (P["w1w2"], P["w1pw2"]) if measured else (0.0, 0.0)

    if P.get("int") is not None:
        def advance(t, a, ad, b, bd, z1, z2, k1b, k1d, v1, act, na, nt, nb, q, qd1):
            return _rk4_rest(stage, t, h, h2, h6, a, ad, b, bd, z1, z2, k1b, k1d, v1, measured, W, S, na, nt, nb,
                             q, qd1)
        return advance

    def advance(t, a, ad, b, bd, z1, z2, k1b, k1d, v1, act, na, nt, nb):
        return _rk4_rest(stage, t, h, h2, h6, a, ad, b, bd, z1, z2, k1b, k1d, v1, measured, W, S, na, nt, nb)

    return advance


def _regime_stages(P, ops):
    """The stage closed (friction and compensator off) and open (no torque), for linearising."""
    closed = dict(P, friction="none", compensator=False, ref=None, dither=None)
    opened = dict(closed)
    if P["fidelity"] == "measured":
        opened["KaKm"] = 0.0
    else:
        opened.update(K0=0.0, K1=0.0, K2=0.0, K3=0.0)
        if P.get("int") is not None:  # the integrator still integrates; its torque is cut off
            opened["int"] = dict(P["int"], kI=0.0)
    return _make_stage(closed, ops), _make_stage(opened, ops)


def _jacobian(stage, P, n, scalar, eps=1e-6):
    """The loop's Jacobian at its equilibrium (plant at rest at the origin, the filter settled on
    the bridge's output there), by central differences of ``stage``: (d, d), or (n, d, d) for a
    batch; d = 4 (plant) or 6 (plant and the differentiator's filter), one more with the
    integrator on alpha (its state last)."""
    measured = P["fidelity"] == "measured"
    integ = P.get("int") is not None
    d = (6 if measured else 4) + integ
    W, S = (P["w1w2"], P["w1pw2"]) if measured else (0.0, 0.0)
    zero = 0.0 if scalar else np.zeros(n)

    def rhs(x):
        a, ad, b, bd = x[:4]
        z1, z2 = (x[4], x[5]) if measured else (zero, zero)
        q = x[d - 1] if integ else zero
        add, bdd, vb, *rest = stage(0.0, a, ad, b, bd, z2, zero, zero, zero, q)
        out = [ad, add, bd, bdd] + ([z2, vb - W * z1 - S * z2] if measured else []) + ([rest[-1]] if integ else [])
        return out if scalar else [np.broadcast_to(np.asarray(v, dtype=float), (n,)) for v in out]

    x_eq = [zero] * d
    if measured:
        vb0 = stage(0.0, zero, zero, zero, zero, zero, zero, zero, zero)[2]
        x_eq[4] = vb0 / W
    J = np.empty((n, d, d))
    for j in range(d):
        xp, xm = list(x_eq), list(x_eq)
        xp[j] = xp[j] + eps
        xm[j] = xm[j] - eps
        for i, (fp, fm) in enumerate(zip(rhs(xp), rhs(xm))):
            J[:, i, j] = (fp - fm) / (2.0 * eps)
    return J[0] if scalar else J


_ETD2_CACHE: dict = {}
_ETD2_CACHE_SIZE = 4096


@functools.lru_cache(maxsize=1)
def _blas_controller():
    """threadpoolctl's controller of the loaded BLAS (None without threadpoolctl)."""
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # pragma: no cover - a dependency; the matrices are the same without it
        return None
    return ThreadpoolController()


def _expm_one_thread(Z):
    """scipy's expm with BLAS on one thread: the matrices are 12x12 or 18x18, for which a
    second BLAS thread only waits (18 us alone, milliseconds when the machine is busy)."""
    from scipy.linalg import expm

    ctl = _blas_controller()
    if ctl is None:  # pragma: no cover
        return expm(Z)
    with ctl.limit(limits=1, user_api="blas"):
        return expm(Z)


def etd2_matrices(J, h):
    """ETD2RK's matrices for x' = J x + N(x) over a step h: G1 = h phi1(hJ), G2 = h phi2(hJ)
    and Q = G1 - G2 - G2 J G1 (phi1(z) = (e^z - 1)/z, phi2(z) = (e^z - 1 - z)/z^2), from one
    exponential of the augmented matrix [[hJ, I, 0], [0, 0, I], [0, 0, 0]]. ``J`` may be stacked
    (..., d, d). With k = f(x) the loop's derivative, one step is

        p = x + G1 k(x),      x_next = x + Q k(x) + G2 k(p)

    (Cox and Matthews's ETD2RK written in the full derivative): exact when N is constant.

    Each distinct (J, h) is computed once per process (a design's loop, linearised, is the same
    in every run of it) and kept: the arrays returned are read-only and shared.
    """
    J = np.asarray(J, dtype=float)
    h = float(h)
    if J.ndim == 2:
        return _etd2_cached(J, h)
    flat = J.reshape((-1,) + J.shape[-2:])
    mats = [_etd2_cached(Ji, h) for Ji in flat]
    return tuple(np.stack([m[k] for m in mats]).reshape(J.shape) for k in range(3))


def _etd2_cached(J, h):
    key = (J.shape, J.tobytes(), h)
    hit = _ETD2_CACHE.get(key)
    if hit is None:
        hit = _etd2_compute(J, h)
        for a in hit:
            a.setflags(write=False)
        if len(_ETD2_CACHE) >= _ETD2_CACHE_SIZE:
            _ETD2_CACHE.pop(next(iter(_ETD2_CACHE)))
        _ETD2_CACHE[key] = hit
    return hit


def _etd2_compute(J, h):
    d = J.shape[-1]
    Z = np.zeros((3 * d, 3 * d))
    Z[:d, :d] = h * J
    Z[:d, d:2 * d] = np.eye(d)
    Z[d:2 * d, 2 * d:] = np.eye(d)
    E = _expm_one_thread(Z)
    G1, G2 = h * E[:d, d:2 * d], h * E[:d, 2 * d:]
    Q = G1 - G2 - G2 @ J @ G1
    return G1, G2, Q


@functools.lru_cache(maxsize=None)
def _affine_factory(d: int, n_mats: int):
    """make(c...) -> f(x_0..x_{d-1}, v0_0.., v1_0.., ...) = x + M0 v0 + M1 v1 + ..., plain floats.

    The arithmetic is written out once per shape (d, number of matrices) and compiled; the
    matrices' entries are the factory's arguments, so each run binds its own without compiling.
    """
    coef = [f"c{m}_{i}_{j}" for m in range(n_mats) for i in range(d) for j in range(d)]
    args = [f"x{i}" for i in range(d)] + [f"v{m}_{j}" for m in range(n_mats) for j in range(d)]
    rows = [" + ".join([f"x{i}"] + [f"c{m}_{i}_{j} * v{m}_{j}" for m in range(n_mats) for j in range(d)])
            for i in range(d)]
    src = (f"def make({', '.join(coef)}):\n"
           f"    def affine({', '.join(args)}):\n"
           f"        return ({', '.join(rows)},)\n"
           f"    return affine\n")
    ns: dict = {}
    exec(compile(src, f"<affine {d}x{n_mats}>", "exec"), {}, ns)  # noqa: S102 - our own generated arithmetic
    return ns["make"]


def _affine(*mats):
    """A plain-float function x, v0, v1, ... -> x + M0 v0 + M1 v1 + ... (no array temporaries)."""
    d = mats[0].shape[0]
    return _affine_factory(d, len(mats))(*[float(v) for M in mats for v in np.asarray(M).ravel()])


def _etd2_advance(P, stage, ops, scalar):
    """advance(...) as :func:`_rk4_advance`, by ETD2RK on the loop linearised in its regime.

    The loop is linearised twice at its equilibrium: closed (the torque follows the controller)
    and open (no torque reaches the plant: inside the dead zone, or the summer at its rail).
    Each step takes the regime of its start (``act``, from stage 1) and integrates the
    linearised loop exactly, the remainder f(x) - J x (the dead zone's offset, the plant's and
    the bridge's nonlinearity, the reference, noise) to second order.
    """
    h = P["h"]
    n = P["n"]
    measured = P["fidelity"] == "measured"
    W, S = (P["w1w2"], P["w1pw2"]) if measured else (0.0, 0.0)
    closed, opened = _regime_stages(P, ops)
    mats = {}
    for key, st in ((True, closed), (False, opened)):
        J = _jacobian(st, P, n, scalar)
        if not scalar and np.all(J == J[:1]):
            J = J[0]
        mats[key] = etd2_matrices(J, h)
    if P.get("int") is not None:
        return _etd2_advance_integral(P, stage, mats, scalar)
    if scalar:
        fns = {k: (_affine(G1), _affine(Q, G2)) for k, (G1, G2, Q) in mats.items()}
        if measured:
            def advance(t, a, ad, b, bd, z1, z2, k1b, k1d, v1, act, na, nt, nb):
                r1 = v1 - W * z1 - S * z2
                point, step = fns[act]
                p0, p1, p2, p3, p4, p5 = point(a, ad, b, bd, z1, z2, ad, k1b, bd, k1d, z2, r1)
                k2b, k2d, v2 = stage(t + h, p0, p1, p2, p3, p5, na, nt, nb)[:3]
                return step(a, ad, b, bd, z1, z2, ad, k1b, bd, k1d, z2, r1,
                            p1, k2b, p3, k2d, p5, v2 - W * p4 - S * p5)
        else:
            def advance(t, a, ad, b, bd, z1, z2, k1b, k1d, v1, act, na, nt, nb):
                point, step = fns[act]
                p0, p1, p2, p3 = point(a, ad, b, bd, ad, k1b, bd, k1d)
                k2b, k2d = stage(t + h, p0, p1, p2, p3, 0.0, na, nt, nb)[:2]
                a, ad, b, bd = step(a, ad, b, bd, ad, k1b, bd, k1d, p1, k2b, p3, k2d)
                return a, ad, b, bd, z1, z2
        return advance

    def mv(M, V):
        return M @ V if M.ndim == 2 else np.einsum("nij,jn->in", M, V)

    def advance(t, a, ad, b, bd, z1, z2, k1b, k1d, v1, act, na, nt, nb):
        if measured:
            X = np.array(np.broadcast_arrays(a, ad, b, bd, z1, z2), dtype=float)
            K1 = np.array(np.broadcast_arrays(ad, k1b, bd, k1d, z2, v1 - W * z1 - S * z2), dtype=float)
        else:
            X = np.array(np.broadcast_arrays(a, ad, b, bd), dtype=float)
            K1 = np.array(np.broadcast_arrays(ad, k1b, bd, k1d), dtype=float)
        act = np.broadcast_to(act, (n,))
        keys = [k for k in (True, False) if (act if k else ~act).any()]
        pts = {k: X + mv(mats[k][0], K1) for k in keys}
        Pt = pts[keys[0]] if len(keys) == 1 else np.where(act, pts[True], pts[False])
        zp = Pt[5] if measured else 0.0
        k2b, k2d, v2 = stage(t + h, Pt[0], Pt[1], Pt[2], Pt[3], zp, na, nt, nb)[:3]
        if measured:
            K2 = np.array(np.broadcast_arrays(Pt[1], k2b, Pt[3], k2d, Pt[5], v2 - W * Pt[4] - S * Pt[5]), dtype=float)
        else:
            K2 = np.array(np.broadcast_arrays(Pt[1], k2b, Pt[3], k2d), dtype=float)
        nxt = {k: X + mv(mats[k][2], K1) + mv(mats[k][1], K2) for k in keys}
        Xn = nxt[keys[0]] if len(keys) == 1 else np.where(act, nxt[True], nxt[False])
        if measured:
            return Xn[0], Xn[1], Xn[2], Xn[3], Xn[4], Xn[5]
        return Xn[0], Xn[1], Xn[2], Xn[3], z1, z2

    return advance


def _rk4_rest(stage, t, h, h2, h6, a, ad, b, bd, z1, z2, k1b, k1d, v1, measured, W, S, na, nt, nb,
              qi=None, qd1=None):
    """Stages 2-4 of one classical RK4 step and its result, for floats (one run) or arrays (a
    batch): the plant's four states and, in the measured loop, the differentiator's two, z1 and z2,
    with z1' = z2, z2' = v - W z1 - S z2 (v: the bridge output the stage returns). With the
    integrator's state ``qi`` (and its derivative ``qd1`` at t) it is advanced too and returned
    seventh."""
    integ = qi is not None
    i2 = i3 = i4 = 0.0
    th = t + h2
    ad2, bd2 = ad + h2 * k1b, bd + h2 * k1d
    q2 = q3 = q4 = z2
    if measured:
        r1 = v1 - W * z1 - S * z2
        p2, q2 = z1 + h2 * z2, z2 + h2 * r1
    if integ:
        i2 = qi + h2 * qd1
    s2 = stage(th, a + h2 * ad, ad2, b + h2 * bd, bd2, q2, na, nt, nb, i2)
    k2b, k2d, v2 = s2[0], s2[1], s2[2]
    ad3, bd3 = ad + h2 * k2b, bd + h2 * k2d
    if measured:
        r2 = v2 - W * p2 - S * q2
        p3, q3 = z1 + h2 * q2, z2 + h2 * r2
    if integ:
        i3 = qi + h2 * s2[7]
    s3 = stage(th, a + h2 * ad2, ad3, b + h2 * bd2, bd3, q3, na, nt, nb, i3)
    k3b, k3d, v3 = s3[0], s3[1], s3[2]
    ad4, bd4 = ad + h * k3b, bd + h * k3d
    if measured:
        r3 = v3 - W * p3 - S * q3
        p4, q4 = z1 + h * q3, z2 + h * r3
    if integ:
        i4 = qi + h * s3[7]
    s4 = stage(t + h, a + h * ad3, ad4, b + h * bd3, bd4, q4, na, nt, nb, i4)
    k4b, k4d, v4 = s4[0], s4[1], s4[2]
    if measured:
        r4 = v4 - W * p4 - S * q4
        z1, z2 = (z1 + h6 * (z2 + 2 * q2 + 2 * q3 + q4),
                  z2 + h6 * (r1 + 2 * r2 + 2 * r3 + r4))
    out = (a + h6 * (ad + 2 * ad2 + 2 * ad3 + ad4), ad + h6 * (k1b + 2 * k2b + 2 * k3b + k4b),
           b + h6 * (bd + 2 * bd2 + 2 * bd3 + bd4), bd + h6 * (k1d + 2 * k2d + 2 * k3d + k4d), z1, z2)
    if integ:
        return out + (qi + h6 * (qd1 + 2 * s2[7] + 2 * s3[7] + s4[7]),)
    return out


def _etd2_advance_integral(P, stage, mats, scalar):
    """:func:`_etd2_advance`'s step with the integrator on alpha, one more state (last) in the
    linearised loop: advance(..., q, qd1) -> (a, ad, b, bd, z1, z2, q)."""
    h, n = P["h"], P["n"]
    measured = P["fidelity"] == "measured"
    W, S = (P["w1w2"], P["w1pw2"]) if measured else (0.0, 0.0)

    def parts(a, ad, b, bd, z1, z2, q, k1b, k1d, v1, qd1):
        if measured:
            return (a, ad, b, bd, z1, z2, q), (ad, k1b, bd, k1d, z2, v1 - W * z1 - S * z2, qd1)
        return (a, ad, b, bd, q), (ad, k1b, bd, k1d, qd1)

    def second(p, s2):
        if measured:
            return (p[1], s2[0], p[3], s2[1], p[5], s2[2] - W * p[4] - S * p[5], s2[7])
        return (p[1], s2[0], p[3], s2[1], s2[7])

    def result(x, z1, z2):
        if measured:
            return tuple(x)
        return x[0], x[1], x[2], x[3], z1, z2, x[4]

    if scalar:
        fns = {k: (_affine(G1), _affine(Q, G2)) for k, (G1, G2, Q) in mats.items()}

        def advance(t, a, ad, b, bd, z1, z2, k1b, k1d, v1, act, na, nt, nb, q, qd1):
            point, step = fns[act]
            X, K1 = parts(a, ad, b, bd, z1, z2, q, k1b, k1d, v1, qd1)
            p = point(*X, *K1)
            s2 = stage(t + h, p[0], p[1], p[2], p[3], p[5] if measured else 0.0, na, nt, nb, p[-1])
            return result(step(*X, *K1, *second(p, s2)), z1, z2)
        return advance

    def mv(M, V):
        return M @ V if M.ndim == 2 else np.einsum("nij,jn->in", M, V)

    def advance(t, a, ad, b, bd, z1, z2, k1b, k1d, v1, act, na, nt, nb, q, qd1):
        Xt, K1t = parts(a, ad, b, bd, z1, z2, q, k1b, k1d, v1, qd1)
        X = np.array(np.broadcast_arrays(*Xt), dtype=float)
        K1 = np.array(np.broadcast_arrays(*K1t), dtype=float)
        act = np.broadcast_to(act, (n,))
        keys = [k for k in (True, False) if (act if k else ~act).any()]
        pts = {k: X + mv(mats[k][0], K1) for k in keys}
        Pt = pts[keys[0]] if len(keys) == 1 else np.where(act, pts[True], pts[False])
        s2 = stage(t + h, Pt[0], Pt[1], Pt[2], Pt[3], Pt[5] if measured else 0.0, na, nt, nb, Pt[-1])
        K2 = np.array(np.broadcast_arrays(*second(Pt, s2)), dtype=float)
        nxt = {k: X + mv(mats[k][2], K1) + mv(mats[k][1], K2) for k in keys}
        Xn = nxt[keys[0]] if len(keys) == 1 else np.where(act, nxt[True], nxt[False])
        return result(Xn, z1, z2)

    return advance


