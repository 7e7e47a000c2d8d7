"""The fixed-step kernels: one run on plain floats, a batch on arrays."""
from __future__ import annotations

import contextlib
import math
from typing import Sequence

import numpy as np


from pendulab.cosim.loop.loopconfig import DIVERGED_ANGLE_RAD, DIVERGED_RATE_RAD_S, HALF_PI, LoopConfig
from pendulab.cosim.loop.results import BatchResult, CosimResult
from pendulab.cosim.loop.stage import _ArrayOps, _ScalarOps, _make_stage, _map, _plan
from pendulab.cosim.loop.noise import _noise_source
from pendulab.cosim.loop.integrators import _blas_controller, _etd2_advance, _rk4_advance

def _initial_filter(P, x0s, ops, scalar):
    """Differentiator state in steady state with the initial beta and beta_dot (a ramp)."""
    bridge = _map(P, "bridge_map", _ArrayOps) if not scalar else _ArrayOps.table(*(v[0] for v in P["bridge_map"]))
    deg = 180.0 / math.pi
    kbe = P["kbe"]
    b0 = np.asarray(x0s[:, 2]) * deg * kbe
    bd0 = np.asarray(x0s[:, 3]) * deg * kbe
    v0 = bridge(b0)
    slope = (bridge(b0 + 1e-3) - bridge(b0 - 1e-3)) / 2e-3
    r = slope * bd0
    w, s = P["w1w2"], P["w1pw2"]
    z1 = v0 / w - r * s / w**2
    z2 = r / w
    if scalar:
        return float(z1[0]), float(z2[0])
    return z1, z2


#: variants integrated together at most: a batch beyond it runs in chunks (the same numbers; a
#: chunk's per-step arrays stay in cache and off mmap, measured at 100k
#: variants: 4.6 s at 16384, 5.9 s at 8192)
BATCH_CHUNK = 16384


def _run(configs: Sequence[LoopConfig], traces: bool = True, state_dtype=np.float64, h=None, out=None):
    configs = list(configs)
    scalar = len(configs) == 1 and out is None
    if not scalar and out is None and len(configs) > BATCH_CHUNK:
        return _run_chunked(configs, traces, state_dtype)
    ops = _ScalarOps if scalar else _ArrayOps
    P = _plan(configs, scalar, h)
    stage = _make_stage(P, ops)
    h = P["h"]
    n_steps = int(math.ceil(configs[0].t_end_s / h - 1e-9))
    x0s = np.array([c.x0 for c in configs])
    measured = P["fidelity"] == "measured"
    noise = _noise_source(P)
    if measured:
        z1, z2 = _initial_filter(P, x0s, ops, scalar)
        tpv, tnv = P["trip_pos_v"], P["trip_neg_v"]
        Kp, kpe = P["Kp"], P["kpe"]
    else:
        z1 = z2 = 0.0
    if configs[0].scheme == "etd2":
        advance = _etd2_advance(P, stage, ops, scalar)
    else:
        advance = _rk4_advance(P, stage)
    if scalar:
        return _run_scalar(configs[0], P, stage, advance, noise, n_steps, h, measured, z1, z2, locals())
    # the per-step products of a 4x4 or 6x6 matrix with (states, variants) stay on one BLAS thread:
    # from about 32k variants OpenBLAS splits them over threads, 5x slower alone and 50x on a busy
    # machine (the batch's 100k variants took 50 s in chunks of 32768, 4.6 s in one thread)
    ctl = _blas_controller()
    with ctl.limit(limits=1, user_api="blas") if ctl is not None else contextlib.nullcontext():
        return _run_array(configs, P, stage, advance, noise, n_steps, h, measured, z1, z2, locals(), traces,
                          state_dtype, out)


def _run_chunked(configs, traces, state_dtype):
    """One batch in chunks of :data:`BATCH_CHUNK` variants, into one time-major store."""
    from pendulab.cosim.loop.blocks import auto_step

    n = len(configs)
    c0 = configs[0]
    h = c0.dt_s if c0.dt_s is not None else auto_step(configs)  # one step for the whole batch
    n_steps = int(math.ceil(c0.t_end_s / h - 1e-9))
    X = np.empty((n_steps + 1, 4, n), dtype=state_dtype)
    TR = [np.empty((n_steps + 1, n)) for _ in range(3)] if traces else None
    parts = []
    for lo in range(0, n, BATCH_CHUNK):
        hi = min(lo + BATCH_CHUNK, n)
        views = (X[:, :, lo:hi], [v[:, lo:hi] for v in TR] if traces else None)
        parts.append((lo, hi, _run(configs[lo:hi], traces, state_dtype, h=h, out=views)))
    last = max(p[2][0] for p in parts)
    end = np.empty(n, dtype=int)
    codes = np.empty(n, dtype=int)
    for lo, hi, (last_c, end_c, codes_c) in parts:
        end[lo:hi], codes[lo:hi] = end_c, codes_c
        if last_c < last:  # every variant of the chunk fell early: frozen to the batch's end
            X[last_c + 1:last + 1, :, lo:hi] = X[last_c, :, lo:hi]
            for v in TR or ():
                v[last_c + 1:last + 1, lo:hi] = v[last_c, lo:hi]
    end = np.where(codes == 0, last, end)
    return _batch_result(configs, X, TR, last, end, codes, h)


def _batch_result(configs, X, TR, last, end, codes, h):
    t_arr = np.arange(last + 1) * h
    x = X[:last + 1].transpose(2, 0, 1)
    tr = tuple(v[:last + 1].T for v in TR) if TR is not None else (None, None, None)
    return BatchResult(t_arr, x, *tr, end, [_REASONS[int(k)] for k in codes], tuple(configs), h)


def _int_clip(P, measured):
    """The integrator's output held within its op-amp's swing (measured; None: no clip)."""
    integ = P.get("int")
    if integ is None or not measured:
        return None
    return integ["rail"]


def _run_scalar(config, P, stage, advance, noise, n_steps, h, measured, z1, z2, L):
    a, ad, b, bd = config.x0
    integ = P.get("int") is not None
    q = 0.0
    irail = _int_clip(P, measured)
    xs, Ts, Tns, vss = [], [], [], []
    if measured:
        tpv, tnv, Kpk = L["tpv"], L["tnv"], L["Kp"] * L["kpe"]
    pi2, big_a, big_r = HALF_PI, DIVERGED_ANGLE_RAD, DIVERGED_RATE_RAD_S
    na, nt, nb = next(noise)
    i = 0
    while True:
        t = i * h
        reason = _scalar_fall(a, ad, b, bd, pi2, big_a, big_r)
        if reason is None and measured:
            v = Kpk * a + na
            if v > tpv or v < tnv:
                reason = "range_limit"
        k1b, k1d, v1, T, Tn, vs, act, qd = stage(t, a, ad, b, bd, z2, na, nt, nb, q)
        xs.append((a, ad, b, bd))
        Ts.append(T)
        Tns.append(Tn)
        vss.append(vs)
        if reason is not None or i == n_steps:
            break
        if integ:
            a, ad, b, bd, z1, z2, q = advance(t, a, ad, b, bd, z1, z2, k1b, k1d, v1, act, na, nt, nb, q, qd)
            if irail is not None:  # the op-amp's output stops at its swing: the windup's bound
                q = -irail if q < -irail else (irail if q > irail else q)
        else:
            a, ad, b, bd, z1, z2 = advance(t, a, ad, b, bd, z1, z2, k1b, k1d, v1, act, na, nt, nb)
        i += 1
        na, nt, nb = next(noise)
    t_arr = np.arange(len(xs)) * h
    return CosimResult.from_arrays(config, t_arr, np.array(xs), Ts, Tns, vss, reason is not None, reason, h)


def _scalar_fall(a, ad, b, bd, pi2, big_a, big_r):
    if not (abs(a) < big_a and abs(b) < big_a and abs(ad) < big_r and abs(bd) < big_r):
        return "diverged"  # NaN fails every comparison
    if abs(a + b) > pi2:
        return "theta"
    return None


def _array_fall(a, ad, b, bd, measured, L, na):
    with np.errstate(invalid="ignore"):
        div = ~((np.abs(a) < DIVERGED_ANGLE_RAD) & (np.abs(b) < DIVERGED_ANGLE_RAD)
                & (np.abs(ad) < DIVERGED_RATE_RAD_S) & (np.abs(bd) < DIVERGED_RATE_RAD_S))
        th = np.abs(a + b) > HALF_PI
        if measured:
            v = L["Kp"] * L["kpe"] * a + na
            rl = (v > L["tpv"]) | (v < L["tnv"])
        else:
            rl = np.zeros_like(div)
    if not (div | th | rl).any():  # the usual step: nobody falls
        return np.zeros(np.shape(a), dtype=int)
    # codes: 0 none, 1 theta, 2 range_limit, 3 diverged (divergence first, then theta, then relay)
    return np.where(div, 3, np.where(th, 1, np.where(rl, 2, 0)))


_REASONS = {0: None, 1: "theta", 2: "range_limit", 3: "diverged"}


def _run_array(configs, P, stage, advance, noise, n_steps, h, measured, z1, z2, L, traces=True,
               state_dtype=np.float64, out=None):
    """The batch's steps. With ``out`` (views of a chunked batch's store) it fills them and
    returns (last index, end indices, fall codes); else a BatchResult."""
    n = len(configs)
    x0 = np.array([c.x0 for c in configs])
    a, ad, b, bd = (x0[:, k].copy() for k in range(4))
    integ = P.get("int") is not None
    q = np.zeros(n)
    irail = _int_clip(P, measured)
    if measured:
        z1, z2 = np.asarray(z1, float) * np.ones(n), np.asarray(z2, float) * np.ones(n)
    # time-major: each step writes contiguous rows (the result's (n, N, 4) is a view of it)
    if out is not None:
        X, TR = out
    else:
        X = np.empty((n_steps + 1, 4, n), dtype=state_dtype)
        TR = [np.empty((n_steps + 1, n)) for _ in range(3)] if traces else None
    if traces:
        TT, TN, VS = TR
    end = np.full(n, n_steps, dtype=int)
    codes = np.zeros(n, dtype=int)
    na, nt, nb = next(noise)
    na = na * np.ones(n) if np.ndim(na) == 0 else na
    c0 = _array_fall(a, ad, b, bd, measured, L, na)
    active = c0 == 0
    codes[~active] = c0[~active]
    end[~active] = 0
    last = n_steps
    running = int(active.sum())  # variants still up; while all are, no step needs a select
    for i in range(n_steps + 1):
        t = i * h
        k1b, k1d, v1, T, Tn, vs, act, qd = stage(t, a, ad, b, bd, z2, na, nt, nb, q)
        X[i, 0], X[i, 1], X[i, 2], X[i, 3] = a, ad, b, bd
        if traces:
            TT[i], TN[i], VS[i] = T, Tn, vs
        if i == n_steps or not running:
            last = i
            break
        if integ:
            na_, ad_, nb_, bd_, nz1, nz2, nq = advance(t, a, ad, b, bd, z1, z2, k1b, k1d, v1, act, na, nt, nb, q, qd)
            if irail is not None:
                nq = np.minimum(np.maximum(nq, -irail), irail)
            q = nq if running == n else np.where(active, nq, q)
        else:
            na_, ad_, nb_, bd_, nz1, nz2 = advance(t, a, ad, b, bd, z1, z2, k1b, k1d, v1, act, na, nt, nb)
        if running == n:
            a, ad, b, bd = na_, ad_, nb_, bd_
            if measured:
                z1, z2 = nz1, nz2
        else:
            a = np.where(active, na_, a)
            ad = np.where(active, ad_, ad)
            b = np.where(active, nb_, b)
            bd = np.where(active, bd_, bd)
            if measured:
                z1 = np.where(active, nz1, z1)
                z2 = np.where(active, nz2, z2)
        na, nt, nb = next(noise)
        nav = na * np.ones(n) if measured and np.ndim(na) == 0 else na  # (only the relay reads it)
        c = _array_fall(a, ad, b, bd, measured, L, nav)
        newly = active & (c != 0)
        if newly.any():
            codes[newly] = c[newly]
            end[newly] = i + 1
            active = active & ~newly
            running = int(active.sum())
    # the variants still running end at the last sample
    end = np.where(codes == 0, last, end)
    if out is not None:
        return last, end, codes
    return _batch_result(configs, X, TR, last, end, codes, h)


