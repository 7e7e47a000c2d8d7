"""ngspice's shared library, in this process, through PySpice 1.5.

Facts of this stack that shape the code (each has a test in ``tests/test_ngspice.py``):

* PySpice 1.5 works with Debian's ngspice 39 in shared mode; it logs "Unsupported Ngspice
  version 39", harmlessly. Its subprocess mode cannot parse ngspice 39's raw output.
* PySpice counts every stderr line not starting with "Warning:" as an error, yet ngspice prints
  notes there and netlist errors sometimes only on stdout: messages are classified here by what
  they say, not by the stream they came on.
* After a netlist error ngspice 39 prints "ngspice.dll cannot recover and awaits to be detached"
  and refuses every later circuit: the library is poisoned for the life of the process. The
  runner (``pendulab.analysis.runner``) therefore keeps ngspice in a worker process that it replaces.
* Reloading circuits leaks unless each run ends with ``destroy all`` and ``remcirc``.
* ``LC_NUMERIC`` must be ``C`` before the library loads.
* One ngspice per process: this module holds a single session.

Lock-step co-simulation hooks in through :meth:`NgspiceSession.attach`: a host object whose
``vsrc(name, time)`` answers external sources, ``accepted(values)`` sees each accepted time point
(the vectors named by ``host.wanted``) and ``sync(...)`` may shorten or reject steps (ngspice's
GetSyncData, which PySpice registers as NULL; this module registers it again through
``ngSpice_Init_Sync``). An exception in a callback cannot cross the C boundary: it is stored in
``host_error``, the run is stopped (``stop``), and the caller raises it afterwards.

Of the nine callbacks a lock step makes per time point, the external-source requests and the
syncs do no work (a held value, a step cut at the next exchange): for a host that allows it
they are compiled (``pendulab.analysis.ccallbacks``) and read the host's buffer of held values,
so that Python runs only at SendData; :meth:`NgspiceSession._use_c` decides which pair a host
gets. Either pair, with no host attached, answers 0 V and leaves the steps alone.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "NgspiceSession", "session", "Plot", "SimulationData", "NgspiceNotFoundError",
    "NetlistError", "ConvergenceError", "SimulationError", "SimulationTimeout",
    "classify", "INSTALL_HINT",
]

INSTALL_HINT = "sudo apt-get install ngspice libngspice0-dev   (Debian/Ubuntu; or run `make test`)"


class NgspiceNotFoundError(RuntimeError):
    """libngspice could not be loaded."""


class NetlistError(ValueError):
    """ngspice rejected the netlist. ``.message`` quotes ngspice, ``.line`` the offending line,
    ``.element`` its first word (the element or card it defines)."""

    def __init__(self, message: str, line: str | None = None):
        self.message, self.line = message, line
        self.element = line.split()[0] if line and line.split() else None
        super().__init__(f"ngspice rejected the netlist: {message}"
                         + (f" (element {self.element}, offending line: {line!r})" if line else ""))

    def __reduce__(self):
        return (type(self), (self.message, self.line))


class ConvergenceError(RuntimeError):
    """An analysis did not converge. ``.analysis`` names it, ``.message`` quotes ngspice,
    ``.element`` the element or node ngspice blamed and ``.line`` the deck line defining it."""

    def __init__(self, analysis: str, message: str, element: str | None = None, line: str | None = None):
        self.analysis, self.message, self.element, self.line = analysis, message, element, line
        where = ""
        if element:
            where = f" at {element}" + (f" (line {line!r})" if line else "")
        super().__init__(f"{analysis} analysis failed to converge{where}: {message}")

    def __reduce__(self):
        return (type(self), (self.analysis, self.message, self.element, self.line))


class SimulationError(RuntimeError):
    """ngspice aborted a run, or returned nothing where results were expected."""


class SimulationTimeout(SimulationError):
    """A run exceeded its time limit and was stopped."""


# ngspice's messages, by what they say.
_NOTE = re.compile(r"^\s*(note:|warning:|trying gmin|supplies reduced|reference value|doing analysis"
                   r"|no\. of data rows|circuit:|initial transient solution|-+\s*$|node\s+voltage"
                   r"|----)", re.I)
_CONVERGENCE = re.compile(r"timestep too small|singular matrix|no convergence|iteration limit"
                          r"|gmin step(ping)? failed|source stepping failed|op failed|failed to converge",
                          re.I)
_ERROR = re.compile(r"error|\berr:|cannot|can't find|unknown|illegal|not in the circuit|aborted|fatal"
                    r"|unrecognized|no such|undefined|too few|missing", re.I)
_POISON = re.compile(r"cannot recover", re.I)
_LINE_NO = re.compile(r"netlist line no\.\s*(\d+)", re.I)


def classify(lines):
    """Split ngspice console lines into ``(notes, convergence, errors)``, by content.

    Examples
    --------
    >>> classify(["stderr Note: Starting dynamic gmin stepping",
    ...           "stderr doAnalyses: TRAN:  Timestep too small; time = 1e-3"])[1]
    ['doAnalyses: TRAN:  Timestep too small; time = 1e-3']
    """
    notes, convergence, errors = [], [], []
    for raw in lines:
        text = raw.split(" ", 1)[1] if raw.startswith(("stdout ", "stderr ")) else raw
        text = text.strip()
        if not text:
            continue
        if _CONVERGENCE.search(text):
            convergence.append(text)
        elif _NOTE.match(text) and not text.lower().startswith("warning: there"):
            notes.append(text)
        elif _ERROR.search(text):
            errors.append(text)
        else:
            notes.append(text)
    return notes, convergence, errors


@dataclass
class Plot:
    """One analysis's vectors: ``kind`` (op/dc/ac/tran), arrays by name, units by name."""

    name: str
    kind: str
    vectors: dict[str, np.ndarray]
    units: dict[str, str] = field(default_factory=dict)

    def __getitem__(self, key: str) -> np.ndarray:
        k = key.lower()
        for cand in (k, f"v({k})"):
            if cand in self.vectors:
                return self.vectors[cand]
        raise KeyError(f"no vector {key!r} in plot {self.name}; available: {', '.join(sorted(self.vectors))}")

    @property
    def scale(self) -> np.ndarray:
        """The sweep variable: time [s], frequency [Hz] or the swept source [V]."""
        for k in ("time", "frequency"):
            if k in self.vectors:
                return self.vectors[k].real
        for k, v in self.vectors.items():
            if k.endswith("-sweep"):
                return v.real
        raise KeyError(f"plot {self.name} has no sweep variable")

    def value(self, key: str) -> float:
        """A one-point vector (an operating point) as a float (through numpy, not float())."""
        return np.asarray(self[key]).real.reshape(-1)[0].item()


@dataclass
class SimulationData:
    """Everything one run produced: its plots in run order, and ngspice's console output."""

    plots: list[Plot]
    log: list[str]

    def plot(self, kind: str, index: int = 0) -> Plot:
        found = [p for p in self.plots if p.kind == kind]
        if len(found) <= index:
            raise SimulationError(f"the run produced no {kind} analysis #{index + 1}; "
                                  f"plots: {', '.join(p.name for p in self.plots) or 'none'}")
        return found[index]

    @property
    def op(self):
        return self.plot("op")

    @property
    def dc(self):
        return self.plot("dc")

    @property
    def ac(self):
        return self.plot("ac")

    @property
    def tran(self):
        return self.plot("tran")


#: a lock-step run of at least this many exchanges compiles the C callbacks (NgspiceSession._use_c):
#: they save about 12 µs of CPU an exchange (10 s at 1 ms: 0.59 -> 0.47 s) and cost about 0.04 s
#: to compile, once a process
C_CALLBACKS_FROM = 3000

_KIND = {"op": "op", "dc": "dc", "ac": "ac", "tran": "tran"}
# ngspice's simulation_type enumeration (unchanged since ngspice 34): index -> unit
_UNITS = {1: "s", 2: "Hz", 3: "V", 4: "A"}


def _pyspice():
    """PySpice's shared-library class and its cffi handle, in the C numeric locale ngspice reads numbers in."""
    os.environ["LC_NUMERIC"] = "C"
    import locale

    try:
        locale.setlocale(locale.LC_NUMERIC, "C")
    except locale.Error:  # pragma: no cover
        pass
    import logging

    # PySpice logs ngspice's stderr as errors and "Unsupported Ngspice version 39" as a warning;
    # this module classifies messages itself.
    logging.getLogger("PySpice").setLevel(logging.CRITICAL)
    try:
        from PySpice.Spice.NgSpice.Shared import NgSpiceShared, ffi
    except ImportError as exc:  # pragma: no cover
        raise NgspiceNotFoundError(f"PySpice is not installed ({exc}); run `make test`") from exc
    return NgSpiceShared, ffi


def _shared_class(NgSpiceShared, ffi, owner):
    """PySpice's ``NgSpiceShared`` with ngspice's callbacks routed to the session ``owner``."""

    class _Shared(NgSpiceShared):
        @staticmethod
        def _send_char(message_c, ngspice_id, user_data):
            text = ffi.string(message_c).decode("utf-8", "replace")
            owner.lines.append(text)
            # PySpice's own buffers (its __init__ reads the version from them): the instance
            # is the handle it registered as user data, as in PySpice's own callbacks
            shared = ffi.from_handle(user_data)
            prefix, _, content = text.partition(" ")
            (shared._stderr if prefix == "stderr" else shared._stdout).append(content)
            return 0

        @staticmethod
        def _exit(exit_status, immediate_unloding, quit_exit, ngspice_id, user_data):
            # the session ended (a quit or exit that reached ngspice by a route check_deck did
            # not see): this process's ngspice is unusable, and its worker is replaced
            owner.poisoned = True
            owner.ended = owner.ended or bool(quit_exit)   # quit/exit, not a netlist error's detach
            return exit_status

        @staticmethod
        def _send_init_data(data, ngspice_id, user_data):
            # a new plot: ngspice builds new vector structs for the points that follow
            owner._send_ptrs = None
            return 0

        @staticmethod
        def _send_data(data, number_of_vectors, ngspice_id, user_data):
            if not owner._live:
                return 0
            try:
                ptrs = owner._send_ptrs
                if ptrs is None:
                    ptrs = owner._wanted_values(data, number_of_vectors)
                raw = owner._raw
                if raw is not None:   # the host's compiled exchange reads the values itself
                    raw()
                else:
                    owner._accepted([p[0] for p in ptrs])
            except BaseException as exc:  # swallowed by the C boundary otherwise
                owner._fail(exc)
            return 0

        @staticmethod
        def _get_vsrc_data(voltage, time, node, ngspice_id, user_data):
            host = owner.host
            if host is None:
                voltage[0] = 0.0
                return 0
            try:
                voltage[0] = host.vsrc(ffi.string(node).decode(), time)
            except BaseException as exc:
                voltage[0] = 0.0
                owner._fail(exc)
            return 0

    return _Shared


class NgspiceSession:
    """The one ngspice of this process. Use :func:`session` to get it."""

    def __init__(self):
        NgSpiceShared, ffi = _pyspice()
        self._ffi = ffi
        self.lines: list[str] = []
        self.poisoned = False
        self.ended = False           # a deck's quit or exit ended the session (ngspice's ControlledExit)
        self.host = None
        self.host_error: BaseException | None = None
        #: which GetVSRCData and GetSyncData a lock-step host gets: "auto" (the compiled ones of
        #: pendulab.analysis.ccallbacks for a host that allows them and a run long enough to repay
        #: compiling them, see _use_c), "c" (whenever the host allows them) or "python"
        self.callbacks = "auto"
        self._live = False           # a host is attached and has not failed
        self._accepted = None        # host.accepted
        self._raw = None             # host.accepted_raw: a host whose exchange is compiled
        self._send_ptrs = None       # the wanted vectors' values in ngspice's SendData structs
        self._c = None               # the compiled callbacks, once loaded
        self._c_attached = False
        self._shared_cls = _shared_class(NgSpiceShared, ffi, self)
        try:
            inst = self._shared_cls(ngspice_id=0, send_data=True)
        except OSError as exc:
            raise NgspiceNotFoundError(
                f"could not load ngspice's shared library libngspice.so ({exc}); install it with: "
                f"{INSTALL_HINT}") from exc
        self.ng = inst
        self.lib = inst._ngspice_shared
        self.version = inst.ngspice_version
        # GetSyncData is registered at the first lock-step host (attach), not here: once
        # registered ngspice calls it twice a time step of every later run (a Monte Carlo
        # worker's range-limit bench: 900 Python callbacks a design), and it cannot be
        # unregistered (ngSpice_Init_Sync with NULL leaves ngspice calling a NULL pointer); it can
        # be replaced, by the compiled pair or the Python pair (_register)
        self._registered = None      # None, "python" or "c"
        self._sync_py = None

    # -- GetVSRCData and GetSyncData: the Python pair or the compiled one -----------------------
    def _register(self, kind: str):
        if self._registered == kind:
            return
        ng = self.ng
        if kind == "c":
            vsrc, sync = self._c.vsrc, self._c.sync
        else:
            if self._sync_py is None:
                self._sync_py = self._ffi.callback("int (double, double *, double, int, int, int, void *)",
                                                   self._sync)
            vsrc, sync = ng._get_vsrc_data_c, self._sync_py
        rc = self.lib.ngSpice_Init_Sync(vsrc, ng._get_isrc_data_c, sync, ng._ngspice_id, ng._self_c)
        if rc:  # pragma: no cover
            raise SimulationError(f"ngSpice_Init_Sync returned {rc}")
        self._registered = kind

    def _sync(self, actual_time, delta_time, old_delta_time, redostep, identnum, location, user_data):
        host = self.host
        if host is None or self.host_error is not None:
            return 0
        try:
            return int(host.sync(actual_time, delta_time, old_delta_time, redostep, location) or 0)
        except BaseException as exc:
            self._fail(exc)
            return 0

    def _use_c(self, host) -> bool:
        """Whether ``host`` gets the compiled callbacks: the one place this is decided.

        Only a host that allows them (``host.c_callbacks``: its held values in ``host.shared``, no
        rejection hook, no overridden ``vsrc``/``sync``). With ``callbacks == "auto"`` also only
        once they are compiled in this process or when the run has at least
        :data:`C_CALLBACKS_FROM` exchanges (``host.exchanges``): compiling them costs about
        0.04 s of CPU once (llvmlite's import included), which a fresh worker's short first run
        would not repay. Where llvmlite is missing the Python pair does the work.
        """
        if self.callbacks not in ("auto", "c", "python"):
            raise ValueError(f"callbacks must be 'auto', 'c' or 'python', got {self.callbacks!r}")
        if self.callbacks == "python" or not getattr(host, "c_callbacks", False):
            return False
        if self._c is None:
            if self.callbacks == "auto" and getattr(host, "exchanges", 0) < C_CALLBACKS_FROM:
                return False
            from pendulab.analysis.ccallbacks import load

            self._c = load(self._ffi) or False
        return bool(self._c)

    def _wanted_values(self, data, number_of_vectors):
        """Pointers to the ``creal`` of each vector the host wants, in its order: the structs stay
        put for the whole plot (ngspice makes new ones at a new plot: SendInitData resets them)."""
        ffi, n = self._ffi, int(number_of_vectors)
        names = [ffi.string(data.vecsa[i].name).decode().lower() for i in range(n)]
        wanted = self.host.wanted
        missing = [w for w in wanted if w not in names]
        if missing:
            raise KeyError(f"the circuit has no vector {', '.join(missing)}; it has {', '.join(names[:40])}")
        self._send_ptrs = [ffi.addressof(data.vecsa[names.index(w)][0], "creal") for w in wanted]
        if self._raw is not None:
            self.host.bind([int(ffi.cast("uintptr_t", p)) for p in self._send_ptrs])
        return self._send_ptrs

    def _fail(self, exc: BaseException):
        if self.host_error is None:
            self.host_error = exc
        self._live = False
        if self._c_attached:
            self._c.halt()
        # Stop the run: the callback cannot raise through C.
        self.lib.ngSpice_Command(b"stop")

    # -- commands -------------------------------------------------------------------------------
    def command(self, cmd: str) -> list[str]:
        """Run one ngspice command; return the console lines it printed."""
        self.lines = []
        self.ng._stdout, self.ng._stderr = [], []
        rc = self.lib.ngSpice_Command(cmd.encode("ascii"))
        out = self.lines
        if rc:
            raise SimulationError(f"ngspice command {cmd!r} returned {rc}: {' | '.join(out)}")
        return out

    def load(self, deck: str) -> list[str]:
        """Load a netlist; raise :class:`NetlistError` quoting ngspice and the offending line.

        The deck is not checked here: :func:`pendulab.analysis.deckcheck.check_deck` refuses what
        would end the session, before a runner sends it; a quit that reaches ngspice anyway ends this
        session (``ended``, ``poisoned``), and its worker is replaced."""
        if self.poisoned:
            raise SimulationError("this process's ngspice is unusable after an earlier netlist error")
        ffi = self._ffi
        lines = [ln for ln in deck.splitlines() if ln.strip()] + [""]
        keep = [ffi.new("char[]", ln.encode("utf-8")) for ln in lines] + [ffi.NULL]
        self.lines = []
        rc = self.lib.ngSpice_Circ(ffi.new("char *[]", keep))
        out = self.lines
        _, conv, errors = classify(out)
        if any(_POISON.search(x) for x in out):
            self.poisoned = True
        if self.ended:
            raise SimulationError("the deck ended the ngspice session (quit or exit in a .control block); "
                                  "remove it")
        if rc or errors:
            message = _first_error(errors or out)
            if re.match(r"error on line \d+", message, re.I):  # the reason follows the line it quotes
                texts = [re.sub(r"^(stdout|stderr) ", "", x).strip() for x in out]
                k = texts.index(message) if message in texts else -1
                if 0 <= k < len(texts) - 2 and texts[k + 2]:
                    message = f"{message.rstrip(':')}: {texts[k + 2]}"
            raise NetlistError(message, _offending_line(out, lines))
        return out

    def run(self, deck_lines=()) -> list[str]:
        """Run every analysis of the loaded deck, in the foreground.

        ``deck_lines`` (the loaded deck) let an error name the analysis, element and line.
        """
        out = self.command("run")
        _, conv, errors = classify(out)
        if conv or errors:
            analysis = _failed_analysis(conv + errors, out, deck_lines)
            element, line = _failure_site(out, deck_lines)
            if conv:
                raise ConvergenceError(analysis, conv[0], element, line)
            where = f" at {element}" + (f" (line {line!r})" if line else "") if element else ""
            raise SimulationError(f"ngspice aborted the {analysis} analysis{where}: {errors[0]}"
                                  + (f" ({errors[1]})" if len(errors) > 1 else ""))
        if self.ended:
            raise SimulationError("the deck ended the ngspice session (quit or exit in a .control block); "
                                  "remove it")
        return out

    def plots(self) -> list[Plot]:
        """Every plot of the current circuit, in run order (oldest first)."""
        ffi = self._ffi
        names = []
        arr = self.lib.ngSpice_AllPlots()
        i = 0
        while arr[i] != ffi.NULL:
            names.append(ffi.string(arr[i]).decode())
            i += 1
        result = []
        # ngspice numbers plots per kind in creation order (dc1, dc2, ...): keep that order.
        names.sort(key=lambda n: (re.sub(r"\d+$", "", n), int(re.search(r"(\d*)$", n).group(1) or 0)))
        for pname in names:
            kind = _KIND.get(re.sub(r"\d+$", "", pname))
            if kind is None:
                continue
            vecs, units = {}, {}
            arr = self.lib.ngSpice_AllVecs(pname.encode())
            j = 0
            while arr[j] != ffi.NULL:
                vname = ffi.string(arr[j]).decode()
                j += 1
                info = self.lib.ngGet_Vec_Info(f"{pname}.{vname}".encode())
                if info == ffi.NULL:
                    continue
                n = info.v_length
                if info.v_compdata != ffi.NULL:
                    raw = np.frombuffer(ffi.buffer(info.v_compdata, n * 16), dtype=np.float64)
                    data = (raw[0::2] + 1j * raw[1::2]).copy()
                else:
                    data = np.frombuffer(ffi.buffer(info.v_realdata, n * 8), dtype=np.float64).copy()
                vecs[vname.lower()] = data
                units[vname.lower()] = _UNITS.get(info.v_type, "")
            result.append(Plot(pname, kind, vecs, units))
        return result

    def reset(self):
        """Free the circuit and its plots (``destroy all`` then ``remcirc``: no leak)."""
        self.command("destroy all")
        self.command("remcirc")

    def attach(self, host):
        """Route external-source, accepted-point and sync callbacks to ``host`` (or None).

        ``host.wanted`` names the vectors (lower case, e.g. ``time``, ``out``, ``xrl.coil``) that
        ``host.accepted(values)`` receives, in that order, at each accepted time point. Where the
        C pair runs, a host whose ``use_compiled_exchange()`` returns true is instead given the
        addresses of those values (``host.bind(addresses)``, again at each new plot) and
        ``host.accepted_raw()`` is called, with no arguments, at each accepted point. A host
        with ``c_callbacks`` true may have its sources answered and its steps cut in compiled code
        (:meth:`_use_c`): it then keeps ``sources`` (lower-case names) and ``shared`` (a writable
        buffer of doubles ``[t_next, tol, held values in sources' order]``, written in place), and
        its ``vsrc_calls`` is credited with the requests answered in C when it is detached.
        """
        prev = self.host
        if self._c_attached:
            n = self._c.detach()
            self._c_attached = False
            if prev is not None:
                prev.vsrc_calls += n
        self.host = host
        self.host_error = None
        self._send_ptrs = None
        self._live = False
        self._accepted = None
        self._raw = None
        if host is None:
            return
        use_c = self._use_c(host)
        self._register("c" if use_c else "python")
        if use_c:
            self._c.attach(host.sources, host.shared, self.ng._get_vsrc_data_c)
            self._c_attached = True
            # a host that can run its whole exchange as machine code (it reads the values itself
            # from the addresses bind() gives it): only where the C pair runs, llvmlite is loaded
            use_compiled = getattr(host, "use_compiled_exchange", None)
            if use_compiled is not None and use_compiled():
                self._raw = host.accepted_raw
        self._accepted = host.accepted
        self._live = True

    def simulate(self, deck: str) -> SimulationData:
        """Load ``deck``, run all its analyses, collect the plots, and clean up."""
        log = list(self.load(deck))
        try:
            log += self.run([ln for ln in deck.splitlines() if ln.strip()])
            plots = self.plots()
        finally:
            log += self.lines
            if not self.poisoned:
                self.reset()
        if not plots:
            raise SimulationError("ngspice ran but produced no analysis results (does the deck have "
                                  ".op/.dc/.ac/.tran lines?)")
        for p in plots:
            if all(v.size == 0 for v in p.vectors.values()):
                raise SimulationError(f"the {p.kind} analysis produced empty vectors")
        return SimulationData(plots, log)


def _first_error(errors):
    for e in errors:
        if not re.match(r"please check|error: ngspice\.dll cannot recover|error on line \d+ or its substitute",
                        re.sub(r"^(stdout|stderr) ", "", e), re.I):
            return re.sub(r"^(stdout|stderr) ", "", e)
    return re.sub(r"^(stdout|stderr) ", "", errors[0]) if errors else "unknown error"


def _offending_line(out, deck_lines):
    for i, text in enumerate(out):
        m = _LINE_NO.search(text)
        if m:
            n = int(m.group(1))
            if 1 <= n <= len(deck_lines):
                return deck_lines[n - 1]
        m = re.search(r"error on line (\d+)", text, re.I)
        if m and i + 1 < len(out):  # ngspice prints the line (or its substitute) next
            return re.sub(r"^(stdout|stderr) ", "", out[i + 1]).strip()
        if "from line" in text and i + 1 < len(out):
            return re.sub(r"^(stdout|stderr) ", "", out[i + 1]).strip()
        m = re.search(r"unknown subckt:\s*(.*)", text, re.I)
        if m:
            return m.group(1).strip()
    return None


_ANALYSIS_NAMES = {"op": "operating-point", "tran": "transient", "ac": "AC", "dc": "DC sweep",
                   "noise": "noise", "tf": "transfer-function", "disto": "distortion", "pz": "pole-zero",
                   "sens": "sensitivity"}


def _failed_analysis(messages, out, deck_lines=()):
    """The analysis that failed: ngspice's ``doAnalyses: OP:``, else the deck's only analysis."""
    for text in list(messages) + list(out):
        m = re.search(r"doAnalyses:\s*(\w+)", text, re.I)
        if m and m.group(1).lower() in _ANALYSIS_NAMES:
            return _ANALYSIS_NAMES[m.group(1).lower()]
    kinds = []
    for ln in deck_lines:
        m = re.match(r"\s*\.(op|tran|ac|dc|noise|tf|disto|pz|sens)\b", ln, re.I)
        if m and m.group(1).lower() not in kinds:
            kinds.append(m.group(1).lower())
    if len(kinds) == 1:
        return _ANALYSIS_NAMES[kinds[0]]
    joined = " ".join(list(messages) + list(out)).lower()
    for key, name in (("tran", "transient"), ("dc transfer", "DC"), ("dc", "DC"), ("ac", "AC"),
                      ("op", "operating-point")):
        if re.search(rf"\b{key}\b", joined):
            return name
    return "an"


def _failure_site(out, deck_lines):
    """``(element, line)`` ngspice blamed for a failed run (``trouble with d-instance x1.d1``,
    ``check node a``), and the deck line that defines that element (or mentions the node)."""
    element = None
    for text in out:
        m = re.search(r"trouble with (?:(\S+?)-instance )?(\S+)", text, re.I) \
            or re.search(r"check node\s+(\S+)()", text, re.I)
        if m:
            element = (m.group(2) or m.group(1)).strip(" :;,")
            break
    if not element:
        return None, None
    leaf = element.split(".")[-1].lower()
    for ln in deck_lines:
        words = ln.split()
        if words and words[0].lower() == leaf:
            return element, ln.strip()
    for ln in deck_lines:  # a node: the first element line that connects it
        words = ln.lower().split()
        if words and not words[0].startswith((".", "*")) and leaf in words[1:]:
            return element, ln.strip()
    return element, None


_SESSION: NgspiceSession | None = None


def session() -> NgspiceSession:
    """The process's ngspice session, created on first use."""
    global _SESSION
    if _SESSION is None:
        _SESSION = NgspiceSession()
    return _SESSION
