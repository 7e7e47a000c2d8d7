"""Circuits designed with the controller: the differentiator's corners and the summer's gain budget
varied with the gains (issue 24, item 2).

The differentiator's corners (w1 = 1/(R1 C1), w2 = 1/(R2 C2), Appendix A.4) bound every fast design:
its phase lag at the loop's crossover is what destabilises pole sets that ignore it. The summer's
gain budget, the summed |K_sys| one summer may apply (:data:`pendulab.cosim.balance.structures.MAX_SUMMER_GAIN`,
300 V/V for one 741: its bandwidth GBW / noise gain, 3.3 kHz), bounds how stiff a design can be.
An option here (:class:`CircuitOption`) is a corner factor (both corners times ``speed``, K_d kept)
and a budget; the search (:func:`pendulab.cosim.balance.search.search_balance`) sizes each option's
differentiator from E-series parts (:meth:`pendulab.circuits.differentiator.Differentiator.from_targets`),
measures that chain in ngspice as it measures the rig's, designs the robust gains on it within
the budget, ranks the options by the linear model's worst cost (cheap: no closed loop is run),
screens the best :data:`pendulab.cosim.balance.search.CODESIGN_SCREENED` of them on twice the
screening samples (the linear cost does not see the amplifier's current limit, which the faster
designs reach: on the thesis's rig it ranks the 3x differentiator first, the samples the 2x), and
scores the best on all samples beside the others.
Its decks, BOM and ``chosen.toml`` carry the differentiator's parts.

The 470 V/V budget is held on one 741 summer (2.1 kHz of bandwidth, still 45 times the fastest
differentiator corner here); the spice verification of the chosen design is what checks that
(the summer there is the datasheet 741 macromodel at the design's gains).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

__all__ = ["CircuitOption", "OPTIONS", "option_differentiator", "option_chain", "option_candidate"]


@dataclass(frozen=True)
class CircuitOption:
    """A circuit choice screened with the gains.

    Attributes
    ----------
    speed : float
        The differentiator's corners w1 and w2 times this (K_d = R2 C1 kept) [-].
    gain_budget : float
        The summer's summed gain budget sum |K_sys| [V/V].
    """

    speed: float
    gain_budget: float

    @property
    def name(self) -> str:
        return f"codesign_d{self.speed:g}x_g{self.gain_budget:g}"

    @property
    def is_baseline(self) -> bool:
        """The thesis's differentiator and the one-741 budget: the plain state feedback's circuits."""
        from pendulab.cosim.balance.structures import MAX_SUMMER_GAIN

        return self.speed == 1.0 and self.gain_budget == MAX_SUMMER_GAIN


#: the options the search screens (the baseline, 1x and 300 V/V, is the state feedback itself)
OPTIONS = tuple(CircuitOption(s, g) for s in (1.0, 1.5, 2.0, 3.0) for g in (300.0, 470.0))


def option_differentiator(option: CircuitOption, base):
    """The differentiator of ``option``: ``base``'s targets (K_d, w1, w2) with both corners times
    ``option.speed``, sized into E96 resistors and E12 capacitors, on ``base``'s op-amp."""
    from pendulab.circuits.differentiator import Differentiator

    return Differentiator.from_targets(kd_s=base.kd_s, w1_rad_s=base.w1_rad_s * option.speed,
                                       w2_rad_s=base.w2_rad_s * option.speed, opamp=base.opamp)


def option_chain(config, option: CircuitOption):
    """(differentiator, characteristics, MeasuredChain, sensor rig) of ``option`` on ``config``'s rig:
    the chain with the option's differentiator measured in ngspice (its op-amps' DC errors at zero,
    as the search measures the rig's: each sample draws its own)."""
    from pendulab.circuits.catalog import without_dc_errors
    from pendulab.cosim.controller.calibrate import calibrated_params
    from pendulab.cosim.loop.measured import MeasuredChain, load_characteristics

    designs = config.circuit_designs()
    diff = option_differentiator(option, designs["differentiator"])
    ch = load_characteristics(None, designs=without_dc_errors({**designs, "differentiator": diff}))
    return diff, ch, MeasuredChain.from_analysis(ch), calibrated_params(config.rig, ch)


def option_candidate(option: CircuitOption, b_range, chain, sensor, diff, characteristics, band):
    """The robust state feedback designed on ``option``'s chain within its budget: a
    :class:`~pendulab.cosim.balance.structures.Candidate` carrying the differentiator it needs
    (``extras["differentiator"]``), its chain's characteristics and its linear worst cost."""
    from pendulab.cosim.balance.structures import Candidate, robust_gains

    K, cost = robust_gains(sensor, b_range, chain=chain, gains=band, objective="cost", max_gain=option.gain_budget)
    return Candidate(option.name, "state_feedback", K, params=sensor, b_range=tuple(b_range),
                     extras={"cost": cost, "differentiator": diff, "characteristics": characteristics,
                             "gain_budget": option.gain_budget, "speed": option.speed},
                     notes=f"co-designed: the differentiator's corners x{option.speed:g} "
                           f"(w1 = {diff.w1_rad_s:.4g}, w2 = {diff.w2_rad_s:.4g} rad/s; R1 = {diff.R1:g} ohm, "
                           f"C1 = {diff.C1:g} F, R2 = {diff.R2:g} ohm, C2 = {diff.C2:g} F), the summer's gain "
                           f"budget {option.gain_budget:g} V/V; the worst 3 deg response's alpha and torque cost "
                           f"least over b in [{b_range[0]:.4g}, {b_range[1]:.4g}]")


def without_characteristics(candidate):
    """``candidate`` without its chain's characteristics in ``extras`` (kept out of its JSON)."""
    return dataclasses.replace(candidate, extras={k: v for k, v in candidate.extras.items() if k != "characteristics"})
