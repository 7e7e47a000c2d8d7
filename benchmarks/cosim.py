"""Benchmark of the closed loop (issue 5): a plain script, not a test. Prints figures; asserts nothing.

    .venv/bin/python benchmarks/cosim.py [--characteristics FILE] [--repeat N]

The case: 10 s, the derived nonlinear plant with K placed on it at the thesis's poles
(-2 +/- 1.5j, -10, -10), dead zone 1 % of T_f, alpha0 = 0.02 rad. It is run

* by :func:`pendulab.cosim.loop.simulate` in each fidelity (``spice`` only if :mod:`pendulab.cosim.loop.lockstep` runs),
  ``ideal`` and ``measured`` with the default integrator (etd2) and again with ``rk4``,
* through python-control's ``input_output_response`` (the same loop as an ``nlsys``),
* through scipy's ``solve_ivp``,

checks that the ideal loop and the two references agree (alpha amplitude over the second half
within 1 %), prints the speed ratios against python-control, and times a batch of 1000 variants
(dead-zone fractions 0-10 %) of the linear thesis model and of the derived plant. Targets:
ideal and measured >= 30x faster than python-control, batch of 1000 < 2 s, spice >= 2x real time.
The measured and spice runs use K_sys calibrated to the measured bridge and differentiator
(:func:`pendulab.cosim.controller.calibrate.calibrated_params`). Compilation (the plant's sympy derivation, once per
process) and the ngspice measurement of the characteristics are done before timing.
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pendulab.cosim.loop import LoopConfig, make_design, simulate, simulate_batch  # noqa: E402
from pendulab.cosim.plant.derived import DerivedPlant  # noqa: E402


def machine() -> str:
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (f"{cpu or platform.machine()}, {os.cpu_count()} CPUs, {platform.system()} {platform.release()}, "
            f"Python {platform.python_version()}, numpy {np.__version__}")


def best_of(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def amplitude(t, alpha):
    t, alpha = np.asarray(t), np.asarray(alpha)
    return float(np.degrees(np.max(np.abs(alpha[t >= 0.5 * t[-1]]))))


def reference_loop(config):
    """u = -K x through the dead zone on the derived plant, as a plain rhs (for the references)."""
    d = make_design(config)
    K = d.K
    th = config.deadzone_fraction * config.params.Tf
    plant = DerivedPlant(config.params)

    def rhs(t, x, *_):
        T = -float(K @ x)
        Tn = T - th if T > th else (T + th if T < -th else 0.0)
        return plant.rhs(np.asarray(x, float), Tn)

    return rhs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--characteristics", help="JSON of 'pendulab analyze --json' (default: measure now)")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)

    import control as ct
    from scipy.integrate import solve_ivp

    case = LoopConfig(model="derived", friction="deadzone", deadzone_fraction=0.01, x0=(0.02, 0, 0, 0),
                      t_end_s=10.0)
    print(f"machine: {machine()}")
    print("case: 10 s, derived plant, K on it at the thesis's poles, dead zone 1 % T_f, alpha0 = 0.02 rad")
    simulate(case.replace(t_end_s=0.1))  # compile the plant once

    rows = []
    t_ideal, r_ideal = best_of(lambda: simulate(case), args.repeat)
    a_ideal = r_ideal.summary()["alpha_amplitude_deg"]
    rows.append(("ideal (pendulab.cosim.loop)", t_ideal, a_ideal, f"{r_ideal.summary()['integrator']} {r_ideal.dt_s * 1e3:g} ms"))
    rk4 = case.replace(integrator="rk4")
    t_ideal_rk4, r_ideal_rk4 = best_of(lambda: simulate(rk4), args.repeat)
    rows.append(("ideal, integrator rk4", t_ideal_rk4, r_ideal_rk4.summary()["alpha_amplitude_deg"],
                 f"rk4 {r_ideal_rk4.dt_s * 1e3:g} ms"))

    chars = args.characteristics
    if chars is None:
        from pendulab.cosim.loop.measured import measured_characteristics

        t0 = time.perf_counter()
        chars = measured_characteristics()
        print(f"(measured the chain's characteristics in ngspice: {time.perf_counter() - t0:.2f} s, not timed)")
    from pendulab.analysis.jsonio import read_json
    from pendulab.cosim.controller.calibrate import calibrated_params

    # K_sys calibrated to the measured bridge and differentiator, as the lock-step chain is built
    ch_dict = read_json(chars) if isinstance(chars, (str, Path)) else chars
    calibrated = calibrated_params(case.params, ch_dict)
    mcase = case.replace(fidelity="measured", characteristics=chars, params=calibrated)
    simulate(mcase.replace(t_end_s=0.1))
    t_meas, r_meas = best_of(lambda: simulate(mcase), args.repeat)
    a_meas = r_meas.summary()["alpha_amplitude_deg"]
    rows.append(("measured (pendulab.cosim.loop)", t_meas, a_meas,
                 f"{r_meas.summary()['integrator']} {r_meas.dt_s * 1e3:g} ms"
                 + (f", fell: {r_meas.fell_reason}" if r_meas.fell else "")))
    mrk4 = mcase.replace(integrator="rk4")
    t_meas_rk4, r_meas_rk4 = best_of(lambda: simulate(mrk4), args.repeat)
    a_meas_rk4 = r_meas_rk4.summary()["alpha_amplitude_deg"]
    rows.append(("measured, integrator rk4", t_meas_rk4, a_meas_rk4, f"rk4 {r_meas_rk4.dt_s * 1e3:g} ms"))

    t_spice = None
    try:
        import pendulab.cosim.loop.lockstep  # noqa: F401
        t0 = time.perf_counter()
        r_sp = simulate(mcase.replace(fidelity="spice"))
        t_spice = time.perf_counter() - t0
        rows.append(("spice (pendulab.cosim.loop.lockstep)", t_spice, r_sp.summary()["alpha_amplitude_deg"], ""))
    except ImportError as exc:
        print(f"spice: pendulab.cosim.loop.lockstep not importable ({exc})")
    except RuntimeError as exc:
        print(f"spice: not run ({str(exc).splitlines()[0]})")

    rhs = reference_loop(case)
    t_eval = np.arange(0, 10.0 + 1e-9, 1e-3)
    sys_ = ct.nlsys(lambda t, x, u, params: rhs(t, x), None, states=4, inputs=0, outputs=4, name="loop")
    t_pc, resp = best_of(lambda: ct.input_output_response(
        sys_, t_eval, 0, X0=list(case.x0), solve_ivp_kwargs={"rtol": 1e-6, "atol": 1e-9}), max(1, args.repeat // 2))
    a_pc = amplitude(resp.time, resp.states[0])
    rows.append(("python-control input_output_response", t_pc, a_pc, "RK45 rtol 1e-6"))
    t_ivp, sol = best_of(lambda: solve_ivp(rhs, (0, 10.0), list(case.x0), t_eval=t_eval, rtol=1e-6, atol=1e-9),
                         max(1, args.repeat // 2))
    a_ivp = amplitude(sol.t, sol.y[0])
    rows.append(("scipy solve_ivp", t_ivp, a_ivp, "RK45 rtol 1e-6"))

    print(f"\n{'run':<40} {'time [s]':>10} {'alpha amp [deg]':>16}  note")
    for name, tt, amp, note in rows:
        print(f"{name:<40} {tt:>10.4f} {amp:>16.5f}  {note}")

    print("\nagreement of the ideal loop (alpha amplitude, target within 1 %):")
    for name, ref in (("python-control", a_pc), ("solve_ivp", a_ivp)):
        err = 100 * (a_ideal - ref) / ref
        print(f"  ideal vs {name:<15} {err:+.4f} %   {'met' if abs(err) <= 1 else 'NOT met'}")

    err = 100 * (a_meas - a_meas_rk4) / a_meas_rk4
    print(f"  measured (default) vs measured (rk4) {err:+.4f} %")

    print("\nspeed (python-control's time over ours, target >= 30x for the defaults):")
    for name, tt in (("ideal", t_ideal), ("measured", t_meas)):
        ratio = t_pc / tt
        print(f"  {name:<9} {ratio:8.1f}x   {'met' if ratio >= 30 else 'NOT met'}")
    for name, tt in (("ideal, rk4", t_ideal_rk4), ("measured, rk4", t_meas_rk4)):
        print(f"  {name:<14} {t_pc / tt:5.1f}x")
    print(f"  solve_ivp over ideal: {t_ivp / t_ideal:.1f}x")
    if t_spice is not None:
        rt = 10.0 / t_spice
        print(f"  spice: {rt:.2f}x real time (target >= 2x)   {'met' if rt >= 2 else 'NOT met'}")

    print("\nbatch of 1000 variants x 10 s (dead zone 0-10 % of T_f), target < 2 s:")
    fr = np.linspace(0.0, 0.1, 1000)
    for label, base in (("ideal, thesis model", LoopConfig(t_end_s=10.0)),
                        ("ideal, derived plant", case)):
        simulate_batch(base.replace(t_end_s=0.1), deadzone_fraction=fr[:2])
        tb, b = best_of(lambda base=base: simulate_batch(base, deadzone_fraction=fr), 2)
        print(f"  {label:<22} {tb:7.3f} s  (step {b.dt_s * 1e3:g} ms, {int(b.fell.sum())} fell)   "
              f"{'met' if tb < 2 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
