"""ngspice's two trivial lock-step callbacks as machine code: Python only at accepted points.

Per accepted time point of a lock step ngspice calls its host about nine times: six external-source
requests (GetVSRCData: one per source per Newton iteration), two GetSyncData and one SendData, each
a call through cffi. The first eight do no work: GetVSRCData returns the value held since
the last exchange, GetSyncData shortens a step so that ngspice lands on the next exchange time.
This module compiles both from LLVM IR, once per process, with llvmlite (numba's own code
generator, installed with it: no C compiler), and exposes the table they read as
:attr:`CCallbacks.table`, a small C struct:

``vsrc_on``, ``sync_on``
    0 when no host is attached (a source reads 0 V, a step is left alone, as the Python callbacks
    do); ``sync_on`` also when the host failed (the run is being stopped).
``shared``
    The host's buffer of doubles, written by it at each exchange: ``[t_next, tol, held_0, ...]``,
    the next exchange time and its tolerance [s], then the value held for each source [V]. A step
    from ``t`` longer than ``t_next - t`` (when that exceeds ``tol``) is cut to it: the same
    comparisons on the same doubles as ``LockStep.sync``.
``names``, ``nsrc``
    The external sources' lower-case names (NUL-terminated), in the held values' order. A request for a
    name not in the table goes to ``fallback``, the session's Python GetVSRCData, so that an unknown
    source is still the host's error, raised after the run.
``vsrc_calls``
    Requests answered here (the host's own count misses them).

SendData stays Python: it runs the plant at exchange points. Nothing here reads or writes
Python objects, so the functions need no GIL and cannot raise. numba's ``cfunc`` was measured for the
same job and not used: importing numba and loading a cached cfunc cost a fresh worker more than its
whole first lock-step run (the figures are in ``docs/performance.md``, "The external-source requests").
"""
from __future__ import annotations

__all__ = ["CCallbacks", "load", "jit", "TABLE_CDEF"]

#: the table both functions read, as cffi declares it (the IR's %table below, field by field)
TABLE_CDEF = """
typedef struct {
    int32_t vsrc_on;
    int32_t sync_on;
    int64_t nsrc;
    int64_t vsrc_calls;
    double *shared;
    char **names;
    void *fallback;
} pendulab_lockstep_table;
"""

# Field numbers of %table, in TABLE_CDEF's order.
_IR = r"""
%table = type { i32, i32, i64, i64, ptr, ptr, ptr }
@table = global %table zeroinitializer

; GetVSRCData(double *voltage, double time, char *name, int ident, void *user)
define i32 @vsrc(ptr %v, double %t, ptr %node, i32 %ident, ptr %user) {
entry:
  %on = load i32, ptr getelementptr (%table, ptr @table, i32 0, i32 0)
  %attached = icmp ne i32 %on, 0
  br i1 %attached, label %search, label %off
off:
  store double 0.0, ptr %v
  ret i32 0
search:
  %n = load i64, ptr getelementptr (%table, ptr @table, i32 0, i32 2)
  %names = load ptr, ptr getelementptr (%table, ptr @table, i32 0, i32 5)
  br label %loop
loop:
  %i = phi i64 [ 0, %search ], [ %i1, %next ]
  %left = icmp slt i64 %i, %n
  br i1 %left, label %name, label %fallback
name:
  %pname = getelementptr ptr, ptr %names, i64 %i
  %s = load ptr, ptr %pname
  br label %bytes
bytes:
  %j = phi i64 [ 0, %name ], [ %j1, %same ]
  %pa = getelementptr i8, ptr %node, i64 %j
  %a = load i8, ptr %pa
  %pb = getelementptr i8, ptr %s, i64 %j
  %b = load i8, ptr %pb
  %differ = icmp ne i8 %a, %b
  br i1 %differ, label %next, label %equal
equal:
  %end = icmp eq i8 %a, 0
  br i1 %end, label %found, label %same
same:
  %j1 = add i64 %j, 1
  br label %bytes
next:
  %i1 = add i64 %i, 1
  br label %loop
found:
  %shared = load ptr, ptr getelementptr (%table, ptr @table, i32 0, i32 4)
  %k = add i64 %i, 2
  %ph = getelementptr double, ptr %shared, i64 %k
  %x = load double, ptr %ph
  store double %x, ptr %v
  %pc = getelementptr %table, ptr @table, i32 0, i32 3
  %c = load i64, ptr %pc
  %c1 = add i64 %c, 1
  store i64 %c1, ptr %pc
  ret i32 0
fallback:
  %fb = load ptr, ptr getelementptr (%table, ptr @table, i32 0, i32 6)
  %r = call i32 %fb(ptr %v, double %t, ptr %node, i32 %ident, ptr %user)
  ret i32 %r
}

; GetSyncData(double time, double *delta, double old_delta, int redostep, int ident, int location,
;             void *user): LockStep.sync without a rejection
define i32 @sync(double %t, ptr %delta, double %old, i32 %redo, i32 %ident, i32 %loc, ptr %user) {
entry:
  %on = load i32, ptr getelementptr (%table, ptr @table, i32 0, i32 1)
  %attached = icmp ne i32 %on, 0
  br i1 %attached, label %check, label %done
check:
  %sh = load ptr, ptr getelementptr (%table, ptr @table, i32 0, i32 4)
  %tn = load double, ptr %sh
  %ptol = getelementptr double, ptr %sh, i64 1
  %tol = load double, ptr %ptol
  %remaining = fsub double %tn, %t
  %ahead = fcmp ogt double %remaining, %tol
  br i1 %ahead, label %check2, label %done
check2:
  %d = load double, ptr %delta
  %long = fcmp ogt double %d, %remaining
  br i1 %long, label %cut, label %done
cut:
  store double %remaining, ptr %delta
  br label %done
done:
  ret i32 0
}
"""


class CCallbacks:
    """The compiled GetVSRCData and GetSyncData of this process, and the table they read.

    ``vsrc`` and ``sync`` are function pointers of ngspice's callback types, cast on ``ffi`` (the
    one the session passes to ``ngSpice_Init_Sync``). Build it with :func:`load`.
    """

    def __init__(self, ffi):
        import cffi

        self._engine, self._module = jit(_IR)
        self.ffi = ffi
        self.vsrc = ffi.cast("int (*)(double *, double, char *, int, void *)",
                             self._engine.get_function_address("vsrc"))
        self.sync = ffi.cast("int (*)(double, double *, double, int, int, int, void *)",
                             self._engine.get_function_address("sync"))
        own = self._own = cffi.FFI()
        own.cdef(TABLE_CDEF)
        if own.sizeof("pendulab_lockstep_table") != 48:  # pragma: no cover - the IR's layout
            raise RuntimeError("the lock-step table's C layout is not the IR's")
        self.table = own.cast("pendulab_lockstep_table *", self._engine.get_global_value_address("table"))
        self._keep = ()

    def attach(self, names, shared, fallback):
        """Answer the sources ``names`` from ``shared`` (a writable buffer of doubles,
        ``[t_next, tol, held_0, ...]``, written in place by the host and kept alive by the caller),
        and cut steps at its ``t_next``. ``fallback``: a GetVSRCData (a cffi callback on the
        session's ffi) for names not in the table."""
        own, tb = self._own, self.table
        keep = [own.new("char[]", n.encode("ascii")) for n in names]
        arr = own.new("char *[]", keep + [own.NULL])
        buf = own.from_buffer("double[]", shared, require_writable=True)
        if len(buf) < 2 + len(names):
            raise ValueError(f"{len(names)} sources want {2 + len(names)} shared doubles, got {len(buf)}")
        self._keep = (keep, arr, buf, shared, fallback)
        tb.vsrc_on = tb.sync_on = 0
        tb.names, tb.shared, tb.nsrc, tb.vsrc_calls = arr, buf, len(names), 0
        tb.fallback = own.cast("void *", int(self.ffi.cast("uintptr_t", fallback)))
        tb.vsrc_on = tb.sync_on = 1

    def halt(self):
        """The host failed: leave the steps alone from now on (the run is being stopped)."""
        self.table.sync_on = 0

    def detach(self) -> int:
        """Stop answering (0 V, steps left alone); return the requests answered since attach."""
        tb = self.table
        tb.vsrc_on = tb.sync_on = 0
        n = int(tb.vsrc_calls)
        tb.nsrc, tb.vsrc_calls = 0, 0
        self._keep = ()
        return n


def jit(ir: str):
    """``(engine, module)``: LLVM IR text compiled to machine code in this process (llvmlite's
    MCJIT), for the host's baseline CPU: nothing here is worth machine-specific code. Keep the
    engine alive as long as its functions are called."""
    import llvmlite.binding as llvm

    llvm.initialize_native_target()
    llvm.initialize_native_asmprinter()
    tm = llvm.Target.from_default_triple().create_target_machine(opt=2)
    mod = llvm.parse_assembly(f'target datalayout = "{tm.target_data}"\n'
                              f'target triple = "{llvm.get_default_triple()}"\n' + ir)
    mod.verify()
    engine = llvm.create_mcjit_compiler(mod, tm)
    engine.finalize_object()
    return engine, mod


_LOADED: CCallbacks | None = None
_FAILED: str | None = None


def load(ffi) -> CCallbacks | None:
    """This process's compiled callbacks (compiled at the first call), or None where llvmlite
    cannot be imported or cannot compile them (the Python callbacks then do the work);
    :data:`_FAILED` then says why."""
    global _LOADED, _FAILED
    if _LOADED is None and _FAILED is None:
        try:
            _LOADED = CCallbacks(ffi)
        except Exception as exc:  # pragma: no cover - no llvmlite, or it cannot build here
            _FAILED = f"{type(exc).__name__}: {exc}"
    return _LOADED
