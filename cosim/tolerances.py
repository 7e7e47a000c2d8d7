"""Component tolerances of a rig configuration (``[tolerances]``), for the Monte-Carlo analysis."""
from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Tolerances", "DISTRIBUTIONS"]

DISTRIBUTIONS = ("uniform", "normal")


@dataclass(frozen=True)
class Tolerances:
    """Component tolerances for the Monte-Carlo analysis, as fractions of the nominal value.

    Parameters
    ----------
    R : float
        Resistors (fields in ohms that are not pots) [fraction], 0.01 = 1 % metal film.
    C : float
        Capacitors (fields in farads) [fraction], 0.05 = 5 % film.
    pot : float
        Potentiometers' end-to-end resistance [fraction], 0.10 = 10 % (typical cermet trimmers
        and the Bourns 6639S). The wiper settings are held where they were set (not re-trimmed).
    distribution : {"uniform", "normal"}
        ``uniform``: each part uniformly within +/- tolerance. ``normal``: Gaussian with the
        tolerance as 3 sigma (not truncated: about 0.3 % of parts fall outside the band).

    Examples
    --------
    >>> Tolerances().R, Tolerances().C
    (0.01, 0.05)
    """

    R: float = 0.01
    C: float = 0.05
    pot: float = 0.10
    distribution: str = "uniform"

    def __post_init__(self):
        for name in ("R", "C", "pot"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not -1 < v < 1 \
                    or not math.isfinite(v) or not 0 <= v < 1:
                raise ValueError(f"tolerance {name} must be a fraction in [0, 1) (0.01 = 1 %), got {v!r}")
            object.__setattr__(self, name, float(v))
        if self.distribution not in DISTRIBUTIONS:
            raise ValueError(f"tolerance distribution must be one of {', '.join(DISTRIBUTIONS)}; "
                             f"got {self.distribution!r}")

    def of(self, kind: str) -> float:
        """The tolerance of a part class ``"R"``, ``"C"`` or ``"pot"``."""
        return getattr(self, kind)

    def to_dict(self) -> dict:
        return {"R": self.R, "C": self.C, "pot": self.pot, "distribution": self.distribution}
