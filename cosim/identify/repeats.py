"""Repeats of one experiment combined: the weighted mean of each parameter, and whether they agree.

The procedure asks for each experiment to be repeated (a swing three times, say). Each fit's
interval reflects the noise in its own recording; what changes between repeats (the release, the
temperature of the grease, the pot's backlash) it cannot see. :func:`combine` takes the
inverse-variance weighted mean of each parameter and its chi-square against the repeats' own
standard errors: when the repeats scatter more than their intervals allow (Birge ratio above 1),
the combined interval is widened by that ratio and a flag says so.

Examples
--------
>>> from pendulab.cosim.identify import fit_swing, simulate_swing
>>> c = combine([fit_swing(simulate_swing(seed=s)) for s in (1, 2)])
>>> abs(c.estimates["b"].value / 0.004 - 1) < 0.05, c.birge["b"] < 3
(True, True)
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pendulab.circuits.tomltext import comment_text

from pendulab.circuits.protocol import Result
from .fitting import Estimate, estimate_figures, identified_tables

__all__ = ["CombinedResult", "combine"]

_AGREE_P = 0.01


@dataclass(frozen=True, eq=False)
class CombinedResult(Result):
    """Several fits of one experiment combined (build with :func:`combine`).

    Attributes
    ----------
    experiment : str
    results : tuple
        The single fits, in the order given.
    estimates : dict of str to Estimate
        The weighted means, their intervals widened by the Birge ratio where it exceeds 1.
    birge : dict of str to float
        sqrt(chi^2 / (n - 1)) of each parameter's repeats (1: they scatter as their errors say).
    agree_p : dict of str to float
        The chi-square p-value of the repeats agreeing.
    flags : tuple of str
    """

    experiment: str
    results: tuple
    estimates: dict
    birge: dict
    agree_p: dict
    flags: tuple = ()

    def toml(self) -> str:
        """The first fit's section with the combined values in place of its own."""
        text = self.results[0].toml()
        lines = [f"# combined from {len(self.results)} recordings: "
                 + ", ".join(comment_text(r.source) for r in self.results)]
        in_identified = False
        for line in text.splitlines():
            if line.startswith("["):
                in_identified = line.startswith("[identified.")
            if in_identified or line.startswith("# the same values with their 95 % intervals"):
                continue   # the first fit's own intervals: replaced by the combined ones below
            key = line.split("=")[0].strip()
            names = {"b": "b", "Tf": "Tf", "c": "c", "I_cm": "I_cm"}
            if key in names and names[key] in self.estimates and "=" in line:
                e = self.estimates[names[key]]
                v = max(e.value, 0.0) if key in ("c", "I_cm") else e.value
                low = max(e.ci_low, 0.0) if key in ("c", "I_cm") else e.ci_low
                line = f"{key} = {v:.4g}  # {e.unit}, 95 % CI {low:.4g} .. {e.ci_high:.4g} (combined)"
            lines.append(line)
        told = {}
        for k in self.results[0].identified():
            e = self.estimates.get(k)
            if e is not None and e.ci_low < e.value < e.ci_high:
                low = max(e.ci_low, 0.0) if k == "I_cm" else e.ci_low
                told[k] = (e.value, low, e.ci_high)
        source = (f"pendulab identify {self.experiment}, {len(self.results)} recordings combined: "
                  + ", ".join(r.source for r in self.results))
        return "\n".join(lines) + "\n" + identified_tables(told, source)

    def summary(self) -> dict:
        """The key figures (the result protocol): the combined estimates with their intervals."""
        return {"experiment": self.experiment, "recordings": len(self.results), **estimate_figures(self.estimates),
                "flags": len(self.flags)}

    def text(self) -> str:
        lines = [f"{self.experiment} experiment, {len(self.results)} recordings combined"]
        for name, e in self.estimates.items():
            each = ", ".join(f"{r_est[name].value:.4g}" for r_est in (self._est(r) for r in self.results))
            lines.append(f"  {e}  [repeats: {each}; Birge ratio {self.birge[name]:.2f}, agree p = "
                         f"{self.agree_p[name]:.2g}]")
        lines += [f"  ! {f}" for f in self.flags]
        return "\n".join(lines)

    __str__ = text

    def __repr__(self):
        return (f"CombinedResult({self.experiment!r}, {len(self.results)} recordings, "
                + ", ".join(f"{k}={e.value:.4g}" for k, e in list(self.estimates.items())[:3]) + ")")

    @staticmethod
    def _est(r) -> dict:
        return r.estimates() if callable(r.estimates) else r.estimates

    def to_dict(self) -> dict:
        return {"experiment": self.experiment, "combined": {k: e.to_dict() for k, e in self.estimates.items()},
                "birge": dict(self.birge), "agree_p": dict(self.agree_p), "flags": list(self.flags),
                "repeats": [r.to_dict() for r in self.results], "toml": self.toml()}

    def plot(self, ax=None, index: int = 0, **kwargs):
        """The figure of repeat ``index``."""
        return self.results[index].plot(ax=ax, **kwargs)


def combine(results) -> CombinedResult:
    """Combine fits of one experiment (SwingResult or BaseResult objects), module docstring.

    Raises
    ------
    ValueError
        Fewer than two results, or results of different experiments.
    """
    results = tuple(results)
    if len(results) < 2:
        raise ValueError(f"combine needs at least two fits of one experiment, got {len(results)}")
    kinds = {r.experiment for r in results}
    if len(kinds) != 1:
        raise ValueError(f"combine takes fits of one experiment, got {', '.join(sorted(kinds))}")
    ests = [CombinedResult._est(r) for r in results]
    names = [n for n in ests[0] if all(n in e for e in ests)]
    out, birge, agree, flags = {}, {}, {}, []
    for name in names:
        vals = np.array([e[name].value for e in ests])
        sds = np.array([max(e[name].std, 1e-300) for e in ests])
        w = 1.0 / sds**2
        mean = float(np.sum(w * vals) / np.sum(w))
        sd = float(math.sqrt(1.0 / np.sum(w)))
        chi2 = float(np.sum(w * (vals - mean) ** 2))
        dof = len(vals) - 1
        ratio = math.sqrt(chi2 / dof)
        from scipy import stats   # at use: see fitting.Estimate.from_std

        p = float(stats.chi2.sf(chi2, dof))
        birge[name], agree[name] = ratio, p
        # widened by the scatter: then the interval is the repeats' own, with n - 1 degrees of freedom
        out[name] = Estimate.from_std(name, mean, sd * max(1.0, ratio), ests[0][name].unit,
                                      dof if ratio > 1 else None)
        if p < _AGREE_P:
            flags.append(f"the repeats disagree on {name} beyond their intervals (chi-square p = {p:.2g}, "
                         f"Birge ratio {ratio:.2g}): the combined interval is widened by that ratio; something "
                         f"changes between runs")
    return CombinedResult(kinds.pop(), results, out, birge, agree, tuple(flags))
