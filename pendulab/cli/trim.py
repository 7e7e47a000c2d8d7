"""``pendulab trim [--config FILE] [--part P] [--simulate]``: the bench's trim procedure as a handout."""
from __future__ import annotations

__all__ = ["register"]


def register(sub):
    from pendulab.circuits.opamps import DEFAULT_PART, PARTS
    from pendulab.cosim.config import add_config_argument

    p = sub.add_parser("trim", help="print the bench's trim procedure (and simulate it on the rig's chain)",
                       description="The ordered trim steps, each a measurement at a named test point with a "
                                   "target and a tolerance, and what it cannot fix. --simulate performs them on "
                                   "the rig's chain with datasheet op-amps in ngspice and shows where the "
                                   "calibrated friction-free loop rests before and after.")
    add_config_argument(p)
    p.add_argument("--part", default=DEFAULT_PART, choices=sorted(PARTS),
                   help=f"datasheet op-amp in every block (default {DEFAULT_PART}, the thesis's 741)")
    p.add_argument("--simulate", action="store_true", help="perform the steps in ngspice and report the rest point")
    p.add_argument("--compensator", action="store_true", help="with the dead-zone compensator (adds its preload step)")
    p.set_defaults(func=run)


def run(args) -> int:
    import math

    from pendulab.cosim.config import load_config
    from pendulab.cosim.loop import simulate
    from pendulab.cosim.studies.realparts import real_parts, rest_alpha_deg
    from pendulab.cosim.studies.trim import handout, trimmed_config

    config = load_config(args)
    rig = "the thesis's rig" if config.source == "<thesis>" else config.source
    if not args.simulate:
        print(handout(rig=rig, part=args.part), end="")
        return 0
    rp = real_parts(args.part, params=config.rig, designs=config.circuit_designs())
    loop = rp.config("spice", friction="none", compensator=args.compensator, t_end_s=8.0)
    trimmed, result = trimmed_config(loop)
    print(handout(rig=rig, part=args.part, result=result), end="")
    before, after = simulate(loop), simulate(trimmed)
    for label, r in (("untrimmed", before), ("trimmed", after)):
        state = f"fell ({r.fell_reason})" if r.fell else f"rests at alpha = {rest_alpha_deg(r):+.2f} deg"
        print(f"calibrated friction-free spice loop, {label}: {state}")
    return 0 if result.ok and not after.fell and math.isfinite(rest_alpha_deg(after)) else 1
