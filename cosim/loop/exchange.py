"""One exchange of the lock-step host as machine code: the float host's own arithmetic, traced.

At each accepted exchange point of a lock step (:mod:`pendulab.cosim.loop.lockstep`) the host reads
the chain's outputs, forms the servo torque, applies the friction, advances the plant one RK4 step,
checks for a fall and sets the sources held for the next interval. In Python that took about 12 µs
an accepted point, a third of a 10 s run at 1 ms (0.46 s of CPU against ngspice's 0.31 s alone).
:func:`compile_exchange` writes the same exchange as one LLVM function (llvmlite, numba's code
generator, as :mod:`pendulab.analysis.ccallbacks` uses: no C compiler, about 20 ms to compile),
which the session's SendData calls with no Python in between: about 1 µs a call on its own, and
the 10 s run takes 0.32 s.

**One implementation.** The arithmetic is not written twice. The float host's plant step (the
RK4 of ``floathost.rk4_float`` on the rig's accelerations, the derived plant's generated code or
the thesis's linear model) and its sensors (``floathost.float_sensors``) are *run* once on
:class:`_Val` tracers: each ``+ - * / **`` and each ``sin``/``cos`` a traced function evaluates
writes one IR instruction, in Python's own order of evaluation, on the same constants. The IR
runs no optimisation pass, and the target is the baseline x86-64 (no fused multiply-add), so each
operation is the IEEE operation Python does and the run matches the Python host bit for bit
(``tests/test_exchange.py``). Only the branches are written here: the dead zone, the dither's
square wave, the range-limit trip and the fall check, each a few ``select``\\ s, tested against
the Python ones. A host the tracer cannot follow (a reference signal, Coulomb friction, a
function with branches) raises :class:`Untraceable` and stays in Python.

The run's state lives in numpy buffers the function reads and writes (:class:`ExchangeRun`); the
function returns flags for the rare events Python handles: stop the run, report progress.
"""
from __future__ import annotations

import math
import struct
import threading
from dataclasses import dataclass, fields

import numpy as np

__all__ = ["Untraceable", "ExchangeSpec", "CompiledExchange", "ExchangeRun", "compile_exchange", "tracing_math",
           "row_width", "STOP", "PROGRESS", "OVERFLOW", "FELL_CODES"]

#: flags the function returns (or'ed)
STOP, PROGRESS, OVERFLOW = 1, 2, 4
#: I[4] after a stop: why it stopped (0: the run's end)
FELL_CODES = {0: None, 1: "range_limit", 2: "diverged", 3: "theta"}

# the int64 slots of I
_K, _ACCEPTED, _ROWS, _STOPPED, _FELL, _FIRST, _CAP, _PROGRESS_K, _N, _EVERY = range(10)
_NI = 10


class Untraceable(TypeError):
    """The host's arithmetic did something the tracer cannot write as straight-line IR."""


def _hex(c) -> str:
    """A double as LLVM IR writes it exactly: its IEEE bits in hex."""
    return "0x%016X" % struct.unpack("<Q", struct.pack("<d", float(c)))[0]


#: the one-argument math functions a traced expression may call (libm's, as Python's math uses)
_MATH1 = ("sin", "cos", "tan", "exp", "log", "sqrt", "asin", "acos", "atan", "sinh", "cosh", "tanh")


class _IR:
    """The instructions being written, one SSA name each."""

    def __init__(self):
        self.lines: list[str] = []
        self.n = 0
        self.declared: set[str] = set()

    def tmp(self) -> str:
        self.n += 1
        return f"%v{self.n}"

    def op(self, text: str) -> str:
        name = self.tmp()
        self.lines.append(f"  {name} = {text}")
        return name

    def emit(self, text: str):
        self.lines.append(f"  {text}")

    def label(self, name: str):
        self.lines.append(f"{name}:")

    def call(self, fn: str, *args: str) -> str:
        self.declared.add(fn)
        return self.op(f"call double @{fn}({', '.join('double ' + a for a in args)})")

    # memory: a double or an i64 at a constant or a computed index of a pointer
    def load(self, ptr: str, index, ty: str = "double") -> str:
        p = self.op(f"getelementptr {ty}, ptr {ptr}, i64 {index}")
        return self.op(f"load {ty}, ptr {p}")

    def store(self, value: str, ptr: str, index, ty: str = "double"):
        p = self.op(f"getelementptr {ty}, ptr {ptr}, i64 {index}")
        self.emit(f"store {ty} {value}, ptr {p}")


class _Val:
    """A double being computed: arithmetic on it writes IR; anything else is :class:`Untraceable`."""

    __slots__ = ("ir", "ref")

    def __init__(self, ir: _IR, ref: str):
        self.ir, self.ref = ir, ref

    def _other(self, other) -> str:
        if isinstance(other, _Val):
            return other.ref
        if isinstance(other, (int, float)) and not isinstance(other, bool):
            return _hex(other)   # an int operand is converted to a double exactly, as Python does
        raise Untraceable(f"cannot trace an operation with {type(other).__name__}")

    def _bin(self, op, a, b):
        return _Val(self.ir, self.ir.op(f"{op} double {a}, {b}"))

    def __add__(self, o):
        return self._bin("fadd", self.ref, self._other(o))

    def __radd__(self, o):
        return self._bin("fadd", self._other(o), self.ref)

    def __sub__(self, o):
        return self._bin("fsub", self.ref, self._other(o))

    def __rsub__(self, o):
        return self._bin("fsub", self._other(o), self.ref)

    def __mul__(self, o):
        return self._bin("fmul", self.ref, self._other(o))

    def __rmul__(self, o):
        return self._bin("fmul", self._other(o), self.ref)

    def __truediv__(self, o):
        return self._bin("fdiv", self.ref, self._other(o))

    def __rtruediv__(self, o):
        return self._bin("fdiv", self._other(o), self.ref)

    def __neg__(self):
        return _Val(self.ir, self.ir.op(f"fneg double {self.ref}"))

    def __pos__(self):
        return self

    def __pow__(self, o):
        # Python's float ** float is libm's pow (after its own special cases, which give pow's
        # result for a finite base and an integral exponent)
        # a constant integral exponent only: there Python's result is pow's for every base (a
        # traced or fractional exponent of a negative base is complex in Python, NaN in libm)
        if isinstance(o, (int, float)) and not isinstance(o, bool) and math.isfinite(o) and float(o).is_integer():
            return _Val(self.ir, self.ir.call("pow", self.ref, self._other(o)))
        raise Untraceable("a power of a traced value other than by a constant whole number")

    def __rpow__(self, o):
        raise Untraceable("a traced exponent")

    def __abs__(self):
        return _Val(self.ir, self.ir.op(f"call double @llvm.fabs.f64(double {self.ref})"))

    def _refuse(self, *_):
        raise Untraceable("a branch or a conversion on a traced value")

    __bool__ = __float__ = __int__ = __index__ = __lt__ = __le__ = __gt__ = __ge__ = __eq__ = __ne__ = _refuse
    __mod__ = __rmod__ = __floordiv__ = __rfloordiv__ = __round__ = __trunc__ = _refuse
    __hash__ = None


def tracing_math(ir: _IR) -> dict:
    """The math functions a traced function's globals should see: each writes a libm call."""
    def make(name):
        def fn(x):
            if not isinstance(x, _Val):
                return getattr(math, name)(x)
            return _Val(ir, ir.call(name, x.ref))
        fn.__name__ = name
        return fn

    return {name: make(name) for name in _MATH1}


@dataclass(frozen=True)
class ExchangeSpec:
    """What one exchange does, with every constant (SI units, the Python host's own values).

    ``trace_plant(ir, x, Tn) -> x'`` and ``trace_sources(ir, x, noise) -> {source: value}`` run the
    float host's own plant step and sensors on tracer values (see the module's docstring);
    ``sources`` is the deck's external sources in the order of the host's held values.
    """

    key: tuple                    # identifies the traced functions (the rig, the model, dt, the sensors)
    trace_plant: object
    trace_sources: object
    sources: tuple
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

    def cache_key(self) -> tuple:
        """Every field but the two traced functions (``key`` stands for what they compute)."""
        return tuple(getattr(self, f.name) for f in fields(self) if f.name not in ("trace_plant", "trace_sources"))


def row_width(n_outputs: int) -> int:
    """Doubles a record row holds: the point's time, the outputs read, T, T_net, v, then x after."""
    return 1 + n_outputs + 3 + 4


def _write_ir(spec: ExchangeSpec) -> str:
    ir = _IR()
    W, nout = row_width(spec.n_outputs), spec.n_outputs
    e = ir.emit
    # ctx: [S (x: 4 doubles), I (int64 slots), shared (t_next, tol, held values), V (pointers to the
    # outputs' values: time first), R (record rows), N (noise rows)]
    S, I, SH, V, R, N = (ir.op(f"load ptr, ptr {ir.op(f'getelementptr ptr, ptr %ctx, i64 {i}')}") for i in range(6))
    pt = ir.op(f"load ptr, ptr {V}")
    t = ir.op(f"load double, ptr {pt}")
    acc = ir.load(I, _ACCEPTED, "i64")
    ir.store(ir.op(f"add i64 {acc}, 1"), I, _ACCEPTED, "i64")
    stopped = ir.load(I, _STOPPED, "i64")
    tn, tol = ir.load(SH, 0), ir.load(SH, 1)
    early = ir.op(f"fcmp olt double {t}, {ir.op(f'fsub double {tn}, {tol}')}")
    skip = ir.op(f"or i1 {early}, {ir.op(f'icmp ne i64 {stopped}, 0')}")
    rows = ir.load(I, _ROWS, "i64")
    cap = ir.load(I, _CAP, "i64")
    e(f"br i1 {skip}, label %before, label %room")

    # a point before the next exchange: only the first point at t = 0 is recorded (LockStep.accepted)
    ir.label("before")
    first = ir.op(f"and i1 {ir.op(f'fcmp oeq double {t}, 0.0')}, {ir.op(f'icmp eq i64 {rows}, 0')}")
    e(f"br i1 {first}, label %first, label %done")
    ir.label("first")
    outs0 = [ir.load(ir.load(V, i + 1, "ptr"), 0) for i in range(nout)]
    ir.store("0.0", R, 0)
    for i, o in enumerate(outs0):
        ir.store(o, R, 1 + i)
    ir.store("1", I, _ROWS, "i64")
    ir.store("1", I, _FIRST, "i64")
    e("br label %done")
    ir.label("done")
    e("ret i32 0")

    ir.label("room")
    e(f"br i1 {ir.op(f'icmp slt i64 {rows}, {cap}')}, label %exchange, label %overflow")
    ir.label("overflow")
    ir.store("1", I, _STOPPED, "i64")
    e(f"ret i32 {OVERFLOW | STOP}")

    ir.label("exchange")
    base = ir.op(f"mul i64 {rows}, {W}")
    outs = [ir.load(ir.load(V, i + 1, "ptr"), 0) for i in range(nout)]
    rec = ir.op(f"getelementptr double, ptr {R}, i64 {base}")
    ir.store(t, rec, 0)
    for i, o in enumerate(outs):
        ir.store(o, rec, 1 + i)
    ir.store(ir.op(f"add i64 {rows}, 1"), I, _ROWS, "i64")
    k = ir.load(I, _K, "i64")
    tk = ir.op(f"fmul double {ir.op(f'sitofp i64 {k} to double')}, {_hex(spec.dt)}")   # k * dt
    # the servo input, torque and friction (run_spice_here's step)
    v = _Val(ir, outs[0])
    if spec.int_gain:
        v = v + spec.int_gain * _Val(ir, outs[2])
    if spec.dither is not None:
        amp, per = spec.dither
        phase = ir.op(f"frem double {tk}, {_hex(per)}")
        high = ir.op(f"fcmp olt double {phase}, {_hex(0.5 * per)}")
        v = v + _Val(ir, ir.op(f"select i1 {high}, double {_hex(amp)}, double {_hex(-amp)}"))
    T = spec.torque_per_v * v
    if spec.deadzone is None:
        Tn = T
    else:
        thp, thn = spec.deadzone
        above = ir.op(f"fcmp ogt double {T.ref}, {_hex(thp)}")
        below = ir.op(f"fcmp olt double {T.ref}, {_hex(-thn)}")
        neg = ir.op(f"select i1 {below}, double {(T + thn).ref}, double 0.0")
        Tn = _Val(ir, ir.op(f"select i1 {above}, double {(T - thp).ref}, double {neg}"))
    for i, val in enumerate((T, Tn, v)):
        ir.store(val.ref, rec, 1 + nout + i)
    k1 = ir.op(f"add i64 {k}, 1")
    ir.store(k1, I, _K, "i64")
    ir.store(ir.op(f"fmul double {ir.op(f'sitofp i64 {k1} to double')}, {_hex(spec.dt)}"), SH, 0)
    tripped = ir.op(f"fcmp ogt double {outs[1]}, {_hex(spec.pull_in)}")
    e(f"br i1 {tripped}, label %range_limit, label %advance")
    ir.label("range_limit")
    ir.store("1", I, _STOPPED, "i64")
    ir.store("1", I, _FELL, "i64")
    e(f"ret i32 {STOP}")

    ir.label("advance")
    x = tuple(_Val(ir, ir.load(S, i)) for i in range(4))
    x = tuple(spec.trace_plant(ir, x, Tn))
    if len(x) != 4 or not all(isinstance(xi, _Val) for xi in x):
        raise Untraceable("the plant step did not return four traced values")
    for i, xi in enumerate(x):
        ir.store(xi.ref, S, i)
        ir.store(xi.ref, rec, 1 + nout + 3 + i)
    every, n_last = ir.load(I, _EVERY, "i64"), ir.load(I, _N, "i64")
    due = ir.op(f"icmp eq i64 {ir.op(f'srem i64 {k}, {every}')}, 0")
    ir.store(ir.op(f"select i1 {due}, i64 {k}, i64 -1"), I, _PROGRESS_K, "i64")
    flag = ir.op(f"select i1 {due}, i32 {PROGRESS}, i32 0")
    # the fall check (floathost.float_fall)
    absx = [ir.op(f"call double @llvm.fabs.f64(double {xi.ref})") for xi in x]
    finite = [ir.op(f"fcmp one double {a}, 0x7FF0000000000000") for a in absx]
    fin01, fin23 = ir.op(f"and i1 {finite[0]}, {finite[1]}"), ir.op(f"and i1 {finite[2]}, {finite[3]}")
    bad = ir.op(f"xor i1 {ir.op(f'and i1 {fin01}, {fin23}')}, true")
    lim_a, lim_r = spec.diverged
    for i, lim in ((0, lim_a), (2, lim_a), (1, lim_r), (3, lim_r)):
        bad = ir.op(f"or i1 {bad}, {ir.op(f'fcmp ogt double {absx[i]}, {_hex(lim)}')}")
    tilt = ir.op(f"call double @llvm.fabs.f64(double {(x[0] + x[2]).ref})")
    theta = ir.op(f"fcmp ogt double {tilt}, {_hex(spec.half_pi)}")
    code = ir.op(f"select i1 {bad}, i64 2, i64 {ir.op(f'select i1 {theta}, i64 3, i64 0')}")
    end = ir.op(f"or i1 {ir.op(f'icmp ne i64 {code}, 0')}, {ir.op(f'icmp sge i64 {k}, {n_last}')}")
    e(f"br i1 {end}, label %fell, label %hold")
    ir.label("fell")
    ir.store("1", I, _STOPPED, "i64")
    ir.store(code, I, _FELL, "i64")
    e(f"ret i32 {ir.op(f'or i32 {flag}, {STOP}')}")

    ir.label("hold")
    if spec.noise:
        nb = ir.op(f"mul i64 {k}, 3")
        noise = tuple(_Val(ir, ir.load(N, ir.op(f"add i64 {nb}, {i}"))) for i in range(3))
    else:
        noise = None
    held = spec.trace_sources(ir, x, noise)
    if set(held) != set(spec.sources):
        raise Untraceable(f"the sensors gave {sorted(held)}, not the sources {sorted(spec.sources)}")
    for i, name in enumerate(spec.sources):
        val = held[name]
        if not isinstance(val, _Val):
            raise Untraceable(f"source {name!r} does not depend on the state")
        ir.store(val.ref, SH, 2 + i)
    e(f"ret i32 {flag}")

    decls = [f"declare double @{fn}(double{', double' if fn == 'pow' else ''})" for fn in sorted(ir.declared)]
    decls.append("declare double @llvm.fabs.f64(double)")
    return "\n".join(decls + ["", "define i32 @exchange(ptr %ctx) {", "entry:"] + ir.lines + ["}", ""])


class CompiledExchange:
    """The machine code of one :class:`ExchangeSpec`: ``fn(ctx) -> flags`` through cffi."""

    def __init__(self, spec: ExchangeSpec):
        import cffi

        from pendulab.analysis.ccallbacks import jit

        self.spec = spec
        self.ir = _write_ir(spec)
        # the baseline CPU, no optimisation pass: each traced operation stays the IEEE operation
        # Python does (no fused multiply-add, no reassociation)
        self._engine, self._module = jit(self.ir)
        self.ffi = cffi.FFI()
        self.fn = self.ffi.cast("int32_t (*)(void *)", self._engine.get_function_address("exchange"))


_LOCK = threading.Lock()
_CACHE: dict = {}


def compile_exchange(spec: ExchangeSpec) -> CompiledExchange:
    """The compiled exchange of ``spec``, once a process per distinct spec (the last 32 kept).
    Raises :class:`Untraceable` where the host's arithmetic cannot be traced, ImportError without
    llvmlite."""
    key = spec.cache_key()
    with _LOCK:
        got = _CACHE.get(key)
        if got is None:
            got = _CACHE[key] = CompiledExchange(spec)
            while len(_CACHE) > 32:
                _CACHE.pop(next(iter(_CACHE)))
        return got


class ExchangeRun:
    """The buffers of one lock-step run on a :class:`CompiledExchange`.

    ``x0``: the initial state; ``shared``: the host's held-value buffer (``array('d')``, read by the
    compiled GetSyncData and GetVSRCData too); ``n``: the last exchange (the run stops after it);
    ``every``: report progress every this many exchanges; ``noise``: an (n + 1, 3) array of the
    sensor noise for exchange k's sources, row 0 the initial ones, or None.
    """

    def __init__(self, compiled: CompiledExchange, x0, shared, n: int, every: int, noise=None):
        spec = compiled.spec
        if n < 1 or every < 1:
            raise ValueError(f"n and every must be at least 1, got {n!r}, {every!r}")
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
        self.shared = shared
        sh_addr = shared.buffer_info()[0]
        self.ctx = np.array([self.S.ctypes.data, self.I.ctypes.data, sh_addr, self.V.ctypes.data,
                             self.R.ctypes.data, self.N.ctypes.data], dtype=np.uint64)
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
