"""``pendulab analyze`` and ``pendulab bode``: measured characteristics and Bode plots."""
from __future__ import annotations

import math
from pathlib import Path

__all__ = ["register", "comparison_table"]


def register(sub):
    p = sub.add_parser("analyze", help="measure each circuit's transfer characteristic in ngspice",
                       description="Run each circuit's analyses in ngspice, extract its transfer "
                                   "characteristic and judge it against its own targets: the config's target "
                                   "keys, or the design's own figures (the thesis's beside, for its designs).")
    p.add_argument("circuits", nargs="*", metavar="CIRCUIT",
                   help="bridge, differentiator, summer, range_limit, deadzone, position_controller "
                        "(default: all)")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--out", metavar="DIR", help="also write <circuit>.json, analysis.json and plots to DIR")
    p.add_argument("--config", metavar="FILE", default=None, help="a lab's rig configuration (TOML)")
    p.add_argument("--strict", action="store_true",
                   help="exit status 1, naming each circuit, if any figure misses its target beyond its tolerance")
    p.add_argument("--opamp", metavar="PART", default=None,
                   help="every op-amp this part: ua741 (the default, the datasheet 741), ua741_worst, tl081, op07, "
                        "or ideal / ua741_ideal (no DC errors)")
    p.set_defaults(func=run_analyze)

    b = sub.add_parser("bode", help="Bode plot of a circuit's simulated response beside its ideal one",
                       description="Regenerate Figure A-6 (or the Bode plot of any circuit with an AC "
                                   "analysis) as PNG and SVG.")
    b.add_argument("circuit", metavar="CIRCUIT", help="differentiator, summer or position_controller")
    b.add_argument("--out", metavar="FILE", help="output file stem (default out/bode_<circuit>)")
    b.add_argument("--config", metavar="FILE", default=None, help="a lab's rig configuration (TOML)")
    b.set_defaults(func=run_bode, out_kind="stem")


def _num(v, unit=""):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    return f"{v:.5g}{(' ' + unit) if unit else ''}"


def _error(c) -> str:
    if not math.isfinite(c.measured):
        return "—"
    if c.tolerance_kind == "rel" and c.target:
        return f"{c.error_pct:+.3f} %"
    return f"{c.error:+.3g}"


def comparison_table(results: dict) -> str:
    """Target, measured value, error and verdict, one row a figure; the thesis's figure beside
    where the design is the thesis's own."""
    head = f"{'circuit':<20} {'quantity':<22} {'target':>11} {'measured':>11} {'error':>10} " \
           f"{'tol':>7}  ok   {'unit':<6} {'thesis':>9}  target from"
    lines = [head, "-" * len(head)]
    for name, ch in results.items():
        for c in ch.comparisons:
            tol = f"{c.tolerance * 100:g}%" if c.tolerance_kind == "rel" else f"±{c.tolerance:g}"
            lines.append(f"{name:<20} {c.quantity:<22} {_num(c.target):>11} {_num(c.measured):>11} "
                         f"{_error(c):>10} {tol:>7}  {'yes' if c.ok else 'NO ':<3}  {c.unit:<6} "
                         f"{_num(c.thesis):>9}  {c.source}")
    return "\n".join(lines)


def misses(results: dict) -> list[str]:
    """One phrase per circuit that misses a target by more than its tolerance."""
    out = []
    for name, ch in results.items():
        bad = [c for c in ch.comparisons if not c.ok]
        if bad:
            what = "; ".join(f"{c.quantity} {_num(c.measured, c.unit)} against {_num(c.target, c.unit)} "
                             f"({_error(c)}, tolerance "
                             f"{f'{c.tolerance * 100:g} %' if c.tolerance_kind == 'rel' else f'±{c.tolerance:g} {c.unit}'})"
                             for c in bad)
            out.append(f"{name} misses {what}")
    return out


def _config(args):
    if getattr(args, "config", None) is None:
        return None
    from pendulab.cosim.config import read_config

    return read_config(args.config)


def _designs(args, config=None):
    """The circuits of ``--config`` (None: the thesis's), with ``--opamp``'s part in every one."""
    part = getattr(args, "opamp", None)
    config = config if config is not None else _config(args)
    if config is None and part is None:
        return None
    from pendulab.circuits.catalog import CIRCUITS, default_design

    designs = config.circuit_designs() if config is not None else {}
    if part is not None:
        from pendulab.circuits.opamps import opamp_from_name

        op = opamp_from_name(part)
        designs = {n: (designs.get(n) or default_design(n)).replace(opamp=op) for n in CIRCUITS}
    return designs


def dc_error_lines(results: dict) -> list[str]:
    """Each block's measured DC error (output offset, switching point), where it has one."""
    keys = (("bridge", "offset_v", "output offset at beta = 0"),
            ("differentiator", "offset_v", "output offset at rest"),
            ("summer", "offset_v", "output offset, inputs at 0 V"),
            ("deadzone", "switch_v", "comparator switching point"))
    return [f"{name:<20} {label:<32} {results[name].figures[key] * 1e3:+9.3f} mV"
            for name, key, label in keys if name in results and key in results[name].figures]


def run_analyze(args) -> int:
    import sys

    from pendulab.analysis.jsonio import dumps, write_json
    from pendulab.cosim.config import THESIS_CONFIG
    from pendulab.analysis.characteristics import MEASURES, analyze_to_dict, measure_all
    from pendulab.progress import progress_bar

    config = _config(args) or THESIS_CONFIG
    names = list(args.circuits) or list(MEASURES)
    for n in names:
        if n not in MEASURES:
            raise ValueError(f"unknown circuit {n!r}; known circuits: {', '.join(MEASURES)}")
    designs = _designs(args, config) or config.circuit_designs()   # a bad --opamp is refused here, before work
    with progress_bar(len(names), "analyze", args) as bar:
        results = measure_all(names, designs=designs,
                              targets=config.circuit_targets(),
                              progress=lambda name: bar.update(name))
    payload = analyze_to_dict(results)
    payload["config"] = "thesis" if config.source == "<thesis>" else config.source
    if args.out:
        out = Path(args.out)
        from pendulab.analysis.figures import plot_characteristic, save_figure

        write_json(out / "analysis.json", payload)
        for name, ch in results.items():
            write_json(out / f"{name}.json", ch.to_dict(curves=True))
            fig = plot_characteristic(ch)
            save_figure(fig, out / f"{name}_characteristic")
            import matplotlib.pyplot as plt

            plt.close(fig)
    if args.json:
        print(dumps(payload))
    else:
        print(f"analyze: the circuits of {config.source if config.source != '<thesis>' else 'the thesis rig'}, "
              "each against its own targets")
        print(comparison_table(results))
        lines = dc_error_lines(results)
        if lines:
            print("\nDC errors (the op-amps' offsets and bias currents; zero with error-free models):")
            print("\n".join(lines))
        if args.out:
            print(f"\nwrote {Path(args.out) / 'analysis.json'} and one JSON file and plot per circuit")
    if getattr(args, "strict", False):
        bad = misses(results)
        if bad:
            print("pendulab: analyze --strict: " + " | ".join(bad), file=sys.stderr)
            return 1
    return 0


def run_bode(args) -> int:
    from pendulab.analysis.bode import bode
    from pendulab.analysis.figures import bode_plot, save_figure

    designs = _designs(args)
    data = bode(args.circuit, designs.get(args.circuit) if designs else None)
    fig = bode_plot(data)
    paths = save_figure(fig, Path(args.out) if args.out else Path("out") / f"bode_{args.circuit}")
    import matplotlib.pyplot as plt

    plt.close(fig)
    for p in paths:
        print(f"wrote {p}")
    return 0
