"""The result of a sizing calculator (:class:`Sizing`): parts, what they achieve, errors, alternatives."""
from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

from pendulab.circuits.protocol import Result






SCHEMA_VERSION = 1
N_ALTERNATIVES = 5
_PREFERRED_R = 10e3  # [ohm] tie-break: prefer resistors near this
_TIE = 9  # relative errors equal to this many decimals are a tie


def _frozen(mapping) -> Mapping:
    return MappingProxyType(dict(mapping))


def _rel_error(achieved: float, target: float) -> float:
    # A zero target (a balance angle of 0 deg, an open summer input) has no relative error:
    # the absolute difference stands in for it.
    if target == 0:
        return achieved - target
    return (achieved - target) / abs(target)


# --------------------------------------------------------------------------------------------
# The result type
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Sizing(Result):
    """Parts sized for a set of targets, what they achieve, and ranked alternatives.

    Parameters
    ----------
    kind : str
        Calculator that made it (``"diffamp"``, ``"differentiator"``, ...).
    targets : mapping of str to float
        Wanted figures, SI, the unit in each name (``w1_rad_s``, ``v_off_pos_v``).
    parts : mapping of str to float
        Part values, SI: resistors [ohm] (``R1``, ``P1`` for a pot), capacitors [F],
        wiper settings ``w*`` as a fraction in [0, 1], flags (``invert1``) as 0 or 1.
    achieved : mapping of str to float
        The figures the parts give, same keys as ``targets``.
    series : mapping of str to str
        Series used per part family, e.g. ``{"R": "E96", "C": "E12"}``.
    alternatives : tuple of Sizing
        Further candidates, best first, each achieving different figures (no nested
        alternatives).
    errors : mapping of str to float
        Relative error ``(achieved - target) / |target|`` per target (the plain difference
        where a target is 0); computed.

    Examples
    --------
    >>> from pendulab.circuits.sizing import size_diffamp
    >>> s = size_diffamp(9.81)
    >>> s.parts["R10"], s.parts["R11"]
    (10700.0, 105000.0)
    >>> f"{s.worst_error:.2%}"
    '0.03%'
    """

    kind: str
    targets: Mapping[str, float]
    parts: Mapping[str, float]
    achieved: Mapping[str, float]
    series: Mapping[str, str]
    alternatives: tuple = ()
    errors: Mapping[str, float] = field(init=False)

    def __post_init__(self):
        if set(self.targets) != set(self.achieved):
            raise ValueError(
                f"achieved must have the keys of targets ({', '.join(self.targets)}), "
                f"got {', '.join(self.achieved)}"
            )
        # Plain floats (not numpy scalars) so results print, compare and serialise simply.
        for name in ("targets", "parts", "achieved"):
            values = {k: float(v) for k, v in getattr(self, name).items()}
            object.__setattr__(self, name, _frozen(values))
        object.__setattr__(self, "series", _frozen(self.series))
        object.__setattr__(self, "alternatives", tuple(self.alternatives))
        errors = {k: _rel_error(self.achieved[k], t) for k, t in self.targets.items()}
        object.__setattr__(self, "errors", _frozen(errors))

    def __reduce__(self):  # mappingproxy does not pickle; rebuild from plain dicts
        return (
            Sizing,
            (self.kind, dict(self.targets), dict(self.parts), dict(self.achieved),
             dict(self.series), self.alternatives),
        )

    @property
    def worst_error(self) -> float:
        """Largest absolute relative error over the targets."""
        return max((abs(e) for e in self.errors.values()), default=0.0)

    def to_dict(self) -> dict:
        """JSON-ready form, with ``schema_version``; alternatives without their own alternatives."""
        out = {
            "schema_version": SCHEMA_VERSION,
            "kind": self.kind,
            "targets": dict(self.targets),
            "parts": dict(self.parts),
            "achieved": dict(self.achieved),
            "errors": dict(self.errors),
            "worst_error": self.worst_error,
            "series": dict(self.series),
        }
        out["alternatives"] = [
            {k: v for k, v in alt.to_dict().items() if k not in ("alternatives", "schema_version")}
            for alt in self.alternatives
        ]
        return out

    def summary(self) -> dict:
        """The kind, the parts [SI] by name and the worst relative error."""
        return {"kind": self.kind, **dict(self.parts), "worst_error": self.worst_error}

    def _frame(self):
        return [{"target": k, "wanted": v, "achieved": self.achieved[k], "error": self.errors[k]}
                for k, v in self.targets.items()]

    def plot(self, ax=None):
        """Each target's relative error [%] as a bar; see :func:`pendulab.circuits.figures.plot_sizing`."""
        from pendulab.circuits.figures import plot_sizing
        from pendulab.circuits.protocol import figure_for

        return plot_sizing(self, fig=figure_for(ax))

    def text(self) -> str:
        """A plain-text table: parts; target, achieved, error; then the ranked alternatives."""
        series = ", ".join(f"{k}: {v}" for k, v in self.series.items())
        lines = [f"{self.kind} sizing ({series})" if series else f"{self.kind} sizing", ""]
        lines.append(f"  {'part':<10} {'value':>14}")
        for name, value in self.parts.items():
            lines.append(f"  {name:<10} {_fmt_part(name, value):>14}")
        lines.append("")
        lines.append(f"  {'target':<18} {'wanted':>12} {'achieved':>12} {'error':>9}")
        for name, target in self.targets.items():
            lines.append(
                f"  {name:<18} {target:>12.6g} {self.achieved[name]:>12.6g} "
                f"{100 * self.errors[name]:>+8.3f}%"
            )
        lines.append(f"  worst error {100 * self.worst_error:.3f} %")
        if self.alternatives:
            lines.append("")
            lines.append("alternatives (best first):")
            for i, alt in enumerate(self.alternatives, 1):
                parts = " ".join(f"{k}={_fmt_part(k, v, short=True)}" for k, v in alt.parts.items())
                lines.append(f"  {i}. worst {100 * alt.worst_error:.3f} %  {parts}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.text()


def is_wiper(name: str) -> bool:
    """A wiper setting (``R8_wiper``, ``w1``): a fraction in [0, 1], written to 4 decimals everywhere."""
    return name.endswith("_wiper") or (name[:1] == "w" and name[1:].isdigit())


_PREFIXES = ((1e6, "M"), (1e3, "k"), (1.0, ""), (1e-3, "m"), (1e-6, "u"), (1e-9, "n"), (1e-12, "p"))


def _eng(value: float) -> str:
    for scale, prefix in _PREFIXES:
        if abs(value) >= scale * 0.9995:
            return f"{value / scale:.4g}{prefix}"
    return f"{value:.4g}"


def _fmt_part(name: str, value: float, short: bool = False) -> str:
    if is_wiper(name):  # a pot's setting: a fraction of its travel, as the TOML writes it
        return f"{value:.4f}"
    if name.startswith(("R", "P")):
        return _eng(value) + ("" if short else " ohm")
    if name.startswith("C"):
        return _eng(value) + ("F" if short else " F")
    if name.startswith("invert"):
        return str(int(value))
    return f"{value:.4f}"


