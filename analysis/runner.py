"""Run ngspice decks robustly: ngspice lives in a worker process that this module replaces.

Why a worker process: one ngspice per process, its memory grows with every circuit it loads,
a netlist error poisons it for good ("cannot recover and awaits to be detached"), and a run
that never ends must be stoppable. The worker is started on first use, recycled after
``recycle_after`` runs or whenever ngspice is poisoned or crashes, and killed on a timeout.

>>> from pendulab.analysis.runner import simulate
>>> from pendulab.circuits import Differentiator
>>> data = simulate(Differentiator())          # its deck: an AC sweep and a ramp
>>> [p.kind for p in data.plots], data.ac["out"].shape
(['ac', 'tran'], (251,))
"""
from __future__ import annotations

import atexit
import importlib
import os
import re
import socket
import subprocess
import sys
import time
import traceback
from multiprocessing.connection import Connection

from pendulab.analysis.deckcheck import check_deck
from pendulab.analysis.ngspice import (ConvergenceError, NetlistError, NgspiceNotFoundError, SimulationData,
                                       SimulationError, SimulationTimeout)

__all__ = ["Runner", "LocalRunner", "simulate", "default_runner", "in_worker", "deck_text", "ConvergenceError", "NetlistError",
           "NgspiceNotFoundError", "SimulationError", "SimulationTimeout", "WorkerCrash", "check_deck",
           "describe_status"]

DEFAULT_TIMEOUT_S = 120.0

#: when set (``pendulab --verbose``), every run's ngspice console output goes to stderr
VERBOSE = False


def set_verbose(on: bool = True):
    """Show ngspice's console output of every run on stderr (``pendulab --verbose``)."""
    global VERBOSE
    VERBOSE = bool(on)


class WorkerCrash(SimulationError):
    """The ngspice worker process died (ngspice crashed) during a run.

    ``.status`` is the worker's exit status: a negative number is the signal that ended it.
    """

    def __init__(self, message: str, status: int | None = None):
        self.status = status
        super().__init__(message)

    def __reduce__(self):
        return (type(self), (self.args[0], self.status))


def describe_status(status: int | None) -> str:
    """``-11`` -> ``"killed by signal SIGSEGV (11)"``; ``3`` -> ``"exit status 3"``."""
    import signal

    if status is None:
        return "still running when it stopped answering"
    if status < 0:
        try:
            name = signal.Signals(-status).name
        except ValueError:
            name = f"signal {-status}"
        return f"killed by signal {name} ({-status})"
    return f"exit status {status}"


def _die_with_parent(parent_pid: int, pdeathsig: bool):
    """End this worker quietly when its parent process is gone.

    Two watches: ``PR_SET_PDEATHSIG`` (Linux; armed only when the parent's main thread started
    the worker, since the signal follows the *thread* that forked), and a daemon thread that
    sees the parent change (``getppid``) within 0.2 s, on any platform and from any thread.
    """
    import signal
    import threading
    import time

    if pdeathsig and sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):  # pragma: no cover - no prctl: the watch thread remains
            pass
    if os.getppid() != parent_pid:  # the parent died before the watch was armed
        os._exit(0)

    def watch():
        while True:
            time.sleep(0.2)
            if os.getppid() != parent_pid:
                os._exit(0)

    threading.Thread(target=watch, name="pendulab-parent-watch", daemon=True).start()


def _worker_entry(fd: int, parent_pid: int | None = None, pdeathsig: bool = False):
    """Entry point of the worker interpreter: serve requests on the inherited socket ``fd``.

    Ctrl-C reaches the whole process group; the parent decides what an interrupt stops (it kills
    the worker if it must), so the worker ignores SIGINT instead of dying with a traceback. The
    worker ends with its parent (:func:`_die_with_parent`), and a parent that went away mid-reply
    ends it silently (no BrokenPipe traceback).
    """
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if parent_pid is not None:
        _die_with_parent(parent_pid, pdeathsig)
    try:
        _worker_main(Connection(fd))
    except (OSError, EOFError):  # the parent closed the socket or died: nobody to tell
        pass
    os._exit(0)  # no interpreter shutdown: nothing flushes into a closed pipe


#: in the worker: where :func:`report_progress` sends, while a call that asked for progress runs
_PROGRESS_CONN = None


def report_progress(done: int, total: int | None = None) -> None:
    """Tell the caller how far a long call has come (``Runner.call(..., progress=callback)``).

    Called from a function that runs in the worker; a no-op elsewhere, or when the caller asked
    for no progress.
    """
    if _PROGRESS_CONN is not None:
        _PROGRESS_CONN.send(("progress", int(done), None if total is None else int(total)))


def _worker_main(conn):
    global _PROGRESS_CONN, _IN_WORKER
    os.environ["LC_NUMERIC"] = "C"
    _IN_WORKER = True
    from pendulab.analysis.ngspice import session

    try:
        s = session()
    except BaseException as exc:  # library missing: report it on the first request
        s, startup_error = None, exc
    else:
        startup_error = None
    while True:
        try:
            msg = conn.recv()
        except EOFError:
            return
        rid, op, payload = msg
        if op == "quit":
            return
        try:
            if startup_error is not None:
                raise startup_error
            if op == "simulate":
                result = s.simulate(payload)
            elif op == "call":
                modname, fname, args, kwargs, *flags = payload
                fn = getattr(importlib.import_module(modname), fname)
                _PROGRESS_CONN = conn if flags and flags[0] else None
                try:
                    result = fn(*args, **kwargs)
                finally:
                    _PROGRESS_CONN = None
            else:  # pragma: no cover
                raise ValueError(f"unknown request {op!r}")
            conn.send((rid, "ok", result, bool(s and s.poisoned)))
        except (OSError, EOFError):
            raise  # the parent is gone
        except BaseException as exc:  # everything goes back to the parent, typed
            try:
                conn.send((rid, "err", exc, bool(s and s.poisoned)))
            except (OSError, EOFError):
                raise
            except Exception:  # an exception that cannot be pickled
                conn.send((rid, "err", SimulationError(f"{type(exc).__name__}: {exc}\n"
                                                       + traceback.format_exc()), True))
        if s is not None and s.poisoned:
            return


class Runner:
    """A handle on one ngspice worker process.

    Parameters
    ----------
    timeout_s : float
        Default time limit per run [s]; a run over it is killed (:class:`SimulationTimeout`).
    recycle_after : int
        Replace the worker after this many runs, so that ngspice's memory does not grow.
    """

    def __init__(self, timeout_s: float = DEFAULT_TIMEOUT_S, recycle_after: int = 100):
        if not timeout_s > 0:
            raise ValueError(f"timeout_s must be positive seconds, got {timeout_s!r}")
        if int(recycle_after) < 1:
            raise ValueError(f"recycle_after must be a positive integer, got {recycle_after!r}")
        self.timeout_s = float(timeout_s)
        self.recycle_after = int(recycle_after)
        self._proc = None
        self._conn = None
        self._runs = 0
        self._seq = 0
        self.restarts = 0
        self.last_log: list[str] = []

    # -- worker lifecycle -------------------------------------------------------------------------
    def _start(self):
        # A fresh interpreter (not fork: ngspice and numpy keep threads and global state; not
        # multiprocessing's spawn: that re-imports the user's __main__).
        parent, child = socket.socketpair()
        env = dict(os.environ, LC_NUMERIC="C")
        import threading

        # PR_SET_PDEATHSIG follows the thread that forks: armed only from the main thread, whose
        # end is the process's (a pool thread's worker relies on the parent watch)
        main = threading.current_thread() is threading.main_thread()
        entry = f"_worker_entry({child.fileno()}, {os.getpid()}, {main})"
        proc = None
        try:
            proc = subprocess.Popen(
                [sys.executable, "-c", f"from pendulab.analysis.runner import _worker_entry; {entry}"],
                pass_fds=(child.fileno(),), env=env, stdin=subprocess.DEVNULL)
            child.close()
            self._proc, self._conn, self._runs = proc, Connection(parent.detach()), 0
        except BaseException:  # interrupted while starting: no worker left behind, no socket open
            if proc is not None and self._proc is not proc:
                proc.kill()
                proc.wait()
            child.close()
            parent.close()
            raise

    def _stop(self, kill: bool = False):
        proc, conn = self._proc, self._conn
        self._proc = self._conn = None
        if proc is None:
            return
        try:
            if not kill:
                conn.send((0, "quit", None))
                proc.wait(2)
        except (OSError, EOFError, BrokenPipeError, subprocess.TimeoutExpired):
            pass
        if proc.poll() is None:
            proc.kill()
            proc.wait()  # SIGKILL cannot be ignored: this returns, and the worker is reaped
        if conn is not None:
            conn.close()
        self.restarts += 1

    def close(self):
        """Stop the worker (it is restarted on the next run)."""
        self._stop()

    def __del__(self):
        # a Runner dropped without close(): its worker would die with this process anyway (the
        # parent watch), but until then it runs unreaped; stop and reap it now
        proc = getattr(self, "_proc", None)
        if proc is not None and proc.poll() is None:
            try:
                proc.kill()
                proc.wait(5)
            except Exception:  # noqa: BLE001 - at interpreter exit anything may be gone
                pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def pid(self):
        return self._proc.pid if self._proc is not None else None

    # -- requests -------------------------------------------------------------------------------
    def _request(self, op, payload, timeout_s, progress=None):
        if self._proc is None or self._proc.poll() is not None or self._runs >= self.recycle_after:
            if self._proc is not None:
                self._stop()
            self._start()
        self._runs += 1
        self._seq += 1
        rid = self._seq
        limit = self.timeout_s if timeout_s is None else float(timeout_s)
        deadline = time.monotonic() + limit
        try:
            self._conn.send((rid, op, payload))
            while True:
                if not self._conn.poll(max(0.0, deadline - time.monotonic())):
                    self._stop(kill=True)
                    raise SimulationTimeout(f"ngspice run exceeded {limit:g} s and was stopped")
                msg = self._conn.recv()
                if msg[0] == "progress":  # the worker's report_progress(done, total)
                    if progress is not None:
                        progress(msg[1], msg[2])
                    continue
                got, status, value, poisoned = msg
                if got == rid:
                    break
                # a reply to an earlier request (one interrupted before its reply came): not ours
        except (EOFError, OSError):
            proc = self._proc
            code = None
            if proc is not None:
                try:
                    code = proc.wait(2)
                except subprocess.TimeoutExpired:
                    code = None
            self._stop(kill=True)
            raise WorkerCrash(f"the ngspice worker died during the run ({describe_status(code)})",
                              code) from None
        except BaseException:
            # interrupted (Ctrl-C) between the request and its reply: the worker is still busy
            # with this deck, so it is replaced; the next run never sees this deck's reply
            self._stop(kill=True)
            raise
        if poisoned:
            self._stop(kill=True)
        if status == "err":
            raise value
        return value

    def simulate(self, deck, timeout_s: float | None = None, save: tuple | None = None) -> SimulationData:
        """Run every analysis of ``deck``: netlist text, a ``Deck``, or a circuit design.

        ``save`` (vector names, ``("v(out)", "v(xdeadzone.a3)")``) keeps only those vectors
        instead of the deck's ``.save all``: ngspice then stores a few vectors a point instead of
        every node and branch, which halves the time of a small deck (the solution is the same).
        """
        text = deck_text(deck, save)
        data = self._request("simulate", text, timeout_s)
        self.last_log = data.log
        _show(text, data)
        return data

    def call(self, func, *args, timeout_s: float | None = None, progress=None, **kwargs):
        """Call a module-level function inside the worker (where ngspice lives) and return its result.

        ``progress``: a callable ``(done, total)`` called here each time the function reports
        progress in the worker (:func:`report_progress`).
        """
        return self._request("call", (func.__module__, func.__qualname__, args, kwargs, progress is not None),
                             timeout_s, progress)


def _show(text: str, data: SimulationData) -> None:
    """With :data:`VERBOSE`, a run's ngspice console output on stderr, under its deck's title."""
    if VERBOSE:
        sys.stderr.write(f"--- ngspice: {text.splitlines()[0]}\n" + "\n".join(data.log) + "\n")


def deck_text(deck, save: tuple | None = None) -> str:
    """The text ngspice loads for ``deck`` (netlist text, a ``Deck`` or a design), checked, with
    its ``.save all`` replaced by ``save`` (vector names) when given."""
    if hasattr(deck, "netlist"):
        deck = deck.netlist()
    text = deck.text() if hasattr(deck, "text") else deck
    if not isinstance(text, str) or not text.strip():
        raise ValueError("deck must be non-empty netlist text")
    check_deck(text)
    if save:
        text = _with_saves(text, save)
    return text


def _with_saves(text: str, save) -> str:
    """``text`` with its ``.save all`` replaced by ``.save`` of the named vectors."""
    names = [str(v) for v in save]
    for v in names:
        if not re.fullmatch(r"[vi]\([A-Za-z0-9_.#:]+\)", v):
            raise ValueError(f"save: expected vector names such as v(out), got {v!r}")
    lines = text.splitlines()
    hits = [i for i, line in enumerate(lines) if line.strip().lower() == ".save all"]
    if not hits:
        raise ValueError("save: the deck has no '.save all' line to replace")
    lines[hits[0]] = ".save " + " ".join(names)
    return "\n".join(lines) + "\n"


_DEFAULT: Runner | None = None
#: True in a worker process: there :func:`default_runner` is the worker's own ngspice
_IN_WORKER = False


class LocalRunner:
    """:class:`Runner`'s interface on this process's own ngspice, for code that already runs in a
    worker (:meth:`Runner.call`): the report's sections, a Monte Carlo's tasks. A runner of their
    own there would be a worker inside the worker: 0.7 s of CPU to start, and each deck and result
    pickled through a pipe (the report's real-parts section: 900 operating points, about 2 s).

    What the worker gives, it keeps: a netlist error poisons the worker, which ends the call
    (:class:`NetlistError`) and is then replaced by its parent; a run that hangs is stopped by the
    outer call's time limit (``timeout_s`` here is not enforced on its own).
    """

    timeout_s = None

    def simulate(self, deck, timeout_s: float | None = None, save: tuple | None = None) -> SimulationData:
        """As :meth:`Runner.simulate`, here."""
        from pendulab.analysis.ngspice import session

        text = deck_text(deck, save)
        data = session().simulate(text)
        self.last_log = data.log
        _show(text, data)
        return data

    def call(self, func, *args, timeout_s: float | None = None, progress=None, **kwargs):
        """``func(*args, **kwargs)`` here (its progress reaches the outer call's caller, if any)."""
        return func(*args, **kwargs)

    def close(self):
        """Nothing to stop: the worker is its parent's."""


def in_worker() -> bool:
    """Whether this process is an ngspice worker (its calls come from :meth:`Runner.call`)."""
    return _IN_WORKER


def default_runner() -> Runner | LocalRunner:
    """The shared runner of this process (started on first use, stopped at exit); in a worker, a
    :class:`LocalRunner` on the worker's own ngspice."""
    global _DEFAULT
    if _IN_WORKER:
        return LocalRunner()
    if _DEFAULT is None:
        _DEFAULT = Runner()
        atexit.register(_DEFAULT.close)
    return _DEFAULT


def simulate(deck, timeout_s: float | None = None) -> SimulationData:
    """Run ``deck`` on the default runner; see :meth:`Runner.simulate`."""
    return default_runner().simulate(deck, timeout_s)
