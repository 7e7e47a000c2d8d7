"""Many samples per ngspice call: the plan of which designs run together, and its execution.

The per-sample path (:func:`samples.measure_sample`) runs each circuit of a sample in ngspice on
its own. Here the samples' designs are planned up front into *groups*: up to
:data:`pendulab.analysis.batch.CALL_SIZE` designs of one circuit, measured in one worker call
(:func:`pendulab.analysis.batch.measure_group`: merged decks of several copies, the extraction
and fits in the worker too, so that only figures and the loop's tables come back). The plan
depends on the samples alone (and on the designs measured earlier in this process, with
``reuse``): the same designs share a deck whatever the number of workers or the order in which
they finish, on threads and on dask alike, so the numbers do not depend on either.

A group whose call fails as a whole (a timeout, ngspice dying twice) has each of its designs
measured alone on the per-sample path, so that a failure stays its sample's.
"""
from __future__ import annotations

import concurrent.futures as cf
import contextlib
import os
import queue
import signal
import threading
import time
from dataclasses import dataclass

from pendulab.cosim.studies.montecarlo.samples import (SampleOutcome, _Cancelled, _first_line, _MeasurementCache,
                                                       _scalars, with_cosim)

__all__ = ["Group", "Plan", "make_plan", "run_group", "evaluate_batch", "measure_groups"]


@dataclass(frozen=True)
class Group:
    """Designs of one circuit measured in one worker call."""

    circuit: str
    designs: tuple


@dataclass(frozen=True)
class _Measured:
    """One design's measurement: (scalars, chars) or the error, with the attempts it took."""

    scalars: dict | None
    chars: dict | None
    error: str | None = None
    attempts: int = 1
    causes: tuple = ()


@dataclass
class Plan:
    """Groups to run, and where each sample's circuits come from.

    ``where[i][circuit]`` is ``(group, position)`` or a :class:`_Measured` taken from the cache;
    ``chunk_groups[c]`` the groups chunk ``c`` (``specs[c*chunk:(c+1)*chunk]``) needs.
    """

    groups: list
    where: list
    chunk: int
    chunk_groups: list

    def spec_groups(self, i: int) -> set:
        return {w[0] for w in self.where[i].values() if isinstance(w, tuple)}


def make_plan(specs, cache: _MeasurementCache | None, chunk: int, call_size: int | None = None) -> Plan:
    """Plan ``specs`` (in order, ``chunk`` samples at a time) into groups of at most ``call_size``.

    With a ``cache`` (``reuse``), a design already measured in this process is taken from it, and
    one planned earlier in this run is measured once; without, every circuit of every sample is
    measured.
    """
    from pendulab.analysis.batch import CALL_SIZE

    size = int(call_size or CALL_SIZE)
    groups: list = []
    where: list = [dict() for _ in specs]
    assigned: dict = {}
    chunk_groups = []
    for c0 in range(0, len(specs), chunk):
        pending: dict = {}
        need = set()
        for i in range(c0, min(c0 + chunk, len(specs))):
            designs = specs[i].designs
            if designs is None:
                continue
            for name, design in designs.items():
                key = (name, design)
                if cache is not None:
                    hit = cache.peek(name, design)
                    if hit is not None:
                        where[i][name] = _Measured(hit[0], hit[1])
                        continue
                    if key in assigned:
                        where[i][name] = assigned[key]
                        need.add(assigned[key][0])
                        continue
                pending.setdefault(name, []).append((i, design))
        for name, items in pending.items():
            for j in range(0, len(items), size):
                part = items[j:j + size]
                g = len(groups)
                groups.append(Group(name, tuple(d for _, d in part)))
                need.add(g)
                for pos, (i, d) in enumerate(part):
                    where[i][name] = (g, pos)
                    if cache is not None:
                        assigned.setdefault((name, d), (g, pos))
        chunk_groups.append(sorted(need))
    return Plan(groups, where, chunk, chunk_groups)


def _alone(name, design, runner, cancelled) -> _Measured:
    """One design on the per-sample path: ngspice alone, a crash retried once on a new worker."""
    from pendulab.analysis.characteristics import measure
    from pendulab.analysis.jsonio import to_jsonable
    from pendulab.analysis.runner import WorkerCrash

    causes = []
    for attempt in (1, 2):
        if cancelled is not None and cancelled.is_set():
            return _Measured(None, None, f"{name}: {_first_line(_Cancelled('the batch was interrupted'))}", attempt)
        try:
            ch = measure(name, design, runner)
            return _Measured(_scalars(name, ch.figures), to_jsonable(ch.to_dict()), None, attempt, tuple(causes))
        except WorkerCrash as exc:
            if attempt == 1:
                causes.append(f"{name}: {_first_line(exc)}")
                continue
            return _Measured(None, None, f"{name}: {_first_line(exc)}", attempt, tuple(causes))
        except Exception as exc:  # noqa: BLE001 - this design's failure, its samples'
            return _Measured(None, None, f"{name}: {_first_line(exc)}", attempt, tuple(causes))
    raise AssertionError("unreachable")  # pragma: no cover


def run_group(group: Group, runner, timeout_s: float, cancelled: threading.Event | None = None) -> list:
    """Measure ``group`` in one call in ``runner``'s worker: a :class:`_Measured` per design.

    The call's time limit is ``timeout_s`` a design. A crash is retried once on a new worker; a
    second crash, a timeout or a poisoned ngspice make each design run alone
    (:func:`_alone`, with ``timeout_s`` a run), as on the per-sample path.
    """
    from pendulab.analysis.batch import measure_group
    from pendulab.analysis.runner import WorkerCrash

    name, designs = group.circuit, list(group.designs)
    causes: list = []
    res = None
    for attempt in (1, 2):
        if cancelled is not None and cancelled.is_set():
            raise _Cancelled("the batch was interrupted")
        try:
            res = runner.call(measure_group, name, designs, timeout_s=timeout_s * len(designs))
            break
        except WorkerCrash as exc:
            causes.append(f"{name}: {_first_line(exc)}")
            if attempt == 2:
                res = None
        except Exception:  # noqa: BLE001 - a timeout, a poisoned ngspice: each design alone
            res = None
            break
    if res is None:
        alone = [_alone(name, d, runner, cancelled) for d in designs]
        return [m if not causes else _Measured(m.scalars, m.chars, m.error, m.attempts + len(causes),
                                               tuple(causes) + m.causes) for m in alone]
    out = []
    for r in res:
        if isinstance(r, BaseException):
            out.append(_Measured(None, None, f"{name}: {_first_line(r)}", len(causes) + 1, tuple(causes)))
        else:
            figures, chars = r
            out.append(_Measured(_scalars(name, figures), chars, None, len(causes) + 1, tuple(causes)))
    return out


def _assemble(spec, plan: Plan, i: int, results) -> tuple[SampleOutcome, dict | None]:
    """Sample ``i``'s outcome from its circuits' measurements (its first failure fails it)."""
    from pendulab.analysis.jsonio import SCHEMA_VERSION

    if spec.designs is None:
        return SampleOutcome(spec.index, spec.kind, spec.label, False, spec.error, spec.deviations, {}), None
    figures, chars = {}, {"schema_version": SCHEMA_VERSION}
    attempts, causes = 1, []
    for name in spec.designs:
        w = plan.where[i][name]
        m = w if isinstance(w, _Measured) else results[w[0]][w[1]]
        attempts = max(attempts, m.attempts)
        causes += [c for c in m.causes if c not in causes]
        if m.error is not None:
            return SampleOutcome(spec.index, spec.kind, spec.label, False, m.error, spec.deviations, {}, attempts,
                                 retry_causes=tuple(causes)), None
        figures[name], chars[name] = m.scalars, m.chars
    return SampleOutcome(spec.index, spec.kind, spec.label, True, None, spec.deviations, figures, attempts,
                         retry_causes=tuple(causes)), chars


def _store(cache, group: Group, measured: list):
    if cache is not None:
        for d, m in zip(group.designs, measured):
            if m.error is None:
                cache.put(group.circuit, d, (m.scalars, m.chars))


def evaluate_batch(specs, runner, cache: _MeasurementCache | None = None, chunk: int | None = None,
                   timeout_s: float = 60.0) -> list[SampleOutcome]:
    """The batched path on one runner: ``specs`` planned, their groups run one after another,
    their loops run in chunks. The same outcomes as :func:`run_montecarlo` on any number of
    workers."""
    from pendulab.cosim.studies.montecarlo import samples

    chunk = int(chunk or samples.LOOP_CHUNK)
    plan = make_plan(specs, cache, chunk)
    results = []
    for g in plan.groups:
        results.append(run_group(g, runner, timeout_s))
        _store(cache, g, results[-1])
    return _chunk_outcomes(specs, plan, range(len(specs)), results)


def _chunk_outcomes(specs, plan, indices, results) -> list[SampleOutcome]:
    """The outcomes of ``specs[i] for i in indices`` with their loops run in one batch."""
    indices = list(indices)
    part = [specs[i] for i in indices]
    measured = [_assemble(specs[i], plan, i, results) for i in indices]
    return with_cosim(part, measured)


# -- on threads ---------------------------------------------------------------------------------

class _Ledger:
    """What a threaded run has left to do: the groups each sample and each chunk of loops waits
    for, the samples done and failed, the outcomes assembled so far."""

    def __init__(self, specs, plan: Plan, chunk: int):
        self.specs, self.plan, self.chunk = specs, plan, chunk
        self.results: list = [None] * len(plan.groups)
        self.users = [0] * len(plan.groups)           # chunks still to use each group's results
        self.chunk_missing = []
        self.group_chunks: list = [[] for _ in plan.groups]
        for c, gs in enumerate(plan.chunk_groups):
            self.chunk_missing.append(len(gs))
            for g in gs:
                self.group_chunks[g].append(c)
                self.users[g] += 1
        self.spec_missing = [len(plan.spec_groups(i)) for i in range(len(specs))]
        self.group_specs: list = [[] for _ in plan.groups]
        for i in range(len(specs)):
            for g in plan.spec_groups(i):
                self.group_specs[g].append(i)
        self.outs: list = [None] * len(specs)
        self.done = self.failed = 0

    def finish_chunk(self, c):
        specs, plan = self.specs, self.plan
        lo, hi = c * self.chunk, min((c + 1) * self.chunk, len(specs))
        self.outs[lo:hi] = _chunk_outcomes(specs, plan, range(lo, hi), self.results)
        for g in plan.chunk_groups[c]:
            self.users[g] -= 1
            if self.users[g] == 0:
                self.results[g] = None     # its tables are no longer needed

    def count(self, i):
        self.done += 1
        w = self.plan.where[i]
        self.failed += self.specs[i].designs is None or any(
            (v if isinstance(v, _Measured) else self.results[v[0]][v[1]]).error is not None for v in w.values())

    def start(self):
        """The samples with nothing to run (failed to build, all cached) and the chunks they complete."""
        for i in range(len(self.specs)):
            if self.spec_missing[i] == 0:
                self.count(i)
        for c in range(len(self.plan.chunk_groups)):
            if self.chunk_missing[c] == 0:
                self.finish_chunk(c)

    def group_done(self, g, measured):
        """Group ``g`` measured: count the samples it completes, run the chunks of loops it completes."""
        self.results[g] = measured
        for i in self.group_specs[g]:
            self.spec_missing[i] -= 1
            if self.spec_missing[i] == 0:
                self.count(i)
        for c in self.group_chunks[g]:
            self.chunk_missing[c] -= 1
            if self.chunk_missing[c] == 0:  # a chunk measured: its loops now (the workers go on)
                self.finish_chunk(c)


def _kill(runners):
    """End the runs in progress on ``runners`` at once (their workers are replaced when next used)."""
    for r in runners:
        pid = r.pid
        if pid is not None:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass


def run_threads(specs, workers, runners, timeout_s, recycle_after, progress, reuse: bool = True,
                cache=None) -> list:
    """Run ``specs`` on ``workers`` new Runners (or ``runners``), one thread each. ``cache``: the
    measurements to take instead of running them (the surrogate's predictions); by default the
    process's (``reuse``) or none."""
    from pendulab.cosim.studies.montecarlo import samples

    if cache is None:
        cache = samples.MEASUREMENTS if reuse else None
    plan = make_plan(specs, cache, samples.LOOP_CHUNK)
    own, pool_runners, task, stop = _pool(workers, runners, timeout_s, recycle_after, plan.groups)
    book = _Ledger(specs, plan, samples.LOOP_CHUNK)
    with _threads(own, pool_runners, stop, "pendulab-mc") as ex:
        book.start()
        if progress is not None and book.done:
            progress(book.done, len(specs), book.failed)
        futures = {ex.submit(task, g): g for g in range(len(plan.groups))}
        for fut in cf.as_completed(futures):
            # forget the future once read: it holds the group's tables (10,000 samples kept
            # 1.3 GiB of them to the end)
            g = futures.pop(fut)
            measured = fut.result()
            del fut
            _store(cache, plan.groups[g], measured)
            book.group_done(g, measured)
            if progress is not None:
                progress(book.done, len(specs), book.failed)
    return book.outs


@contextlib.contextmanager
def _threads(own, pool_runners, stop, prefix):
    """A thread a Runner of ``pool_runners``; on Ctrl-C (or an error in a callback) nothing new
    starts and the runs in progress end at once; the Runners are closed after if they are ``own``."""
    ex = cf.ThreadPoolExecutor(max_workers=len(pool_runners), thread_name_prefix=prefix)
    try:
        yield ex
    except BaseException:
        stop.set()
        ex.shutdown(wait=False, cancel_futures=True)
        _kill(pool_runners)
        raise
    finally:
        ex.shutdown(wait=True)
        if own:
            for r in pool_runners:
                r.close()


def _pool(workers, runners, timeout_s, recycle_after, groups):
    """The threads' Runners (new ones, or ``runners``), the task that measures group ``g`` on a
    free one, and the event that stops the tasks not yet started."""
    from pendulab.analysis.runner import Runner

    own = runners is None
    pool_runners = [Runner(timeout_s=timeout_s, recycle_after=recycle_after) for _ in range(workers)] \
        if own else list(runners)
    free: queue.Queue = queue.Queue()
    for r in pool_runners:
        free.put(r)
    stop = threading.Event()

    def task(g):
        if stop.is_set():
            return None
        r = free.get()
        try:
            return run_group(groups[g], r, timeout_s, stop)
        finally:
            free.put(r)

    return own, pool_runners, task, stop


def measure_groups(groups, workers=1, runners=None, dask=None, timeout_s=60.0, recycle_after=2000) -> list:
    """Measure ``groups`` (:class:`Group`) on threads' Runners or as dask tasks, as the Monte Carlo
    measures its samples: a list of :class:`_Measured` per group, in order (the surrogate's
    training runs, :mod:`.surrogate`)."""
    groups = list(groups)
    if dask is not None:
        client = _connect(dask)
        token = f"{os.getpid()}-{time.monotonic_ns()}"
        futs = [client.submit(_dask_group, g, timeout_s, recycle_after, key=f"pendulab-fit-{token}-{k}", pure=False)
                for k, g in enumerate(groups)]
        try:
            return client.gather(futs)
        except BaseException:
            client.cancel(futs)
            raise
        finally:
            client.close()
    own, pool_runners, task, stop = _pool(workers, runners, timeout_s, recycle_after, groups)
    with _threads(own, pool_runners, stop, "pendulab-fit") as ex:
        futures = [ex.submit(task, g) for g in range(len(groups))]
        return [f.result() for f in futures]


# -- on dask ------------------------------------------------------------------------------------

_LOCAL = threading.local()


def _worker_runner(timeout_s, recycle_after):
    runner = getattr(_LOCAL, "runner", None)
    if runner is None:
        import atexit

        from pendulab.analysis.runner import Runner

        runner = Runner(timeout_s=timeout_s, recycle_after=recycle_after)
        _LOCAL.runner = runner
        atexit.register(runner.close)
    return runner


def _dask_group(group: Group, timeout_s: float, recycle_after: int) -> list:
    """A group measured in a dask worker, on a Runner kept per worker thread (and process)."""
    return run_group(group, _worker_runner(timeout_s, recycle_after), timeout_s)


def _dask_chunk(specs, plan_part: Plan, lo: int, *group_results) -> list[SampleOutcome]:
    """A chunk's outcomes and loops, in a dask worker, from the results of the groups it needs."""
    results = dict(zip(plan_part.chunk_groups[0], group_results))
    return _chunk_outcomes_from(specs, plan_part, lo, results)


def _chunk_outcomes_from(specs, plan_part, lo, results):
    measured = [_assemble(s, plan_part, k, results) for k, s in enumerate(specs)]
    return with_cosim(list(specs), measured)


def _connect(address):
    """A client of the dask scheduler at ``address`` (ValueError, in one line, when it cannot be had)."""
    try:
        from distributed import Client
    except ImportError:
        raise ValueError("--dask needs dask.distributed: pip install 'pendulab[dask]'") from None
    from pendulab.cosim.studies.montecarlo import samples

    samples.check_dask_address(address)
    try:
        return Client(address, timeout="5s", set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ValueError(f"--dask: cannot connect to a dask scheduler at {address!r}: {exc}") from None


def run_dask(specs, address, timeout_s, recycle_after, progress, reuse: bool = True, cache=None) -> list:
    """Run ``specs`` on the dask scheduler at ``address``: a task a group, a task a chunk's loops
    (depending on its groups' tasks; the groups' tables go from worker to worker). With
    ``reuse``, designs measured earlier in this process are taken from its cache (or from
    ``cache``: the surrogate's predictions); what the cluster measures is not kept here (its
    tables stay on the cluster)."""
    from pendulab.cosim.studies.montecarlo import samples

    client = _connect(address)
    from distributed import as_completed
    if cache is None:
        cache = samples.MEASUREMENTS if reuse else None
    chunk = samples.LOOP_CHUNK
    plan = make_plan(specs, cache, chunk)
    outs: list = [None] * len(specs)
    gfuts, cfuts = [], []
    try:
        token = f"{os.getpid()}-{time.monotonic_ns()}"  # unique task keys per run (not in the results)
        for g, group in enumerate(plan.groups):
            gfuts.append(client.submit(_dask_group, group, timeout_s, recycle_after,
                                       key=f"pendulab-mc-{token}-g{g}", pure=False))
        starts = {}
        for c, need in enumerate(plan.chunk_groups):
            lo, hi = c * chunk, min((c + 1) * chunk, len(specs))
            part = Plan([], plan.where[lo:hi], chunk, [need])
            f = client.submit(_dask_chunk, specs[lo:hi], part, lo, *[gfuts[g] for g in need],
                              key=f"pendulab-mc-{token}-c{c}", pure=False)
            cfuts.append(f)
            starts[f.key] = lo
        done = failed = 0
        for fut in as_completed(cfuts, loop=client.loop):
            got = fut.result()
            lo = starts[fut.key]
            outs[lo:lo + len(got)] = got
            done += len(got)
            failed += sum(not o.ok for o in got)
            if progress is not None:
                progress(done, len(specs), failed)
    except BaseException:
        client.cancel(gfuts + cfuts)
        raise
    finally:
        client.close()
    return outs
