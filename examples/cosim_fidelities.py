"""User story 3: co-simulate a rig's closed loop in each fidelity.

The thesis's rig on its own model (eq. 2.66) with the thesis's poles, 1 % of the motor's dead
zone (Figure 6-2 (a)), from alpha = 0.02 rad: with ideal gains, with the circuits as ngspice
measures them (K_sys calibrated to the measured bridge, as on the bench), and with the chain
itself in ngspice in lock step with the plant.

    python examples/cosim_fidelities.py [T_END_S]
"""
import sys

from pendulab.cosim import LoopConfig, calibrated_params, simulate
from pendulab.cosim.loop.measured import measured_characteristics
from pendulab.cosim.plant import THESIS_RIG


def main(t_end_s=4.0):
    t_end_s = float(t_end_s)
    chars = measured_characteristics()                 # every circuit of the chain, in ngspice
    rig = calibrated_params(THESIS_RIG, chars)
    results = {}
    for fidelity in ("ideal", "measured", "spice"):
        config = LoopConfig(fidelity=fidelity, t_end_s=t_end_s, characteristics=chars,
                            params=THESIS_RIG if fidelity == "ideal" else rig)
        results[fidelity] = r = simulate(config)
        print(f"{fidelity:<9} {r}")
    return results


if __name__ == "__main__":
    main(*sys.argv[1:])
