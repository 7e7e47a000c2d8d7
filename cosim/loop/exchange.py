"""One exchange of the lock-step host as machine code: numba compiling the loop's own float functions.

At each accepted exchange point of a lock step (:mod:`pendulab.cosim.loop.lockstep`) the host reads
the chain's outputs, forms the servo torque, applies the friction, advances the plant one RK4 step,
checks for a fall and sets the sources held for the next interval. In Python that is a third of
a 10 s run at 1 ms; :func:`compile_exchange` gives the same exchange as one C-callable function
(a numba ``cfunc``), which the session's SendData calls with one cffi call and no Python
arithmetic in between.

**One implementation, one compiler.** The plant's accelerations are the fixed-step kernel's own
(:func:`pendulab.cosim.loop.stage.accel`: the derived plant's generated code or the thesis's
eq. (2.66) rows), compiled by numba as the kernel is; the RK4 step, the dead zone, the dither's
square wave, the sensors and the fall check are the float host's (:mod:`pendulab.cosim.loop.floathost`)
written in the same order on the same constants. numba compiles without fast-math (no
reassociation, no fused multiply-add), so each operation is the IEEE operation Python does and a
run matches the Python host bit for bit (``tests/test_exchange.py``). The function is one for
every rig and option set: what differs (the rig's parameters, the gains, the thresholds) is data
in the run's constant buffer, so it is compiled once a machine and kept in numba's on-disk cache
(``pendulab precompile`` builds it ahead). A host it does not cover (a reference signal, Coulomb
friction) stays in Python, as does any run whose compile fails.

The run's state lives in numpy buffers the function reads and writes (:class:`ExchangeRun`); the
function returns flags for the rare events Python handles: stop the run, report progress.
"""
from __future__ import annotations

import functools
import math
import threading
from dataclasses import dataclass

import numpy as np
from numba import carray, njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from pendulab.cosim.loop import stage as st

__all__ = ["ExchangeSpec", "CompiledExchange", "ExchangeRun", "compile_exchange", "exchange_function",
           "plant_vector", "row_width", "STOP", "PROGRESS", "OVERFLOW", "FELL_CODES", "SOURCES"]

#: flags the function returns (or'ed)
STOP, PROGRESS, OVERFLOW = 1, 2, 4
#: I[4] after a stop: why it stopped (0: the run's end)
FELL_CODES = {0: None, 1: "range_limit", 2: "diverged", 3: "theta"}
#: carray views (they allocate nothing, but numba wants its runtime for them)
_JIT = dict(st._JIT_ALLOC)
#: the deck's external sources the exchange sets, in the order of the held values
SOURCES = ("valpha", "vtach", "vbeta")

# the int64 slots of I
_K, _ACCEPTED, _ROWS, _STOPPED, _FELL, _FIRST, _CAP, _PROGRESS_K, _N, _EVERY = range(10)
_NI = 10
# the double slots of C, then the plant's parameter vector (stage.PARAMS) from _NC
(_C_DT, _C_TPV, _C_INTG, _C_DITHER, _C_DAMP, _C_DPER, _C_DZ, _C_THP, _C_THN, _C_PULL, _C_NOISE,
 _C_DERIVED, _C_KA, _C_KP, _C_KT, _C_EB, _C_DEG, _C_DIVA, _C_DIVR, _C_HALFPI, _C_NOUT) = range(21)
_NC = 21
# the slots of ctx: the addresses of S (x: 4 doubles), I, shared (t_next, tol, the held values),
# V (the addresses of the values ngspice writes: time first), R (record rows), N (noise rows), C
_NCTX = 7


def row_width(n_outputs: int) -> int:
    """Doubles a record row holds: the point's time, the outputs read, T, T_net, v, then x after."""
    return 1 + n_outputs + 3 + 4


@dataclass(frozen=True)
class ExchangeSpec:
    """What one exchange does, with every constant (SI units, the Python host's own values).

    ``plant``: the stage's parameter vector (:data:`pendulab.cosim.loop.stage.PARAMS`: the thesis
    model's A and B rows or the derived plant's coefficients), ``derived`` which of the two;
    ``sensors``: (k_alpha, k_pot, k_tach, e_beta) as :func:`pendulab.cosim.loop.floathost.float_sensors`
    forms them.
    """

    plant: tuple
    derived: bool
    sensors: tuple
    n_outputs: int                # the vectors read: out, the relay's coil current, [vint]
    dt: float
    torque_per_v: float
    int_gain: float               # vint's gain into the servo input (0: no integrator)
    dither: tuple | None          # (amplitude [V], period [s]) of the square wave, or None
    deadzone: tuple | None        # (positive, negative threshold) [N m], or None: no friction
    pull_in: float                # the range limit's trip: the relay's coil current [mA], as its ctl vector reads
    noise: bool                   # sensor noise from the buffer N (a row of three per exchange)
    diverged: tuple               # (angle [rad], rate [rad/s]) past which a run has diverged
    half_pi: float                # |alpha + beta| past which the pendulum has fallen

    def constants(self) -> np.ndarray:
        """The buffer C the function reads its constants from."""
        c = np.zeros(_NC + len(self.plant))
        c[_C_DT], c[_C_TPV], c[_C_INTG] = self.dt, self.torque_per_v, self.int_gain
        if self.dither is not None:
            c[_C_DITHER], (c[_C_DAMP], c[_C_DPER]) = 1.0, self.dither
        if self.deadzone is not None:
            c[_C_DZ], (c[_C_THP], c[_C_THN]) = 1.0, self.deadzone
        c[_C_PULL], c[_C_NOISE], c[_C_DERIVED] = self.pull_in, float(self.noise), float(self.derived)
        c[_C_KA], c[_C_KP], c[_C_KT], c[_C_EB] = self.sensors
        c[_C_DEG] = 180.0 / math.pi  # numpy.degrees' factor, as float_sensors
        c[_C_DIVA], c[_C_DIVR] = self.diverged
        c[_C_HALFPI], c[_C_NOUT] = self.half_pi, self.n_outputs
        c[_NC:] = self.plant
        return c


def plant_vector(config) -> tuple:
    """The stage's parameter vector (:data:`pendulab.cosim.loop.stage.PARAMS`) with the plant of
    ``config``: the thesis model's rows of eq. (2.66), or the derived plant's coefficients, and the
    servo amplifier's limits (the other entries, which the exchange does not read, 0)."""
    from pendulab.cosim.loop import stage as st

    p = [0.0] * len(st.PARAMS)
    if config.model == "derived":
        from pendulab.cosim.plant.derived import plant_coefficients

        for i, v in zip(range(st.I_L, st.I_ICM + 1), plant_coefficients(config.params), strict=True):
            p[i] = float(v)
    else:
        from pendulab.cosim.plant.thesis_model import thesis_linear_model

        m = thesis_linear_model(config.params)
        for j in range(4):
            p[st.I_A10 + j], p[st.I_A30 + j] = float(m.A[1][j]), float(m.A[3][j])
        p[st.I_B1], p[st.I_B3] = float(m.B[1]), float(m.B[3])
    # the servo amplifier's limits, as the kernels' plan has them (plan._servo)
    q = config.params
    p[st.I_TMAX], p[st.I_TVC], p[st.I_KW] = q.Km * q.I_max, q.Km * q.V_max / q.R_a, q.Km * q.Km / q.R_a
    return tuple(p)


@intrinsic
def _ptr(typingctx, addr):
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], cgutils.voidptr_t)
    return types.voidptr(types.uint64), codegen


@njit(inline="always", **_JIT)
def _f64(addr, n):
    return carray(_ptr(addr), (n,), np.float64)


@njit(inline="always", **_JIT)
def _rk4(x0, x1, x2, x3, T, h, p, derived):
    # floathost.rk4_float, term for term
    h2, h6 = 0.5 * h, h / 6.0
    k1a, k1b = st.accel(x0, x1, x2, x3, T, p, derived)
    a2, ad2, b2, bd2 = x0 + h2 * x1, x1 + h2 * k1a, x2 + h2 * x3, x3 + h2 * k1b
    k2a, k2b = st.accel(a2, ad2, b2, bd2, T, p, derived)
    a3, ad3, b3, bd3 = x0 + h2 * ad2, x1 + h2 * k2a, x2 + h2 * bd2, x3 + h2 * k2b
    k3a, k3b = st.accel(a3, ad3, b3, bd3, T, p, derived)
    a4, ad4, b4, bd4 = x0 + h * ad3, x1 + h * k3a, x2 + h * bd3, x3 + h * k3b
    k4a, k4b = st.accel(a4, ad4, b4, bd4, T, p, derived)
    return (x0 + h6 * (x1 + 2 * ad2 + 2 * ad3 + ad4), x1 + h6 * (k1a + 2 * k2a + 2 * k3a + k4a),
            x2 + h6 * (x3 + 2 * bd2 + 2 * bd3 + bd4), x3 + h6 * (k1b + 2 * k2b + 2 * k3b + k4b))


@njit(inline="always", **_JIT)
def _exchange(ctx):
    A = carray(ctx, (_NCTX,), np.uint64)
    I = carray(_ptr(A[1]), (_NI,), np.int64)
    C0 = _f64(A[6], _NC)
    nout = int(C0[_C_NOUT])
    C = _f64(A[6], _NC + len(st.PARAMS))
    SH = _f64(A[2], 2 + len(SOURCES))
    V = carray(_ptr(A[3]), (1 + nout,), np.uint64)
    W = 1 + nout + 7
    cap = I[_CAP]
    R = _f64(A[4], cap * W)
    t = _f64(V[0], 1)[0]
    I[_ACCEPTED] += 1
    rows = I[_ROWS]
    if t < SH[0] - SH[1] or I[_STOPPED] != 0:
        # a point before the next exchange: only the first point at t = 0 is recorded
        if t == 0.0 and rows == 0:
            R[0] = 0.0
            for i in range(nout):
                R[1 + i] = _f64(V[1 + i], 1)[0]
            I[_ROWS] = 1
            I[_FIRST] = 1
        return 0
    if rows >= cap:
        I[_STOPPED] = 1
        return OVERFLOW | STOP
    base = rows * W
    R[base] = t
    for i in range(nout):
        R[base + 1 + i] = _f64(V[1 + i], 1)[0]
    I[_ROWS] = rows + 1
    k = I[_K]
    dt = C[_C_DT]
    S = _f64(A[0], 4)
    p = C[_NC:]
    T, Tn, v = _servo(C, R[base + 1], R[base + 3], k * dt, S[1])
    R[base + 1 + nout] = T
    R[base + 2 + nout] = Tn
    R[base + 3 + nout] = v
    I[_K] = k + 1
    SH[0] = (k + 1) * dt
    if R[base + 2] > C[_C_PULL]:
        I[_STOPPED] = 1
        I[_FELL] = 1
        return STOP
    a, ad, b, bd = _rk4(S[0], S[1], S[2], S[3], Tn, dt, p, C[_C_DERIVED] != 0.0)
    S[0], S[1], S[2], S[3] = a, ad, b, bd
    R[base + 4 + nout], R[base + 5 + nout], R[base + 6 + nout], R[base + 7 + nout] = a, ad, b, bd
    flag = 0
    I[_PROGRESS_K] = -1
    if k % I[_EVERY] == 0:
        flag = PROGRESS
        I[_PROGRESS_K] = k
    code = _fall_code(C, a, ad, b, bd)
    if code != 0 or k >= I[_N]:
        I[_STOPPED] = 1
        I[_FELL] = code
        return flag | STOP
    _hold(C, SH, A[5], k, a, ad, b)
    return flag


@njit(inline="always", **_JIT)
def _servo(C, v_sum, v_int, t, ad):
    """The servo input, torque and net torque after friction at exchange time ``t`` and base rate
    ``ad`` (run_spice_here's step): the torque within the servo amplifier's limits."""
    v = v_sum
    if C[_C_INTG] != 0.0:
        v = v + C[_C_INTG] * v_int
    if C[_C_DITHER] != 0.0:
        per = C[_C_DPER]
        amp = C[_C_DAMP]
        v = v + (amp if (t % per) < 0.5 * per else -amp)
    T, _clipped = st.amplifier_clip(C[_C_TPV] * v, ad, C[_NC:])
    Tn = T
    if C[_C_DZ] != 0.0:
        thp, thn = C[_C_THP], C[_C_THN]
        Tn = T - thp if T > thp else (T + thn if T < -thn else 0.0)
    return T, Tn, v


@njit(inline="always", **_JIT)
def _fall_code(C, a, ad, b, bd):
    """The fall check (floathost.float_fall): 0 up, 2 diverged, 3 theta past 90 degrees."""
    lim_a, lim_r = C[_C_DIVA], C[_C_DIVR]
    if not (math.isfinite(a) and math.isfinite(ad) and math.isfinite(b) and math.isfinite(bd)) or \
            abs(a) > lim_a or abs(b) > lim_a or abs(ad) > lim_r or abs(bd) > lim_r:
        return 2
    if abs(a + b) > C[_C_HALFPI]:
        return 3
    return 0


@njit(inline="always", **_JIT)
def _hold(C, SH, noise_addr, k, a, ad, b):
    """The sources held until the next exchange (floathost.float_sensors, no reference)."""
    n0, n1, n2 = 0.0, 0.0, 0.0
    if C[_C_NOISE] != 0.0:
        N = _f64(noise_addr, 3 * (k + 1))
        n0, n1, n2 = N[3 * k], N[3 * k + 1], N[3 * k + 2]
    r = 0.0
    SH[2] = C[_C_KA] * a - C[_C_KP] * r + n0
    SH[3] = C[_C_KT] * ad + n1
    SH[4] = (C[_C_EB] * b) * C[_C_DEG] + n2


@functools.lru_cache(maxsize=1)
def exchange_function():
    """The compiled exchange, ``int32 exchange(void *ctx)`` (a numba ``cfunc``): loaded from
    the kernel's on-disk cache (:mod:`pendulab.cosim.loop.numbacache`), or compiled now (about 10-20 s of CPU the first time on a machine;
    ``pendulab precompile`` does it at install)."""
    from pendulab.cosim.loop.compilenotice import compile_notice
    from pendulab.cosim.loop.kernels import _kernels

    key = _kernels().key   # binds the derived plant's compiled accelerations (stage._derived)
    with compile_notice("the lock step's exchange"):
        return _cfunc(key)


def _cfunc(key):
    from numba.core import sigutils
    from numba.core.ccallback import CFunc

    from pendulab.cosim.loop import numbacache

    # ``key`` named once: a closure variable, part of numba's cache index (see kernels._entries)
    def exchange(ctx):
        if len(key) > 0:
            return _exchange(ctx)
        return 0

    # numba's @cfunc(cache=True), with the kernel's trusted cache (numbacache) instead of numba's own
    sig = sigutils.normalize_signature(types.int32(types.voidptr))
    compiled = CFunc(exchange, sig, locals={}, options=dict(_JIT))
    compiled._cache = numbacache._Cache(exchange)
    compiled.compile()
    return compiled


class CompiledExchange:
    """The machine code of one :class:`ExchangeSpec`: ``fn(ctx) -> flags`` through cffi, and the
    spec's constants."""

    def __init__(self, spec: ExchangeSpec):
        import cffi

        self.spec = spec
        self.constants = spec.constants()
        self._cfunc = exchange_function()
        self.ffi = cffi.FFI()
        self.fn = self.ffi.cast("int32_t (*)(void *)", self._cfunc.address)


_LOCK = threading.Lock()


def compile_exchange(spec: ExchangeSpec) -> CompiledExchange:
    """The compiled exchange for ``spec`` (the function is compiled or loaded once a process)."""
    with _LOCK:
        return CompiledExchange(spec)


class ExchangeRun:
    """The buffers of one lock-step run on a :class:`CompiledExchange`.

    ``x0``: the initial state; ``shared``: the host's held-value buffer (``array('d')``, read by the
    compiled GetSyncData and GetVSRCData too: ``[t_next, tol, valpha, vtach, vbeta]``); ``n``: the
    last exchange (the run stops after it); ``every``: report progress every this many exchanges;
    ``noise``: an (n + 1, 3) array of the sensor noise for exchange k's sources, row 0 the initial
    ones, or None.
    """

    def __init__(self, compiled: CompiledExchange, x0, shared, n: int, every: int, noise=None):
        spec = compiled.spec
        if n < 1 or every < 1:
            raise ValueError(f"n and every must be at least 1, got {n!r}, {every!r}")
        if len(shared) != 2 + len(SOURCES):
            raise ValueError(f"shared must hold t_next, tol and {len(SOURCES)} held values, got {len(shared)}")
        self.compiled = compiled
        self.S = np.array(x0, dtype=float).reshape(4)
        self.I = np.zeros(_NI, dtype=np.int64)
        self.I[_K] = 1
        self.I[_CAP] = n + 4
        self.I[_N], self.I[_EVERY] = n, every
        self.R = np.full((n + 4, row_width(spec.n_outputs)), np.nan)
        self.V = np.zeros(1 + spec.n_outputs, dtype=np.uint64)
        if spec.noise:
            self.N = np.ascontiguousarray(noise, dtype=float)
            if self.N.shape != (n + 1, 3):
                raise ValueError(f"noise must be ({n + 1}, 3), got {self.N.shape}")
        else:
            self.N = np.zeros((1, 3))
        self.C = compiled.constants
        self.shared = shared
        sh_addr = shared.buffer_info()[0]
        self.ctx = np.array([self.S.ctypes.data, self.I.ctypes.data, sh_addr, self.V.ctypes.data,
                             self.R.ctypes.data, self.N.ctypes.data, self.C.ctypes.data], dtype=np.uint64)
        #: the function and its one argument, for a caller that binds before calling (the host)
        self.fn, self.arg = compiled.fn, compiled.ffi.cast("void *", int(self.ctx.ctypes.data))

    def bind(self, addresses):
        """The addresses of the doubles ngspice writes each point's values to: time, then the outputs."""
        if len(addresses) != self.V.size:
            raise ValueError(f"want {self.V.size} vector addresses, got {len(addresses)}")
        self.V[:] = addresses

    def __call__(self) -> int:
        if not self.V[0]:
            raise RuntimeError("the exchange's vectors are not bound (no SendData seen)")
        return self.fn(self.arg)

    # what the run did
    @property
    def k_next(self) -> int:
        return int(self.I[_K])

    @property
    def accepted_points(self) -> int:
        return int(self.I[_ACCEPTED])

    @property
    def stopped(self) -> bool:
        return bool(self.I[_STOPPED])

    @property
    def fell(self):
        return FELL_CODES[int(self.I[_FELL])]

    @property
    def progress_k(self) -> int:
        return int(self.I[_PROGRESS_K])

    def rows(self) -> np.ndarray:
        """The records so far: each accepted point recorded (the first at t = 0, then the exchanges)."""
        return self.R[: int(self.I[_ROWS])]

    @property
    def first_row(self) -> int:
        """1 where row 0 is the point at t = 0 (before the first exchange), else 0."""
        return int(self.I[_FIRST])
