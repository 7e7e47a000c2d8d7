"""Sizing calculators: targets in, preferred-value parts out, with the error achieved.

Each calculator takes the figures a circuit of Appendix A must meet, searches the allowed
preferred-number values (:mod:`pendulab.circuits.eseries`) and returns a :class:`Sizing`: the parts, what
they achieve, the relative error on each target, and a ranked list of alternatives (best first,
each achieving something different from the others). Infeasible targets raise ValueError saying
why.

:data:`THESIS_TARGETS` holds each calculator's thesis targets, so a circuit takes its default
parts as ``size_differentiator(**THESIS_TARGETS["differentiator"])`` (or
``thesis_sizing("differentiator")``); every calculator's defaults are those same targets. Results
are cached (``functools.lru_cache``) and immutable, so that call is cheap and always the same.

Ranking: the worst relative error first, then the sum of squared errors, then a preference for
resistors near 10 kOhm (a comfortable impedance for 741-class op-amps, and the thesis's own
choice in A.3) so that equally good solutions in different decades resolve the same way.
"""
__all__ = [
    "Sizing",
    "SCHEMA_VERSION",
    "N_ALTERNATIVES",
    "THESIS_TARGETS",
    "SUMMER_GAINS_B0",
    "CALCULATORS",
    "thesis_sizing",
    "size_diffamp",
    "size_bridge_balance",
    "size_bridge_slope",
    "bridge_output_v",
    "bridge_balance_range",
    "size_differentiator",
    "size_summer",
    "size_deadzone_divider",
    "deadzone_offsets",
    "size_range_reference",
    "size_integrator",
    "size_position_command",
]


from pendulab.circuits.sizing.result import N_ALTERNATIVES, SCHEMA_VERSION, Sizing
from pendulab.circuits.sizing.targets import SUMMER_GAINS_B0, THESIS_TARGETS
from pendulab.circuits.sizing.diffamp import size_diffamp
from pendulab.circuits.sizing.bridge import bridge_balance_range, bridge_output_v, size_bridge_balance
from pendulab.circuits.sizing.bridge_slope import size_bridge_slope
from pendulab.circuits.sizing.differentiator import size_differentiator
from pendulab.circuits.sizing.summer import size_summer
from pendulab.circuits.sizing.deadzone import deadzone_offsets, size_deadzone_divider
from pendulab.circuits.sizing.range_limit import size_range_reference
from pendulab.circuits.sizing.calculators import CALCULATORS, thesis_sizing
from pendulab.circuits.sizing.balance import size_integrator, size_position_command
