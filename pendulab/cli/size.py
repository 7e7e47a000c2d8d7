"""``pendulab size KIND [targets] [--series E96] [--c-series E12] [--json]``: the sizing calculators.

A thin layer over :mod:`pendulab.circuits.sizing`: each KIND's options map one to one onto its
calculator's keyword arguments, and an option not given takes the thesis's value
(``pendulab.circuits.sizing.THESIS_TARGETS[kind]``). Unknown kinds, unknown series and infeasible targets are ValueErrors, which
the dispatcher turns into one line on stderr and exit status 2.
"""
from __future__ import annotations

import argparse
import sys

from pendulab.circuits import sizing

__all__ = ["register", "run", "KINDS"]


class _OptionError(argparse.ArgumentParser):
    """A per-kind parser whose errors are one ValueError line, not usage text and SystemExit."""

    def error(self, message):
        raise ValueError(f"size {self.prog.split()[-1]}: {message}")


def _common(p, c_series=False):
    p.add_argument("--series", help="resistor series: E12, E24, E48, E96 (default), E192")
    if c_series:
        p.add_argument("--c-series", dest="c_series", help="capacitor series: E6, E12 (default)")
    p.add_argument("--r-range", dest="r_range", nargs=2, type=float, metavar=("LO", "HI"),
                   help="allowed resistor values [ohm]")
    p.add_argument("--json", action="store_true", help="print the sizing as JSON")
    p.add_argument("--toml", action="store_true",
                   help="print the [circuits.<name>] section to paste into a rig configuration")
    p.add_argument("--config", metavar="FILE",
                   help="a lab's rig configuration: its circuits' targets (and, for summer, its design's "
                        "gains -K_sys) replace the thesis's as defaults")


def _diffamp(p):
    p.add_argument("--gain", type=float, help="differential gain R11/R10 [V/V] (9.81)")
    _common(p)
    return sizing.size_diffamp, {"series": "series"}


_AS_BUILT = {"R6": "470", "R7": "470", "R8": "1k pot", "R9": "10.0k", "R10": "10.0k", "R11": "98.1k",
             "R12": "98.1k"}


def _bridge_leg(p, diffamp=True):
    p.add_argument("--beta0-deg", dest="beta0_deg", type=float, help="angle to balance at [deg] (0)")
    p.add_argument("--v-reg", dest="v_reg", type=float, help="regulator voltage [V] (4.94)")
    p.add_argument("--r-pot", dest="r_pot", type=float, help="beta pot resistance [ohm] (10e3, Bourns 6639S)")
    p.add_argument("--travel-deg", dest="travel_deg", type=float, help="pot's electrical travel [deg] (340)")
    names = ("R6", "R7", "R8", "R9", "R10", "R11", "R12") if diffamp else ("R6", "R7", "R8")
    for name in names:
        p.add_argument(f"--{name.lower()}", dest=name, type=float,
                       help=f"{name} [ohm] (the bridge as built: {_AS_BUILT[name]})")


def _bridge(p):
    _bridge_leg(p)
    p.add_argument("--json", action="store_true", help="print the sizing as JSON")
    p.add_argument("--toml", action="store_true",
                   help="print the [circuits.bridge] section to paste into a rig configuration")
    return sizing.size_bridge_balance, {}


def _bridge_slope(p):
    p.add_argument("--slope", dest="slope_v_per_deg", type=float,
                   help="bridge + diff-amp slope [V/deg] (0.1425 = K_bp K_b, Table 4.3)")
    _bridge_leg(p, diffamp=False)
    _common(p)
    return sizing.size_bridge_slope, {"series": "series"}


def _differentiator(p):
    p.add_argument("--kd", dest="kd_s", type=float, help="K_d = R2 C1 [s] (0.0105)")
    p.add_argument("--w1", dest="w1_rad_s", type=float, help="lower break 1/(R1 C1) [rad/s] (95.9)")
    p.add_argument("--w2", dest="w2_rad_s", type=float, help="upper break 1/(R2 C2) [rad/s] (352)")
    p.add_argument("--c-range", dest="c_range", nargs=2, type=float, metavar=("LO", "HI"),
                   help="allowed capacitor values [F]")
    _common(p, c_series=True)
    return sizing.size_differentiator, {"series": "r_series"}


def _summer(p):
    p.add_argument("--gains", type=float, nargs=4, metavar=("G_ALPHA", "G_ALPHADOT", "G_BETA", "G_BETADOT"),
                   help="target gains [V/V], sign included (the thesis's -K_sys)")
    p.add_argument("--rf", type=float, help="feedback resistor [ohm] (100e3)")
    p.add_argument("--pot", type=float, nargs="+", metavar="OHM",
                   help="gain pot(s) [ohm], one for all inputs or four; omit for fixed resistors")
    _common(p)
    return sizing.size_summer, {"series": "series"}


def _deadzone(p):
    p.add_argument("--v-off-pos", dest="v_off_pos", type=float, help="V_off with V_s high [V] (1.20)")
    p.add_argument("--v-off-neg", dest="v_off_neg", type=float, help="V_off with V_s low [V] (-0.80)")
    p.add_argument("--vs-high", dest="vs_high", type=float, help="V_s high [V] (10.5)")
    p.add_argument("--vs-low", dest="vs_low", type=float, help="V_s low [V] (-10.5)")
    p.add_argument("--r-load", dest="r_load", type=float, help="summing input resistor [ohm] (100e3)")
    p.add_argument("--v-pos-rail", dest="v_pos_rail", type=float, help="positive rail [V] (12)")
    p.add_argument("--v-neg-rail", dest="v_neg_rail", type=float, help="negative rail [V] (-12)")
    _common(p)
    return sizing.size_deadzone_divider, {"series": "series"}


def _range_reference(p):
    p.add_argument("--angle-limit-deg", dest="angle_limit_deg", type=float, help="trip angle [deg] (45)")
    p.add_argument("--pot-gain", dest="pot_gain_v_per_rad", type=float, help="pot gain [V/rad] (0.2584)")
    p.add_argument("--amp-gain", dest="amp_gain", type=float, help="amplifier gain [V/V] (10)")
    p.add_argument("--v-supply", dest="v_supply", type=float, help="supply magnitude [V] (12)")
    p.add_argument("--v-out-max", dest="v_out_max", type=float, help="op-amp output swing [V] (10.5)")
    _common(p)
    return sizing.size_range_reference, {"series": "series"}


#: CLI kind -> (THESIS_TARGETS key, option builder)
KINDS = {
    "diffamp": ("diffamp", _diffamp),
    "bridge-balance": ("bridge_balance", _bridge),
    "differentiator": ("differentiator", _differentiator),
    "summer": ("summer", _summer),
    "deadzone": ("deadzone", _deadzone),
    "range-reference": ("range_reference", _range_reference),
    "bridge-slope": ("bridge_slope", _bridge_slope),
}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "size",
        help="size a circuit's parts from targets and a preferred-number series",
        description=__doc__.splitlines()[0],
        epilog="KIND is one of: " + ", ".join(KINDS)
        + ". See 'pendulab size KIND --help' for its options; each defaults to the thesis target.",
    )
    p.add_argument("kind", metavar="KIND", help="what to size: " + ", ".join(KINDS))
    p.add_argument("options", nargs=argparse.REMAINDER, help="the KIND's targets and options")
    p.set_defaults(func=run)


def parse(kind: str, argv, with_toml: bool = False):
    """Parse one KIND's options; return (THESIS_TARGETS key, calculator kwargs, json flag)
    (and, ``with_toml``, the --toml flag last).

    The kwargs are the kind's thesis targets overridden by the options given.
    """
    if kind not in KINDS:
        raise ValueError(f"unknown sizing kind {kind!r}; known: {', '.join(KINDS)}")
    key, build = KINDS[kind]
    parser = _OptionError(prog=f"pendulab size {kind}", description=f"Size the {kind} circuit.")
    _, renames = build(parser)
    # the common options, accepted after the kind too (a sizing has no progress or ngspice output)
    parser.add_argument("--quiet", "-q", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--verbose", "-v", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--progress", action="store_true", help=argparse.SUPPRESS)
    ns = vars(parser.parse_args(list(argv)))
    for name in ("quiet", "verbose", "progress"):
        ns.pop(name)
    as_json = ns.pop("json")
    as_toml = ns.pop("toml", False)
    config_path = ns.pop("config", None)
    kwargs = dict(sizing.THESIS_TARGETS[key])
    if config_path is not None:
        kwargs.update(_config_targets(key, config_path))
    kwargs.update({renames.get(k, k): v for k, v in ns.items() if v is not None})
    for name in ("r_range", "c_range", "gains"):
        if name in kwargs:
            kwargs[name] = tuple(kwargs[name])
    if "pot" in kwargs:
        pots = kwargs["pot"]
        if len(pots) not in (1, 4):
            raise ValueError(f"--pot takes one pot resistance or four, got {len(pots)}")
        kwargs["pot"] = pots[0] if len(pots) == 1 else tuple(pots)
    if as_json and as_toml:
        raise ValueError("size: give --json or --toml, not both")
    return (key, kwargs, as_json, as_toml) if with_toml else (key, kwargs, as_json)


#: sizing kind -> (circuit in the config, {config target key: calculator keyword})
_CONFIG_TARGETS = {
    "diffamp": ("bridge", {"gain": "gain"}),
    "bridge_balance": ("bridge", {"beta0_deg": "beta0_deg"}),
    "bridge_slope": ("bridge", {"slope_v_per_deg": "slope_v_per_deg", "beta0_deg": "beta0_deg"}),
    "differentiator": ("differentiator", {"kd_s": "kd_s", "w1_rad_s": "w1_rad_s", "w2_rad_s": "w2_rad_s"}),
    "summer": ("summer", {"rf": "rf"}),
    "deadzone": ("deadzone", {}),
    "range_reference": ("range_limit", {"angle_limit_deg": "angle_limit_deg",
                                        "pot_gain_v_per_rad": "pot_gain_v_per_rad", "amp_gain": "amp_gain"}),
}


def _config_targets(key: str, path) -> dict:
    """The calculator defaults a rig configuration implies."""
    from pendulab.cosim.config import read_config

    config = read_config(path)
    circuit, names = _CONFIG_TARGETS[key]
    table = config.circuits.get(circuit, {})
    out = {kw: table[name] for name, kw in names.items() if name in table}
    if key == "summer":
        out["gains"] = tuple(-k for k in config.design.kz_sys)
    if key == "deadzone":
        # the config gives the output offsets; the divider is sized for ten times them (x10 stage)
        if "offset_pos_v" in table:
            out["v_off_pos"] = 10 * table["offset_pos_v"]
        if "offset_neg_v" in table:
            out["v_off_neg"] = 10 * table["offset_neg_v"]
    return out


def run(args) -> int:
    key, kwargs, as_json, as_toml = parse(args.kind, args.options, with_toml=True)
    result = sizing.CALCULATORS[key](**kwargs)
    if as_toml:
        from pendulab.circuits.sizing.toml import sizing_section

        sys.stdout.write(sizing_section(result, kwargs))
        return 0
    if as_json:
        from pendulab.analysis.jsonio import dumps

        sys.stdout.write(dumps(result.to_dict()) + "\n")
    else:
        from pendulab.circuits.sizing.toml import config_rows

        print(result.text())
        # what --toml writes, in the configuration's own keys and units (the dead zone's are a tenth
        # of the divider's V_off: the compensator's x10 stage)
        table, targets, parts = config_rows(result, kwargs)
        print(f"\n--toml writes [circuits.{table}]: " + ", ".join(f"{k} = {v:.6g}" if isinstance(v, float) else
                                                             f"{k} = {v}" for k, v in targets.items()))
    return 0
