"""``pendulab config show`` and ``pendulab montecarlo``: the rig configuration and the tolerance analysis.

``--tolerance`` takes ``R=1%``, ``C=5%``, ``pot=10%`` (or fractions, ``R=0.01``) and
``dist=uniform|normal``; what is not given comes from the configuration's ``[tolerances]``.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

from pendulab.cosim.config import add_config_argument, load_config

__all__ = ["register", "run_config_show", "run_config_check", "run_montecarlo_command"]


def register(subparsers) -> None:
    p = subparsers.add_parser("config", help="the rig configuration: 'config show' prints it as TOML, "
                                        "'config check' its derived values",
                              description="Print the rig configuration (the thesis's, or --config FILE's) "
                                          "as TOML that reads back to the same configuration.")
    sub = p.add_subparsers(dest="config_command", metavar="ACTION", parser_class=type(p))
    show = sub.add_parser("show", help="print the configuration as TOML")
    add_config_argument(show)
    show.add_argument("--no-comments", action="store_true", help="leave out the comments")
    show.set_defaults(func=run_config_show)
    check = sub.add_parser("check", help="every value the configuration derives, its source, every conflict")
    add_config_argument(check)
    check.add_argument("--json", action="store_true", help="print the check as JSON")
    check.set_defaults(func=run_config_check)
    p.set_defaults(func=run_config_show)  # bare "pendulab config": the thesis's, as "config show"

    m = subparsers.add_parser(
        "montecarlo",
        help="component tolerances -> ngspice -> realised gains, closed-loop poles, stability yield",
        description="Draw every circuit's parts within their tolerances, measure each sample in ngspice, and "
                    "report the realised loop gains, the closed-loop poles on the thesis's and the derived "
                    "model, the stability yield and the alpha amplitude with the dead zone, beside the "
                    "worst-case corners.")
    m.add_argument("--samples", type=int, default=100, metavar="N", help="random samples (default 100)")
    m.add_argument("--seed", type=int, default=0, metavar="S", help="seed (default 0); same seed, same numbers")
    m.add_argument("--tolerance", nargs="+", action="extend", default=[], metavar="KIND=TOL",
                   help="e.g. --tolerance R=1%% C=5%% pot=10%% dist=normal (default: the config's [tolerances])")
    m.add_argument("--workers", type=int, default=min(4, os.cpu_count() or 1), metavar="W",
                   help="ngspice worker threads (default: up to 4, one per core)")
    m.add_argument("--dask", metavar="ADDRESS", help="run on an existing dask.distributed scheduler instead")
    m.add_argument("--no-corners", action="store_true", help="skip the worst-case corners")
    m.add_argument("--trim", action="store_true",
                   help="trim each sample as on the bench: zero the bridge with R8, reset the summer's gain pots")
    m.add_argument("--calibrate", action="store_true",
                   help="K_sys calibrated to the nominal circuits as measured in ngspice, as 'cosim --calibrate' "
                        "(the bridge's loaded slope and the differentiator's K_d): the bench's calibration")
    m.add_argument("--surrogate", choices=("auto", "on", "off"), default="auto",
                   help="predict the random samples' smooth circuits (bridge, differentiator, summer, position "
                        "controller) from a fit of ngspice runs across the tolerance box, the range limit and "
                        "dead zone still measured, and check --check samples on full ngspice; auto (default): "
                        "from 1000 samples; off: every circuit of every sample in ngspice (the reference)")
    m.add_argument("--check", type=int, default=200, metavar="N",
                   help="with the surrogate: random samples run again on full ngspice, every verdict compared "
                        "(default 200)")
    m.add_argument("--json", action="store_true", help="print the result as JSON")
    m.add_argument("--out", metavar="DIR", help="write montecarlo.json, yield.csv and histograms to DIR")
    add_config_argument(m)
    m.set_defaults(func=run_montecarlo_command, out_kind="montecarlo.json")


def run_config_show(args) -> int:
    config = load_config(args)
    sys.stdout.write(config.to_toml(comments=not getattr(args, "no_comments", False)))
    return 0


def run_config_check(args) -> int:
    from pendulab.cosim.config_check import check_config

    check = check_config(load_config(args))
    if args.json:
        from pendulab.analysis.jsonio import dumps

        sys.stdout.write(dumps(check.to_dict()) + "\n")
    else:
        print(check.text())
    return 0


def run_montecarlo_command(args) -> int:
    from pendulab.circuits.atomic import check_output_dir
    from pendulab.circuits.validation import check_int
    from pendulab.cosim.studies.montecarlo.run import MAX_SAMPLES, MAX_SEED, MAX_WORKERS, SURROGATE_FROM
    from pendulab.cosim.studies.montecarlo.samples import check_dask_address
    from pendulab.cosim.studies.montecarlo import parse_tolerances, run_montecarlo
    from pendulab.progress import progress_bar

    check_int("--samples", args.samples, 1, MAX_SAMPLES)
    check_int("--check", args.check, 0, MAX_SAMPLES)
    check_int("--seed", args.seed, 0, MAX_SEED)
    check_int("--workers", args.workers, 1, MAX_WORKERS)
    if args.dask is not None:
        check_dask_address(args.dask)
    if args.out:
        check_output_dir(args.out, marker="montecarlo.json")
    config = load_config(args)
    if args.calibrate:
        from pendulab.cosim.controller.calibrate import calibrated_params
        from pendulab.cosim.loop.measured import load_characteristics

        chars = load_characteristics(None, designs=config.circuit_designs() if config.circuits else None)
        config = config.replace(rig=calibrated_params(config.rig, chars))
    tolerances = parse_tolerances(args.tolerance, config.tolerances)
    with progress_bar(None, "montecarlo", args, unit="sample") as bar:
        def progress(done, total, failed=0):
            bar.to(done, total)
            if failed:
                bar.note(f"{failed} failed")

        result = run_montecarlo(config, samples=args.samples, seed=args.seed, tolerances=tolerances,
                                workers=args.workers, dask=args.dask, corners=not args.no_corners,
                                progress=progress if bar.shown else None, trim=args.trim,
                                surrogate=args.surrogate == "on" or (args.surrogate == "auto"
                                                                      and args.samples >= SURROGATE_FROM),
                                check=args.check)
    differ = (result.surrogate or {}).get("verdicts_differ") or []
    if differ:
        print(f"pendulab: montecarlo: the surrogate's verdicts differed from full ngspice on {len(differ)} of "
              f"{result.surrogate['n_checked']} checked samples (their full measurement kept); the unchecked "
              "samples may differ too: --surrogate off measures every sample", file=sys.stderr)
    for r in result.retries():
        print(f"pendulab: montecarlo: {r['kind']} sample {r['label']} took {r['attempts']} attempts"
              + (f" ({'; '.join(r['causes'])})" if r["causes"] else ""), file=sys.stderr)
    if args.out:
        result.write(Path(args.out))
    if args.json:
        from pendulab.analysis.jsonio import dumps

        sys.stdout.write(dumps(result.to_dict()) + "\n")
    else:
        print(result.text())
        if args.out:
            print(f"\nwrote {Path(args.out) / 'montecarlo.json'}, yield.csv, histograms.png, characteristics.png")
    return 0
