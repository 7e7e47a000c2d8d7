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

    @staticmethod
    def tables(xs_rows, ys_rows):
        """One piecewise-linear map per variant (row i: ``xs_rows[i]`` -> ``ys_rows[i]``, each
        increasing, held at its ends), evaluated row-wise: f(x) with x of shape (n,). One shared
        map when all rows are the same."""
        first_x, first_y = xs_rows[0], ys_rows[0]
        if all(x is first_x or np.array_equal(x, first_x) for x in xs_rows) and \
                all(y is first_y or np.array_equal(y, first_y) for y in ys_rows):
            return _ArrayOps.table(first_x, first_y)
        n = len(xs_rows)
        lens = np.array([len(x) for x in xs_rows])
        m = int(lens.max())
        X = np.empty((n, m))
        Y = np.empty((n, m))
        for i, (x, y) in enumerate(zip(xs_rows, ys_rows)):
            k = len(x)
            X[i, :k], Y[i, :k] = x, y
            X[i, k:] = x[-1] + np.arange(1, m - k + 1)  # never reached: x is held at the row's ends
            Y[i, k:] = y[-1]
        lo, hi = X[:, 0], X[np.arange(n), lens - 1]
        # rows side by side on one increasing axis, so one searchsorted finds every row's interval
        span = float(np.max(X[:, -1] - X[:, 0])) + 1.0
        offset = (np.arange(n) * 2.0 * span - X[:, 0])[:, None]
        flat = (X + offset).ravel()
        rows = np.arange(n)
        base = rows * m

        def f(x):
            xc = np.minimum(np.maximum(x, lo), hi)
            j = np.searchsorted(flat, xc + offset[:, 0], side="right") - base
            j = np.minimum(np.maximum(j, 1), lens - 1)
            xa, xb = X[rows, j - 1], X[rows, j]
            ya, yb = Y[rows, j - 1], Y[rows, j]
            return ya + (yb - ya) * (xc - xa) / (xb - xa)

        return f


def _collapse(values):
    """A float if all variants agree, else an array of shape (n,)."""
    arr = np.asarray(values, dtype=float)
    if arr.size == 1 or np.all(arr == arr.flat[0]):
        return float(arr.flat[0])
    return arr


_SHARED = ("fidelity", "model", "friction", "t_end_s", "compensator", "beta_dot_as_wired", "design_model", "integrator")


def _plan(configs: Sequence[LoopConfig], scalar: bool, h: float | None = None):
    """Everything the kernel needs, floats (or per-variant arrays where the variants differ)."""
    c0 = configs[0]
    for name in _SHARED:
        vals = {getattr(c, name) for c in configs}
        if len(vals) > 1:
            raise ValueError(f"a batch's runs must share {name}, got {sorted(map(str, vals))}")
    dts = {c.dt_s for c in configs}
    if len(dts) > 1:
        raise ValueError(f"a batch's runs must share dt_s, got {sorted(map(str, dts))}")
    if h is None:  # (a chunk of a batch gets the whole batch's step)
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
        # one model per distinct rig (a batch's variants mostly share it)
        distinct = {p: thesis_linear_model(p) for p in dict.fromkeys(params)}
        if len(distinct) == 1:
            (m0,) = distinct.values()
            A, B = np.asarray(m0.A, float)[None], np.asarray(m0.B, float)[None]
        else:
            A = np.array([distinct[p].A for p in params])
            B = np.array([distinct[p].B for p in params])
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
    fr = _frictions(configs, scalar)
    P["friction"] = c0.friction
    if c0.friction == "deadzone":
        if isinstance(fr, _Thresholds):
            P["thp"], P["thn"] = col(fr.thp), col(fr.thn)
        else:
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
        # one chain per characteristics source (make_chain caches them), its figures per variant
        chains = _chains(configs)
        g = np.array([ch.servo_gains(d.kz_sys, c0.beta_dot_as_wired) for ch, d in zip(chains, designs)])
        for i in range(4):
            P[f"g{i}"] = col(g[:, i])
        P["chain"] = chains[0]
        P["bridge_map"] = ([ch.bridge_beta_deg for ch in chains], [ch.bridge_v for ch in chains])
        if c0.compensator:
            # the compensator's map in two branches either side of each chain's switching point
            branches = [ch.deadzone_branches() for ch in chains]
            P["deadzone_switch"] = col([br[0] for br in branches])
            P["deadzone_left"] = ([br[1][0] for br in branches], [br[1][1] for br in branches])
            P["deadzone_right"] = ([br[2][0] for br in branches], [br[2][1] for br in branches])
        w1 = np.array([ch.w1_rad_s for ch in chains])
        w2 = np.array([ch.w2_rad_s for ch in chains])
        kd = np.array([ch.kd_s for ch in chains])
        P["w1w2"], P["w1pw2"] = col(w1 * w2), col(w1 + w2)
        P["gd"] = col(-kd * w1 * w2)
        P["trip_pos_v"] = col([ch.trip_pos_v for ch in chains])
        P["trip_neg_v"] = col([ch.trip_neg_v for ch in chains])
        P["enabled"] = col([ch.enabled_gain for ch in chains])
        P["rail"] = col([ch.rail_v for ch in chains])
        P["doff"] = col([ch.diff_offset_v for ch in chains])
        P["soff"] = col([ch.summer_offset_v + c.servo_offset_v for ch, c in zip(chains, configs)])
    else:
        P["chain"] = None
        offs = [c.servo_offset_v for c in configs]
        P["servo_offset"] = col(offs) if any(offs) else None
    P["int"] = _integral_plan(configs, col, P, designs) if any(c.integral_gain != 0 for c in configs) else None
    return P


def _integral_plan(configs, col, P, designs):
    """The integrator on alpha: k_I (ideal), or the op-amp integrator's figures (measured)."""
    out = {"kI": col([c.integral_gain for c in configs])}
    if P["fidelity"] != "measured":
        return out
    from pendulab.cosim.loop.blocks import integrator_figures

    figs = [integrator_figures(c) for c in configs]
    for k in ("ki", "wl", "e_in", "vos", "rail"):
        out[k] = col([f[k] for f in figs])
    # the summer's fifth gain realises k_I against the integrator's nominal 1/(R1 C1)
    out["g"] = col([c.integral_gain / (c.params.Ka * c.params.Km * c.params.Kp * f["ki"])
                    for c, f in zip(configs, figs)])
    return out


def _frictions(configs, scalar):
    """The friction model of each config: one per distinct setting, or for a dead zone shared by
    rig and form, one model over the array of fractions (its thresholds per variant)."""
    c0 = configs[0]
    if not scalar and c0.friction == "deadzone" and len({(c.params, c.asymmetric_deadzone) for c in configs}) == 1:
        from pendulab.cosim.plant.motor import friction_model

        fractions = np.array([c.deadzone_fraction for c in configs])
        f = friction_model("deadzone", fractions, c0.params, asymmetric=c0.asymmetric_deadzone)
        n = len(configs)
        thp = np.broadcast_to(np.asarray(f.threshold_pos, dtype=float), (n,))
        thn = np.broadcast_to(np.asarray(f.threshold_neg, dtype=float), (n,))
        return _Thresholds(thp, thn)
    seen: dict = {}
    out = []
    for c in configs:
        key = (c.friction, c.deadzone_fraction, c.params, c.asymmetric_deadzone, c.dt_s, c.scheme)
        if key not in seen:
            seen[key] = make_friction(c)
        out.append(seen[key])
    return out


class _Thresholds(list):
    """A dead zone's per-variant thresholds, as a sequence of objects with them."""

    def __init__(self, thp, thn):
        super().__init__()
        self.thp, self.thn = thp, thn


def _chains(configs):
    """The measured chain of each config, built once per characteristics source."""
    from pendulab.cosim.loop.measured import MeasuredChain

    by_source: dict = {}
    out = []
    for c in configs:
        src = c.characteristics
        key = id(src)
        chain = by_source.get(key)
        if chain is None:
            chain = by_source[key] = make_chain(c)
            if not isinstance(chain, MeasuredChain):  # pragma: no cover
                raise RuntimeError("measured chain could not be built")
        out.append(chain)
    return out


def _map(P, name, ops):
    """The per-variant static map ``P[name]`` (a shared one where all variants have the same)."""
    xs, ys = P[name]
    if ops is _ScalarOps:
        return ops.table(xs[0], ys[0])
    return ops.tables(xs, ys)


def _make_stage(P, ops):
    """stage(t, a, ad, b, bd, z2, na, nt, nb, q=0) -> (add, bdd, v_bridge, T, T_net, v_servo, act, qd).

    q is the integrator's state (ideal: the integral of alpha [rad s]; measured: its output [V])
    and qd its derivative; without an integrator (``P["int"]`` None) q is ignored and qd is 0."""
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
        bridge = _map(P, "bridge_map", ops)
        dzmap = None
        if comp:
            # the step at the comparator's switching point is kept (no interpolation across it)
            xsw = P["deadzone_switch"]
            dz_left, dz_right = _map(P, "deadzone_left", ops), _map(P, "deadzone_right", ops)

            def dzmap(v):
                return where(v < xsw, dz_left(v), dz_right(v))
        g0, g1, g2, g3 = P["g0"], P["g1"], P["g2"], P["g3"]
        gd, enabled, rail = P["gd"], P["enabled"], P["rail"]
        doff, soff = P["doff"], P["soff"]
        mrail = -rail
    else:
        cp = KaKm * DEADZONE_V_POS
        cn = KaKm * DEADZONE_V_NEG
    integ = P.get("int")
    has_int = integ is not None
    servo_offset = P.get("servo_offset")
    has_offset = servo_offset is not None
    if has_int:
        kI = integ["kI"]
        if measured:
            i_ki, i_wl, i_ein, i_vos, i_g = integ["ki"], integ["wl"], integ["e_in"], integ["vos"], integ["g"]

    def stage(t, a, ad, b, bd, z2, na, nt, nb, q=0.0):
        # act: the torque reaching the plant follows the controller's (the regime etd2 linearises
        # with the loop closed); False inside the dead zone or with the summer at its rail
        r = reference(t) if has_ref else 0.0
        if measured:
            va = Kp * kpe * a + na - Kp * r
            vt = Kt * kte * ad + nt
            vb = bridge(deg * kbe * b + nb)
            s = g0 * va + g1 * vt + g2 * vb + g3 * (gd * z2 + doff) + soff
            if has_int:
                # the inverting integrator on the alpha pot's voltage (its input offset e_in, its
                # leak about its own output offset), into the summer's fifth input
                s = s + i_g * q
                qd = -i_ki * (va - i_ein) - i_wl * (q - i_vos)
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
            if has_int:
                T = T - kI * q
                qd = kpe * a + na / Kp - r
            if has_offset:
                T = T + KaKm * servo_offset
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
            return add0 + f1 * Tn, bdd0 + (bdd1 - bdd0) * Tn, vb, T, Tn, vs, act, (qd if has_int else 0.0)
        else:
            Tn = T
        add, bdd = accel(a, ad, b, bd, Tn)
        return add, bdd, vb, T, Tn, vs, act, (qd if has_int else 0.0)

    return stage


