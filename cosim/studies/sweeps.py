"""The thesis's Chapter 6 studies as commands: the dead zone (Figure 6-2 as a curve) and damping.

Each study runs the loop as a batch (:func:`pendulab.cosim.loop.simulate_batch`) and puts the
describing-function prediction (:mod:`pendulab.cosim.studies.describing`) beside each simulated amplitude.

``deadzone``
    alpha's limit-cycle amplitude against the dead-zone fraction of T_f = 0.0306 N m
    (Table 4.1), with the thesis's two points marked: 1 % -> about +/-2 deg (Figure 6-2a) and
    10 % -> about +/-20 deg (Figure 6-2b). On the linear thesis model the amplitude is exactly
    proportional to the threshold (the loop is homogeneous), and the DF says the same.
``damping``
    The same against the hinge damping b (Section 5.2's estimate 0.004 N m s/rad), with the
    poles re-placed for each b at the thesis's -2 +/- 1.5j, -10, -10: K is designed on the model
    with that b, as the thesis did for each test condition (Section 5.2), so the comparison is
    between loops with the same closed-loop poles and only the plant's damping differs.
    Section 6.1: the amplitude "increased moderately as the damping, b, increased".
"""
from __future__ import annotations

import csv
import dataclasses
import io
import math
from dataclasses import dataclass, field

import numpy as np

from pendulab.circuits.protocol import ResultSet, figure_for
from pendulab.cosim.studies.describing import predict_for_config
from pendulab.cosim.loop import COSIM_SCHEMA_VERSION, LoopConfig, simulate_batch

__all__ = ["StudyResult", "deadzone_study", "damping_study", "STUDIES", "DEFAULT_FRACTIONS", "DEFAULT_DAMPINGS",
           "THESIS_DEADZONE_POINTS"]

DEFAULT_FRACTIONS = (0.0, 0.0025, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2)
DEFAULT_DAMPINGS = (0.0, 0.001, 0.002, 0.004, 0.006, 0.008)
#: fraction of T_f -> the thesis's "about" amplitude of alpha [deg] (Section 6.1, Figure 6-2)
THESIS_DEADZONE_POINTS = {0.01: 2.0, 0.1: 20.0}


@dataclass(frozen=True, eq=False)
class StudyResult(ResultSet):
    """A study's table: one row a variant, simulated beside predicted.

    Attributes
    ----------
    name : str
        ``"deadzone"`` or ``"damping"``.
    x_name : str
        The swept quantity's column (``deadzone_fraction``, ``b_nm_s_rad``).
    rows : tuple of dict
        Columns: the swept value, ``threshold_nm``, ``sim_alpha_amplitude_deg``,
        ``sim_theta_amplitude_deg``, ``sim_frequency_hz``, ``fell``, ``df_alpha_amplitude_deg``,
        ``df_theta_amplitude_deg``, ``df_frequency_hz``, ``df_over_sim``, ``thesis_alpha_deg``.
    base : LoopConfig
        The configuration the variants were made from.
    notes : tuple of str
    """

    name: str
    x_name: str
    rows: tuple
    base: LoopConfig
    notes: tuple = ()
    schema_version: int = field(default=COSIM_SCHEMA_VERSION, init=False)

    def column(self, name: str) -> np.ndarray:
        """One column as a float array (None -> NaN)."""
        if self.rows and name not in self.rows[0]:
            raise ValueError(f"unknown column {name!r}; known: {', '.join(self.rows[0])}")
        return np.array([np.nan if r[name] is None else float(r[name]) for r in self.rows])

    def to_dict(self) -> dict:
        def clean(v):
            return None if isinstance(v, float) and not math.isfinite(v) else v

        return {"schema_version": self.schema_version, "study": self.name, "x_name": self.x_name,
                "rows": [{k: clean(v) for k, v in r.items()} for r in self.rows],
                "base": self.base.to_dict(), "notes": list(self.notes)}

    def summary(self) -> dict:
        """``study``, the swept quantity, its range, how many variants fell and the largest
        simulated alpha amplitude [deg]."""
        xs, amp = self.column(self.x_name), self.column("sim_alpha_amplitude_deg")
        return {"study": self.name, "x_name": self.x_name, "variants": len(self.rows),
                "x_min": float(np.nanmin(xs)) if xs.size else None, "x_max": float(np.nanmax(xs)) if xs.size else None,
                "fell": int(sum(bool(r["fell"]) for r in self.rows)),
                "max_sim_alpha_amplitude_deg": float(np.nanmax(amp)) if np.isfinite(amp).any() else None}

    def _frame(self):
        return [dict(r) for r in self.rows]

    def to_csv(self, path=None) -> str:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(self.rows[0]), lineterminator="\n")
        w.writeheader()
        for r in self.rows:
            w.writerow({k: ("" if v is None else v) for k, v in r.items()})
        text = buf.getvalue()
        if path is not None:
            from pendulab.analysis.jsonio import atomic_write_bytes

            atomic_write_bytes(path, text.encode("utf-8"))
        return text

    def text(self) -> str:
        """A plain-text table."""
        head = (f"{self.x_name:>18} {'T_f [N m]':>10} {'sim alpha':>10} {'DF alpha':>10} {'DF/sim':>7} "
                f"{'sim f[Hz]':>9} {'DF f[Hz]':>9} {'thesis':>7}  fell")
        lines = [f"study {self.name}: alpha amplitude [deg], simulated and describing-function", head,
                 "-" * len(head)]

        def f(v, spec):
            return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)

        for r in self.rows:
            lines.append(f"{f(r[self.x_name], '.5g'):>18} {f(r['threshold_nm'], '.3g'):>10} "
                         f"{f(r['sim_alpha_amplitude_deg'], '.4g'):>10} {f(r['df_alpha_amplitude_deg'], '.4g'):>10} "
                         f"{f(r['df_over_sim'], '.3f'):>7} {f(r['sim_frequency_hz'], '.3f'):>9} "
                         f"{f(r['df_frequency_hz'], '.3f'):>9} {f(r['thesis_alpha_deg'], 'g'):>7}  "
                         f"{'yes' if r['fell'] else 'no'}")
        lines += list(self.notes)
        return "\n".join(lines)

    def plot(self, ax=None):
        """Simulated and predicted amplitudes; see :func:`pendulab.cosim.loop.figures.plot_study`."""
        from pendulab.cosim.loop.figures import plot_study

        return plot_study(self, fig=figure_for(ax))


def _rows(name, x_name, xs, batch, cfgs, thesis):
    rows = []
    for i, (xv, c) in enumerate(zip(xs, cfgs)):
        s = batch.result(i).summary()
        df = predict_for_config(c)
        sim = s["alpha_amplitude_deg"]
        dfa = df.alpha_amplitude_deg if df.exists else None
        rows.append({
            x_name: float(xv),
            "threshold_nm": c.deadzone_fraction * c.params.Tf,
            "sim_alpha_amplitude_deg": sim,
            "sim_theta_amplitude_deg": s["theta_amplitude_deg"],
            "sim_frequency_hz": s["alpha_frequency_hz"],
            "fell": s["fell"],
            "fell_reason": s["fell_reason"],
            "df_alpha_amplitude_deg": dfa,
            "df_theta_amplitude_deg": df.theta_amplitude_deg if df.exists else None,
            "df_frequency_hz": df.frequency_hz if df.exists else None,
            "df_over_sim": (dfa / sim) if (dfa is not None and sim and not s["fell"] and sim > 1e-6) else None,
            "thesis_alpha_deg": thesis.get(float(xv)),
        })
    return tuple(rows)


def deadzone_study(fractions=DEFAULT_FRACTIONS, base: LoopConfig | None = None, t_end_s: float = 30.0) -> StudyResult:
    """alpha's amplitude against the dead-zone fraction of T_f (Figure 6-2 as a curve).

    Parameters
    ----------
    fractions : sequence of float
        Fractions of T_f = 0.0306 N m (non-negative).
    base : LoopConfig, optional
        The loop (default: ideal, thesis model, dead zone, alpha0 = 0.02 rad as Figure 6-1/6-2).
    t_end_s : float
        Run length [s]; amplitudes are over its second half.

    Returns
    -------
    StudyResult
    """
    fr = _values("fractions", fractions, nonnegative=True)
    base = (base or LoopConfig()).replace(t_end_s=float(t_end_s), friction=(base.friction if base else "deadzone"))
    batch = simulate_batch(base, deadzone_fraction=list(fr))
    notes = ("thesis points: 1 % -> about 2 deg (Figure 6-2a), 10 % -> about 20 deg (Figure 6-2b)",
             "DF: dead zone = 1 - saturation; amplitude proportional to T_f (see pendulab.cosim.studies.describing)")
    return StudyResult("deadzone", "deadzone_fraction", _rows("deadzone", "deadzone_fraction", fr, batch,
                                                              batch.configs, THESIS_DEADZONE_POINTS), base, notes)


def damping_study(dampings=DEFAULT_DAMPINGS, fraction: float = 0.01, base: LoopConfig | None = None,
                  t_end_s: float = 30.0) -> StudyResult:
    """alpha's amplitude against the hinge damping b, poles re-placed per b (module docstring).

    Parameters
    ----------
    dampings : sequence of float
        Values of b [N m s/rad] (non-negative).
    fraction : float
        Dead-zone fraction of T_f (default 1 %, Figure 6-2a).
    base : LoopConfig, optional
    t_end_s : float
        Run length [s].
    """
    bs = _values("dampings", dampings, nonnegative=True)
    base = (base or LoopConfig()).replace(t_end_s=float(t_end_s), deadzone_fraction=float(fraction))
    params = [dataclasses.replace(base.params, b=float(b)) for b in bs]
    batch = simulate_batch(base, params=params)
    notes = (f"dead zone {100 * fraction:g} % of T_f; K re-placed for each b at poles "
             f"{', '.join(str(complex(p)) for p in base.poles)}",
             "Section 6.1: the amplitude increased moderately as b increased")
    return StudyResult("damping", "b_nm_s_rad", _rows("damping", "b_nm_s_rad", bs, batch, batch.configs, {}),
                       base, notes)


def _values(name, values, nonnegative=False):
    try:
        arr = [float(v) for v in values]
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a sequence of numbers, got {values!r}") from None
    if not arr or not all(math.isfinite(v) and (v >= 0 or not nonnegative) for v in arr):
        raise ValueError(f"{name} must be a non-empty sequence of non-negative finite numbers, got {values!r}")
    return arr


STUDIES = {"deadzone": deadzone_study, "damping": damping_study}
