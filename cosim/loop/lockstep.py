"""ngspice in lock step with a Python plant: the analog chain as a deck, the pendulum in Python.

How the two advance together (the facts, measured on Debian's ngspice 39, are in
``analysis/ngspice.py`` and ``tests/test_lockstep.py``):

* The sensor voltages enter the deck through bare ``external`` sources (``dc 0 external``
  crashes ngspice 39). ngspice asks for their values at every Newton iteration of every trial
  time point, the operating point included, and sometimes for a time earlier than one it already
  asked for (a rejected step redone): :meth:`LockStep.vsrc` returns the held values and has no
  side effects.
* GetSyncData (registered by ``pendulab.analysis.ngspice``; PySpice leaves it NULL) shortens each step so
  that ngspice lands exactly on the next exchange time ``t_k = k * dt``.
* At an accepted time point (SendData) that is an exchange time, the host reads the circuit's
  outputs, applies them, advances its plant to ``t_{k+1}`` and sets the inputs held for the next
  interval: a zero-order hold, one exchange step from sensing to actuation. Rejected steps are
  never seen by SendData, so the plant advances only on accepted points.
* An exception raised in a callback is stored, the run is stopped, and it is raised afterwards.
"""
from __future__ import annotations

import functools
import math
from array import array
from dataclasses import dataclass, field

import numpy as np

from pendulab.cosim.loop.loopconfig import DIVERGED_ANGLE_RAD, DIVERGED_RATE_RAD_S, HALF_PI
from pendulab.cosim.plant.params import RigParams

__all__ = ["LockStep", "LockStepTrace", "run_lockstep", "run_spice"]


@dataclass
class LockStepTrace:
    """What a lock-step run did: exchange times and outputs, and counts of the callbacks."""

    t: np.ndarray
    outputs: np.ndarray          # (exchanges, len(output names))
    output_names: tuple
    vsrc_calls: int
    accepted_points: int
    exchanges: int
    rejected_by_host: int
    stopped_early: bool
    log: list = field(default_factory=list)


class LockStep:
    """The host object ngspice calls back (see :meth:`pendulab.analysis.ngspice.NgspiceSession.attach`).

    Parameters
    ----------
    inputs : dict
        Source name (lower case) -> initial value held [V].
    outputs : sequence of str
        Vectors read at each exchange (lower case, as ngspice names them: ``out``, ``xrl.coil``).
    step : callable ``(k, t, outputs) -> dict | None``
        Called at each accepted exchange time ``t = k*dt`` with the outputs there; returns the
        source values to hold until the next exchange, or None to stop the run.
    dt : float
        Exchange step [s].
    reject : callable ``(t) -> bool``, optional
        Test hook: reject (make ngspice redo) the step that would be accepted at ``t``.
    exchanges : int, optional
        How many exchanges the run is planned to take (the session compiles its C callbacks
        only for a run long enough to repay them).

    The held values and the next exchange time live in ``shared``, ``[t_next, tol, held values
    in the order of sources]``, written in place at each exchange: :meth:`vsrc` reads them and so
    do the compiled callbacks (:mod:`pendulab.analysis.ccallbacks`), which answer the sources and
    cut the steps instead of :meth:`vsrc` and :meth:`sync` when ``c_callbacks`` is true (no
    rejection hook, neither method overridden): the same doubles either way.
    """

    def __init__(self, inputs, outputs, step, dt, reject=None, exchanges=0):
        self.sources = tuple(k.lower() for k in inputs)
        self._slot = {name: i + 2 for i, name in enumerate(self.sources)}
        self.output_names = tuple(o.lower() for o in outputs)
        self.wanted = ("time",) + self.output_names
        self.step = step
        self.dt = float(dt)
        self.reject = reject
        self.exchanges = int(exchanges)
        self.k_next = 1
        self.t_next = self.dt
        self.tol = 1e-9 * self.dt
        self.shared = array("d", [self.t_next, self.tol] + [float(v) for v in inputs.values()])
        self.c_callbacks = reject is None and type(self).vsrc is LockStep.vsrc and type(self).sync is LockStep.sync
        self.vsrc_calls = 0
        self.accepted_points = 0
        self.rejected_by_host = 0
        self._rejected = set()
        self.stopped = False
        self.times = []
        self.values = []

    # -- callbacks (ngspice's thread; no exceptions escape: pendulab.analysis.ngspice stores them) --------
    @property
    def held(self) -> dict:
        """Source name -> the value held now [V]."""
        return {name: self.shared[i] for name, i in self._slot.items()}

    def vsrc(self, name, t):
        self.vsrc_calls += 1
        return self.shared[self._slot[name]]

    def sync(self, t, delta, old_delta, redostep, location):
        # each exchange point may be rejected once (a host that always rejects would never finish)
        reject = (location == 1 and not redostep and self.reject is not None
                  and abs(t - self.t_next) <= self.tol and self.k_next not in self._rejected
                  and self.reject(t))
        # t is the time the next step starts from; after our own rejection ngspice goes back by old_delta
        start = t - old_delta if reject else t
        remaining = self.t_next - start
        if remaining > self.tol and delta[0] > remaining:
            delta[0] = remaining
        if reject:
            self._rejected.add(self.k_next)
            self.rejected_by_host += 1
            delta[0] = min(delta[0], old_delta / 2)
            return 1
        return 0

    def accepted(self, values):
        self.accepted_points += 1
        t = values[0]
        if t < self.t_next - self.tol or self.stopped:
            if t == 0.0 and not self.times:  # the operating point / first point
                self.times.append(0.0)
                self.values.append(values[1:])
            return
        out = values[1:]
        self.times.append(t)
        self.values.append(out)
        new = self.step(self.k_next, self.k_next * self.dt, dict(zip(self.output_names, out)))
        self.k_next += 1
        self.t_next = self.shared[0] = self.k_next * self.dt
        if new is None:
            self.stopped = True
            raise _Stop()
        shared, slot = self.shared, self._slot
        for k, v in new.items():
            if k not in slot:
                raise KeyError(f"the step returned a value for {k!r}, not one of the sources {', '.join(self.sources)}")
            shared[slot[k]] = float(v)


class _Stop(Exception):
    """Raised inside a callback to stop the run on purpose (a fall is a result, not an error)."""


def run_lockstep(deck: str, inputs, outputs, step, dt: float, t_end: float, reject=None,
                 session=None) -> LockStepTrace:
    """Run ``deck`` (with ``external`` sources named in ``inputs``) in lock step with ``step``.

    Must run in the process that owns ngspice (``pendulab.analysis.runner.Runner.call`` runs it in the
    worker). The deck's ``.tran`` should have a maximum step no larger than ``dt``.
    """
    from pendulab.analysis.ngspice import SimulationError, session as get_session

    if not (dt > 0 and t_end > 0 and math.isfinite(dt) and math.isfinite(t_end)):
        raise ValueError(f"dt and t_end must be positive seconds, got {dt!r}, {t_end!r}")
    s = session or get_session()
    host = LockStep(inputs, outputs, step, dt, reject, exchanges=int(t_end / dt))
    s.attach(host)
    log = []
    try:
        log += s.load(deck)
        try:
            log += s.command("run")
        finally:
            log += s.lines
        err = s.host_error
        if err is not None and not isinstance(err, _Stop):
            raise err
        if not isinstance(err, _Stop):
            from pendulab.analysis.ngspice import classify

            _, conv, errors = classify(log)
            if conv or errors:
                raise SimulationError("ngspice aborted the lock-step run: " + "; ".join((conv + errors)[:3]))
        if len(host.times) < 2:
            raise SimulationError("the lock-step run reached no exchange time; ngspice said: "
                                  + " | ".join(log[-5:]))
    finally:
        s.attach(None)
        if not s.poisoned:
            s.reset()
    return LockStepTrace(np.array(host.times), np.array(host.values), host.output_names,
                         host.vsrc_calls, host.accepted_points, host.k_next - 1,
                         host.rejected_by_host, host.stopped, log)


def _pull_in_ma(chain) -> float:
    """The coil current [mA] above which the range limit's relay grounds the servo input."""
    return chain.range_limit.relay.pull_in_a * 1e3


def spice_chain(config):
    """The connected analog chain for ``config``: the summer sized for its design's K_sys."""
    from pendulab.circuits.chain import Chain

    from pendulab.cosim.loop.blocks import make_design

    design = make_design(config)
    dt = exchange_step(config)
    return Chain.default(gains=tuple(-design.kz_sys), designs=config.circuits, use_deadzone=config.compensator,
                         max_step_s=dt, test_stop_s=config.t_end_s,
                         opamp_errors=tuple(r for r in config.opamp_errors if r[0] != "integrator"))


def spice_deck(config, chain) -> tuple[str, float]:
    """The lock-step deck and the gain [V/V] of the integrator's output ``vint`` into the servo
    input (0 without integral action).

    With ``config.integral_gain`` the op-amp integrator (:func:`pendulab.cosim.loop.blocks.integrator_design`,
    its own DC errors from ``opamp_errors`` rows of block ``"integrator"``) is added on the alpha
    pot's node, so that ngspice integrates, leaks and clips it; its output joins the servo input
    on the host side, as the dither does, at the gain of the summer's fifth input sized for k_I
    against its nominal 1/(R1 C1), times the range limit's divider (the summer's rail on the sum
    and the fifth input's loading are neglected). It starts discharged (``.ic``).
    """
    import dataclasses

    deck = chain.deck(external=True)
    if config.integral_gain == 0:
        return deck.text(), 0.0
    from pendulab.circuits.opamps import with_instance_errors
    from pendulab.cosim.loop.blocks import integrator_design

    integ = integrator_design(config)
    own = {inst: err for blk, inst, err in config.opamp_errors if blk == "integrator"}
    sub = with_instance_errors(integ.subckt(), own) if own else integ.subckt()
    # .ic: the integrator starts discharged, as the measured loop's state (reset at the release),
    # not charged by the held initial tilt as the operating point would leave it
    extra = [f"Xint valpha vint vcc vee {integ.name}", ".ic v(vint)=0", sub] + [m for m in integ.models() if m not in deck.body]
    deck = dataclasses.replace(deck, body=tuple(deck.body) + tuple(extra))
    p, rl = config.params, chain.range_limit
    gain = config.integral_gain * integ.R1 * integ.C1 / (p.Ka * p.Km * p.Kp)
    return deck.text(), gain * rl.R_load / (rl.R_series + rl.R_load)


def exchange_step(config) -> float:
    """The lock-step exchange period [s]: ``config.dt_s``, or 1 ms."""
    return config.dt_s if config.dt_s is not None else 1e-3


def run_spice(config, progress=None):
    """The ``spice`` fidelity of the closed loop: the analog chain in ngspice, the plant in Python.

    Runs in the ngspice worker process (``pendulab.analysis.runner``), so that a crash or a poisoned
    library never takes the caller down; returns a ``pendulab.cosim.loop.CosimResult``. A run that
    ngspice aborts raises ``SimulationError`` quoting ngspice. ``progress``: a callable
    ``(exchanges done, exchanges in all)``, called here about every 2 % of the run.
    """
    from pendulab.analysis.runner import default_runner

    return default_runner().call(run_spice_here, config, timeout_s=max(120.0, 30 * config.t_end_s),
                                 progress=progress)


@functools.lru_cache(maxsize=256)
def _scalar_accel(params: RigParams):
    """The derived plant's accelerations for plain floats, specialised to one rig.

    The same generated code as :func:`pendulab.cosim.plant.derived.DerivedPlant` (sympy's lambdify, once per
    process), partially evaluated for the rig: every subexpression of the eight parameters alone
    is folded to a number (by the AST, so the arithmetic is the generated code's own), and the
    function takes the five state and torque values only. The lock-step loop's float host
    (:mod:`pendulab.cosim.loop.lockstep`) steps its plant with it; the fixed-step loop uses the
    compiled :func:`accel`.
    """
    import ast
    import inspect

    from pendulab.cosim.plant.derived import _compiled, plant_coefficients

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


def _float_step(config, friction, dt):
    """(step(x, T_net) -> x after one RK4 step of ``dt``, net(T) -> T_net) on plain floats, or
    None where the friction needs the plant (Coulomb's stick phase: the array path).

    The same classical RK4 as :func:`pendulab.cosim.loop.blocks.rk4_step` with the torque held
    over the step, on the plant's accelerations for floats (the derived plant's generated code
    specialised to the rig, as the fixed-step loop's single run uses; the thesis's eq. (2.66)
    written out), so a lock-step run no longer builds small arrays four times per exchange.
    ``step`` takes and returns the state as four numbers (a tuple).
    """
    from pendulab.cosim.plant.motor import DeadZone, NoFriction
    from pendulab.cosim.plant.thesis_model import thesis_linear_model

    if isinstance(friction, DeadZone):
        thp, thn = float(friction.threshold_pos), float(friction.threshold_neg)

        def net(T):
            return T - thp if T > thp else (T + thn if T < -thn else 0.0)
    elif isinstance(friction, NoFriction):
        def net(T):
            return T
    else:
        return None
    if config.model == "derived":
        accel = _scalar_accel(config.params)
    else:
        m = thesis_linear_model(config.params)
        A1, A3 = [float(v) for v in m.A[1]], [float(v) for v in m.A[3]]
        B1, B3 = float(m.B[1]), float(m.B[3])

        def accel(a, ad, b, bd, T):
            return (A1[0] * a + A1[1] * ad + A1[2] * b + A1[3] * bd + B1 * T,
                    A3[0] * a + A3[1] * ad + A3[2] * b + A3[3] * bd + B3 * T)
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

    return step, net


def _float_sensors(config):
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


def _float_fall(x):
    """:func:`pendulab.cosim.loop.blocks.fall_check` for one state of four floats."""
    a, ad, b, bd = x
    if not (math.isfinite(a) and math.isfinite(ad) and math.isfinite(b) and math.isfinite(bd)) or \
            abs(a) > DIVERGED_ANGLE_RAD or abs(b) > DIVERGED_ANGLE_RAD or \
            abs(ad) > DIVERGED_RATE_RAD_S or abs(bd) > DIVERGED_RATE_RAD_S:
        return "diverged"
    if abs(a + b) > HALF_PI:
        return "theta"
    return None


def _array_step(config, plant, friction, dt):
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


#: the vectors the host reads at each exchange: the servo input and the range limit's coil current
_OUTPUTS = ("out", "xrl.xrelay.ctl")


def _saving_only(deck: str, outputs) -> str:
    """``deck`` with its ``.save all`` narrowed to ``outputs``: ngspice then stores and sends two
    vectors a point instead of every node and branch (about 6 % of a run; the host reads nothing else)."""
    lines = deck.splitlines()
    if lines.count(".save all") != 1:
        return deck
    lines[lines.index(".save all")] = ".save " + " ".join(f"v({o})" for o in outputs)
    return "\n".join(lines) + "\n"


def run_spice_here(config, reject=None, trace: list | None = None):
    """:func:`run_spice` in this process (which must own ngspice). ``reject``: test hook."""
    from pendulab.cosim.loop.blocks import make_friction, make_plant
    from pendulab.analysis.runner import report_progress
    from pendulab.cosim.loop.noise import SensorNoise
    from pendulab.cosim.loop.results import CosimResult

    chain = spice_chain(config)
    deck, int_gain = spice_deck(config, chain)
    outputs = _OUTPUTS + (("vint",) if int_gain else ())
    deck = _saving_only(deck, outputs)
    friction = make_friction(config)
    dt = exchange_step(config)
    n = int(round(config.t_end_s / dt))
    every = max(1, n // 50)
    # the loop's noise process: the mean over each exchange period (at 1 ms, one sample each)
    noise = SensorNoise([config.seed], [config.noise_std], dt) if any(config.noise_std) else None
    pull_in = _pull_in_ma(chain)

    # the host's work per exchange on plain floats (no small arrays): the plant's RK4 step, the
    # friction, the sensors and the fall check
    # advance(x, T): the plant over one exchange with the servo torque T held, the friction
    # applied to it (at each RK4 stage where the friction depends on the state)
    fast = _float_step(config, friction, dt)
    if fast is not None:
        fstep, fnet0 = fast

        def advance(x, T):
            return fstep(x, fnet0(T))

        def fnet(T, x):
            return fnet0(T)
    else:
        advance, fnet = _array_step(config, make_plant(config), friction, dt)
    sources = _float_sensors(config)
    torque_per_v = config.params.Ka * config.params.Km  # servo_torque: K_a K_m v (Table 4.1)
    if config.dither is not None:
        amp, per = config.dither[0], 1.0 / config.dither[1]

    x0 = tuple(float(v) for v in config.x0)
    ts, xs, torques, nets, servos = [0.0], [x0], [], [], []
    state = {"x": x0, "fell": None}

    def step(k, t, out):
        x = state["x"]
        v = out["out"]
        if int_gain:
            v = v + int_gain * out["vint"]
        if config.dither is not None:
            # the dither joins the servo input here, not in the deck (an astable into a summer
            # input, its level through the range limit's 470 ohm / 100 kohm divider neglected)
            v = v + (amp if (t % per) < 0.5 * per else -amp)  # as the kernels' stage
        T = torque_per_v * v
        Tn = fnet(T, x)
        torques.append(T)
        nets.append(Tn)
        servos.append(v)
        if out["xrl.xrelay.ctl"] > pull_in:
            state["fell"] = "range_limit"
            return None
        x = advance(x, T)
        state["x"] = x
        ts.append(t + dt)
        xs.append(x)
        if trace is not None:
            trace.append((k, t))
        if k % every == 0:
            report_progress(k, n)
        reason = _float_fall(x)
        if reason or k >= n:
            state["fell"] = reason
            return None
        return sources(x, t + dt, None if noise is None else next(noise))

    run_lockstep(deck, sources(x0, 0.0, None if noise is None else next(noise)), list(outputs),
                 step, dt, config.t_end_s + 2 * dt, reject=reject)
    m = len(torques)
    t = np.array(ts[:m])
    x = np.array(xs[:m], dtype=float).reshape(m, 4)
    fell = state["fell"]
    return CosimResult.from_arrays(config, t, x, np.array(torques), np.array(nets), np.array(servos),
                                   fell is not None, fell, dt)
