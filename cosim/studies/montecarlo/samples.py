"""One sample measured in ngspice (the per-sample path), the measurement cache, the loops' batches."""
from __future__ import annotations

import dataclasses
import re
import threading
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

    def peek(self, name, design):
        """The held (figures, JSON form) of ``design``, or None (counted as a hit when held)."""
        with self._lock:
            hit = self._d.pop((name, design), None)
            if hit is not None:
                self._d[(name, design)] = hit
                self.hits += 1
            return hit

    def put(self, name, design, value):
        """Hold ``value`` (figures, JSON form) for ``design``, measured elsewhere (counted as a miss)."""
        with self._lock:
            self.misses += 1
            self._d[(name, design)] = value
            while len(self._d) > self.size:
                self._d.pop(next(iter(self._d)))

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


def evaluate_sample(spec: SampleSpec, runner, cancelled: threading.Event | None = None,
                    cache: _MeasurementCache | None = MEASUREMENTS) -> SampleOutcome:
    """Measure every circuit of ``spec`` on ``runner`` and (with ``spec.cosim``) run its own
    closed loop alone: the per-sample path (:func:`measure_sample`, then ``spec.cosim.run``).
    The Monte Carlo itself measures the samples and runs their loops in batches
    (:func:`batching.evaluate_batch`: many designs per ngspice call); both give the same outcomes, to
    the tolerances of ``tests/test_montecarlo_batch.py``."""
    out, chars = measure_sample(spec, runner, cancelled, cache)
    if out.ok and spec.cosim is not None:
        out = dataclasses.replace(out, **spec.cosim.run(chars))
    return out


#: samples whose closed loops run as one batch, by index (specs[0:250], [250:500], ...): on the
#: threads as each such chunk is measured (its characteristics then dropped), on dask as a task
#: (:mod:`batching`).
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
