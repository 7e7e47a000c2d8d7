"""One sample measured in ngspice, and the samples run on threads or on a dask cluster."""
from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import os
import queue
import re
import signal
import threading
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np


from pendulab.cosim.studies.montecarlo.sampling import STATES, SampleSpec

# -- one sample ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class SampleOutcome:
    """What ngspice measured for one sample: figures per circuit, or why it failed."""

    index: int
    kind: str
    label: str
    ok: bool
    error: str | None
    deviations: dict
    figures: dict             # circuit -> {figure: float}
    attempts: int = 1
    alpha_amplitude_deg: float = float("nan")
    fell: bool = False
    fell_reason: str | None = None
    cosim_error: str | None = None
    #: the failures this sample survived (a crashed worker, retried): "circuit: error" each
    retry_causes: tuple = ()

    def flat(self) -> dict:
        """``"circuit.figure" -> float`` (NaN where a figure is missing)."""
        return {f"{c}.{k}": v for c, figs in self.figures.items() for k, v in figs.items()}


def _scalars(circuit: str, figures: dict) -> dict:
    out = {}
    for k, v in figures.items():
        if circuit == "summer" and k == "gains":
            for state, g in zip(STATES, v):
                out[f"gain_{state}"] = float(g)
        elif isinstance(v, (list, tuple)):
            for j, x in enumerate(v):
                out[f"{k}_{j}"] = float("nan") if x is None else float(x)
        elif v is None:
            out[k] = float("nan")
        elif isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool):
            out[k] = float(v)
    return out


class _Cancelled(RuntimeError):
    pass


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".strip()


class _MeasurementCache:
    """Each distinct design measured once per process: ``(circuit, design)`` -> (figures, JSON form).

    A design is a frozen dataclass of its parts and bench settings, which fix its deck, so equal
    designs measure the same (the report's two Monte Carlos share every circuit but the trimmed
    bridge and summer). Least recently used entries go beyond ``size``.
    """

    def __init__(self, size: int = 4096):
        self.size = int(size)
        self._d: dict = {}
        self._lock = threading.Lock()
        self.hits = self.misses = 0

    def get(self, name, design, runner):
        from pendulab.analysis.characteristics import measure
        from pendulab.analysis.jsonio import to_jsonable

        key = (name, design)
        with self._lock:
            hit = self._d.pop(key, None)
            if hit is not None:
                self._d[key] = hit  # most recent last
                self.hits += 1
                return hit
        ch = measure(name, design, runner)
        value = (_scalars(name, ch.figures), to_jsonable(ch.to_dict()))
        with self._lock:
            self.misses += 1
            self._d[key] = value
            while len(self._d) > self.size:
                self._d.pop(next(iter(self._d)))
        return value

    def clear(self):
        with self._lock:
            self._d.clear()
            self.hits = self.misses = 0


MEASUREMENTS = _MeasurementCache()


def measure_sample(spec: SampleSpec, runner, cancelled: threading.Event | None = None,
                   cache: _MeasurementCache | None = MEASUREMENTS) -> tuple[SampleOutcome, dict | None]:
    """Measure every circuit of ``spec`` on ``runner``: (its outcome, the analyze JSON of its
    circuits for the loop, or None when it failed). A failure is returned, not raised.

    A :class:`pendulab.analysis.runner.WorkerCrash` (ngspice died) is retried once on the runner's new
    worker; a second crash, or any other error of ngspice or of the measurement, fails the
    sample with the circuit and the error's first line. ``cancelled`` (set on Ctrl-C) stops it
    between circuits. Designs already measured in this process come from ``cache``
    (None: measure every one).
    """
    from pendulab.analysis.jsonio import SCHEMA_VERSION

    if spec.designs is None:
        return SampleOutcome(spec.index, spec.kind, spec.label, False, spec.error, spec.deviations, {}), None
    cache = cache if cache is not None else _MeasurementCache(0)
    from pendulab.analysis.runner import WorkerCrash

    attempts, causes = 0, []
    while True:
        attempts += 1
        figures, chars, current = {}, {"schema_version": SCHEMA_VERSION}, None
        try:
            for name, design in spec.designs.items():
                current = name
                if cancelled is not None and cancelled.is_set():
                    raise _Cancelled("the batch was interrupted")
                figures[name], chars[name] = cache.get(name, design, runner)
            return SampleOutcome(spec.index, spec.kind, spec.label, True, None, spec.deviations, figures,
                                 attempts, retry_causes=tuple(causes)), chars
        except WorkerCrash as exc:
            if attempts < 2 and not (cancelled is not None and cancelled.is_set()):
                causes.append(f"{current}: {_first_line(exc)}")
                continue
            err = f"{current}: {_first_line(exc)}"
        except Exception as exc:  # noqa: BLE001 - every failure of one sample is that sample's
            err = f"{current}: {_first_line(exc)}"
        return SampleOutcome(spec.index, spec.kind, spec.label, False, err, spec.deviations, {}, attempts,
                         retry_causes=tuple(causes)), None


def evaluate_sample(spec: SampleSpec, runner, cancelled: threading.Event | None = None) -> SampleOutcome:
    """Measure every circuit of ``spec`` on ``runner`` and (with ``spec.cosim``) run its own
    closed loop alone: the per-sample path (:func:`measure_sample`, then ``spec.cosim.run``).
    The Monte Carlo itself measures the samples and runs their loops in batches
    (:func:`evaluate_batch`); both give the same outcomes."""
    out, chars = measure_sample(spec, runner, cancelled)
    if out.ok and spec.cosim is not None:
        out = dataclasses.replace(out, **spec.cosim.run(chars))
    return out


def evaluate_batch(specs, runner, cancelled: threading.Event | None = None,
                   cache: _MeasurementCache | None = MEASUREMENTS) -> list[SampleOutcome]:
    """Measure ``specs`` one after another on ``runner``, then run their closed loops in one batch."""
    measured = [measure_sample(s, runner, cancelled, cache) for s in specs]
    return with_cosim(specs, measured)


#: samples whose closed loops run as one batch, by index (specs[0:250], [250:500], ...): on the
#: threads as each such chunk is measured (its characteristics then dropped), on dask as a task.
#: The same chunks either way, so any number of workers or a cluster gives the same numbers
#: (a batch's matrix products round a variant by where it sits in the batch, at 1e-14).
LOOP_CHUNK = 250


def with_cosim(specs, measured) -> list[SampleOutcome]:
    """The outcomes of ``measured`` ((outcome, chars) per spec) with their closed loops run in
    batches (:meth:`CosimSpec.run_batch`) where the spec asks for one."""
    outs = [o for o, _ in measured]
    todo = [k for k, (s, (o, ch)) in enumerate(zip(specs, measured)) if o.ok and s.cosim is not None]
    groups: dict = {}
    for k in todo:
        groups.setdefault(id(specs[k].cosim), []).append(k)
    for ks in groups.values():
        cosim = specs[ks[0]].cosim
        for k, fields in zip(ks, cosim.run_batch([measured[k][1] for k in ks])):
            outs[k] = dataclasses.replace(outs[k], **fields)
    return outs


# -- running the samples ---------------------------------------------------------------------------

ProgressFn = Callable[[int, int, int], None]  # (done, total, failed)


def _run_threads(specs, workers, runners, timeout_s, recycle_after, progress,
                 reuse: bool = True) -> list[SampleOutcome]:
    from pendulab.analysis.runner import Runner

    own = runners is None
    pool_runners = [Runner(timeout_s=timeout_s, recycle_after=recycle_after) for _ in range(workers)] \
        if own else list(runners)
    free: queue.Queue = queue.Queue()
    for r in pool_runners:
        free.put(r)
    stop = threading.Event()

    def task(spec):
        if stop.is_set():
            return None
        r = free.get()
        try:
            return measure_sample(spec, r, stop, MEASUREMENTS if reuse else None)
        finally:
            free.put(r)

    results: list = [None] * len(specs)
    missing = [min(LOOP_CHUNK, len(specs) - k) for k in range(0, len(specs), LOOP_CHUNK)]
    done = failed = 0
    ex = cf.ThreadPoolExecutor(max_workers=len(pool_runners), thread_name_prefix="pendulab-mc")
    try:
        futures = {ex.submit(task, s): k for k, s in enumerate(specs)}
        for fut in cf.as_completed(futures):
            out = fut.result()
            k = futures[fut]
            results[k] = out
            done += 1
            failed += not out[0].ok
            c = k // LOOP_CHUNK
            missing[c] -= 1
            if missing[c] == 0:  # a chunk measured: its loops now (the workers go on measuring)
                lo, hi = c * LOOP_CHUNK, min((c + 1) * LOOP_CHUNK, len(specs))
                results[lo:hi] = [(o, None) for o in with_cosim(specs[lo:hi], results[lo:hi])]
            if progress is not None:
                progress(done, len(specs), failed)
    except BaseException:
        # Ctrl-C (or an error in a callback): start nothing new, end the runs in progress
        stop.set()
        ex.shutdown(wait=False, cancel_futures=True)
        for r in pool_runners:
            pid = r.pid
            if pid is not None:
                try:
                    os.kill(pid, signal.SIGKILL)
                except OSError:
                    pass
        ex.shutdown(wait=True)
        raise
    finally:
        ex.shutdown(wait=True)
        if own:
            for r in pool_runners:
                r.close()
    return [o for o, _ in results]


_LOCAL = threading.local()


def _dask_task(specs: list, timeout_s: float, recycle_after: int, reuse: bool = True) -> list[SampleOutcome]:
    """Run a chunk of samples in a dask worker (measured, then their loops in one batch), on a
    Runner kept per worker thread (and process)."""
    runner = getattr(_LOCAL, "runner", None)
    if runner is None:
        import atexit

        from pendulab.analysis.runner import Runner

        runner = Runner(timeout_s=timeout_s, recycle_after=recycle_after)
        _LOCAL.runner = runner
        atexit.register(runner.close)
    return evaluate_batch(specs, runner, cache=MEASUREMENTS if reuse else None)


_DASK_ADDRESS = re.compile(r"\A(?:(?:tcp|tls|ws|wss|ucx)://)?(?:\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(\d{1,5})/?\Z")


def check_dask_address(address) -> str:
    """Refuse an address a dask scheduler cannot have, before connecting (``tcp://host:8786``)."""
    if isinstance(address, str) and re.match(r"\Ainproc://[\w.:/-]+\Z", address):
        return address
    m = _DASK_ADDRESS.match(address) if isinstance(address, str) else None
    if m is None or not 1 <= int(m.group(1)) <= 65535:
        raise ValueError(f"--dask must be a scheduler address such as tcp://host:8786 (host and port 1-65535), "
                         f"got {address!r}")
    return address


DASK_CHUNK = LOOP_CHUNK


def _run_dask(specs, address, timeout_s, recycle_after, progress, reuse: bool = True) -> list[SampleOutcome]:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ValueError("--dask needs dask.distributed: pip install 'pendulab[dask]'") from None
    check_dask_address(address)
    try:
        client = Client(address, timeout="5s", set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ValueError(f"--dask: cannot connect to a dask scheduler at {address!r}: {exc}") from None
    results: list = [None] * len(specs)
    futures = []
    try:
        token = f"{os.getpid()}-{time.monotonic_ns()}"  # unique task keys per run (not in the results)
        starts = range(0, len(specs), DASK_CHUNK)
        for k in starts:
            futures.append(client.submit(_dask_task, specs[k:k + DASK_CHUNK], timeout_s, recycle_after, reuse,
                                         key=f"pendulab-mc-{token}-{k}", pure=False))
        index = {f.key: k for k, f in zip(starts, futures)}
        done = failed = 0
        for fut in as_completed(futures, loop=client.loop):
            outs = fut.result()
            k = index[fut.key]
            results[k:k + len(outs)] = outs
            done += len(outs)
            failed += sum(not o.ok for o in outs)
            if progress is not None:
                progress(done, len(specs), failed)
    except BaseException:
        client.cancel(futures)
        raise
    finally:
        client.close()
    return results

