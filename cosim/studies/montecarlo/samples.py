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


def evaluate_sample(spec: SampleSpec, runner, cancelled: threading.Event | None = None) -> SampleOutcome:
    """Measure every circuit of ``spec`` on ``runner``; a failure is returned, not raised.

    A :class:`pendulab.analysis.runner.WorkerCrash` (ngspice died) is retried once on the runner's new
    worker; a second crash, or any other error of ngspice or of the measurement, fails the
    sample with the circuit and the error's first line. ``cancelled`` (set on Ctrl-C) stops it
    between circuits.
    """
    from pendulab.analysis.characteristics import measure
    from pendulab.analysis.jsonio import SCHEMA_VERSION, to_jsonable
    from pendulab.analysis.runner import WorkerCrash

    if spec.designs is None:
        return SampleOutcome(spec.index, spec.kind, spec.label, False, spec.error, spec.deviations, {})
    attempts, causes = 0, []
    while True:
        attempts += 1
        figures, chars, current = {}, {"schema_version": SCHEMA_VERSION}, None
        try:
            for name, design in spec.designs.items():
                current = name
                if cancelled is not None and cancelled.is_set():
                    raise _Cancelled("the batch was interrupted")
                ch = measure(name, design, runner)
                figures[name] = _scalars(name, ch.figures)
                if spec.cosim is not None:  # the loop reads the tables too
                    chars[name] = to_jsonable(ch.to_dict())
            out = SampleOutcome(spec.index, spec.kind, spec.label, True, None, spec.deviations, figures,
                                attempts, retry_causes=tuple(causes))
            if spec.cosim is not None:
                out = dataclasses.replace(out, **spec.cosim.run(chars))
            return out
        except WorkerCrash as exc:
            if attempts < 2 and not (cancelled is not None and cancelled.is_set()):
                causes.append(f"{current}: {_first_line(exc)}")
                continue
            err = f"{current}: {_first_line(exc)}"
        except Exception as exc:  # noqa: BLE001 - every failure of one sample is that sample's
            err = f"{current}: {_first_line(exc)}"
        return SampleOutcome(spec.index, spec.kind, spec.label, False, err, spec.deviations, {}, attempts,
                             retry_causes=tuple(causes))


# -- running the samples ---------------------------------------------------------------------------

ProgressFn = Callable[[int, int, int], None]  # (done, total, failed)


def _run_threads(specs, workers, runners, timeout_s, recycle_after, progress) -> list[SampleOutcome]:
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
            return evaluate_sample(spec, r, stop)
        finally:
            free.put(r)

    results: list = [None] * len(specs)
    done = failed = 0
    ex = cf.ThreadPoolExecutor(max_workers=len(pool_runners), thread_name_prefix="pendulab-mc")
    try:
        futures = {ex.submit(task, s): k for k, s in enumerate(specs)}
        for fut in cf.as_completed(futures):
            out = fut.result()
            results[futures[fut]] = out
            done += 1
            failed += not out.ok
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
    return results


_LOCAL = threading.local()


def _dask_task(spec: SampleSpec, timeout_s: float, recycle_after: int) -> SampleOutcome:
    """Run one sample in a dask worker, on a Runner kept per worker thread (and process)."""
    runner = getattr(_LOCAL, "runner", None)
    if runner is None:
        import atexit

        from pendulab.analysis.runner import Runner

        runner = Runner(timeout_s=timeout_s, recycle_after=recycle_after)
        _LOCAL.runner = runner
        atexit.register(runner.close)
    return evaluate_sample(spec, runner)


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


def _run_dask(specs, address, timeout_s, recycle_after, progress) -> list[SampleOutcome]:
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
        for k, spec in enumerate(specs):
            futures.append(client.submit(_dask_task, spec, timeout_s, recycle_after,
                                         key=f"pendulab-mc-{token}-{k}", pure=False))
        index = {f.key: k for k, f in enumerate(futures)}
        done = failed = 0
        for fut in as_completed(futures, loop=client.loop):
            out = fut.result()
            results[index[fut.key]] = out
            done += 1
            failed += not out.ok
            if progress is not None:
                progress(done, len(specs), failed)
    except BaseException:
        client.cancel(futures)
        raise
    finally:
        client.close()
    return results

