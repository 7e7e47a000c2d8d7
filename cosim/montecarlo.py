"""Monte-Carlo tolerance analysis: random parts -> ngspice -> realised loop gains -> poles, yield.

For each sample every circuit's parts are drawn within their tolerances, every circuit is
measured in ngspice (:func:`analysis.characteristics.measure`, one run per circuit), and from
the measured characteristics come the gains the loop really has::

    K_realised_i = -Ka Km e g_i s_i                            (u = -K x, Appendix B.3 inverted)

with g_i the summer's measured gain on input i, e the range limit's measured gain into the
servo input (its series resistor against the amplifier's input resistance), and s_i the sensor
chain's gain: Kp for alpha, Kt for alpha_dot (neither is a circuit), the bridge's measured slope
[V/rad] for beta, and that slope times the differentiator's fitted kd_s for beta_dot (its
inversion taken as undone, as Appendix B.3 intends). The closed-loop poles eig(A - B K) on the
thesis's (eq. 2.66) and the derived linear model give the stability yield, and the batched
co-simulation (:mod:`cosim.loop`, fidelity ``measured``: each sample's own
measured circuits) with the configuration's dead zone (1 % of T_f, Figure 6-2(a)) gives the
distribution of the alpha amplitude.

Which parts vary (by the field metadata of each design, ``dataclasses.fields(design)``):

* ``unit == "farads"``: capacitors, tolerance ``C``;
* ``unit == "ohms"`` and a pot -- named ``P<n>`` (the summer's gain pots), containing ``pot``
  (the beta pot ``r_pot``), or having a ``<name>_wiper`` field (the bridge's R8): tolerance
  ``pot`` on the end-to-end resistance, the wiper held where it was set;
* any other ``unit == "ohms"``: resistors, tolerance ``R``.

Excluded: ``range_limit.R_load``, the servo amplifier's input resistance (not a part one buys).
Wipers, supply and regulator voltages, and bench settings (sweeps, test levels) do not vary.
Distributions: ``uniform`` within +/- tol, or ``normal`` with tol = 3 sigma (untruncated).

Worst-case corners beside the random samples (each run through ngspice like a sample):

* ``all +tol`` and ``all -tol``: every varying part at its upper / lower limit;
* ``K_<state> up`` / ``down`` for each of the four gains: each part that the gain's first-order
  formula contains is put at the limit that raises (lowers) it, the others nominal. The formulas
  (loading neglected) are |g_i| = Rf / (R_i + w_i P_i) for the summer, the bridge slope
  K_bp R12/(R9 + R12) (1 + R11/R10), and kd = R2 C1; the direction of each part is found by
  evaluating the formula at +tol and -tol.

Determinism: sample ``i`` draws from ``SeedSequence(seed, spawn_key=(i,))``, so its parts do not
depend on the number of samples, the number of workers or the completion order; results are
ordered by sample index.

Examples
--------
>>> result = run_montecarlo(samples=4, seed=1)          # doctest: +SKIP
>>> result.yield_table()[1]["fraction"]                  # doctest: +SKIP
"""
from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import math
import os
import queue
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from .config import THESIS_CONFIG, RigConfig, Tolerances

__all__ = [
    "MonteCarloResult",
    "SampleSpec",
    "SampleOutcome",
    "run_montecarlo",
    "varying_parts",
    "part_class",
    "sample_specs",
    "corner_specs",
    "evaluate_sample",
    "realised_gains",
    "CosimSpec",
    "parse_tolerances",
    "TerminalProgress",
    "MONTECARLO_SCHEMA_VERSION",
    "STATES",
    "MODELS",
]

MONTECARLO_SCHEMA_VERSION = 1
STATES = ("alpha", "alpha_dot", "beta", "beta_dot")
MODELS = ("thesis", "derived")
#: (circuit, field) pairs in ohms that are not parts one buys
NOT_PARTS = frozenset({("range_limit", "R_load")})
#: alpha amplitude [deg] that counts as "small" in the yield table
SMALL_AMPLITUDE_DEG = 5.0


# -- which parts vary ------------------------------------------------------------------------------

def part_class(design, name: str) -> str | None:
    """``"R"``, ``"C"``, ``"pot"`` or None (does not vary) for field ``name`` of ``design``."""
    if (getattr(design, "name", None), name) in NOT_PARTS:
        return None
    fields = {f.name: f for f in dataclasses.fields(design)}
    unit = fields[name].metadata.get("unit")
    if unit == "farads":
        return "C"
    if unit == "ohms":
        is_pot = (name.startswith("P") and name[1:].isdigit()) or "pot" in name.lower() \
            or f"{name}_wiper" in fields
        return "pot" if is_pot else "R"
    return None


def varying_parts(designs: dict) -> list[tuple[str, str, str]]:
    """``(circuit, part, class)`` for every part that varies, in catalog then field order."""
    out = []
    for circuit, design in designs.items():
        for f in dataclasses.fields(design):
            if f.metadata.get("unit"):
                kind = part_class(design, f.name)
                if kind is not None:
                    out.append((circuit, f.name, kind))
    return out


def _apply(designs: dict, factors: dict) -> dict:
    """Designs with parts scaled: ``factors[(circuit, part)] = 1 + deviation``."""
    by_circuit: dict[str, dict] = {}
    for (circuit, part), k in factors.items():
        by_circuit.setdefault(circuit, {})[part] = getattr(designs[circuit], part) * k
    return {name: (d.replace(**by_circuit[name]) if name in by_circuit else d) for name, d in designs.items()}


def trim_designs(designs: dict, nominal: dict) -> dict:
    """The bench procedure after building: zero the bridge with R8 (section 5.1) and set each
    summer gain pot so that its input's gain is the nominal design's again (section 4.3.3: the
    gains were adjusted by their pots). A gain beyond a pot's travel stays at the end stop."""
    out = dict(designs)
    if "bridge" in out:
        out["bridge"] = out["bridge"].balanced()
    if "summer" in out and "summer" in nominal:
        s, target = out["summer"], nominal["summer"]
        wipers = {}
        for i in range(1, 5):
            pot = getattr(s, f"P{i}")
            g = abs(target.gains[i - 1])
            if g > 0 and pot > 0 and getattr(target, f"w{i}") > 0:
                w = (s.Rf / g - getattr(s, f"R{i}")) / pot
                wipers[f"w{i}"] = min(max(w, 0.0), 1.0)
        out["summer"] = s.replace(**wipers)
    return out


# -- sample specifications ---------------------------------------------------------------------------

@dataclass(frozen=True)
class SampleSpec:
    """One set of parts to measure: the designs (or why they could not be built) and the deviations."""

    index: int
    kind: str                 # "nominal", "random" or "corner"
    label: str
    designs: dict | None
    deviations: dict          # "circuit.part" -> relative deviation
    error: str | None = None
    cosim: Any = None         # CosimSpec: run the closed loop on the measured circuits too


def _spec(index, kind, label, nominal, parts, devs) -> SampleSpec:
    factors = {(c, p): 1.0 + d for (c, p, _), d in zip(parts, devs)}
    deviations = {f"{c}.{p}": float(d) for (c, p, _), d in zip(parts, devs)}
    try:
        designs = _apply(nominal, factors)
    except ValueError as exc:  # e.g. a normal draw past -100 %
        return SampleSpec(index, kind, label, None, deviations, f"parts: {exc}")
    return SampleSpec(index, kind, label, designs, deviations)


def sample_specs(nominal: dict, tolerances: Tolerances, samples: int, seed: int) -> list[SampleSpec]:
    """The random samples 0..samples-1 (each from its own ``SeedSequence(seed, spawn_key=(i,))``)."""
    parts = varying_parts(nominal)
    tol = np.array([tolerances.of(k) for _, _, k in parts])
    specs = []
    for i in range(samples):
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,)))
        if tolerances.distribution == "uniform":
            devs = tol * rng.uniform(-1.0, 1.0, size=tol.size)
        else:
            devs = tol / 3.0 * rng.standard_normal(size=tol.size)
        specs.append(_spec(i, "random", f"sample {i}", nominal, parts, devs))
    return specs


def _gain_formulas(d: dict) -> np.ndarray:
    """The four loop-gain magnitudes from part values, first order (loading neglected)."""
    s, b, df = d["summer"], d["bridge"], d["differentiator"]
    bridge = b.pot_gain_v_per_deg * b.R12 / (b.R9 + b.R12) * (1 + b.R11 / b.R10)
    g = np.abs(np.array(s.gains))
    return np.array([g[0], g[1], g[2] * bridge, g[3] * bridge * df.R2 * df.C1])


def corner_specs(nominal: dict, tolerances: Tolerances, start_index: int = 0) -> list[SampleSpec]:
    """The worst-case corners (see the module docstring): all +tol, all -tol, each gain up/down."""
    parts = varying_parts(nominal)
    tol = np.array([tolerances.of(k) for _, _, k in parts])
    specs = [_spec(start_index, "corner", "all +tol", nominal, parts, tol),
             _spec(start_index + 1, "corner", "all -tol", nominal, parts, -tol)]
    direction = np.zeros((len(parts), 4))
    for j, (c, p, _) in enumerate(parts):
        if tol[j] == 0:
            continue
        up = _gain_formulas(_apply(nominal, {(c, p): 1 + tol[j]}))
        down = _gain_formulas(_apply(nominal, {(c, p): 1 - tol[j]}))
        diff = up - down
        scale = np.maximum(np.abs(up), np.abs(down))
        direction[j] = np.where(np.abs(diff) > 1e-12 * scale, np.sign(diff), 0.0)
    k = start_index + 2
    for i, state in enumerate(STATES):
        for sign, word in ((1.0, "up"), (-1.0, "down")):
            specs.append(_spec(k, "corner", f"K_{state} {word}", nominal, parts, sign * direction[:, i] * tol))
            k += 1
    return specs


# -- one sample ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class SampleOutcome:
    """What ngspice measured for one sample: figures per circuit, or why it failed."""

    index: int
    kind: str
    label: str
    ok: bool
    error: str | None
    deviations: dict
    figures: dict             # circuit -> {figure: float}
    attempts: int = 1
    alpha_amplitude_deg: float = float("nan")
    fell: bool = False
    fell_reason: str | None = None
    cosim_error: str | None = None

    def flat(self) -> dict:
        """``"circuit.figure" -> float`` (NaN where a figure is missing)."""
        return {f"{c}.{k}": v for c, figs in self.figures.items() for k, v in figs.items()}


def _scalars(circuit: str, figures: dict) -> dict:
    out = {}
    for k, v in figures.items():
        if circuit == "summer" and k == "gains":
            for state, g in zip(STATES, v):
                out[f"gain_{state}"] = float(g)
        elif isinstance(v, (list, tuple)):
            for j, x in enumerate(v):
                out[f"{k}_{j}"] = float("nan") if x is None else float(x)
        elif v is None:
            out[k] = float("nan")
        elif isinstance(v, (int, float, np.floating, np.integer)) and not isinstance(v, bool):
            out[k] = float(v)
    return out


class _Cancelled(RuntimeError):
    pass


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".strip()


def evaluate_sample(spec: SampleSpec, runner, cancelled: threading.Event | None = None) -> SampleOutcome:
    """Measure every circuit of ``spec`` on ``runner``; a failure is returned, not raised.

    A :class:`analysis.runner.WorkerCrash` (ngspice died) is retried once on the runner's new
    worker; a second crash, or any other error of ngspice or of the measurement, fails the
    sample with the circuit and the error's first line. ``cancelled`` (set on Ctrl-C) stops it
    between circuits.
    """
    from analysis.characteristics import measure
    from analysis.jsonio import SCHEMA_VERSION, to_jsonable
    from analysis.runner import WorkerCrash

    if spec.designs is None:
        return SampleOutcome(spec.index, spec.kind, spec.label, False, spec.error, spec.deviations, {})
    attempts = 0
    while True:
        attempts += 1
        figures, chars, current = {}, {"schema_version": SCHEMA_VERSION}, None
        try:
            for name, design in spec.designs.items():
                current = name
                if cancelled is not None and cancelled.is_set():
                    raise _Cancelled("the batch was interrupted")
                ch = measure(name, design, runner)
                figures[name] = _scalars(name, ch.figures)
                if spec.cosim is not None:  # the loop reads the tables too
                    chars[name] = to_jsonable(ch.to_dict())
            out = SampleOutcome(spec.index, spec.kind, spec.label, True, None, spec.deviations, figures,
                                attempts)
            if spec.cosim is not None:
                out = dataclasses.replace(out, **spec.cosim.run(chars))
            return out
        except WorkerCrash as exc:
            if attempts < 2 and not (cancelled is not None and cancelled.is_set()):
                continue
            err = f"{current}: {_first_line(exc)}"
        except Exception as exc:  # noqa: BLE001 - every failure of one sample is that sample's
            err = f"{current}: {_first_line(exc)}"
        return SampleOutcome(spec.index, spec.kind, spec.label, False, err, spec.deviations, {}, attempts)


# -- running the samples ---------------------------------------------------------------------------

ProgressFn = Callable[[int, int, int], None]  # (done, total, failed)


def _run_threads(specs, workers, runners, timeout_s, recycle_after, progress) -> list[SampleOutcome]:
    from analysis.runner import Runner

    own = runners is None
    pool_runners = [Runner(timeout_s=timeout_s, recycle_after=recycle_after) for _ in range(workers)] \
        if own else list(runners)
    free: queue.Queue = queue.Queue()
    for r in pool_runners:
        free.put(r)
    stop = threading.Event()

    def task(spec):
        if stop.is_set():
            return None
        r = free.get()
        try:
            return evaluate_sample(spec, r, stop)
        finally:
            free.put(r)

    results: list = [None] * len(specs)
    done = failed = 0
    ex = cf.ThreadPoolExecutor(max_workers=len(pool_runners), thread_name_prefix="pendulab-mc")
    try:
        futures = {ex.submit(task, s): k for k, s in enumerate(specs)}
        for fut in cf.as_completed(futures):
            out = fut.result()
            results[futures[fut]] = out
            done += 1
            failed += not out.ok
            if progress is not None:
                progress(done, len(specs), failed)
    except BaseException:
        # Ctrl-C (or an error in a callback): start nothing new, end the runs in progress
        stop.set()
        ex.shutdown(wait=False, cancel_futures=True)
        for r in pool_runners:
            pid = r.pid
            if pid is not None:
                try:
                    os.kill(pid, signal.SIGKILL)
                except OSError:
                    pass
        ex.shutdown(wait=True)
        raise
    finally:
        ex.shutdown(wait=True)
        if own:
            for r in pool_runners:
                r.close()
    return results


_LOCAL = threading.local()


def _dask_task(spec: SampleSpec, timeout_s: float, recycle_after: int) -> SampleOutcome:
    """Run one sample in a dask worker, on a Runner kept per worker thread (and process)."""
    runner = getattr(_LOCAL, "runner", None)
    if runner is None:
        import atexit

        from analysis.runner import Runner

        runner = Runner(timeout_s=timeout_s, recycle_after=recycle_after)
        _LOCAL.runner = runner
        atexit.register(runner.close)
    return evaluate_sample(spec, runner)


def _run_dask(specs, address, timeout_s, recycle_after, progress) -> list[SampleOutcome]:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise ValueError("--dask needs dask.distributed: pip install 'pendulab[dask]'") from None
    try:
        client = Client(address, timeout="5s", set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ValueError(f"--dask: cannot connect to a dask scheduler at {address!r}: {exc}") from None
    results: list = [None] * len(specs)
    futures = []
    try:
        token = f"{os.getpid()}-{time.monotonic_ns()}"  # unique task keys per run (not in the results)
        for k, spec in enumerate(specs):
            futures.append(client.submit(_dask_task, spec, timeout_s, recycle_after,
                                         key=f"pendulab-mc-{token}-{k}", pure=False))
        index = {f.key: k for k, f in enumerate(futures)}
        done = failed = 0
        for fut in as_completed(futures, loop=client.loop):
            out = fut.result()
            results[index[fut.key]] = out
            done += 1
            failed += not out.ok
            if progress is not None:
                progress(done, len(specs), failed)
    except BaseException:
        client.cancel(futures)
        raise
    finally:
        client.close()
    return results


# -- from figures to gains, poles and amplitudes -----------------------------------------------------

def _sensor_design(rig) -> np.ndarray:
    return np.array([rig.Kp, rig.Kt, rig.Kbp * rig.Kb, rig.Kbp * rig.Kb * rig.Kd])  # Appendix B.3


def realised_gains(outcome: SampleOutcome, rig) -> np.ndarray:
    """K_realised [N m/rad, N m s/rad, N m/rad, N m s/rad] from one sample's measured figures.

    -Ka Km e g_i s_i, with e the range limit's measured gain into the servo input (its series
    resistor against the amplifier's input resistance), g_i the summer's measured gains and s_i
    the sensor chain (module docstring). The differentiator's inversion is taken as undone before
    the summer, as Appendix B.3 intends (``cosim.measured.MeasuredChain.effective_K`` with
    ``as_wired=False``). NaN for a failed sample.
    """
    if not outcome.ok:
        return np.full(4, np.nan)
    f = outcome.figures
    g = np.array([f["summer"][f"gain_{s}"] for s in STATES])
    bridge_v_per_rad = f["bridge"]["gain_v_per_deg"] * 180.0 / math.pi
    sensor = np.array([rig.Kp, rig.Kt, bridge_v_per_rad, bridge_v_per_rad * f["differentiator"]["kd_s"]])
    enabled = f["range_limit"]["enabled_gain_v_per_v"]  # its series resistor into the servo input
    return -rig.Ka * rig.Km * enabled * g * sensor


def _poles(K: np.ndarray, model: str, rig) -> np.ndarray:
    from .design import linear_model

    lin = linear_model(model, rig)
    out = np.full(K.shape, np.nan + 0j, dtype=complex)
    ok = np.all(np.isfinite(K), axis=1)
    if ok.any():
        M = lin.A[None, :, :] - lin.B[None, :, None] * K[ok][:, None, :]
        out[ok] = np.sort_complex(np.linalg.eigvals(M))
    return out


COSIM_T_END_S = 20.0  # [s] long enough for Figure 6-2's limit cycle to settle


@dataclass(frozen=True)
class CosimSpec:
    """The closed loop each sample runs on its own measured circuits (:mod:`cosim.loop`).

    Fidelity ``"measured"``: the sample's bridge map, differentiator fit, summer gains, range
    limit and servo divider, on the configuration's plant and friction (``deadzone_fraction`` of
    T_f), from alpha = 0.02 rad (Figure 6-1), for ``loop.t_end_s``. The amplitude is max |alpha|
    over the second half of the run (up to a fall).

    ``summer_targets`` are the gains the loop's design asks of the summer (-K_sys): the measured
    gains are handed to the loop as ratios to them, so that a sample's part drift is seen (the
    analysis's own comparison rows hold the perturbed parts' gains, which would hide it).
    """

    loop: Any                 # cosim.loop.LoopConfig
    summer_targets: tuple

    @classmethod
    def for_config(cls, config: RigConfig, t_end_s: float = COSIM_T_END_S) -> "CosimSpec":
        from .loop import LoopConfig

        base = LoopConfig(fidelity="measured", model=config.design_model, friction=config.friction_model,
                          deadzone_fraction=config.deadzone_fraction, asymmetric_deadzone=config.asymmetric_deadzone,
                          params=config.rig, poles=config.poles, t_end_s=t_end_s)
        return cls(base, tuple(-float(k) for k in config.design.kz_sys))

    def describe(self) -> str:
        c = self.loop
        return (f"cosim.loop.simulate per sample, fidelity measured, {c.model} plant, {c.friction} "
                f"{100 * c.deadzone_fraction:g} % of Tf, {c.t_end_s:g} s from alpha = {c.x0[0]:g} rad")

    def run(self, characteristics: dict) -> dict:
        """SampleOutcome fields: alpha_amplitude_deg, fell, fell_reason (or cosim_error)."""
        from .loop import simulate

        chars = dict(characteristics)
        summer = dict(chars["summer"])
        names = [f"gain_{s}" for s in STATES]
        summer["comparisons"] = [dict(row, target=self.summer_targets[names.index(row["quantity"])])
                                 if row.get("quantity") in names else row for row in summer.get("comparisons", [])]
        chars["summer"] = summer
        try:
            r = simulate(self.loop.replace(characteristics=chars))
        except Exception as exc:  # noqa: BLE001 - the measurement stands; the loop could not run
            return {"cosim_error": _first_line(exc)}
        return {"alpha_amplitude_deg": float(r.summary()["alpha_amplitude_deg"]), "fell": bool(r.fell),
                "fell_reason": r.fell_reason}


def _fallback_amplitudes(outcomes: Sequence[SampleOutcome], config: RigConfig,
                         t_end_s: float = COSIM_T_END_S) -> tuple[list, str]:
    """ADAPTER for a tree without :mod:`cosim.loop`: u = -K_realised x on the linear model."""
    ok = [i for i, o in enumerate(outcomes) if o.ok]
    K = np.array([realised_gains(outcomes[i], config.rig) for i in ok]).reshape(-1, 4)
    a, dv = _linear_amplitudes(K, config, t_end_s)
    out = list(outcomes)
    for j, i in enumerate(ok):
        out[i] = dataclasses.replace(out[i], alpha_amplitude_deg=float(a[j]), fell=bool(dv[j]),
                                     fell_reason="diverged" if dv[j] else None)
    return out, (f"linear {config.design_model} model with K_realised (RK4, 1 ms), {t_end_s:g} s "
                 f"from alpha = 0.02 rad")


def _linear_amplitudes(K, config, t_end_s, dt_s=1e-3, x0=(0.02, 0.0, 0.0, 0.0)):
    """Fallback: u = -K x on the linear model, friction on the torque, RK4; (amplitude, diverged)."""
    from .design import linear_model
    from .motor import friction_model

    lin = linear_model(config.design_model, config.rig)
    fric = friction_model(config.friction_model, config.deadzone_fraction, config.rig,
                          asymmetric=config.asymmetric_deadzone)
    A, B = lin.A, lin.B
    x = np.tile(np.asarray(x0, dtype=float), (K.shape[0], 1))
    alive = np.ones(K.shape[0], dtype=bool)
    peak = np.zeros(K.shape[0])
    steps = int(round(t_end_s / dt_s))

    def f(x):
        u = -np.einsum("ij,ij->i", K, x)
        return x @ A.T + fric.net_torque(u, x, lin)[:, None] * B[None, :]

    for k in range(steps):
        k1 = f(x)
        k2 = f(x + 0.5 * dt_s * k1)
        k3 = f(x + 0.5 * dt_s * k2)
        k4 = f(x + dt_s * k3)
        x = np.where(alive[:, None], x + dt_s / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4), x)
        a = np.abs(x[:, 0])
        blown = alive & ~(a < math.pi / 2)
        alive &= ~blown
        x[blown] = 0.0
        if k >= steps // 2:
            peak = np.maximum(peak, np.where(alive, a, 0.0))
    return np.where(alive, np.degrees(peak), np.inf), ~alive


# -- the result ------------------------------------------------------------------------------------

def _wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return float("nan"), float("nan")
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


def _stats(values: np.ndarray) -> dict:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"n": 0, "mean": None, "std": None, "min": None, "p5": None, "median": None,
                "p95": None, "max": None}
    return {"n": int(v.size), "mean": float(v.mean()), "std": float(v.std(ddof=1)) if v.size > 1 else 0.0,
            "min": float(v.min()), "p5": float(np.percentile(v, 5)), "median": float(np.median(v)),
            "p95": float(np.percentile(v, 95)), "max": float(v.max())}


def _cplx(z) -> list | None:
    z = complex(z)
    if not (math.isfinite(z.real) and math.isfinite(z.imag)):
        return None
    return [z.real, z.imag]


@dataclass(frozen=True, eq=False)
class MonteCarloResult:
    """The outcome of a Monte-Carlo run: every sample and corner, and what follows from them.

    Attributes
    ----------
    config : RigConfig
    seed, n_samples : int
    tolerances : Tolerances
    parts : tuple of (circuit, part, class)
        The parts that varied.
    nominal : SampleOutcome
        The configuration's own designs, measured.
    samples, corners : tuple of SampleOutcome
        In index order.
    K_design : numpy.ndarray, shape (4,)
        The designed gain row (u = -K x).
    cosim_method : str
        How the alpha amplitudes were computed ("" if they were not).
    """

    config: RigConfig
    seed: int
    n_samples: int
    tolerances: Tolerances
    parts: tuple
    nominal: SampleOutcome
    samples: tuple
    corners: tuple
    K_design: np.ndarray
    cosim_method: str = ""
    trim: bool = False
    schema_version: int = field(default=MONTECARLO_SCHEMA_VERSION, init=False)

    # -- arrays ------------------------------------------------------------------------------------
    def outcomes(self, kind: str = "random") -> tuple:
        return {"random": self.samples, "corner": self.corners, "nominal": (self.nominal,)}[kind]

    @property
    def n_failed(self) -> int:
        return sum(not s.ok for s in self.samples)

    @property
    def n_ok(self) -> int:
        return self.n_samples - self.n_failed

    def quantities(self) -> list[str]:
        """Every measured figure, ``"circuit.figure"``, in a fixed order."""
        names: dict[str, None] = dict.fromkeys(self.nominal.flat()) if self.nominal.ok else {}
        for s in self.samples + self.corners:
            for k in s.flat():
                names.setdefault(k, None)
        return list(names)

    def values(self, quantity: str, kind: str = "random") -> np.ndarray:
        """One measured figure across the outcomes of ``kind`` (NaN where failed)."""
        return np.array([o.flat().get(quantity, np.nan) for o in self.outcomes(kind)], dtype=float)

    def alpha_amplitude(self, kind: str = "random") -> np.ndarray:
        """Alpha amplitude in the co-simulation [deg] (NaN where not run or failed)."""
        return np.array([o.alpha_amplitude_deg for o in self.outcomes(kind)], dtype=float)

    def fell(self, kind: str = "random") -> np.ndarray:
        """True where the co-simulated loop fell (range limit, |theta| > 90 deg, divergence)."""
        return np.array([o.fell for o in self.outcomes(kind)], dtype=bool)

    def K_realised(self, kind: str = "random") -> np.ndarray:
        """Realised gains, shape (n, 4) (NaN rows for failed samples)."""
        return np.array([realised_gains(o, self.config.rig) for o in self.outcomes(kind)]).reshape(-1, 4)

    def K_ratio(self, kind: str = "random") -> np.ndarray:
        """K_realised / K_design, shape (n, 4)."""
        return self.K_realised(kind) / self.K_design

    def poles(self, model: str = "thesis", kind: str = "random") -> np.ndarray:
        """Closed-loop poles with the realised gains [1/s], shape (n, 4), each row sorted."""
        if model not in MODELS:
            raise ValueError(f"model must be one of {', '.join(MODELS)}, got {model!r}")
        return _poles(self.K_realised(kind), model, self.config.rig)

    def max_real_pole(self, model: str = "thesis", kind: str = "random") -> np.ndarray:
        p = self.poles(model, kind)
        return np.where(np.all(np.isfinite(p), axis=1), p.real.max(axis=1), np.nan)

    def stable(self, model: str = "thesis", kind: str = "random") -> np.ndarray:
        """True where every closed-loop pole is in the left half-plane (False for failed samples)."""
        m = self.max_real_pole(model, kind)
        return np.isfinite(m) & (m < 0)

    # -- tables ------------------------------------------------------------------------------------
    def yield_table(self) -> list[dict]:
        """Rows ``{criterion, passed, of, fraction, low, high}`` (Wilson 95 % interval).

        The ngspice row counts every random sample; the others count the samples that ran.
        """
        n, ok = self.n_samples, self.n_ok
        rows = [("ngspice runs succeeded", n - self.n_failed, n)]
        for model in MODELS:
            rows.append((f"closed loop stable, {model} model", int(self.stable(model).sum()), ok))
        amp = self.alpha_amplitude("random")
        frac = self.config.deadzone_fraction
        up = np.isfinite(amp) & ~self.fell("random")
        rows.append((f"did not fall, dead zone {100 * frac:g} % of Tf", int(np.sum(up)), ok))
        rows.append((f"alpha amplitude < {SMALL_AMPLITUDE_DEG:g} deg, dead zone {100 * frac:g} % of Tf",
                     int(np.sum(up & (amp < SMALL_AMPLITUDE_DEG))), ok))
        out = []
        for criterion, k, of in rows:
            lo, hi = _wilson(k, of)
            out.append({"criterion": criterion, "passed": k, "of": of,
                        "fraction": k / of if of else None, "low": lo if of else None, "high": hi if of else None})
        return out

    def corner_table(self) -> list[dict]:
        """One row per corner (and the nominal design first): K ratios, poles, amplitude."""
        rows = []
        for kind in ("nominal", "corner"):
            ratio = self.K_ratio(kind)
            mt, md = self.max_real_pole("thesis", kind), self.max_real_pole("derived", kind)
            amp, fell = self.alpha_amplitude(kind), self.fell(kind)
            for o, r, a, b, c, fl in zip(self.outcomes(kind), ratio, mt, md, amp, fell):
                rows.append({"label": o.label, "ok": o.ok, "error": o.error,
                             "K_ratio": {s: float(x) for s, x in zip(STATES, r)},
                             "max_real_pole_thesis": float(a), "max_real_pole_derived": float(b),
                             "stable_thesis": bool(np.isfinite(a) and a < 0),
                             "stable_derived": bool(np.isfinite(b) and b < 0),
                             "alpha_amplitude_deg": float(c), "fell": bool(fl)})
        return rows

    def statistics(self) -> dict:
        """Per quantity: the random samples' statistics and the nominal value."""
        out = {}
        ratio = self.K_ratio("random")
        nominal_ratio = self.K_ratio("nominal")[0]
        for i, s in enumerate(STATES):
            out[f"K_ratio.{s}"] = {**_stats(ratio[:, i]), "nominal": float(nominal_ratio[i])}
        for model in MODELS:
            out[f"max_real_pole.{model}"] = {**_stats(self.max_real_pole(model)),
                                             "nominal": float(self.max_real_pole(model, "nominal")[0])}
        out["alpha_amplitude_deg"] = {**_stats(self.alpha_amplitude("random")),
                                      "nominal": float(self.alpha_amplitude("nominal")[0])}
        for q in self.quantities():
            out[q] = {**_stats(self.values(q)), "nominal": float(self.values(q, "nominal")[0])}
        return out

    def failures(self) -> dict:
        """``{"count": n, "samples": [{index, error}]}``."""
        return {"count": self.n_failed,
                "samples": [{"index": s.index, "error": s.error} for s in self.samples if not s.ok]}

    # -- JSON, text, files -----------------------------------------------------------------------------
    def _outcome_dict(self, o: SampleOutcome, K, K_ratio, poles_t, poles_d) -> dict:
        return {"index": o.index, "kind": o.kind, "label": o.label, "ok": o.ok, "error": o.error,
                "deviations": o.deviations, "figures": o.figures,
                "K_realised": K.tolist(), "K_ratio": K_ratio.tolist(),
                "poles": {"thesis": [_cplx(z) for z in poles_t], "derived": [_cplx(z) for z in poles_d]},
                "stable": {"thesis": bool(np.all(np.isfinite(poles_t)) and poles_t.real.max() < 0),
                           "derived": bool(np.all(np.isfinite(poles_d)) and poles_d.real.max() < 0)},
                "alpha_amplitude_deg": o.alpha_amplitude_deg, "fell": o.fell, "fell_reason": o.fell_reason,
                "cosim_error": o.cosim_error}

    def _outcomes_dicts(self, kind: str) -> list[dict]:
        outs = self.outcomes(kind)
        K, R = self.K_realised(kind), self.K_ratio(kind)
        pt, pd = self.poles("thesis", kind), self.poles("derived", kind)
        return [self._outcome_dict(o, *row) for o, *row in zip(outs, K, R, pt, pd)]

    def to_dict(self) -> dict:
        """The JSON form (schema_version 1): settings, parts, every outcome, statistics, yield."""
        from .design import system_gains

        return {
            "schema_version": self.schema_version,
            "kind": "montecarlo",
            "seed": self.seed,
            "samples": self.n_samples,
            "failed": self.n_failed,
            "tolerances": self.tolerances.to_dict(),
            "config": self.config.to_dict(),
            "parts": [{"circuit": c, "part": p, "class": k, "tolerance": self.tolerances.of(k),
                       "nominal": float(getattr(self.config.circuit_designs()[c], p))} for c, p, k in self.parts],
            "K_design": self.K_design.tolist(),
            "cosim_method": self.cosim_method,
            "trim": self.trim,
            "kz_sys": system_gains(self.K_design, self.config.rig).tolist(),
            "sensor_gains_design": _sensor_design(self.config.rig).tolist(),
            "yield": self.yield_table(),
            "statistics": self.statistics(),
            "failures": self.failures(),
            "corners": self.corner_table(),
            "outcomes": {"nominal": self._outcomes_dicts("nominal")[0],
                         "random": self._outcomes_dicts("random"),
                         "corner": self._outcomes_dicts("corner")},
        }

    def text(self) -> str:
        """A plain-text summary: yield table, gain and pole statistics, corners, failures."""
        t = self.tolerances
        lines = [f"Monte Carlo: {self.n_samples} samples, seed {self.seed}, {t.distribution} tolerances "
                 f"R {100 * t.R:g} %, C {100 * t.C:g} %, pot {100 * t.pot:g} % "
                 f"({len(self.parts)} parts vary); {self.n_failed} failed", "", "yield:"]
        for row in self.yield_table():
            frac = "   n/a" if row["fraction"] is None else f"{100 * row['fraction']:6.1f} %"
            ci = "" if row["low"] is None else f"  (95 %: {100 * row['low']:.1f}-{100 * row['high']:.1f} %)"
            lines.append(f"  {row['criterion']:<62} {row['passed']:>5}/{row['of']:<5} {frac}{ci}")
        stats = self.statistics()
        lines += ["", f"  {'quantity':<28} {'nominal':>10} {'mean':>10} {'std':>10} {'p5':>10} {'p95':>10}"]

        def fmt(v):
            return f"{v:>10.4g}" if v is not None and np.isfinite(v) else f"{'-':>10}"

        keys = [f"K_ratio.{s}" for s in STATES] + [f"max_real_pole.{m}" for m in MODELS] + ["alpha_amplitude_deg"]
        keys += [q for q in ("bridge.gain_v_per_deg", "differentiator.kd_s", "differentiator.w1_rad_s",
                             "differentiator.w2_rad_s", "deadzone.offset_pos_v", "deadzone.offset_neg_v",
                             "range_limit.trip_pos_deg", "range_limit.trip_neg_deg") if q in stats]
        for k in keys:
            s = stats[k]
            lines.append(f"  {k:<28} {fmt(s['nominal'])} {fmt(s['mean'])} {fmt(s['std'])} {fmt(s['p5'])} {fmt(s['p95'])}")
        lines += ["", "corners (K realised / designed; max Re pole [1/s]; alpha amplitude [deg]):",
                  f"  {'corner':<18} " + " ".join(f"{s:>9}" for s in STATES)
                  + f" {'thesis':>9} {'derived':>9} {'alpha':>8}"]
        for row in self.corner_table():
            if not row["ok"]:
                lines.append(f"  {row['label']:<18} failed: {row['error']}")
                continue
            lines.append(f"  {row['label']:<18} " + " ".join(f"{row['K_ratio'][s]:>9.4f}" for s in STATES)
                         + f" {row['max_real_pole_thesis']:>9.3f} {row['max_real_pole_derived']:>9.3f}"
                         + f" {row['alpha_amplitude_deg']:>8.3g}" + (" fell" if row["fell"] else ""))
        fails = self.failures()["samples"]
        if fails:
            lines += ["", f"failed samples ({len(fails)}):"]
            lines += [f"  sample {f['index']}: {f['error']}" for f in fails[:20]]
            if len(fails) > 20:
                lines.append(f"  ... and {len(fails) - 20} more (see the JSON)")
        return "\n".join(lines)

    def yield_csv(self) -> str:
        rows = ["criterion,passed,of,fraction,low,high"]
        for r in self.yield_table():
            vals = ["" if r[k] is None else f"{r[k]:.6g}" for k in ("fraction", "low", "high")]
            rows.append(f"\"{r['criterion']}\",{r['passed']},{r['of']}," + ",".join(vals))
        return "\n".join(rows) + "\n"

    def write(self, directory: str | Path, plots: bool = True) -> list[Path]:
        """Write ``montecarlo.json``, ``yield.csv`` and (with ``plots``) the histograms to ``directory``.

        Each file goes through a temporary file and a rename: an interrupted write leaves the
        previous file or none, never half of one.
        """
        from analysis.jsonio import atomic_write_bytes, dumps

        d = Path(directory)
        files = {"montecarlo.json": (dumps(self.to_dict()) + "\n").encode("utf-8"),
                 "yield.csv": self.yield_csv().encode("utf-8")}
        if plots:
            from .montecarlo_plots import figure_png, plot_characteristics, plot_histograms

            files["histograms.png"] = figure_png(plot_histograms(self))
            files["characteristics.png"] = figure_png(plot_characteristics(self))
        paths = []
        for name, data in files.items():
            atomic_write_bytes(d / name, data)
            paths.append(d / name)
        return paths

    def plot_histograms(self, **kw):
        from .montecarlo_plots import plot_histograms

        return plot_histograms(self, **kw)

    def plot_characteristics(self, **kw):
        from .montecarlo_plots import plot_characteristics

        return plot_characteristics(self, **kw)


# -- the entry point ---------------------------------------------------------------------------------

def run_montecarlo(config: RigConfig = THESIS_CONFIG, samples: int = 100, seed: int = 0,
                   tolerances: Tolerances | None = None, workers: int = 1, dask: str | None = None,
                   runners: Sequence | None = None, corners: bool = True, cosim: bool = True,
                   progress: ProgressFn | None = None, timeout_s: float = 60.0,
                   recycle_after: int = 50, trim: bool = False) -> MonteCarloResult:
    """Run the Monte-Carlo tolerance analysis of the configuration's circuits.

    Parameters
    ----------
    config : RigConfig
        The rig, its circuits and (unless ``tolerances`` is given) its tolerances.
    samples : int
        Number of random samples (>= 1).
    seed : int
        Seed (>= 0); the same seed gives the same numbers for any ``workers``.
    tolerances : Tolerances, optional
        Overrides ``config.tolerances``.
    workers : int
        Threads, each owning an :class:`analysis.runner.Runner` (its ngspice in a subprocess,
        recycled after ``recycle_after`` runs, replaced when it dies).
    dask : str, optional
        Address of a dask.distributed scheduler (``tcp://host:8786``): run the samples there
        instead (each dask worker thread keeps its own Runner).
    runners : sequence of Runner, optional
        Run on these (one thread each, left open) instead of starting ``workers`` new ones.
    corners : bool
        Also run the worst-case corners.
    cosim : bool
        Also simulate the closed loop for the alpha-amplitude distribution.
    progress : callable, optional
        ``progress(done, total, failed)`` after each sample (in the calling thread).
    timeout_s : float
        Time limit of one ngspice run [s].
    recycle_after : int
        ngspice runs before a worker is replaced.
    trim : bool
        Trim each sample as on the bench before measuring it (:func:`trim_designs`: the bridge
        zeroed with R8, the summer's gain pots reset to the nominal gains).

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    ValueError
        A bad argument, or a dask scheduler that cannot be reached.
    KeyboardInterrupt
        Passed on after the runs in progress are stopped; nothing has been written.
    """
    if not isinstance(config, RigConfig):
        raise ValueError(f"config must be a RigConfig, got {config!r}")
    for name, v, lo in (("samples", samples, 1), ("seed", seed, 0), ("workers", workers, 1)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
            raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
    tolerances = config.tolerances if tolerances is None else tolerances
    if not isinstance(tolerances, Tolerances):
        raise ValueError(f"tolerances must be a Tolerances, got {tolerances!r}")
    nominal_designs = config.circuit_designs()
    parts = tuple(varying_parts(nominal_designs))
    specs = [SampleSpec(0, "nominal", "nominal", nominal_designs, {})]
    randoms = sample_specs(nominal_designs, tolerances, int(samples), int(seed))
    specs += randoms
    if corners:
        specs += corner_specs(nominal_designs, tolerances)
    if trim:
        specs = [s if s.designs is None or s.kind == "nominal" else
                 dataclasses.replace(s, designs=trim_designs(s.designs, nominal_designs)) for s in specs]
    cosim_spec, method = None, ""
    if cosim:
        try:
            cosim_spec = CosimSpec.for_config(config)
        except ImportError:  # ADAPTER: no cosim.loop in this tree (see _fallback_amplitudes)
            cosim_spec = None
        else:
            method = cosim_spec.describe()
            specs = [dataclasses.replace(s, cosim=cosim_spec) for s in specs]
    if dask is not None:
        outs = _run_dask(specs, dask, timeout_s, recycle_after, progress)
    else:
        outs = _run_threads(specs, int(workers), runners, timeout_s, recycle_after, progress)
    if cosim and cosim_spec is None:
        outs, method = _fallback_amplitudes(outs, config)
    nominal, rest = outs[0], outs[1:]
    rand = tuple(rest[:len(randoms)])
    corn = tuple(rest[len(randoms):])
    result = MonteCarloResult(config=config, seed=int(seed), n_samples=int(samples), tolerances=tolerances,
                              parts=parts, nominal=nominal, samples=rand, corners=corn,
                              K_design=np.asarray(config.design.K, dtype=float), cosim_method=method,
                              trim=bool(trim))
    return result


# -- CLI helpers -----------------------------------------------------------------------------------

def parse_tolerances(items: Sequence[str], base: Tolerances) -> Tolerances:
    """``["R=1%", "C=0.05", "pot=10%", "dist=normal"]`` -> Tolerances (others from ``base``).

    Examples
    --------
    >>> parse_tolerances(["R=2%", "C=0.1"], Tolerances()).R
    0.02
    """
    values = base.to_dict()
    for item in items or ():
        name, sep, text = item.partition("=")
        name, text = name.strip(), text.strip()
        if name in ("dist", "distribution"):
            values["distribution"] = text
            continue
        if not sep or name not in ("R", "C", "pot"):
            raise ValueError(f"--tolerance expects R=1%, C=5%, pot=10% or dist=uniform|normal, got {item!r}")
        try:
            v = float(text[:-1]) / 100.0 if text.endswith("%") else float(text)
        except ValueError:
            raise ValueError(f"--tolerance {name}: expected a percentage (1%) or a fraction (0.01), "
                             f"got {text!r}") from None
        values[name] = v
    return Tolerances(**values)


class TerminalProgress:
    """A progress bar on stderr, drawn only when stderr is a terminal (silent otherwise).

    Call it as ``progress(done, total, failed)``; :meth:`close` ends the line.
    """

    def __init__(self, label: str = "montecarlo", stream=None, width: int = 30):
        self.stream = stream or sys.stderr
        self.label, self.width = label, width
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self._t0 = time.monotonic()
        self._drawn = False

    def __call__(self, done: int, total: int, failed: int = 0):
        if not self.enabled:
            return
        n = int(self.width * done / total) if total else self.width
        elapsed = time.monotonic() - self._t0
        eta = elapsed / done * (total - done) if done else 0.0
        self.stream.write(f"\r{self.label} [{'#' * n}{'.' * (self.width - n)}] {done}/{total}"
                          f"  failed {failed}  {elapsed:5.0f} s (eta {eta:4.0f} s) ")
        self.stream.flush()
        self._drawn = True

    def close(self):
        if self.enabled and self._drawn:
            self.stream.write("\n")
            self.stream.flush()
