"""The loop's stage function: everything the kernels need from a set of runs (the plan) and the
derivative of plant and chain at one point (the stage), for plain floats or per-variant arrays."""
from __future__ import annotations

import bisect
import functools
import math
from typing import Any, Sequence

import numpy as np

from pendulab.cosim.plant.motor import DEADZONE_V_NEG, DEADZONE_V_POS
from pendulab.cosim.plant.params import RigParams
from pendulab.cosim.plant.derived import plant_coefficients, _compiled
from pendulab.cosim.plant.thesis_model import thesis_linear_model

from pendulab.cosim.loop.loopconfig import LoopConfig
from pendulab.cosim.loop.blocks import auto_step, make_chain, make_design, make_friction

@functools.lru_cache(maxsize=256)
def _scalar_accel(params: RigParams):
    """The derived plant's accelerations for plain floats, specialised to one rig.

    The same generated code as :func:`pendulab.cosim.plant.derived.DerivedPlant` (sympy's lambdify, once per
    process), partially evaluated for the rig: every subexpression of the eight parameters alone
    is folded to a number (by the AST, so the arithmetic is the generated code's own), and the
    function takes the five state and torque values only. About a third of a single run's cost.
    """
    import ast
    import inspect

    fn = _compiled(True).accel_math
    coef = plant_coefficients(params)
    names = ("L", "m", "R", "g", "b", "c", "M", "I")
    try:
        tree = ast.parse(inspect.getsource(fn))
        fdef = tree.body[0]
        args = [a.arg for a in fdef.args.args]
        if not isinstance(fdef, ast.FunctionDef) or tuple(args[5:]) != names:
            raise ValueError("unexpected layout")
    except (OSError, TypeError, SyntaxError, ValueError, IndexError):  # pragma: no cover
        return lambda a, ad, b, bd, T: fn(a, ad, b, bd, T, *coef)
    env = dict(fn.__globals__)
    known = dict(zip(names, map(float, coef)))

    def constant(node):
        ids = {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}
        return ids <= set(known) | {k for k in env if callable(env.get(k))} and \
            any(isinstance(n, ast.Name) and n.id in known for n in ast.walk(node))

    class Fold(ast.NodeTransformer):
        def generic_visit(self, node):
            if isinstance(node, ast.expr) and not isinstance(node, (ast.Name, ast.Constant)) and constant(node):
                value = eval(compile(ast.Expression(node), "<fold>", "eval"), env, dict(known))  # noqa: S307
                return ast.copy_location(ast.Constant(float(value)), node)
            return super().generic_visit(node)

    body = []
    for stmt in fdef.body:
        if isinstance(stmt, ast.Assign) and len(stmt.targets) == 1 and isinstance(stmt.targets[0], ast.Name) \
                and constant(stmt.value):
            known[stmt.targets[0].id] = float(eval(compile(ast.Expression(stmt.value), "<fold>", "eval"),  # noqa: S307
                                                   env, dict(known)))
            continue
        body.append(Fold().visit(stmt))
    # names folded away become constants where still used
    class Sub(ast.NodeTransformer):
        def visit_Name(self, node):
            if isinstance(node.ctx, ast.Load) and node.id in known:
                return ast.copy_location(ast.Constant(known[node.id]), node)
            return node

    body = [Sub().visit(s) for s in body]
    fdef.body = body
    fdef.args.args = fdef.args.args[:5]
    ast.fix_missing_locations(tree)
    ns: dict = {}
    exec(compile(tree, "<accel>", "exec"), env, ns)  # noqa: S102
    return ns[fdef.name]


class _ScalarOps:
    """Plain-float operations for a single run (no array temporaries)."""

    @staticmethod
    def clip(x, lo, hi):
        return lo if x < lo else (hi if x > hi else x)

    @staticmethod
    def where(c, a, b):
        return a if c else b

    @staticmethod
    def table(xs, ys):
        xs, ys = list(map(float, xs)), list(map(float, ys))
        br = bisect.bisect_right
        x0, xn, y0, yn = xs[0], xs[-1], ys[0], ys[-1]

        def f(x):
            if x <= x0:
                return y0
            if x >= xn:
                return yn
            i = br(xs, x)
            xa, xb = xs[i - 1], xs[i]
            ya = ys[i - 1]
            return ya + (ys[i] - ya) * (x - xa) / (xb - xa)

        return f


class _ArrayOps:
    """numpy operations for a batch (one value per variant)."""

    @staticmethod
    def clip(x, lo, hi):
        return np.minimum(np.maximum(x, lo), hi)

    where = staticmethod(np.where)

    @staticmethod
    def table(xs, ys):
        xs, ys = np.asarray(xs, float), np.asarray(ys, float)
        return lambda x: np.interp(x, xs, ys)


def _collapse(values):
    """A float if all variants agree, else an array of shape (n,)."""
    arr = np.asarray(values, dtype=float)
    if arr.size == 1 or np.all(arr == arr.flat[0]):
        return float(arr.flat[0])
    return arr


_SHARED = ("fidelity", "model", "friction", "t_end_s", "compensator", "beta_dot_as_wired", "design_model", "integrator")


def _plan(configs: Sequence[LoopConfig], scalar: bool):
    """Everything the kernel needs, floats (or per-variant arrays where the variants differ)."""
    c0 = configs[0]
    for name in _SHARED:
        vals = {getattr(c, name) for c in configs}
        if len(vals) > 1:
            raise ValueError(f"a batch's runs must share {name}, got {sorted(map(str, vals))}")
    if c0.fidelity == "measured":
        from pendulab.cosim.loop.blocks import chain_key

        ids = {chain_key(c) for c in configs}
        if len(ids) > 1:
            raise ValueError("a batch's measured runs must share one characteristics source")
    dts = {c.dt_s for c in configs}
    if len(dts) > 1:
        raise ValueError(f"a batch's runs must share dt_s, got {sorted(map(str, dts))}")
    h = c0.dt_s if c0.dt_s is not None else auto_step(configs)
    col = (lambda v: float(v[0])) if scalar else _collapse
    P: dict[str, Any] = {"h": h, "n": len(configs)}
    params = [c.params for c in configs]
    P["KaKm"] = col([p.Ka * p.Km for p in params])
    P["Kp"] = col([p.Kp for p in params])
    P["Kt"] = col([p.Kt for p in params])
    P["kpe"] = col([1 + c.pot_gain_error for c in configs])
    P["kte"] = col([1 + c.tach_gain_error for c in configs])
    P["kbe"] = col([1 + c.beta_pot_gain_error for c in configs])
    designs = [make_design(c) for c in configs]
    K = np.array([d.K for d in designs])
    for i in range(4):
        P[f"K{i}"] = col(K[:, i])
    refs = [c.alpha_ref for c in configs]
    if all(r is None for r in refs):
        P["ref"] = None
    else:
        P["ref"] = (col([0.0 if r is None else r.amplitude_rad for r in refs]),
                    col([1.0 if r is None else r.period_s for r in refs]))
    dith = [c.dither for c in configs]
    if all(d is None for d in dith):
        P["dither"] = None
    else:  # a run without dither in a dithered batch: zero amplitude
        P["dither"] = (col([0.0 if d is None else d[0] for d in dith]),
                       col([1.0 if d is None else 1.0 / d[1] for d in dith]))
    # plant
    if c0.model == "thesis":
        mats = [thesis_linear_model(p) for p in params]
        A = np.array([m.A for m in mats])
        B = np.array([m.B for m in mats])
        P["lin"] = {f"A{i}{j}": col(A[:, i, j]) for i in (1, 3) for j in range(4)}
        P["lin"].update({"B1": col(B[:, 1]), "B3": col(B[:, 3])})
        P["accel"] = None
    else:
        fns = _compiled(True)
        if scalar:
            coef = ()
            fn = _scalar_accel(params[0])
        else:
            coef = tuple(_collapse(v) for v in plant_coefficients(params))
            fn = fns.accel_np
        P["accel"] = (fn, coef)
        P["lin"] = None
    # friction
    fr = [make_friction(c) for c in configs]
    P["friction"] = c0.friction
    if c0.friction == "deadzone":
        P["thp"] = col([f.threshold_pos for f in fr])
        P["thn"] = col([f.threshold_neg for f in fr])
    elif c0.friction == "coulomb":
        for k in ("kinetic_pos", "kinetic_neg", "static_pos", "static_neg", "velocity_band", "settle_time"):
            P[k] = col([getattr(f, k) for f in fr])
    # noise
    P["noise"] = any(any(c.noise_std) for c in configs)
    P["noise_std"] = np.array([c.noise_std for c in configs])
    P["seeds"] = [c.seed for c in configs]
    # chain
    P["fidelity"] = c0.fidelity
    P["compensator"] = c0.compensator
    if c0.fidelity == "measured":
        from pendulab.cosim.loop.measured import MeasuredChain

        chain = make_chain(c0)
        if not isinstance(chain, MeasuredChain):  # pragma: no cover
            raise RuntimeError("measured chain could not be built")
        g = np.array([chain.servo_gains(d.kz_sys, c0.beta_dot_as_wired) for d in designs])
        for i in range(4):
            P[f"g{i}"] = col(g[:, i])
        P["chain"] = chain
        w1, w2, kd = chain.w1_rad_s, chain.w2_rad_s, chain.kd_s
        P["w1w2"], P["w1pw2"] = w1 * w2, w1 + w2
        P["gd"] = -kd * w1 * w2
        P["trip_pos_v"], P["trip_neg_v"] = chain.trip_pos_v, chain.trip_neg_v
        P["enabled"] = chain.enabled_gain
        P["rail"] = chain.rail_v
        P["doff"], P["soff"] = chain.diff_offset_v, chain.summer_offset_v
    else:
        P["chain"] = None
    return P


def _make_stage(P, ops):
    """stage(t, a, ad, b, bd, z2, na, nt, nb) -> (add, bdd, v_bridge, T, T_net, v_servo, act)."""
    clip, where = ops.clip, ops.where
    scalar = ops is _ScalarOps
    K0, K1, K2, K3 = P["K0"], P["K1"], P["K2"], P["K3"]
    KaKm, Kp, Kt = P["KaKm"], P["Kp"], P["Kt"]
    kpe, kte, kbe = P["kpe"], P["kte"], P["kbe"]
    deg = 180.0 / math.pi
    rad = math.pi / 180.0
    ref = P["ref"]
    if ref is not None:
        r_amp, r_per = ref
        r_half = r_per * 0.5 if not isinstance(r_per, np.ndarray) else r_per * 0.5

        def reference(t):
            return where((t % r_per) < r_half, r_amp, -r_amp)
    else:
        reference = None
    dith = P.get("dither")
    has_dither = dith is not None
    if has_dither:
        d_amp, d_per = dith
        d_half = 0.5 * d_per

        def dither(t):  # [V] into the summer; the first half-period positive
            return where((t % d_per) < d_half, d_amp, -d_amp)

    if P["lin"] is not None:
        L = P["lin"]
        A10, A11, A12, A13 = L["A10"], L["A11"], L["A12"], L["A13"]
        A30, A31, A32, A33 = L["A30"], L["A31"], L["A32"], L["A33"]
        B1, B3 = L["B1"], L["B3"]

        def accel(a, ad, b, bd, T):
            return (A10 * a + A11 * ad + A12 * b + A13 * bd + B1 * T,
                    A30 * a + A31 * ad + A32 * b + A33 * bd + B3 * T)
    else:
        fn, coef = P["accel"]
        if coef:
            def accel(a, ad, b, bd, T):
                return fn(a, ad, b, bd, T, *coef)
        else:
            accel = fn

    fric = P["friction"]
    is_dz, is_coulomb = fric == "deadzone", fric == "coulomb"
    has_ref = reference is not None
    if fric == "deadzone":
        thp, thn = P["thp"], P["thn"]
        mthn = -thn
    elif fric == "coulomb":
        kpos, kneg = P["kinetic_pos"], P["kinetic_neg"]
        spos, sneg = P["static_pos"], P["static_neg"]
        band, settle = P["velocity_band"], P["settle_time"]

    comp = P["compensator"]
    measured = P["fidelity"] == "measured"
    if measured:
        chain = P["chain"]
        bridge = ops.table(chain.bridge_beta_deg, chain.bridge_v)
        dzmap = None
        if comp:
            # the step at the comparator's switching point is kept (no interpolation across it)
            xsw, (lx, ly), (rx, ry) = chain.deadzone_branches()
            dz_left, dz_right = ops.table(lx, ly), ops.table(rx, ry)

            def dzmap(v):
                return where(v < xsw, dz_left(v), dz_right(v))
        g0, g1, g2, g3 = P["g0"], P["g1"], P["g2"], P["g3"]
        gd, enabled, rail = P["gd"], P["enabled"], P["rail"]
        doff, soff = P["doff"], P["soff"]
        mrail = -rail
    else:
        cp = KaKm * DEADZONE_V_POS
        cn = KaKm * DEADZONE_V_NEG

    def stage(t, a, ad, b, bd, z2, na, nt, nb):
        # act: the torque reaching the plant follows the controller's (the regime etd2 linearises
        # with the loop closed); False inside the dead zone or with the summer at its rail
        r = reference(t) if has_ref else 0.0
        if measured:
            va = Kp * kpe * a + na - Kp * r
            vt = Kt * kte * ad + nt
            vb = bridge(deg * kbe * b + nb)
            s = g0 * va + g1 * vt + g2 * vb + g3 * (gd * z2 + doff) + soff
            if has_dither:
                s = s + dither(t)
            if scalar:
                act = mrail < s < rail
                s = mrail if s <= mrail else (rail if s >= rail else s)
            else:
                act = (s > mrail) & (s < rail)
                s = clip(s, mrail, rail)
            if comp:
                s = dzmap(s)
            vs = enabled * s
            T = KaKm * vs
        else:
            vb = 0.0
            act = True
            T = -(K0 * (kpe * a + na / Kp - r) + K1 * (kte * ad + nt / Kt) + K2 * (kbe * b + rad * nb) + K3 * bd)
            if has_dither:
                T = T + KaKm * dither(t)
            if comp:
                T = T + where(T > 0, cp, where(T < 0, cn, 0.0))
            vs = T / KaKm
        if is_dz:
            if scalar:
                if T < mthn:
                    Tn = T - mthn
                elif T > thp:
                    Tn = T - thp
                else:
                    Tn, act = 0.0, False
            else:
                Tn = T - clip(T, mthn, thp)
                act = act & ((T < mthn) | (T > thp))
        elif is_coulomb:
            add0, bdd0 = accel(a, ad, b, bd, 0.0 * T)
            add1, bdd1 = accel(a, ad, b, bd, 0.0 * T + 1.0)
            f1 = add1 - add0
            t_stick = (-ad / settle - add0) / f1
            held = T + clip(t_stick - T, -spos, sneg)
            sliding = T - where(ad > 0, kpos, -kneg)
            Tn = where(abs(ad) < band, held, sliding)
            return add0 + f1 * Tn, bdd0 + (bdd1 - bdd0) * Tn, vb, T, Tn, vs, act
        else:
            Tn = T
        add, bdd = accel(a, ad, b, bd, Tn)
        return add, bdd, vb, T, Tn, vs, act

    return stage


