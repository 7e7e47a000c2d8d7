"""Do the ramp's and the step's 95 % intervals mean 95 %? Their coverage study on the toolkit's simulator.

Each cell (the experiment, the logger's noise, the motor's viscous friction c) is a set of synthetic
recordings (:func:`simulate_ramp` / :func:`simulate_step`: the stick-slip integrator, not the fit's
equation) at Appendix A.5's thresholds (+0.12 V / -0.08 V), fitted as a lab fits them. A cell's
coverage of a parameter (the two thresholds, T_f, c) is the fraction of its decided recordings whose
interval holds the truth, with a Wilson interval. A recording is undecided when the fit refuses it
or flags its acceleration as noise-dominated (the intervals then do not claim to hold); any other
flag on these clean recordings is a false flag and is counted.

About 0.25 s of CPU a recording: :data:`BASE_FULL_GRID` (16 cells) at 100 recordings a cell takes
about 7 minutes on one core; on a dask.distributed cluster, one task a cell.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pendulab.cosim.plant.motor import DEADZONE_V_NEG, DEADZONE_V_POS
from pendulab.cosim.plant.params import THESIS_RIG
from pendulab.cosim.studies.proportion import wilson_interval
from pendulab.circuits.protocol import Result, figure_for
from .coverage import TARGET, CellStudy, cells_of, run_cells

__all__ = ["BaseCell", "BaseCellCoverage", "BaseCoverageResult", "BASE_FULL_GRID", "BASE_QUICK_GRID",
           "base_cell_coverage", "base_coverage_study", "BASE_PARAMETERS"]

#: the parameters whose intervals are checked
BASE_PARAMETERS = ("threshold_pos_v", "threshold_neg_v", "Tf", "c")
_NOISY = "the acceleration is noise-dominated"


@dataclass(frozen=True)
class BaseCell:
    """One cell: the experiment ("ramp" or "step"), the logger's noise [V] and the motor's viscous friction c [N m s/rad]."""

    experiment: str
    noise_v: float
    c: float = 0.0

    def truth(self) -> dict:
        k = THESIS_RIG.Ka * THESIS_RIG.Km
        return {"threshold_pos_v": DEADZONE_V_POS, "threshold_neg_v": DEADZONE_V_NEG,
                "Tf": k * (DEADZONE_V_POS - DEADZONE_V_NEG) / 2, "c": self.c}

    def label(self) -> str:
        return f"{self.experiment} noise={1e3 * self.noise_v:g}mV c={self.c:g}"


#: the ramp's and the step's grid (issue 26 item 2): noise 0.5-5 mV, without and with viscous friction
BASE_FULL_GRID = {"experiment": ("ramp", "step"), "noise_v": (5e-4, 1e-3, 3e-3, 5e-3), "c": (0.0, 2e-3)}
#: four cells: each experiment at 1 and 3 mV, c = 0 (the case whose intervals missed the truth)
BASE_QUICK_GRID = {"experiment": ("ramp", "step"), "noise_v": (1e-3, 3e-3), "c": (0.0,)}


def base_grid_cells(grid: dict) -> list[BaseCell]:
    return cells_of(grid, BaseCell, "a ramp/step coverage grid")


@dataclass(frozen=True)
class BaseCellCoverage:
    """One cell's counts: recordings, decided ones, and per parameter how many intervals held the truth."""

    cell: BaseCell
    n: int
    decided: int
    covered: dict              # parameter -> count
    errors: dict               # parameter -> relative errors (absolute for c) of the decided estimates
    false_flags: int           # decided recordings with any flag
    flag_examples: tuple = ()

    def coverage(self, name) -> float:
        return self.covered[name] / self.decided if self.decided else math.nan

    def in_target(self, name) -> bool:
        if not self.decided:
            return False
        lo, hi = wilson_interval(self.covered[name], self.decided)
        return hi >= TARGET[0] and lo <= TARGET[1]

    @property
    def all_in_target(self) -> bool:
        return all(self.in_target(p) for p in BASE_PARAMETERS)

    def to_dict(self) -> dict:
        per = {}
        for p in BASE_PARAMETERS:
            lo, hi = wilson_interval(self.covered[p], self.decided) if self.decided else (0.0, 1.0)
            e = self.errors[p]
            per[p] = {"covered": self.covered[p], "coverage": self.coverage(p), "coverage_ci95": [lo, hi],
                      "median_abs_error": float(np.median(np.abs(e))) if e else None, "in_target": self.in_target(p)}
        return {"cell": dict(self.cell.__dict__), "n": self.n, "decided": self.decided, "parameters": per,
                "false_flags": self.false_flags, "flag_examples": list(self.flag_examples),
                "in_target": self.all_in_target}


def base_cell_coverage(cell: BaseCell, n: int, seed: int = 0) -> BaseCellCoverage:
    """Simulate and fit ``n`` recordings of one cell (seeds ``seed`` .. ``seed + n - 1``)."""
    from .recording import FitRefused
    from .simulate import simulate_ramp, simulate_step
    from .ramp import fit_ramp
    from .step import fit_step

    sim, fit = (simulate_ramp, fit_ramp) if cell.experiment == "ramp" else (simulate_step, fit_step)
    truth = cell.truth()
    covered = {p: 0 for p in BASE_PARAMETERS}
    errors = {p: [] for p in BASE_PARAMETERS}
    decided = false_flags = 0
    examples = []
    for k in range(n):
        try:
            r = fit(sim(THESIS_RIG, c=cell.c, noise_v=cell.noise_v, seed=seed + k))
        except FitRefused:
            continue
        if any(_NOISY in f for f in r.flags):
            continue
        decided += 1
        if r.flags:
            false_flags += 1
            examples.extend(f for f in r.flags if f not in examples)
        for p in BASE_PARAMETERS:
            e = r[p]
            covered[p] += e.contains(truth[p])
            errors[p].append(e.value / truth[p] - 1 if truth[p] else e.value)
    return BaseCellCoverage(cell, n, decided, covered, {p: tuple(v) for p, v in errors.items()}, false_flags,
                            tuple(examples[:3]))


@dataclass(frozen=True, eq=False, repr=False)
class BaseCoverageResult(CellStudy, Result):
    """The ramp and step coverage study's cells (build with :func:`base_coverage_study`)."""

    cells: tuple
    recordings: int
    seed: int

    @staticmethod
    def _cell_in_target(cell) -> bool:
        return cell.all_in_target

    def summary(self) -> dict:
        """The study's size and how many cells cover every parameter in the target band."""
        return self._counts()

    def text(self) -> str:
        lines = [f"ramp and step coverage study: {len(self.cells)} cells x {self.recordings} simulated recordings "
                 f"(seed {self.seed}), Appendix A.5's thresholds; coverage of each 95 % interval (Wilson 95 %)",
                 f"  {'cell':<28} {'decided':>8}  " + "  ".join(f"{p:>20}" for p in BASE_PARAMETERS)
                 + f"  {'false flags':>11}"]
        for c in self.cells:
            cols = []
            for p in BASE_PARAMETERS:
                if not c.decided:
                    cols.append(f"{'-':>20}")
                    continue
                lo, hi = wilson_interval(c.covered[p], c.decided)
                mark = "" if c.in_target(p) else "!"
                cols.append(f"{c.covered[p]:>3}/{c.decided:<3} {100 * lo:>3.0f}-{100 * hi:<3.0f}%{mark:1}".rjust(20))
            lines.append(f"  {c.cell.label():<28} {c.decided:>4}/{c.n:<3}  " + "  ".join(cols)
                         + f"  {c.false_flags:>11}")
        k = sum(c.all_in_target for c in self.cells)
        lines.append(f"  {k} of {len(self.cells)} cells consistent with 90-99 % on every parameter ('!': a "
                     "parameter's Wilson interval misses 90-99 %); undecided: refused or flagged noise-dominated")
        for c in self.cells:
            for f in c.flag_examples:
                lines.append(f"  false flag in {c.cell.label()}: {f}")
        return "\n".join(lines)

    __str__ = text

    def plot(self, ax=None):
        """Each cell's coverage of each parameter (:func:`pendulab.cosim.identify.figures.plot_base_coverage`)."""
        from pendulab.cosim.identify.figures import plot_base_coverage

        return plot_base_coverage(self, fig=figure_for(ax))


def base_coverage_study(grid: dict = BASE_QUICK_GRID, recordings: int = 20, seed: int = 0,
                        client=None, on_cell=None) -> BaseCoverageResult:
    """Run :func:`base_cell_coverage` over every cell of ``grid`` (on ``client``, one task a cell; else
    here; ``on_cell`` as :func:`run_cells`)."""
    return BaseCoverageResult(run_cells(base_cell_coverage, base_grid_cells(grid), recordings, seed, client, on_cell),
                              recordings, seed)
