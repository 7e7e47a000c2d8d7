"""A bench recording: a CSV of sensor voltages against time, read, validated and cleaned once.

The file a lab's logger writes: a header row naming the columns, then one row per sample. The
columns pendulab knows (any other name is refused, listing these, so a typo does not pass as an
extra channel):

========== =========================================================================
t_s        time [s]; any start (shifted to 0), increasing; a repeated time stamp is a
           repeated sample and is dropped
beta_pot_v the beta pot's wiper [V] (Kbp V/rad, Table 4.3, plus an offset)
beta_v     the bridge's differential-amplifier output [V] (Kb Kbp V/rad, zero upright)
alpha_v    the base pot [V] (Kp V/rad, Table 4.1, plus an offset)
tach_v     the tachometer [V] (Kt V/(rad/s), Table 4.1, plus an offset)
servo_v    the servo amplifier's input [V] (Ka Km N m/V at the motor, Table 4.1)
========== =========================================================================

Everything that cannot be used is a :class:`RecordingError` (a ``ValueError``) naming the file,
the row or column and what was expected; an experiment that cannot be fitted from a valid file
(too short, saturated, no motion) raises :class:`FitRefused`, a subclass.

Examples
--------
>>> rec = Recording.from_arrays([0.0, 0.01, 0.01, 0.02], alpha_v=[0.1, 0.2, 0.2, 0.3], source="lab.csv")
>>> rec.n_samples, rec.notes
(3, ('dropped 1 repeated sample(s) (same t_s)',))
>>> Recording.from_arrays([0.0, 0.02, 0.01], alpha_v=[0, 0, 0], source="lab.csv")
Traceback (most recent call last):
...
pendulab.cosim.identify.recording.RecordingError: lab.csv: t_s must increase, but row 4 has 0.01 s after 0.02 s (row 3)
"""
from __future__ import annotations

import csv
import io
import math
import os
import stat
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np

__all__ = ["COLUMNS", "RecordingError", "FitRefused", "Recording", "read_recording"]

#: column -> what it holds (the unit is in the name)
COLUMNS: Mapping[str, str] = MappingProxyType({
    "t_s": "time [s]",
    "beta_pot_v": "beta pot wiper [V]",
    "beta_v": "bridge differential-amplifier output [V]",
    "alpha_v": "base (alpha) pot [V]",
    "tach_v": "tachometer [V]",
    "servo_v": "servo amplifier input [V]",
})


class RecordingError(ValueError):
    """A recording that cannot be read or used; the message names the file, row or column."""


#: the largest recording file read [bytes]
MAX_FILE_BYTES = 256 << 20
#: the largest start time (a Unix time in seconds is 1.7e9) and the longest recording [s]
MAX_START_S, MAX_SPAN_S = 1e10, 1e6


class FitRefused(RecordingError):
    """A valid recording from which the experiment cannot be fitted (too short, saturated, no motion)."""


@dataclass(frozen=True, eq=False)
class Recording:
    """Samples of sensor voltages, in time order, cleaned: build with :func:`read_recording`
    or :meth:`from_arrays`.

    Attributes
    ----------
    source : str
        The file (or a label) the samples came from, for messages.
    t_s : numpy.ndarray
        Sample times [s], strictly increasing, starting at 0.
    columns : mapping of str to numpy.ndarray
        The voltage columns [V], each as long as ``t_s``.
    t0_s : float
        The recorded time of the first sample [s] (subtracted from ``t_s``).
    notes : tuple of str
        What cleaning did (repeated samples dropped, gaps seen).
    """

    source: str
    t_s: np.ndarray
    columns: Mapping[str, np.ndarray]
    t0_s: float = 0.0
    notes: tuple = field(default=())

    @classmethod
    def from_arrays(cls, t_s, source: str = "<arrays>", **columns) -> "Recording":
        """Validate and clean samples given as arrays (what :func:`read_recording` does after parsing)."""
        t = np.asarray(t_s, dtype=float).ravel()
        cols = {}
        for name, v in columns.items():
            if name not in COLUMNS or name == "t_s":
                raise RecordingError(f"{source}: unknown column {name!r}; known columns: {', '.join(COLUMNS)}")
            arr = np.asarray(v, dtype=float).ravel()
            if arr.shape != t.shape:
                raise RecordingError(f"{source}: column {name} has {arr.size} samples, t_s has {t.size}")
            cols[name] = arr
        if not cols:
            raise RecordingError(f"{source}: no voltage columns; expected some of "
                                 f"{', '.join(c for c in COLUMNS if c != 't_s')}")
        for name, arr in [("t_s", t)] + list(cols.items()):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise RecordingError(f"{source}: row {bad[0] + 2}, column {name}: {arr[bad[0]]!r} is not a finite "
                                     f"number ({COLUMNS[name]})")
        if t.size < 2:
            raise RecordingError(f"{source}: {t.size} sample(s); a recording needs at least 2 rows of samples "
                                 f"(and an experiment many more)")
        with np.errstate(over="ignore", invalid="ignore"):   # times of 1e308 each side: refused below
            dt = np.diff(t)
        back = np.flatnonzero(dt < 0)
        if back.size:
            i = back[0]
            raise RecordingError(f"{source}: t_s must increase, but row {i + 3} has {t[i + 1]:g} s after "
                                 f"{t[i]:g} s (row {i + 2})")
        keep = np.ones(t.size, dtype=bool)
        keep[1:] = dt > 0
        notes = []
        n_rep = int((~keep).sum())
        if n_rep:
            notes.append(f"dropped {n_rep} repeated sample(s) (same t_s)")
        t = t[keep]
        if t.size < 2:
            raise RecordingError(f"{source}: all samples have the same t_s; a recording needs at least 2 times")
        cols = {k: v[keep] for k, v in cols.items()}
        with np.errstate(over="ignore", invalid="ignore"):
            step = np.diff(t)
            med = float(np.median(step))
        gaps = int(np.sum(step > 1.5 * med))
        if gaps:
            notes.append(f"{gaps} gap(s) longer than 1.5 sample periods (dropped samples)")
        t0 = float(t[0])
        for arr in cols.values():
            arr.setflags(write=False)
        # the shift and the span checked on the shifted times: a huge start would overflow, or
        # swallow the sample period in its rounding
        with np.errstate(over="ignore", invalid="ignore"):
            t = t - t0
        span = float(t[-1])
        if not (abs(t0) <= MAX_START_S and math.isfinite(span) and span <= MAX_SPAN_S):
            raise RecordingError(f"{source}: t_s must be seconds, starting within {MAX_START_S:g} s of zero and "
                                 f"spanning at most {MAX_SPAN_S:g} s, got {t0:g} s .. {t0 + span:g} s")
        if med <= abs(t0) * 1e-13:   # the period then rounds by over 0.2 %
            raise RecordingError(f"{source}: t_s starts at {t0:g} s, too far from zero to resolve its "
                                 f"{med:g} s sample period; write the time from the start of the recording")
        t.setflags(write=False)
        return cls(source, t, MappingProxyType(cols), t0, tuple(notes))

    # -- what it holds ---------------------------------------------------------------------------
    @property
    def n_samples(self) -> int:
        return int(self.t_s.size)

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1])

    @property
    def rate_hz(self) -> float:
        """The sampling rate, from the median sample period [Hz]."""
        return float(1.0 / np.median(np.diff(self.t_s)))

    def column(self, name: str) -> np.ndarray:
        if name not in self.columns:
            raise RecordingError(f"{self.source}: no column {name}; it has {', '.join(self.columns)}")
        return self.columns[name]

    def require(self, names, experiment: str) -> None:
        """Refuse (RecordingError) unless every column of ``names`` is present, naming the missing ones."""
        missing = [n for n in names if n not in self.columns]
        if missing:
            raise RecordingError(f"{self.source}: missing column(s) {', '.join(missing)}; the {experiment} "
                                 f"experiment needs t_s, {', '.join(names)}; the file has "
                                 f"t_s, {', '.join(self.columns)}")

    def check_length(self, experiment: str, min_samples: int, min_duration_s: float) -> None:
        """FitRefused if the recording is shorter than the experiment needs."""
        if self.n_samples < min_samples or self.duration_s < min_duration_s:
            raise FitRefused(f"{self.source}: too short for the {experiment} experiment: {self.n_samples} samples "
                             f"over {self.duration_s:.3g} s; it needs at least {min_samples} samples over "
                             f"{min_duration_s:g} s (see 'pendulab identify {experiment} --help')")

    def check_saturation(self, names, min_run: int = 10) -> None:
        """FitRefused if a column sits at its extreme value for ``min_run`` samples or more in a row.

        A clipped amplifier or ADC holds one value exactly; a noisy but unclipped signal does not,
        even while held still. A signal without noise (a simulation with ``noise_v=0``) cannot be
        told from a clipped one and is not checked.
        """
        for name in names:
            v = self.column(name)
            if float(v.max()) == float(v.min()):
                continue  # constant: the experiment's own "no motion" check says what is wrong
            d2 = np.diff(v, 2)
            if v.size < 3 or float(np.median(np.abs(d2 - np.median(d2)))) == 0.0:
                continue  # no noise: a value held exactly is no sign of clipping
            for extreme in (float(v.max()), float(v.min())):
                at = v == extreme
                # lengths of runs of consecutive samples at the extreme
                edges = np.diff(np.concatenate(([0], at.astype(np.int8), [0])))
                starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
                for s, e in zip(starts, ends):
                    if e - s >= min_run:
                        raise FitRefused(f"{self.source}: column {name} is saturated: {e - s} samples in a row "
                                         f"pinned at {extreme:.4g} V from t = {self.t_s[s]:.4g} s; keep the signal "
                                         f"inside its amplifier's range (smaller excitation or gain)")

    def binned(self, names, dt_s: float):
        """Means over time bins of width ``dt_s`` (empty bins left out): ``(t_s, {name: values}, counts)``.

        Averages away noise at high sampling rates and copes with dropped samples; a bin's time is
        the mean of its samples' times.
        """
        idx = np.floor(self.t_s / dt_s).astype(np.int64)
        uniq, inv, counts = np.unique(idx, return_inverse=True, return_counts=True)
        tb = np.bincount(inv, self.t_s) / counts
        out = {n: np.bincount(inv, self.column(n)) / counts for n in names}
        return tb, out, counts

    def uniform(self, names, rate_hz: float):
        """The columns on a uniform grid at ``rate_hz``: bin means, then linear interpolation over gaps."""
        dt = 1.0 / rate_hz
        tb, vb, _ = self.binned(names, dt)
        t = np.arange(0.0, self.duration_s + 0.5 * dt, dt)
        return t, {n: np.interp(t, tb, v) for n, v in vb.items()}

    # -- writing ----------------------------------------------------------------------------------
    def to_csv(self, path=None) -> str:
        """CSV text with a header row (times as recorded: ``t0_s`` added back); written atomically."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        names = list(self.columns)
        w.writerow(["t_s"] + names)
        t = self.t_s + self.t0_s
        data = np.column_stack([t] + [self.columns[n] for n in names])
        for row in data:
            w.writerow([f"{row[0]:.7f}"] + [f"{x:.6f}" for x in row[1:]])
        text = buf.getvalue()
        if path is not None:
            from pendulab.circuits.atomic import atomic_write_bytes

            atomic_write_bytes(path, text.encode("utf-8"))
        return text

    def __repr__(self):
        return (f"Recording({self.source!r}: {self.n_samples} samples over {self.duration_s:.4g} s at "
                f"{self.rate_hz:.4g} Hz; columns {', '.join(self.columns)})")


def read_recording(path) -> Recording:
    """Read and validate a recording CSV (module docstring).

    Raises
    ------
    RecordingError
        The file cannot be read, is empty, has no header row, an unknown or repeated column,
        no ``t_s``, a row of the wrong length, a cell that is not a finite number, fewer than 2
        samples, or time that goes backwards; the message names the file, row and column.
    """
    path = Path(path)
    src = str(path)
    try:
        # a regular file of bounded size: /dev/zero or a FIFO named as a recording would be read
        # until memory runs out, or forever
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))   # a FIFO's open would wait for a writer
        with open(fd, "rb", buffering=0) as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
                raise RecordingError(f"{src}: not a regular file; expected a CSV recording")
            data = fh.read(MAX_FILE_BYTES + 1)
        if len(data) > MAX_FILE_BYTES:
            raise RecordingError(f"{src}: larger than {MAX_FILE_BYTES >> 20} MiB; a recording is a CSV of samples "
                                 "(a day at 1 kHz is about 60 MiB)")
        text = data.decode("utf-8-sig")
    except OSError as exc:
        raise RecordingError(f"{src}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise RecordingError(f"{src}: not a text (UTF-8) CSV file") from None
    try:
        rows = [r for r in csv.reader(io.StringIO(text)) if r and any(c.strip() for c in r)]
    except csv.Error as exc:   # a field over csv.field_size_limit() (128 KiB), a NUL byte, a stray quote
        raise RecordingError(f"{src}: not a CSV of numbers ({exc}); expected a header row and rows of "
                             "samples, one number a field") from None
    if not rows:
        raise RecordingError(f"{src}: empty; expected a header row (t_s, ...) and rows of samples")
    header = [c.strip() for c in rows[0]]
    if all(_is_number(c) for c in header):
        raise RecordingError(f"{src}: no header row: the first line must name the columns "
                             f"(t_s and some of {', '.join(c for c in COLUMNS if c != 't_s')}), got {rows[0]!r}")
    for name in header:
        if name not in COLUMNS:
            raise RecordingError(f"{src}: unknown column {name!r}; known columns: {', '.join(COLUMNS)}")
    dup = sorted({n for n in header if header.count(n) > 1})
    if dup:
        raise RecordingError(f"{src}: column(s) {', '.join(dup)} appear more than once in the header")
    if "t_s" not in header:
        raise RecordingError(f"{src}: no time column t_s (seconds); the header has {', '.join(header)}")
    data = np.empty((len(rows) - 1, len(header)))
    for i, row in enumerate(rows[1:]):
        if len(row) != len(header):
            raise RecordingError(f"{src}: row {i + 2} has {len(row)} field(s), the header has {len(header)}")
        for j, cell in enumerate(row):
            try:
                v = float(cell)
            except ValueError:
                v = math.nan
            if not math.isfinite(v):
                raise RecordingError(f"{src}: row {i + 2}, column {header[j]}: {cell.strip()!r} is not a finite "
                                     f"number ({COLUMNS[header[j]]})")
            data[i, j] = v
    cols = {name: data[:, j] for j, name in enumerate(header) if name != "t_s"}
    return Recording.from_arrays(data[:, header.index("t_s")], source=src, **cols)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
