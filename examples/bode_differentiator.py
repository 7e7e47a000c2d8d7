"""User story 1: regenerate the differentiator's Bode plot (Figure A-6) from the Python API.

Simulates the thesis's differentiator (Appendix A.4) in ngspice, fits K_d, w1 and w2 to the
simulated response and saves the plot beside the ideal eq. (A.3).

    python examples/bode_differentiator.py [OUT_STEM]
"""
import sys
from pathlib import Path

from pendulab.analysis.bode import bode
from pendulab.analysis.characteristics import fit_differentiator
from pendulab.circuits import Differentiator
from pendulab.analysis.figures import save_figure


def main(out_stem="out/examples/bode_differentiator"):
    design = Differentiator.from_targets()            # the thesis's targets, E96/E12 parts
    data = bode("differentiator", design)              # an ngspice AC analysis
    kd, w1, w2 = fit_differentiator(data.freq_hz, data.h_sim)
    fit = {"kd_s": kd, "w1_rad_s": w1, "w2_rad_s": w2}
    print(f"parts: {design.parts()}")
    print(f"fitted: K_d = {kd:.5g} s, w1 = {w1:.4g} rad/s, w2 = {w2:.4g} rad/s")
    fig = data.plot()
    paths = save_figure(fig, Path(out_stem))
    print("wrote " + ", ".join(map(str, paths)))
    return fit, paths


if __name__ == "__main__":
    main(*sys.argv[1:])
