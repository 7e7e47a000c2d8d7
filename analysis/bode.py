"""Frequency responses measured in ngspice, beside the ideal transfer function of the design."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pendulab.circuits.protocol import Result, figure_for
from pendulab.circuits import catalog

from pendulab.analysis.jsonio import SCHEMA_VERSION
from pendulab.analysis.runner import default_runner

__all__ = ["BodeData", "bode", "AC_CIRCUITS"]

#: circuits whose test bench has an AC analysis
AC_CIRCUITS = ("differentiator", "summer", "position_controller")


@dataclass(frozen=True)
class BodeData(Result):
    """Simulated and ideal frequency response of one circuit (input ``in``/``in1`` to ``out``)."""

    circuit: str
    freq_hz: np.ndarray
    h_sim: np.ndarray
    h_ideal: np.ndarray
    breaks_rad_s: tuple
    ideal_label: str

    @property
    def mag_db(self):
        return 20 * np.log10(np.abs(self.h_sim))

    @property
    def phase_deg(self):
        return np.degrees(np.unwrap(np.angle(self.h_sim)))

    @property
    def ideal_mag_db(self):
        return 20 * np.log10(np.abs(self.h_ideal))

    @property
    def ideal_phase_deg(self):
        return np.degrees(np.unwrap(np.angle(self.h_ideal)))

    def __repr__(self) -> str:
        f = np.asarray(self.freq_hz)
        peak = float(np.max(self.mag_db))
        return (f"BodeData({self.circuit}: {f.size} points, {f[0]:.3g}-{f[-1]:.3g} Hz, "
                f"peak {peak:.2f} dB at {f[int(np.argmax(self.mag_db))]:.3g} Hz)")

    def to_dict(self) -> dict:
        return {"schema_version": SCHEMA_VERSION, "circuit": self.circuit, "freq_hz": self.freq_hz,
                "mag_db": self.mag_db, "phase_deg": self.phase_deg, "ideal_mag_db": self.ideal_mag_db,
                "ideal_phase_deg": self.ideal_phase_deg, "breaks_rad_s": list(self.breaks_rad_s)}

    def summary(self) -> dict:
        """The sweep and its peak: ``circuit``, ``points``, ``f_min_hz``, ``f_max_hz``,
        ``peak_db``, ``peak_hz``, ``breaks_rad_s`` (the ideal response's break frequencies)."""
        f = np.asarray(self.freq_hz)
        i = int(np.argmax(self.mag_db))
        return {"circuit": self.circuit, "points": int(f.size), "f_min_hz": float(f[0]), "f_max_hz": float(f[-1]),
                "peak_db": float(self.mag_db[i]), "peak_hz": float(f[i]),
                "breaks_rad_s": [float(b) for b in self.breaks_rad_s]}

    def _frame(self):
        return {"freq_hz": np.asarray(self.freq_hz), "mag_db": self.mag_db, "phase_deg": self.phase_deg,
                "ideal_mag_db": self.ideal_mag_db, "ideal_phase_deg": self.ideal_phase_deg}

    def plot(self, ax=None):
        """Figure A-6 style; see :func:`pendulab.analysis.figures.bode_plot`."""
        from pendulab.analysis.figures import bode_plot

        return bode_plot(self, fig=figure_for(ax))


def bode(name: str, design=None, runner=None) -> BodeData:
    """Run circuit ``name``'s AC analysis and pair it with the design's ideal response."""
    if name not in AC_CIRCUITS:
        known = ", ".join(AC_CIRCUITS)
        if name in catalog.CIRCUITS:
            raise ValueError(f"circuit {name!r} has no AC analysis; circuits with one: {known}")
        raise ValueError(f"unknown circuit {name!r}; circuits with an AC analysis: {known}")
    design = design or catalog.default_design(name)
    ac = (runner or default_runner()).simulate(design).ac
    f = ac.scale
    s = 2j * np.pi * f
    if name == "differentiator":
        num, den = design.transfer_function()
        ideal = np.polyval(num, s) / np.polyval(den, s)
        breaks = (design.w1_rad_s, design.w2_rad_s)
        label = "ideal, eq. (A.3)"
    elif name == "summer":
        ideal = np.full_like(s, design.gains[0])
        breaks = ()
        label = "ideal gain -Rf/(R1+w1 P1)"
    else:
        ideal = np.full_like(s, -design.gains[0])
        breaks = ()
        label = "ideal gain -Rf/R1"
    return BodeData(name, f, ac["out"], ideal, tuple(float(b) for b in breaks), label)
