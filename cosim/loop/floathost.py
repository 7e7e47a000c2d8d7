"""The lock-step host's arithmetic on plain floats: the plant's RK4 step, the sensors, the fall check.

At each exchange of a lock step (:mod:`pendulab.cosim.loop.lockstep`) the host advances the
pendulum one exchange period with the servo torque held, and sets the three sensor voltages the
deck's external sources hold until the next exchange. These are the fixed-step loop's own blocks
(:mod:`pendulab.cosim.loop.blocks`) written for one state of four floats, so that an exchange
builds no small arrays: the same arithmetic in the same order (``tests/test_lockstep.py``).

The same functions are traced into machine code by :mod:`pendulab.cosim.loop.exchange` (their
``math_env``/tracer arguments): one implementation, run as Python or compiled.
"""
from __future__ import annotations

import functools
import math

import numpy as np

from pendulab.cosim.loop.loopconfig import DIVERGED_ANGLE_RAD, DIVERGED_RATE_RAD_S, HALF_PI
from pendulab.cosim.plant.params import RigParams

__all__ = ["scalar_accel", "scalar_accel_code", "float_step", "float_accel", "rk4_float", "float_sensors",
           "float_fall", "array_step"]


@functools.lru_cache(maxsize=256)
def scalar_accel(params: RigParams):
    """The derived plant's accelerations for plain floats, specialised to one rig: see
    :func:`scalar_accel_code`."""
    code, name, env = scalar_accel_code(params)
    return _exec_accel(code, name, env)


def _exec_accel(code, name, env, math_env=None):
    """The function ``name`` that ``code`` defines, run in ``env`` (with ``math_env``'s functions
    in place of math's: the tracer of :mod:`pendulab.cosim.loop.exchange`)."""
    if code is None:   # the generated code could not be specialised: env holds the fallback
        fn, coef = env["fn"], env["coef"]
        if math_env is not None:
            from pendulab.cosim.loop.exchange import Untraceable

            raise Untraceable("the rig's accelerations are not specialised code")
        return lambda a, ad, b, bd, T: fn(a, ad, b, bd, T, *coef)
    ns: dict = {}
    exec(code, env if math_env is None else {**env, **math_env}, ns)  # noqa: S102
    return ns[name]


@functools.lru_cache(maxsize=256)
def scalar_accel_code(params: RigParams):
    """The derived plant's accelerations for plain floats, specialised to one rig, as
    ``(code, function name, globals)``.

    The same generated code as :func:`pendulab.cosim.plant.derived.DerivedPlant` (sympy's lambdify, once per
    process), partially evaluated for the rig: every subexpression of the rig's parameters alone
    is folded to a number (by the AST, so the arithmetic is the generated code's own), and the
    function takes the five state and torque values only. The lock-step loop's float host
    (:mod:`pendulab.cosim.loop.lockstep`) steps its plant with it; the fixed-step loop uses the
    compiled :func:`accel`.
    """
    import ast
    import inspect

    from pendulab.cosim.plant.derived import PARAM_NAMES, _compiled, plant_coefficients

    fn = _compiled(True).accel_math
    coef = plant_coefficients(params)
    names = PARAM_NAMES
    try:
        tree = ast.parse(inspect.getsource(fn))
        fdef = tree.body[0]
        args = [a.arg for a in fdef.args.args]
        if not isinstance(fdef, ast.FunctionDef) or tuple(args[5:]) != names:
            raise ValueError("unexpected layout")
    except (OSError, TypeError, SyntaxError, ValueError, IndexError):  # pragma: no cover
        return None, None, {"fn": fn, "coef": coef}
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
    return compile(tree, "<accel>", "exec"), fdef.name, env


def float_step(config, friction, dt):
    """(step(x, T_net) -> x after one RK4 step of ``dt``, net(T) -> T_net) on plain floats, or
    None where the friction needs the plant (Coulomb's stick phase: the array path).

    The same classical RK4 as :func:`pendulab.cosim.loop.blocks.rk4_step` with the torque held
    over the step, on the plant's accelerations for floats (the derived plant's generated code
    specialised to the rig, as the fixed-step loop's single run uses; the thesis's eq. (2.66)
    written out), so a lock-step run no longer builds small arrays four times per exchange.
    ``step`` takes and returns the state as four numbers (a tuple).
    """
    from pendulab.cosim.plant.motor import DeadZone, NoFriction

    if isinstance(friction, DeadZone):
        thp, thn = float(friction.threshold_pos), float(friction.threshold_neg)

        def net(T):
            return T - thp if T > thp else (T + thn if T < -thn else 0.0)
    elif isinstance(friction, NoFriction):
        def net(T):
            return T
    else:
        return None
    return rk4_float(float_accel(config), dt), net


def float_accel(config, math_env=None):
    """``accel(a, ad, b, bd, T) -> (alpha'', beta'')`` on plain floats: the derived plant's
    generated code specialised to the rig, or the thesis's eq. (2.66) written out. ``math_env``:
    math functions to use instead of math's (the tracer of :mod:`pendulab.cosim.loop.exchange`)."""
    from pendulab.cosim.plant.thesis_model import thesis_linear_model

    if config.model == "derived":
        if math_env is None:
            return scalar_accel(config.params)
        return _exec_accel(*scalar_accel_code(config.params), math_env=math_env)
    m = thesis_linear_model(config.params)
    A1, A3 = [float(v) for v in m.A[1]], [float(v) for v in m.A[3]]
    B1, B3 = float(m.B[1]), float(m.B[3])

    def accel(a, ad, b, bd, T):
        return (A1[0] * a + A1[1] * ad + A1[2] * b + A1[3] * bd + B1 * T,
                A3[0] * a + A3[1] * ad + A3[2] * b + A3[3] * bd + B3 * T)

    return accel


def rk4_float(accel, dt):
    """``step(x, T) -> x`` after one classical RK4 step of ``dt`` with ``T`` held, on ``accel``:
    four numbers in, four out (floats, or the exchange compiler's tracers)."""
    h, h2, h6 = dt, 0.5 * dt, dt / 6.0

    def step(x, T):
        a, ad, b, bd = x
        k1a, k1b = accel(a, ad, b, bd, T)
        a2, ad2, b2, bd2 = a + h2 * ad, ad + h2 * k1a, b + h2 * bd, bd + h2 * k1b
        k2a, k2b = accel(a2, ad2, b2, bd2, T)
        a3, ad3, b3, bd3 = a + h2 * ad2, ad + h2 * k2a, b + h2 * bd2, bd + h2 * k2b
        k3a, k3b = accel(a3, ad3, b3, bd3, T)
        a4, ad4, b4, bd4 = a + h * ad3, ad + h * k3a, b + h * bd3, bd + h * k3b
        k4a, k4b = accel(a4, ad4, b4, bd4, T)
        return (a + h6 * (ad + 2 * ad2 + 2 * ad3 + ad4), ad + h6 * (k1a + 2 * k2a + 2 * k3a + k4a),
                b + h6 * (bd + 2 * bd2 + 2 * bd3 + bd4), bd + h6 * (k1b + 2 * k2b + 2 * k3b + k4b))

    return step


def float_sensors(config):
    """``sources(x, t, noise) -> {source: V}``: :func:`pendulab.cosim.loop.blocks.sensor_voltages`
    for one state of four floats, written out (the same arithmetic in the same order, so the
    same numbers), as the deck's three external sources want them. ``noise``: three floats or None."""
    p = config.params
    ka = p.Kp * (1 + config.pot_gain_error)
    kp = p.Kp
    kt = p.Kt * (1 + config.tach_gain_error)
    eb = 1 + config.beta_pot_gain_error
    deg = 180.0 / math.pi  # numpy.degrees' factor
    ref = config.alpha_ref

    def sources(x, t, noise=None):
        a, ad, b, _ = x
        r = 0.0 if ref is None else float(ref(t))
        n0, n1, n2 = (0.0, 0.0, 0.0) if noise is None else noise
        return {"valpha": ka * a - kp * r + n0, "vtach": kt * ad + n1, "vbeta": (eb * b) * deg + n2}

    return sources


def float_fall(x):
    """:func:`pendulab.cosim.loop.blocks.fall_check` for one state of four floats."""
    a, ad, b, bd = x
    if not (math.isfinite(a) and math.isfinite(ad) and math.isfinite(b) and math.isfinite(bd)) or \
            abs(a) > DIVERGED_ANGLE_RAD or abs(b) > DIVERGED_ANGLE_RAD or \
            abs(ad) > DIVERGED_RATE_RAD_S or abs(bd) > DIVERGED_RATE_RAD_S:
        return "diverged"
    if abs(a + b) > HALF_PI:
        return "theta"
    return None


def array_step(config, plant, friction, dt):
    """(step(x, T) -> x, net(T, x) -> T_net) on arrays: the path for frictions that need the plant
    (Coulomb's stick phase). ``step`` takes the servo torque, not the net one: the friction is
    applied at each RK4 stage, on that stage's state."""
    from pendulab.cosim.loop.blocks import rk4_step

    def rhs(x, T):
        return plant.rhs(x, friction.net_torque(T, x, plant))

    def step(x, T):
        return tuple(float(v) for v in rk4_step(rhs, np.array(x, float), T, dt))

    def net(T, x):
        return float(friction.net_torque(T, np.array(x, float), plant))

    return step, net
