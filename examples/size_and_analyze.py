"""User story 2: size a differentiator for a lab's own targets, then measure it in ngspice.

The lab wants K_d = 0.02 s with w1 = 50 rad/s and w2 = 200 rad/s from E96 resistors and E12
capacitors; the sizer picks the parts, and ngspice measures what the circuit built from them does.

    python examples/size_and_analyze.py
"""
from pendulab.analysis.characteristics import measure
from pendulab.circuits import Differentiator
from pendulab.circuits.sizing import size_differentiator

TARGETS = {"kd_s": 0.02, "w1_rad_s": 50.0, "w2_rad_s": 200.0}


def main():
    sizing = size_differentiator(**TARGETS, r_series="E96", c_series="E12")
    print(sizing.text())
    design = Differentiator(**{k: sizing.parts[k] for k in ("R1", "C1", "R2", "C2")})
    measured = measure("differentiator", design)
    for key, target in TARGETS.items():
        got = measured[key]
        print(f"{key:<10} target {target:<8g} measured {got:<10.5g} error {100 * (got / target - 1):+.2f} %")
    return sizing, measured


if __name__ == "__main__":
    main()
