"""The calculators by kind, and the thesis's sizing of each (:func:`thesis_sizing`)."""
from __future__ import annotations

from types import MappingProxyType




from pendulab.circuits.sizing.result import Sizing
from pendulab.circuits.sizing.diffamp import size_diffamp
from pendulab.circuits.sizing.bridge import size_bridge_balance
from pendulab.circuits.sizing.bridge_slope import size_bridge_slope
from pendulab.circuits.sizing.differentiator import size_differentiator
from pendulab.circuits.sizing.summer import size_summer
from pendulab.circuits.sizing.deadzone import size_deadzone_divider
from pendulab.circuits.sizing.range_limit import size_range_reference
from pendulab.circuits.sizing.targets import THESIS_TARGETS

CALCULATORS = MappingProxyType({
    "diffamp": size_diffamp,
    "bridge_balance": size_bridge_balance,
    "bridge_slope": size_bridge_slope,
    "differentiator": size_differentiator,
    "summer": size_summer,
    "deadzone": size_deadzone_divider,
    "range_reference": size_range_reference,
})


def thesis_sizing(kind: str) -> Sizing:
    """The sizing of one thesis circuit from its :data:`THESIS_TARGETS` (cached).

    Examples
    --------
    >>> thesis_sizing("diffamp").parts["R11"]
    105000.0
    """
    from pendulab.circuits.validation import check_choice

    check_choice("kind", kind, tuple(CALCULATORS))
    return CALCULATORS[kind](**THESIS_TARGETS[kind])
