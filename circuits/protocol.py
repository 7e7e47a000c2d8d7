"""The result protocol: what every result object of pendulab offers, in one place.

A result (a sizing, a measured characteristic, a Bode sweep, a design, a closed-loop run, a batch,
a Monte Carlo, a study, a fit) is built by a computation and read by a person or a notebook. Each
follows python-control's ``TimeResponseData`` and scikit-rf's ``NetworkSet``:

``repr(r)``
    one line with the key figures;
``r.summary() -> dict``
    the key figures by name, plain Python scalars (JSON-ready);
``r.text() -> str``
    the summary for a person, as the command line prints it;
``r.to_dict()`` / ``r.to_json(path=None)``
    the whole result as JSON-ready data; ``to_json`` returns the text and writes it atomically to
    ``path`` when one is given;
``r.plot(ax=None) -> matplotlib.figure.Figure``
    its figure (drawn by the package's ``figures`` module, no window opened); with ``ax``, the
    figure that axes belongs to is used (cleared first) instead of a new one;
``r.to_dataframe()``
    a :class:`pandas.DataFrame` (pandas imported when it is called: the optional extra
    ``pendulab[pandas]``): the time series of a run, the frequency points of a sweep, one row a
    variant or sample of a set, otherwise the summary as one row.

A set of results (:class:`ResultSet`: a batch of runs, a Monte Carlo) adds ``statistics()``: the
mean, standard deviation, extremes and percentiles of each numeric column over the set.

Classes mix :class:`Result` in and define ``summary``, ``to_dict`` and ``plot``; ``text``,
``to_json`` and ``to_dataframe`` (through ``_frame``) have defaults here.

Examples
--------
>>> from pendulab.circuits.sizing import size_diffamp
>>> s = size_diffamp(9.81)
>>> isinstance(s, Result), sorted(s.summary())[:2]
(True, ['R10', 'R11'])
"""
from __future__ import annotations

import json
import math
from typing import Any

__all__ = ["Result", "ResultSet", "figure_for", "jsonable", "STATISTICS"]

#: the statistics :meth:`ResultSet.statistics` gives for each numeric column
STATISTICS = ("n", "mean", "std", "min", "p5", "median", "p95", "max")


def jsonable(v: Any) -> Any:
    """``v`` with numpy scalars and arrays as Python numbers and lists, non-finite floats as None."""
    if hasattr(v, "tolist") and not isinstance(v, (str, bytes)):
        v = v.tolist()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, complex):
        return [jsonable(v.real), jsonable(v.imag)]
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    return v


def figure_for(ax):
    """The figure a result's ``plot(ax=...)`` draws into: None (a new one) or ``ax``'s, cleared."""
    if ax is None:
        return None
    fig = ax.get_figure() if hasattr(ax, "get_figure") else None
    if fig is None:
        raise ValueError(f"ax must be a matplotlib Axes, got {ax!r}")
    fig.clear()
    return fig


def _pandas():
    try:
        import pandas
    except ImportError:  # pragma: no cover - the optional extra
        raise ImportError("to_dataframe() needs pandas: pip install 'pendulab[pandas]'") from None
    return pandas


def _scalar(v) -> bool:
    return v is None or isinstance(v, (bool, int, float, str))


class Result:
    """Mixin: the result protocol (see the module's docstring)."""

    def summary(self) -> dict:
        """The key figures: the scalar entries of :meth:`to_dict` (classes refine it)."""
        return {k: v for k, v in self.to_dict().items() if _scalar(v) and k != "schema_version"}

    def text(self) -> str:
        """The summary for a person: one ``name: value`` line a figure."""
        def fmt(v):
            return f"{v:.6g}" if isinstance(v, float) else str(v)

        return "\n".join(f"{k}: {fmt(v)}" for k, v in self.summary().items())

    def to_json(self, path=None) -> str:
        """The JSON text of :meth:`to_dict`; written atomically to ``path`` if given."""
        text = json.dumps(jsonable(self.to_dict()), indent=2) + "\n"
        if path is not None:
            from pendulab.circuits.atomic import atomic_write_bytes

            atomic_write_bytes(path, text.encode("utf-8"))
        return text

    def _frame(self):
        """What :meth:`to_dataframe` tabulates: columns (a dict of equal-length arrays) or rows."""
        return [self.summary()]

    def to_dataframe(self):
        """A :class:`pandas.DataFrame` of the result (pandas imported here)."""
        return _pandas().DataFrame(self._frame())


class ResultSet(Result):
    """Mixin for a set of results (variants, samples): statistics over the set, as skrf's NetworkSet."""

    def statistics(self) -> dict:
        """``{column: {n, mean, std, min, p5, median, p95, max}}`` over the set's numeric columns of
        :meth:`to_dataframe`'s table (NaN and None left out; booleans as fractions of True)."""
        import numpy as np

        frame = self._frame()
        if isinstance(frame, list):
            keys = list(dict.fromkeys(k for row in frame for k in row))
            frame = {k: [row.get(k) for row in frame] for k in keys}
        out = {}
        for name, col in frame.items():
            values = list(col)
            if not values or not all(v is None or isinstance(v, (bool, int, float, np.number, np.bool_))
                                     for v in values):
                continue
            v = np.array([np.nan if x is None else float(x) for x in values], dtype=float)
            v = v[np.isfinite(v)]
            if v.size == 0:
                out[name] = {"n": 0, **{s: None for s in STATISTICS[1:]}}
                continue
            out[name] = {"n": int(v.size), "mean": float(v.mean()),
                         "std": float(v.std(ddof=1)) if v.size > 1 else 0.0, "min": float(v.min()),
                         "p5": float(np.percentile(v, 5)), "median": float(np.median(v)),
                         "p95": float(np.percentile(v, 95)), "max": float(v.max())}
        return out
