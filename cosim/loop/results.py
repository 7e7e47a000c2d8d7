"""Results of the closed loop: one run (:class:`CosimResult`) and a batch (:class:`BatchResult`)."""
from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field

import numpy as np


from pendulab.circuits.protocol import Result, ResultSet, figure_for
from pendulab.cosim.loop.loopconfig import COSIM_SCHEMA_VERSION, LoopConfig

def _second_half(t):
    return t >= 0.5 * t[-1] if t.size else np.zeros(0, bool)


def _summary(t, x, torque, fell, fell_reason, dt, config) -> dict:
    alpha = np.degrees(x[:, 0])
    theta = np.degrees(x[:, 0] + x[:, 2])
    half = _second_half(t)
    a_amp = float(np.max(np.abs(alpha[half]))) if half.any() else float("nan")
    peak_deg, peak_t, catch = _peak_and_catch(t, alpha, a_amp, fell)
    th_amp = float(np.max(np.abs(theta[half]))) if half.any() else float("nan")
    peak = float(np.max(np.abs(torque))) if torque.size else 0.0
    ref = 0.0 if config.alpha_ref is None else abs(config.alpha_ref.amplitude_rad)
    size = max(abs(alpha[0]), abs(theta[0]), math.degrees(ref)) if alpha.size else 0.0
    band = float(max(0.02 * size, 0.01))
    outside = np.nonzero((np.abs(alpha) > band) | (np.abs(theta) > band))[0]
    settling = None
    if not fell:
        if outside.size == 0:
            settling = 0.0
        elif outside[-1] + 1 < t.size and t[outside[-1] + 1] <= 0.9 * t[-1]:
            settling = float(t[outside[-1] + 1])
    freq = None
    a2 = x[half, 0]
    if a2.size > 2:
        up = np.nonzero((a2[:-1] < 0) & (a2[1:] >= 0))[0]
        if up.size >= 2 and settling is None:
            th = t[half]
            tc = th[up] - a2[up] * (th[up + 1] - th[up]) / (a2[up + 1] - a2[up])
            freq = float((up.size - 1) / (tc[-1] - tc[0]))
    return {
        "alpha_amplitude_deg": a_amp,
        "alpha_peak_deg": peak_deg,
        "alpha_peak_time_s": peak_t,
        "catch_time_s": catch,
        "theta_amplitude_deg": th_amp,
        "beta_amplitude_deg": float(np.max(np.abs(np.degrees(x[half, 2])))) if half.any() else float("nan"),
        "peak_torque_nm": peak,
        # the motor's current, T / K_m, beside the amplifier's limit (both clip the torque in every fidelity)
        "peak_current_a": peak / config.params.Km,
        "current_limit_a": config.params.I_max,
        "current_limited": bool(peak >= 0.999 * config.params.torque_limit_nm),
        "fell": bool(fell),
        "fell_reason": fell_reason,
        "fall_time_s": float(t[-1]) if fell else None,
        "settling_time_s": settling,
        "settling_band_deg": band,
        "alpha_frequency_hz": freq,
        "t_end_s": float(t[-1]) if t.size else 0.0,
        "dt_s": dt,
        "integrator": config.scheme,
        "characteristics": _characteristics(config),
    }


def _peak_and_catch(t, alpha_deg, late_deg, fell) -> tuple:
    """The largest |alpha| over the whole run [deg] and when [s], and the catch: the time after
    which |alpha| stays within its late cycle (the largest |alpha| over the second half), i.e. the
    last sample above it, or None when the run fell (nothing was caught)."""
    if not alpha_deg.size:
        return float("nan"), None, None
    a = np.abs(alpha_deg)
    k = int(np.argmax(a))
    catch = None
    if not fell and math.isfinite(late_deg):
        above = np.nonzero(a > late_deg)[0]
        catch = float(t[above[-1] + 1]) if above.size else 0.0
    return float(a[k]), float(t[k]), catch


def _characteristics(config) -> str:
    from pendulab.cosim.loop.blocks import characteristics_used

    return characteristics_used(config)


def _verdict(s: dict, config) -> str:
    """One line of a run's key figures (a result's repr)."""
    head = f"{config.fidelity}, {config.model} plant, {s['t_end_s']:g} s at {s['dt_s'] * 1e3:g} ms"
    lim = " (at the amplifier's limit)" if s["current_limited"] else ""
    if s["fell"]:
        return f"{head}: fell ({s['fell_reason']}) at {s['fall_time_s']:.3g} s, peak current {s['peak_current_a']:.3g} A{lim}"
    if s["settling_time_s"] is not None:
        how = f"settled in {s['settling_time_s']:.3g} s"
    else:
        how = f"late cycle alpha within +/-{s['alpha_amplitude_deg']:.3g} deg"
        if s["alpha_frequency_hz"]:
            how += f" at {s['alpha_frequency_hz']:.3g} Hz"
    return (f"{head}: alpha peak {s['alpha_peak_deg']:.3g} deg, {how}, peak torque {s['peak_torque_nm']:.3g} N m, "
            f"peak current {s['peak_current_a']:.3g} A{lim}")


def _atomic_write_text(path, text: str):
    from pendulab.analysis.jsonio import atomic_write_bytes

    atomic_write_bytes(path, text.encode("utf-8"))


def _jsonable(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.generic):
        return _jsonable(v.item())
    return v


#: the named signals of a run (:meth:`CosimResult.signal`), SI: angles [rad], rates [rad/s], torques
#: [N m], the servo input [V]
SIGNALS = ("alpha", "alpha_dot", "beta", "beta_dot", "theta", "torque_nm", "torque_net_nm", "servo_v")

CSV_COLUMNS = ("t_s", "alpha_rad", "alpha_dot_rad_s", "beta_rad", "beta_dot_rad_s", "theta_rad",
               "torque_nm", "torque_net_nm", "servo_v")


@dataclass(frozen=True, eq=False)
class CosimResult(Result):
    """One closed-loop run.

    Its signals have names (:data:`SIGNALS`, python-control's ``TimeResponseData`` style):
    ``r.signal("alpha")``, ``r.signals`` (a dict) and ``r.to_dataframe()`` (one column a signal,
    indexed by time) read them without column numbers.

    Attributes
    ----------
    t : numpy.ndarray, shape (N,)
        Sample times [s] (every integration step; the run ends at a fall).
    x : numpy.ndarray, shape (N, 4)
        State [alpha, alpha_dot, beta, beta_dot] [rad, rad/s].
    torque_nm : numpy.ndarray, shape (N,)
        Motor torque demanded (before friction) [N m].
    torque_net_nm : numpy.ndarray, shape (N,)
        Torque on the base after friction [N m].
    servo_v : numpy.ndarray, shape (N,)
        Servo-amplifier input [V] (``ideal``: the equivalent u / (K_a K_m)).
    fell : bool
    fell_reason : {"theta", "range_limit", "diverged", None}
    config : LoopConfig
    dt_s : float
        The step used [s].
    """

    t: np.ndarray
    x: np.ndarray
    torque_nm: np.ndarray
    torque_net_nm: np.ndarray
    servo_v: np.ndarray
    fell: bool
    fell_reason: str | None
    config: LoopConfig
    dt_s: float = float("nan")
    schema_version: int = field(default=COSIM_SCHEMA_VERSION, init=False)

    @classmethod
    def from_arrays(cls, config, t, x, torque_nm, torque_net_nm, servo_v, fell, fell_reason, dt_s=None):
        """Build from arrays (as the lock-step loop does), checking shapes and the fall fields."""
        if not isinstance(config, LoopConfig):
            raise ValueError(f"config must be a LoopConfig, got {config!r}")
        t = np.asarray(t, dtype=float).reshape(-1)
        x = np.asarray(x, dtype=float)
        if x.shape != (t.size, 4):
            raise ValueError(f"x must have shape ({t.size}, 4) to match t, got {x.shape}")
        arrs = []
        for name, v in (("torque_nm", torque_nm), ("torque_net_nm", torque_net_nm), ("servo_v", servo_v)):
            a = np.asarray(v, dtype=float).reshape(-1)
            if a.shape != t.shape:
                raise ValueError(f"{name} must have {t.size} samples to match t, got {a.size}")
            arrs.append(a)
        if fell_reason not in (None, "theta", "range_limit", "diverged"):
            raise ValueError(f"fell_reason must be 'theta', 'range_limit', 'diverged' or None, got {fell_reason!r}")
        if bool(fell) != (fell_reason is not None):
            raise ValueError(f"fell ({fell!r}) and fell_reason ({fell_reason!r}) disagree")
        if dt_s is None:
            dt_s = float(np.median(np.diff(t))) if t.size > 1 else float("nan")
        for a in (t, x, *arrs):
            a.setflags(write=False)
        return cls(t, x, arrs[0], arrs[1], arrs[2], bool(fell), fell_reason, config, float(dt_s))

    @property
    def theta(self) -> np.ndarray:
        """Pendulum angle from vertical, alpha + beta [rad]."""
        return self.x[:, 0] + self.x[:, 2]

    @property
    def signals(self) -> dict:
        """Every named signal (:data:`SIGNALS`) as an array over :attr:`t`."""
        return {"alpha": self.x[:, 0], "alpha_dot": self.x[:, 1], "beta": self.x[:, 2], "beta_dot": self.x[:, 3],
                "theta": self.theta, "torque_nm": self.torque_nm, "torque_net_nm": self.torque_net_nm,
                "servo_v": self.servo_v}

    def signal(self, name: str) -> np.ndarray:
        """The signal ``name`` (one of :data:`SIGNALS`) over :attr:`t`.

        >>> from pendulab.cosim.loop import LoopConfig, simulate
        >>> r = simulate(LoopConfig(t_end_s=1.0))
        >>> r.signal("alpha").shape == r.t.shape
        True
        """
        if name not in SIGNALS:
            raise ValueError(f"unknown signal {name!r}; the signals are {', '.join(SIGNALS)}")
        return self.signals[name]

    def _frame(self):
        return {"t_s": self.t, **self.signals}

    def to_dataframe(self):
        """The signals as a :class:`pandas.DataFrame` indexed by ``t_s`` (pandas imported here)."""
        return super().to_dataframe().set_index("t_s")

    def __repr__(self) -> str:
        return f"CosimResult({_verdict(self.summary(), self.config)})"

    def summary(self) -> dict:
        """Figures of the run.

        Keys: ``alpha_amplitude_deg`` and ``theta_amplitude_deg`` (largest |value| over the
        second half of the run: the late cycle), ``alpha_peak_deg`` and ``alpha_peak_time_s``
        (the largest |alpha| over the whole run, the release's catch included, and when),
        ``catch_time_s`` (the time after which |alpha| stays within its late cycle; None when
        the run fell), ``beta_amplitude_deg``, ``peak_torque_nm`` (largest |motor
        torque|, after the amplifier's clip), ``peak_current_a`` (the same over K_m [A]),
        ``current_limit_a`` (the rig's I_max) and ``current_limited`` (the peak at that limit), ``fell``, ``fell_reason``, ``fall_time_s``, ``settling_time_s``,
        ``settling_band_deg``, ``alpha_frequency_hz`` (from alpha's upward zero crossings over
        the second half; None with fewer than two), ``t_end_s``, ``dt_s``.

        Settling: the band is 2 % of the disturbance (the largest of |alpha0|, |theta0| and the
        reference's amplitude), at least 0.01 deg, on both |alpha| and |theta| (degrees), about
        zero; ``settling_time_s`` is the time after which both stay in
        it to the end, or None when the run fell or last left the band in its final 10 %
        (a sustained oscillation never settles).
        """
        return _summary(self.t, self.x, self.torque_nm, self.fell, self.fell_reason, self.dt_s, self.config)

    def to_dict(self, series: bool = False) -> dict:
        """JSON-ready: schema version, summary, config (and the time series with ``series``)."""
        d = {"schema_version": self.schema_version, **self.summary(), "config": self.config.to_dict()}
        if series:
            d["series"] = {"t_s": self.t.tolist(), "x": self.x.tolist(), "torque_nm": self.torque_nm.tolist(),
                           "torque_net_nm": self.torque_net_nm.tolist(), "servo_v": self.servo_v.tolist()}
        return _jsonable(d)

    def to_json(self, path=None, series: bool = False) -> str:
        """The JSON text; written atomically to ``path`` if given."""
        text = json.dumps(self.to_dict(series), indent=2) + "\n"
        if path is not None:
            _atomic_write_text(path, text)
        return text

    def to_csv(self, path=None) -> str:
        """The time series as CSV (:data:`CSV_COLUMNS`), written atomically to ``path`` if given."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(CSV_COLUMNS)
        cols = np.column_stack([self.t, self.x, self.theta, self.torque_nm, self.torque_net_nm, self.servo_v])
        for row in cols:
            w.writerow([f"{v:.9g}" for v in row])
        text = buf.getvalue()
        if path is not None:
            _atomic_write_text(path, text)
        return text

    def plot(self, ax=None):
        """Figure 6-1 style plot; see :func:`pendulab.cosim.loop.figures.plot_cosim`."""
        from pendulab.cosim.loop.figures import plot_cosim

        return plot_cosim(self, fig=figure_for(ax))

    def animate(self, path, **kwargs):
        """Animation on the arcing base; see :func:`pendulab.cosim.loop.figures.animate_cosim`."""
        from pendulab.cosim.loop.figures import animate_cosim

        return animate_cosim(self, path, **kwargs)


@dataclass(frozen=True, eq=False)
class BatchResult(ResultSet):
    """Many runs integrated together (variants on a leading axis).

    As a set (scikit-rf's ``NetworkSet`` style): :meth:`to_dataframe` has one row a variant (its
    summary), :meth:`statistics` each figure's mean, spread and percentiles over the variants.

    Attributes
    ----------
    t : numpy.ndarray, shape (N,)
    x : numpy.ndarray, shape (n, N, 4)
        States; a fallen variant is frozen at its fall (samples after ``end_index`` repeat it).
    torque_nm, torque_net_nm, servo_v : numpy.ndarray, shape (n, N), or None
        None when the batch ran with ``traces=False`` (:func:`pendulab.cosim.loop.simulate_batch`).
    end_index : numpy.ndarray of int, shape (n,)
        Index of each variant's last sample.
    fell_reason : list of (str or None)
    configs : tuple of LoopConfig
    """

    t: np.ndarray
    x: np.ndarray
    torque_nm: np.ndarray
    torque_net_nm: np.ndarray
    servo_v: np.ndarray
    end_index: np.ndarray
    fell_reason: list
    configs: tuple
    dt_s: float

    def __len__(self):
        return len(self.configs)

    def __repr__(self) -> str:
        c = self.configs[0]
        fell = int(self.fell.sum())
        return (f"BatchResult({len(self)} runs, {c.fidelity}, {c.model} plant, {self.t[-1]:g} s at "
                f"{self.dt_s * 1e3:g} ms: {len(self) - fell} up, {fell} fell)")

    def to_dict(self) -> dict:
        """JSON-ready: each run's summary (its config as :meth:`LoopConfig.to_dict`)."""
        return _jsonable({"schema_version": COSIM_SCHEMA_VERSION, "runs": len(self),
                          "dt_s": self.dt_s, "results": [self.result(i).to_dict() for i in range(len(self))]})

    def summary(self) -> dict:
        """``runs``, how many stayed ``up`` and ``fell``, the fidelity, model, length and step."""
        c = self.configs[0]
        fell = int(self.fell.sum())
        return {"runs": len(self), "up": len(self) - fell, "fell": fell, "fidelity": c.fidelity, "model": c.model,
                "t_end_s": float(self.t[-1]), "dt_s": float(self.dt_s)}

    def _frame(self):
        return [{"variant": i, **s} for i, s in enumerate(self.summaries())]

    def plot(self, ax=None):
        """Every run's alpha against time; see :func:`pendulab.cosim.loop.figures.plot_batch`."""
        from pendulab.cosim.loop.figures import plot_batch

        return plot_batch(self, fig=figure_for(ax))

    @property
    def fell(self) -> np.ndarray:
        return np.array([r is not None for r in self.fell_reason])

    def result(self, i: int) -> CosimResult:
        """Variant ``i`` as a :class:`CosimResult`, ending at its fall (torque and servo voltage
        NaN when the batch kept no traces)."""
        e = int(self.end_index[i]) + 1
        nan = np.full(e, np.nan)
        tr = [nan if v is None else v[i, :e] for v in (self.torque_nm, self.torque_net_nm, self.servo_v)]
        return CosimResult.from_arrays(self.configs[i], self.t[:e], self.x[i, :e], *tr,
                                       self.fell_reason[i] is not None, self.fell_reason[i], self.dt_s)

    def results(self) -> list[CosimResult]:
        return [self.result(i) for i in range(len(self))]

    def summaries(self) -> list[dict]:
        return [self.result(i).summary() for i in range(len(self))]

    def peaks_deg(self) -> np.ndarray:
        """Largest |alpha| [deg] per variant over its whole run up to its fall, as
        :meth:`CosimResult.summary`'s ``alpha_peak_deg``."""
        ends = np.asarray(self.end_index, dtype=int)
        a = np.abs(self.x[:, :, 0])
        keep = np.arange(self.t.size)[None, :] <= ends[:, None]
        return np.degrees(np.max(np.where(keep, a, 0.0), axis=1))

    def amplitudes_deg(self) -> np.ndarray:
        """alpha amplitude [deg] per variant (largest |alpha| over the second half of its run,
        up to its fall), as :meth:`CosimResult.summary` has it."""
        out = np.empty(len(self))
        ends = np.asarray(self.end_index, dtype=int)
        for e in np.unique(ends):
            rows = np.nonzero(ends == e)[0]
            half = _second_half(self.t[:e + 1])
            if not half.any():
                out[rows] = np.nan
                continue
            k0 = int(np.argmax(half))
            out[rows] = np.degrees(np.max(np.abs(self.x[rows, k0:e + 1, 0]), axis=1))
        return out


