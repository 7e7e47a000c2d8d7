"""Many designs of one circuit measured per ngspice run: copies of the bench in one deck.

The Monte Carlo measures thousands of designs that differ only in their part values. Each copy
of a circuit gets its own subcircuit (``deadzone__3``) and its own output nodes (``out__3``);
the sources that are the same for every copy (the supplies, the swept input) are shared, so one
DC sweep, AC sweep or transient runs every copy at once, and the vectors are split back into one
:class:`~pendulab.analysis.ngspice.SimulationData` per design under the names a single bench has.
The measurement code (:mod:`pendulab.analysis.characteristics`) then reads them exactly as it
reads a bench of its own (through :class:`Prefetched`).

What it changes, measured on this machine (ms of ngspice CPU a design, one deck of N copies):
the differentiator 10.8 -> 3.4 (N = 16), the summer 1.9 -> 0.6, the position controller 1.3 ->
0.34, the bridge 5.1 -> 3.4. The dead zone is not merged: on the datasheet 741 its table alone
cost 24.6 ms a design alone and 29.0 ms four to a deck (each copy's comparator switching at its
own point costs every copy Newton iterations), and its one run carries a fine sweep about its
own predicted switching point (:func:`pendulab.analysis.characteristics.deadzone_analyses`),
which the copies cannot share. Nor is the range limit: every copy's relay events would cut the
shared time step for all (64 copies ran 4.7x slower a copy). Each of their designs runs alone,
still in one worker call.

The copies' matrix is block diagonal, so each copy's Newton iterates are its own; what the
others change is when the iteration stops (every copy must converge) and the pivot order. A
merged design's figures agree with its own bench's to about 1e-9 relative (``tests/test_batch.py``
states each tolerance), not bit for bit.
"""
from __future__ import annotations

import dataclasses
import pickle
import re

from pendulab.analysis.ngspice import Plot, SimulationData

__all__ = ["COPIES", "CALL_SIZE", "multi_deck", "split", "Prefetched", "measure_group", "LocalRunner"]

#: copies of each circuit merged into one deck (1: each design alone). See the module docstring.
COPIES = {"bridge": 16, "differentiator": 16, "summer": 16, "position_controller": 16, "deadzone": 1,
          "range_limit": 1}
#: designs measured per worker call (one request, one reply: the vectors never leave the worker)
CALL_SIZE = 16

_SEP = "__"


def _first_word(item: str) -> str:
    words = item.split()
    return words[0] if words else ""


def multi_deck(designs, save, analyses=None):
    """One deck running every design of ``designs`` (one circuit), and the vectors to keep.

    Parameters
    ----------
    designs : sequence of circuit designs
        Designs of one circuit (the same class and name); each gets its copy ``k``.
    save : sequence of str
        The vectors a single bench keeps (``v(out)``, ``v(xdeadzone.a3)``).
    analyses : tuple, optional
        Replace the benches' analyses (which must otherwise be the same for every design).

    Returns
    -------
    (str, tuple of str)
        The deck text (with ``.save`` of the copies' vectors) and the names saved.

    Raises
    ------
    ValueError
        The benches cannot share one deck (different analyses, options or models, or an
        element outside the subcircuit).
    """
    from pendulab.analysis.runner import _with_saves

    designs = list(designs)
    if not designs:
        raise ValueError("multi_deck needs at least one design")
    name = designs[0].name
    benches = [d.bench() for d in designs]
    renamed = [d.replace(name=f"{name}{_SEP}{k}").bench() for k, d in enumerate(designs)]
    first = benches[0]
    for b in benches[1:]:
        if b.options != first.options or (analyses is None and b.analyses != first.analyses):
            raise ValueError(f"{name}: the designs' benches differ in their analyses or options")
    # the sources every copy shares drive the nodes the copies share
    sources: dict[str, set] = {}
    for b in benches:
        for item in b.body:
            w = _first_word(item)
            if w[:1] in "Vv":
                sources.setdefault(w, set()).add(item)
    shared_src = {s for s, texts in sources.items() if len(texts) == 1}
    shared_nodes = {"0"}
    for item in first.body:
        w = item.split()
        if w and w[0] in shared_src:
            shared_nodes.update(w[1:3])
    body, common = [], []
    own_sub = f".subckt {name}{_SEP}"
    for k, (b, r) in enumerate(zip(benches, renamed)):
        if len(b.body) != len(r.body):
            raise ValueError(f"{name}: a renamed bench has another shape")
        for item, ritem in zip(b.body, r.body):
            w = _first_word(item)
            if w[:1] in "Vv":
                if w in shared_src:
                    if k == 0:
                        common.append(item)
                    continue
                words = item.split()  # a source of this copy alone: its own name and node
                words[0] += f"{_SEP}{k}"
                words[1] += f"{_SEP}{k}"
                body.append(" ".join(words))
            elif w[:1] in "Xx":
                words = ritem.split()
                nodes = [n if n in shared_nodes else f"{n}{_SEP}{k}" for n in words[1:-1]]
                body.append(" ".join([words[0], *nodes, words[-1]]))
            elif ritem.lower().startswith(own_sub.lower()):
                body.append(ritem)
            elif w.startswith("."):  # models, other subcircuits, parameters: one copy, the same for all
                if k == 0:
                    common.append(item)
                elif item not in first.body:
                    raise ValueError(f"{name}: the designs need different models ({w})")
            else:
                raise ValueError(f"{name}: element {w!r} outside the subcircuit cannot be copied")
    kept = []
    for v in save:
        m = re.fullmatch(r"v\(([^)]*)\)", v)
        if m is None:
            raise ValueError(f"save: expected vector names such as v(out), got {v!r}")
        node = m.group(1)
        head, dot, rest = node.partition(".")
        if dot:
            kept += [f"v({head}{_SEP}{k}.{rest})" for k in range(len(designs))]
        elif node in shared_nodes:
            kept.append(v)
        else:
            kept += [f"v({node}{_SEP}{k})" for k in range(len(designs))]
    deck = dataclasses.replace(first, body=tuple(common + body), prints=(),
                               analyses=first.analyses if analyses is None else tuple(analyses))
    return _with_saves(deck.text(), kept), tuple(kept)


_COPY = re.compile(rf"^(.*?){_SEP}(\d+)(\..*)?$")


def split(data: SimulationData, n: int) -> list[SimulationData]:
    """The run of a :func:`multi_deck` of ``n`` copies as ``n`` runs of one bench each."""
    per = [[] for _ in range(n)]
    for p in data.plots:
        vecs = [dict() for _ in range(n)]
        units = [dict() for _ in range(n)]
        for name, arr in p.vectors.items():
            head, _, tail = name.partition(".")
            m = _COPY.match(head)
            if m is None:  # the sweep, a shared input: every copy's
                for k in range(n):
                    vecs[k][name] = arr
                    units[k][name] = p.units.get(name, "")
                continue
            base = m.group(1) + (f".{tail}" if tail else "")
            k = int(m.group(2))
            vecs[k][base] = arr
            units[k][base] = p.units.get(name, "")
        for k in range(n):
            per[k].append(Plot(p.name, p.kind, vecs[k], units[k]))
    return [SimulationData(plots, data.log) for plots in per]


class LocalRunner:
    """The ngspice session of this process (a worker's) behind :meth:`Runner.simulate`'s face."""

    def __init__(self, session=None):
        from pendulab.analysis.ngspice import session as get

        self.session = session or get()

    def simulate(self, deck, timeout_s=None, save=None):
        from pendulab.analysis.runner import deck_text

        return self.session.simulate(deck_text(deck, save))


class Prefetched:
    """A runner that answers the benches already run in a merged deck, and runs the rest.

    :func:`pendulab.analysis.characteristics._run` asks it first (``lookup``); a bench it does not
    hold (a design whose merged run failed, the range limit's full-sweep fallback) runs on
    ``runner`` alone, as it would without batching.
    """

    def __init__(self, runner):
        self.runner = runner
        self._held: dict = {}

    def lookup(self, design, save, analyses=None):
        return self._held.get((design, tuple(save), analyses))

    def simulate(self, deck, timeout_s=None, save=None):
        return self.runner.simulate(deck, timeout_s=timeout_s, save=save)

    def run_merged(self, designs, save, analyses=None):
        """Run ``designs`` in one deck and hold each one's vectors (raises what ngspice raised)."""
        text, _ = multi_deck(designs, save, analyses)
        data = self.runner.simulate(text)
        for d, one in zip(designs, split(data, len(designs))):
            self._held[(d, tuple(save), analyses)] = one

    def drop(self):
        self._held.clear()


def _picklable(exc: BaseException) -> BaseException:
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:  # noqa: BLE001 - an exception that cannot cross the process boundary
        from pendulab.analysis.ngspice import SimulationError

        return SimulationError(f"{type(exc).__name__}: {exc}")


def _merge_runs(name, designs, pre: Prefetched):
    """Run ``designs`` of circuit ``name`` merged, COPIES[name] to a deck, into ``pre``."""
    from pendulab.analysis import characteristics as ch

    n = COPIES.get(name, 1)
    if n <= 1 or len(designs) < 2:
        return
    save = ch.SAVES[name]
    for j in range(0, len(designs), n):
        part = designs[j:j + n]
        if len(part) < 2:
            continue
        try:
            pre.run_merged(part, save)
        except Exception:  # noqa: BLE001 - each design of this deck then runs alone
            if getattr(getattr(pre.runner, "session", None), "poisoned", False):
                raise
            continue


def measure_group(name: str, designs, merge: bool = True) -> list:
    """Measure every design of circuit ``name`` in this process's ngspice (a worker's).

    The designs run in merged decks (:data:`COPIES`), or each alone with ``merge=False`` or where
    a merged run failed. Returns, per design, ``(figures, JSON form)`` of its
    :class:`~pendulab.analysis.characteristics.Characteristic` or the exception its measurement
    raised (a failure is that design's, not the group's).
    """
    from pendulab.analysis.characteristics import measure
    from pendulab.analysis.jsonio import to_jsonable

    designs = list(designs)
    local = LocalRunner()
    pre = Prefetched(local)
    if merge:
        _merge_runs(name, designs, pre)
    out = []
    for d in designs:
        try:
            c = measure(name, d, pre)
            out.append((c.figures, to_jsonable(c.to_dict())))
        except Exception as exc:  # noqa: BLE001 - this design's failure
            if local.session.poisoned:
                raise
            out.append(_picklable(exc))
    return out
