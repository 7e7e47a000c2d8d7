"""The fixed-step kernels: one run on plain floats, a batch on arrays."""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np


from pendulab.cosim.loop.loopconfig import DIVERGED_ANGLE_RAD, DIVERGED_RATE_RAD_S, HALF_PI, LoopConfig
from pendulab.cosim.loop.results import BatchResult, CosimResult
from pendulab.cosim.loop.stage import _ArrayOps, _ScalarOps, _make_stage, _plan
from pendulab.cosim.loop.noise import _noise_source
from pendulab.cosim.loop.integrators import _etd2_advance, _rk4_advance

def _initial_filter(P, x0s, ops, scalar):
    """Differentiator state in steady state with the initial beta and beta_dot (a ramp)."""
    chain = P["chain"]
    bt, bv = chain.bridge_beta_deg, chain.bridge_v
    deg = 180.0 / math.pi
    kbe = P["kbe"]
    b0 = np.asarray(x0s[:, 2]) * deg * kbe
    bd0 = np.asarray(x0s[:, 3]) * deg * kbe
    v0 = np.interp(b0, bt, bv)
    slope = (np.interp(b0 + 1e-3, bt, bv) - np.interp(b0 - 1e-3, bt, bv)) / 2e-3
    r = slope * bd0
    w, s = P["w1w2"], P["w1pw2"]
    z1 = v0 / w - r * s / w**2
    z2 = r / w
    if scalar:
        return float(z1[0]), float(z2[0])
    return z1, z2


def _run(configs: Sequence[LoopConfig]):
    configs = list(configs)
    scalar = len(configs) == 1
    ops = _ScalarOps if scalar else _ArrayOps
    P = _plan(configs, scalar)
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
    return _run_array(configs, P, stage, advance, noise, n_steps, h, measured, z1, z2, locals())


def _run_scalar(config, P, stage, advance, noise, n_steps, h, measured, z1, z2, L):
    a, ad, b, bd = config.x0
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
        k1b, k1d, v1, T, Tn, vs, act = stage(t, a, ad, b, bd, z2, na, nt, nb)
        xs.append((a, ad, b, bd))
        Ts.append(T)
        Tns.append(Tn)
        vss.append(vs)
        if reason is not None or i == n_steps:
            break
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
    # codes: 0 none, 1 theta, 2 range_limit, 3 diverged (divergence first, then theta, then relay)
    return np.where(div, 3, np.where(th, 1, np.where(rl, 2, 0)))


_REASONS = {0: None, 1: "theta", 2: "range_limit", 3: "diverged"}


def _run_array(configs, P, stage, advance, noise, n_steps, h, measured, z1, z2, L):
    n = len(configs)
    x0 = np.array([c.x0 for c in configs])
    a, ad, b, bd = (x0[:, k].copy() for k in range(4))
    if measured:
        z1, z2 = np.asarray(z1, float) * np.ones(n), np.asarray(z2, float) * np.ones(n)
    X = np.empty((n, n_steps + 1, 4))
    TT = np.empty((n, n_steps + 1))
    TN = np.empty((n, n_steps + 1))
    VS = np.empty((n, n_steps + 1))
    end = np.full(n, n_steps, dtype=int)
    codes = np.zeros(n, dtype=int)
    na, nt, nb = next(noise)
    na = na * np.ones(n) if np.ndim(na) == 0 else na
    c0 = _array_fall(a, ad, b, bd, measured, L, na)
    active = c0 == 0
    codes[~active] = c0[~active]
    end[~active] = 0
    ones = np.ones(n)
    last = n_steps
    for i in range(n_steps + 1):
        t = i * h
        k1b, k1d, v1, T, Tn, vs, act = stage(t, a, ad, b, bd, z2, na, nt, nb)
        X[:, i, 0], X[:, i, 1], X[:, i, 2], X[:, i, 3] = a, ad, b, bd
        TT[:, i], TN[:, i], VS[:, i] = T * ones, Tn * ones, vs * ones
        if i == n_steps or not active.any():
            last = i
            break
        na_, ad_, nb_, bd_, nz1, nz2 = advance(t, a, ad, b, bd, z1, z2, k1b, k1d, v1, act, na, nt, nb)
        a = np.where(active, na_, a)
        ad = np.where(active, ad_, ad)
        b = np.where(active, nb_, b)
        bd = np.where(active, bd_, bd)
        if measured:
            z1 = np.where(active, nz1, z1)
            z2 = np.where(active, nz2, z2)
        na, nt, nb = next(noise)
        nav = na * ones if np.ndim(na) == 0 else na
        c = _array_fall(a, ad, b, bd, measured, L, nav)
        newly = active & (c != 0)
        if newly.any():
            codes[newly] = c[newly]
            end[newly] = i + 1
            active = active & ~newly
    # the variants still running end at the last sample
    end = np.where(codes == 0, last, end)
    t_arr = np.arange(last + 1) * h
    return BatchResult(t_arr, X[:, :last + 1], TT[:, :last + 1], TN[:, :last + 1], VS[:, :last + 1], end,
                       [_REASONS[int(k)] for k in codes], tuple(configs), h)


