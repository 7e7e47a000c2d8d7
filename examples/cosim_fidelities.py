"""User story 3: co-simulate a rig's closed loop in each fidelity.

The thesis's rig on its own model (eq. 2.66) with the thesis's poles, 1 % of the motor's dead
zone (Figure 6-2 (a)), from alpha = 0.02 rad: with ideal gains, with the circuits as ngspice
measures them (K_sys calibrated to the measured bridge, as on the bench), and with the chain
itself in ngspice in lock step with the plant. The chain is built with the error-free 741
(``ua741_ideal``), as the thesis's study assumed: with datasheet 741s (pendulab's default) the
untrimmed offsets move the rest point by tens of degrees and the loop falls until the chain is
trimmed (``pendulab trim``, docs/trim.md).

    python examples/cosim_fidelities.py [T_END_S]
"""
import sys

from pendulab.circuits.catalog import designs_with_opamp
from pendulab.cosim import LoopConfig, calibrated_params, simulate
from pendulab.cosim.loop.measured import measured_characteristics
from pendulab.cosim.plant import THESIS_RIG


def main(t_end_s=4.0):
    t_end_s = float(t_end_s)
    designs = designs_with_opamp("ua741_ideal")        # the thesis's circuits, offset-free 741s
    chars = measured_characteristics(designs)          # every circuit of the chain, in ngspice
    rig = calibrated_params(THESIS_RIG, chars)
    results = {}
    for fidelity in ("ideal", "measured", "spice"):
        config = LoopConfig(fidelity=fidelity, t_end_s=t_end_s, characteristics=chars,
                            circuits=None if fidelity == "ideal" else designs,
                            params=THESIS_RIG if fidelity == "ideal" else rig)
        results[fidelity] = r = simulate(config)
        print(f"{fidelity:<9} {r}")
    return results


if __name__ == "__main__":
    main(*sys.argv[1:])
