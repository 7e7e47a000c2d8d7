"""The plan of a set of runs: every figure the compiled loop needs, as floats where the runs
agree and per-variant arrays where they differ (:func:`_plan`), packed into the arrays the
kernel takes (:func:`_pack`)."""
from __future__ import annotations

from typing import Any, NamedTuple, Sequence

import numpy as np

from pendulab.cosim.plant.derived import PARAM_NAMES, plant_coefficients
from pendulab.cosim.plant.motor import DEADZONE_V_NEG, DEADZONE_V_POS
from pendulab.cosim.plant.thesis_model import thesis_linear_model

from pendulab.cosim.loop.loopconfig import LoopConfig
from pendulab.cosim.loop.blocks import auto_step, make_chain, make_design, make_friction
from pendulab.cosim.loop import stage as st

__all__: list = []


def _collapse(values):
    """A float if all variants agree, else an array of shape (n,)."""
    arr = np.asarray(values, dtype=float)
    if arr.size == 1 or np.all(arr == arr.flat[0]):
        return float(arr.flat[0])
    return arr


_SHARED = ("fidelity", "model", "friction", "t_end_s", "compensator", "beta_dot_as_wired", "design_model", "integrator")


def batch_key(configs: Sequence[LoopConfig]) -> tuple:
    """What ``configs`` (runs of one job) must share with another job's for the two to run in one
    batch with each run computed as in a batch of its own: the fields a batch shares, the scheme,
    the step (given or chosen), and whether the loop carries the integrator's state (a batch with
    it integrates the state for every run)."""
    c0 = configs[0]
    return (tuple(getattr(c0, n) for n in _SHARED), c0.scheme, c0.dt_s,
            any(c.integral_gain != 0 for c in configs),
            c0.dt_s if c0.dt_s is not None else auto_step(configs))


def _servo(params, col) -> dict:
    """The servo amplifier and motor of each variant: K_a K_m (Table 4.1), and the amplifier's limits
    (RigParams.torque_bounds): the current's K_m I_max, the compliance's K_m V_max / R_a and the back
    EMF's K_m^2 / R_a per rad/s."""
    return {"KaKm": col([p.Ka * p.Km for p in params]), "tmax": col([p.Km * p.I_max for p in params]),
            "tvc": col([p.Km * p.V_max / p.R_a for p in params]), "kw": col([p.Km * p.Km / p.R_a for p in params])}


def _plan(configs: Sequence[LoopConfig], scalar: bool = False, h: float | None = None):
    """Everything the kernel needs, floats (or per-variant arrays where the variants differ).

    ``scalar``: one run (its figures as floats); the packing into arrays (:func:`_pack`) is the
    same either way."""
    c0 = configs[0]
    _check_shared(configs)
    if h is None:  # (a chunk of a batch gets the whole batch's step)
        h = c0.dt_s if c0.dt_s is not None else auto_step(configs)
    col = (lambda v: float(v[0])) if scalar else _collapse
    P: dict[str, Any] = {"h": h, "n": len(configs)}
    designs = [make_design(c) for c in configs]
    _plan_gains(P, configs, col, designs)
    _plan_plant(P, configs, col)
    _plan_friction(P, configs, col, scalar)
    # noise
    P["noise"] = any(any(c.noise_std) for c in configs)
    P["noise_std"] = np.array([c.noise_std for c in configs])
    P["seeds"] = [c.seed for c in configs]
    _plan_chain(P, configs, col, designs)
    P["int"] = _integral_plan(configs, col, P, designs) if any(c.integral_gain != 0 for c in configs) else None
    return P


def _check_shared(configs):
    """A ValueError unless the runs share the fields a batch shares (:data:`_SHARED`) and the step."""
    for name in _SHARED:
        vals = {getattr(c, name) for c in configs}
        if len(vals) > 1:
            raise ValueError(f"a batch's runs must share {name}, got {sorted(map(str, vals))}")
    dts = {c.dt_s for c in configs}
    if len(dts) > 1:
        raise ValueError(f"a batch's runs must share dt_s, got {sorted(map(str, dts))}")


def _plan_gains(P, configs, col, designs):
    """The servo's and sensors' gains, the sensors' gain errors, K, the reference and the dither."""
    params = [c.params for c in configs]
    P.update(_servo(params, col))
    P["Kp"] = col([p.Kp for p in params])
    P["Kt"] = col([p.Kt for p in params])
    P["kpe"] = col([1 + c.pot_gain_error for c in configs])
    P["kte"] = col([1 + c.tach_gain_error for c in configs])
    P["kbe"] = col([1 + c.beta_pot_gain_error for c in configs])
    K = np.array([d.K for d in designs])
    for i in range(4):
        P[f"K{i}"] = col(K[:, i])
    refs = [c.alpha_ref for c in configs]
    if all(r is None for r in refs):
        P["ref"] = None
    else:
        P["ref"] = (col([0.0 if r is None else r.amplitude_rad for r in refs]),
                    col([1.0 if r is None else r.period_s for r in refs]))
    dith = [c.dither for c in configs]
    if all(d is None for d in dith):
        P["dither"] = None
    else:  # a run without dither in a dithered batch: zero amplitude
        P["dither"] = (col([0.0 if d is None else d[0] for d in dith]),
                       col([1.0 if d is None else 1.0 / d[1] for d in dith]))


def _plan_plant(P, configs, col):
    """The plant: the thesis's linear model's rows, or the derived plant's coefficients."""
    params = [c.params for c in configs]
    if configs[0].model == "thesis":
        # one model per distinct rig (a batch's variants mostly share it)
        distinct = {p: thesis_linear_model(p) for p in dict.fromkeys(params)}
        if len(distinct) == 1:
            (m0,) = distinct.values()
            A, B = np.asarray(m0.A, float)[None], np.asarray(m0.B, float)[None]
        else:
            A = np.array([distinct[p].A for p in params])
            B = np.array([distinct[p].B for p in params])
        P["lin"] = {f"A{i}{j}": col(A[:, i, j]) for i in (1, 3) for j in range(4)}
        P["lin"].update({"B1": col(B[:, 1]), "B3": col(B[:, 3])})
        P["accel"] = None
    else:
        P["accel"] = dict(zip(PARAM_NAMES, (col(v) for v in plant_coefficients(params))))
        P["lin"] = None


def _plan_friction(P, configs, col, scalar):
    """The friction's figures: a dead zone's thresholds or Coulomb friction's levels."""
    c0 = configs[0]
    fr = _frictions(configs, scalar)
    P["friction"] = c0.friction
    if c0.friction == "deadzone":
        if isinstance(fr, _Thresholds):
            P["thp"], P["thn"] = col(fr.thp), col(fr.thn)
        else:
            P["thp"] = col([f.threshold_pos for f in fr])
            P["thn"] = col([f.threshold_neg for f in fr])
    elif c0.friction == "coulomb":
        for k in ("kinetic_pos", "kinetic_neg", "static_pos", "static_neg", "velocity_band", "settle_time"):
            P[k] = col([getattr(f, k) for f in fr])


def _plan_chain(P, configs, col, designs):
    """The chain: the measured one's gains, maps, corners, trips, rails and offsets, or the ideal
    one's servo offset."""
    c0 = configs[0]
    P["fidelity"] = c0.fidelity
    P["compensator"] = c0.compensator
    if c0.fidelity != "measured":
        P["chain"] = None
        P["chains"] = None
        offs = [c.servo_offset_v for c in configs]
        P["servo_offset"] = col(offs) if any(offs) else None
        return
    # one chain per characteristics source (make_chain caches them), its figures per variant
    chains = _chains(configs)
    g = np.array([ch.servo_gains(d.kz_sys, c0.beta_dot_as_wired) for ch, d in zip(chains, designs)])
    for i in range(4):
        P[f"g{i}"] = col(g[:, i])
    P["chain"] = chains[0]
    P["chains"] = chains
    P["bridge_map"] = ([ch.bridge_beta_deg for ch in chains], [ch.bridge_v for ch in chains])
    if c0.compensator:
        # the compensator's map in two branches either side of each chain's switching point
        branches = [ch.deadzone_branches() for ch in chains]
        P["deadzone_switch"] = col([br[0] for br in branches])
        P["deadzone_left"] = ([br[1][0] for br in branches], [br[1][1] for br in branches])
        P["deadzone_right"] = ([br[2][0] for br in branches], [br[2][1] for br in branches])
    w1 = np.array([ch.w1_rad_s for ch in chains])
    w2 = np.array([ch.w2_rad_s for ch in chains])
    kd = np.array([ch.kd_s for ch in chains])
    P["w1w2"], P["w1pw2"] = col(w1 * w2), col(w1 + w2)
    P["gd"] = col(-kd * w1 * w2)
    P["trip_pos_v"] = col([ch.trip_pos_v for ch in chains])
    P["trip_neg_v"] = col([ch.trip_neg_v for ch in chains])
    P["enabled"] = col([ch.enabled_gain for ch in chains])
    P["rail"] = col([ch.rail_v for ch in chains])
    P["doff"] = col([ch.diff_offset_v for ch in chains])
    P["soff"] = col([ch.summer_offset_v + c.servo_offset_v for ch, c in zip(chains, configs)])


def _integral_plan(configs, col, P, designs):
    """The integrator on alpha: k_I and the leak of the config's integrator circuit (ideal), or the
    op-amp integrator's figures (measured)."""
    out = {"kI": col([c.integral_gain for c in configs])}
    if P["fidelity"] != "measured":
        from pendulab.cosim.loop.blocks import ideal_integrator_leak

        out["wl"] = col([ideal_integrator_leak(c) for c in configs])
        return out
    from pendulab.cosim.loop.blocks import integrator_figures

    figs = [integrator_figures(c) for c in configs]
    for k in ("ki", "wl", "e_in", "vos", "rail"):
        out[k] = col([f[k] for f in figs])
    # the summer's fifth gain realises k_I against the integrator's nominal 1/(R1 C1)
    out["g"] = col([c.integral_gain / (c.params.Ka * c.params.Km * c.params.Kp * f["ki"])
                    for c, f in zip(configs, figs)])
    return out


def _frictions(configs, scalar):
    """The friction model of each config: one per distinct setting, or for a dead zone shared by
    rig and form, one model over the array of fractions (its thresholds per variant)."""
    c0 = configs[0]
    if not scalar and c0.friction == "deadzone" and len({(c.params, c.asymmetric_deadzone) for c in configs}) == 1:
        from pendulab.cosim.plant.motor import friction_model

        fractions = np.array([c.deadzone_fraction for c in configs])
        f = friction_model("deadzone", fractions, c0.params, asymmetric=c0.asymmetric_deadzone)
        n = len(configs)
        thp = np.broadcast_to(np.asarray(f.threshold_pos, dtype=float), (n,))
        thn = np.broadcast_to(np.asarray(f.threshold_neg, dtype=float), (n,))
        return _Thresholds(thp, thn)
    seen: dict = {}
    out = []
    for c in configs:
        key = (c.friction, c.deadzone_fraction, c.params, c.asymmetric_deadzone, c.dt_s, c.scheme)
        if key not in seen:
            seen[key] = make_friction(c)
        out.append(seen[key])
    return out


class _Thresholds(list):
    """A dead zone's per-variant thresholds, as a sequence of objects with them."""

    def __init__(self, thp, thn):
        super().__init__()
        self.thp, self.thn = thp, thn


def _chains(configs):
    """The measured chain of each config, built once per characteristics source."""
    from pendulab.cosim.loop.measured import MeasuredChain

    by_source: dict = {}
    out = []
    for c in configs:
        src = c.characteristics
        key = id(src)
        chain = by_source.get(key)
        if chain is None:
            chain = by_source[key] = make_chain(c)
            if not isinstance(chain, MeasuredChain):  # pragma: no cover
                raise RuntimeError("measured chain could not be built")
        out.append(chain)
    return out


class Packed(NamedTuple):
    """A plan as the compiled kernel takes it.

    ``PV`` (rows, NPAR): the figures of :data:`stage.PARAMS`, one row (all variants agree) or
    one per variant (NaN where a figure is not used); ``FL``: the options (:data:`stage.FLAGS`);
    ``TX``, ``TY`` (tables, 3, m) and ``TL`` (tables, 3): the static maps of each distinct
    chain (bridge, compensator left and right branches), padded, with their lengths; ``tab_idx``
    (n,): each variant's chain; ``d``: the loop's number of states (4 or 6, one more with the
    integrator).
    """

    PV: np.ndarray
    FL: np.ndarray
    TX: np.ndarray
    TY: np.ndarray
    TL: np.ndarray
    tab_idx: np.ndarray
    d: int


def _pack(P) -> Packed:
    """The plan ``P`` (:func:`_plan`) as arrays."""
    n = P["n"]
    vals = {}
    for k in ("K0", "K1", "K2", "K3", "KaKm", "Kp", "Kt", "kpe", "kte", "kbe", "tmax", "tvc", "kw"):
        vals[k] = P[k]
    if P["ref"] is not None:
        vals["r_amp"], vals["r_per"] = P["ref"]
    if P["dither"] is not None:
        vals["d_amp"], vals["d_per"] = P["dither"]
    if P["lin"] is not None:
        vals.update(P["lin"])
    else:
        vals.update(P["accel"])
    fric = {"none": 0, "deadzone": 1, "coulomb": 2}[P["friction"]]
    if fric == 1:
        vals["thp"], vals["thn"] = P["thp"], P["thn"]
    elif fric == 2:
        vals.update(kpos=P["kinetic_pos"], kneg=P["kinetic_neg"], spos=P["static_pos"], sneg=P["static_neg"],
                    band=P["velocity_band"], settle=P["settle_time"])
    measured = P["fidelity"] == "measured"
    if measured:
        for k in ("g0", "g1", "g2", "g3", "gd", "enabled", "rail", "doff", "soff"):
            vals[k] = P[k]
        vals["W"], vals["S"] = P["w1w2"], P["w1pw2"]
        vals["tpv"], vals["tnv"] = P["trip_pos_v"], P["trip_neg_v"]
        if P["compensator"]:
            vals["xsw"] = P["deadzone_switch"]
    else:
        vals["cp"] = P["KaKm"] * DEADZONE_V_POS
        vals["cn"] = P["KaKm"] * DEADZONE_V_NEG
        if P["servo_offset"] is not None:
            vals["servo_offset"] = P["servo_offset"]
    integ = P.get("int")
    if integ is not None:
        vals["kI"] = integ["kI"]
        vals["i_wl"] = integ["wl"]
        if measured:
            for k in ("ki", "wl", "e_in", "vos", "g", "rail"):
                vals["i_" + k] = integ[k]
    rows = n if any(isinstance(v, np.ndarray) for v in vals.values()) else 1
    PV = np.full((rows, len(st.PARAMS)), np.nan)
    index = {name: i for i, name in enumerate(st.PARAMS)}
    for k, v in vals.items():
        PV[:, index[k]] = v
    flags = {"measured": measured, "derived": P["lin"] is None, "friction": fric,
             "comp": bool(P["compensator"]), "ref": P["ref"] is not None, "dither": P["dither"] is not None,
             "int": integ is not None, "offset": (not measured) and P["servo_offset"] is not None}
    FL = np.array([int(flags[f]) for f in st.FLAGS], dtype=np.int64)
    TX, TY, TL, tab_idx = _tables(P, n)
    d = (6 if measured else 4) + (integ is not None)
    return Packed(PV, FL, TX, TY, TL, tab_idx, d)


def _tables(P, n):
    """The measured chains' static maps, one padded set per distinct chain (a 1-point dummy
    for the ideal loop)."""
    chains = P.get("chains")
    if not chains:
        return np.zeros((1, 3, 1)), np.zeros((1, 3, 1)), np.ones((1, 3), dtype=np.int64), np.zeros(n, dtype=np.int64)
    order: dict = {}
    tab_idx = np.array([order.setdefault(id(ch), len(order)) for ch in chains], dtype=np.int64)
    distinct = list({id(ch): ch for ch in chains}.values())
    maps = []
    for ch in distinct:
        rows = [(np.asarray(ch.bridge_beta_deg, float), np.asarray(ch.bridge_v, float))]
        if P["compensator"]:
            _, left, right = ch.deadzone_branches()
            rows += [tuple(np.asarray(v, float) for v in left), tuple(np.asarray(v, float) for v in right)]
        else:
            rows += [rows[0], rows[0]]
        maps.append(rows)
    m = max(len(x) for rows in maps for x, _ in rows)
    TX = np.zeros((len(maps), 3, m))
    TY = np.zeros((len(maps), 3, m))
    TL = np.zeros((len(maps), 3), dtype=np.int64)
    for i, rows in enumerate(maps):
        for k, (x, y) in enumerate(rows):
            if len(x) < 2 or len(x) != len(y) or not np.all(np.diff(x) >= 0):
                raise ValueError("a measured chain's static map must be non-decreasing, with one value per point")
            TX[i, k, :len(x)], TY[i, k, :len(y)] = x, y
            TL[i, k] = len(x)
    return TX, TY, TL, tab_idx
