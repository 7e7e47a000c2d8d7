"""The main job: from a rig (the thesis's, or a lab's own) to a verification report.

:func:`build_report` regenerates the decks, measures every circuit in ngspice, designs the
controller on both plant models, runs the closed loop in every fidelity, the thesis's studies and
a Monte-Carlo tolerance analysis, and writes ``DIR/report.json`` (every number the page shows) and
``DIR/index.html`` (a static page that opens from disk). The page is rendered from
``report.json``'s data alone, and its conclusion is drawn from those numbers, not written in
advance. Every file is written through a temporary file and a rename; ``index.html`` comes last,
so an interrupted run leaves no page that points at missing figures.
"""
from __future__ import annotations

import html
import math
import re
import time
from pathlib import Path


from pendulab.analysis.jsonio import SCHEMA_VERSION, atomic_write_bytes, dumps, to_jsonable
from pendulab.report.findings import conclusions, findings
from pendulab.report.schematics import build_section, render_section
from pendulab.report.verdict import render_verdict, verdict_data

__all__ = ["build_report", "render_html", "conclusions", "BALANCE_SAMPLES"]

#: samples of the report's balance search (the page says how many; a lab decides with
#: ``pendulab balance --samples 1000``). Up to 50 the search runs every screened option on all
#: samples in shared batches (three in all); the section is the report's longest path (issue 13).
BALANCE_SAMPLES = 50


def _say(progress, msg):
    if progress is not None:
        progress(msg)


def _save(fig, path: Path) -> str:
    from pendulab.report.background import save_png

    return save_png(fig, path)


def _collect(future, progress):
    """A background section's data, once it is done; the lines it said are said now."""
    data, said = future.result()
    for line in said:
        _say(progress, line)
    return data


def build_report(config=None, out_dir="out/report", **kw) -> Path:
    """Build the report (see :func:`_build_report`) all or nothing: into a temporary folder beside
    ``out_dir`` that then replaces it whole; an interrupted or failed run leaves the previous report."""
    from pendulab.circuits.atomic import atomic_directory

    target = Path(out_dir)
    with atomic_directory(target, marker="report.json") as tmp:
        index = _build_report(config, tmp, **kw)
    return target / index.relative_to(tmp)


def _build_report(config=None, out_dir="out/report", *, mc_samples: int = 40, workers: int = 2,
                 seed: int = 1, quick: bool = False, progress=None) -> Path:
    """Run everything and write the report; return the path of ``index.html``.

    Parameters
    ----------
    config : pendulab.cosim.config.RigConfig, optional
        The rig (default the thesis's).
    out_dir : path
        Output folder (created).
    mc_samples : int
        Monte-Carlo samples (plus the nominal design and the corners).
    workers : int
        ngspice worker processes for the Monte Carlo.
    seed : int
        Monte-Carlo seed.
    quick : bool
        Shorter runs and sparser studies (for tests); the page says so.
    progress : callable, optional
        ``progress(message)`` at each step.
    """
    from pendulab.cosim.config import THESIS_CONFIG

    config = config or THESIS_CONFIG
    out = Path(out_dir)
    figs = out / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    started = time.time()
    # two ngspice workers beside the main thread: the measurements split between them, then the
    # sections that need nothing else of the page, then the lock-step runs
    from pendulab.report.background import Background

    background = Background(workers=2)
    done = False
    try:
        index = _build_in(config, out, figs, started, background, mc_samples=mc_samples, workers=workers, seed=seed,
                          quick=quick, progress=progress)
        done = True
        return index
    finally:
        background.close(abort=not done)


def _error_free(designs: dict) -> dict:
    """The designs with the error-free 741 (``ua741_ideal``): the datasheet 741, every circuit's default,
    untrimmed moves the rest point by tens of degrees (the real-parts section shows it)."""
    from pendulab.circuits.models import OpAmp

    return {n: d.replace(opamp=OpAmp("ua741_ideal")) for n, d in designs.items()}


def _build_in(config, out, figs, started, background, *, mc_samples, workers, seed, quick, progress):
    """:func:`_build_report`'s work, with ``background`` (a :class:`pendulab.report.background.Background`)
    running the independent parts."""
    from pendulab.analysis.bode import AC_CIRCUITS, bode
    from pendulab.analysis.figures import bode_plot, plot_characteristic
    from pendulab.circuits.chain import Chain

    from pendulab.cosim.controller.calibrate import calibrated_params
    from pendulab.cosim.controller.compare import compare_models
    from pendulab.cosim.loop.figures import animate_cosim, plot_cosim, plot_study
    from pendulab.cosim.studies.describing import predict_for_config
    from pendulab.cosim.controller.design import closed_loop_poles, design_controller
    from pendulab.cosim.loop import simulate
    from pendulab.cosim.studies.montecarlo import run_montecarlo
    from pendulab.cosim.studies.sweeps import damping_study, deadzone_study
    from pendulab.cosim.studies.montecarlo.figures import characteristic_circuits
    from pendulab.cosim.config import THESIS_CONFIG

    rig = config.rig
    data: dict = {"schema_version": SCHEMA_VERSION, "source": config.source, "quick": bool(quick),
                  "generated_s": None}
    from pendulab.cosim.provenance import parts_table, rig_table

    thesis_rig = config == THESIS_CONFIG
    data["rig"] = {"thesis": bool(thesis_rig),
                   "name": "the thesis's rig" if thesis_rig else f"the rig of {config.source}",
                   "given": list(config.given or ()),
                   "kbp_kb_v_per_deg": rig.Kbp * rig.Kb * math.pi / 180.0, "Tf_nm": rig.Tf,
                   "deadzone_fraction": config.deadzone_fraction}
    data["rig_table"] = rig_table(config)
    data["parts_table"] = parts_table(config)
    steps = 7

    # 1. the decks -------------------------------------------------------------------------------
    _say(progress, f"[1/{steps}] regenerating the netlists")
    designs = config.circuit_designs()
    decks = {f"{name}.cir": d.netlist() for name, d in designs.items()}
    decks["chain.cir"] = Chain.default(gains=tuple(-config.design.kz_sys), designs=designs).netlist()
    for fname, text in decks.items():
        atomic_write_bytes(out / "netlists" / fname, text.encode("ascii"))
    data["netlists"] = [f"netlists/{f}" for f in decks]
    data["build"] = build_section(config, out)  # the boards' schematics and BOM (issue 25)

    # 2. every analysis ---------------------------------------------------------------------------
    _say(progress, f"[2/{steps}] measuring every circuit in ngspice")
    results = background.measure_all(designs, config.circuit_targets())
    data["analysis"] = {k: v.to_dict() for k, v in results.items()}
    # the sections that need none of the page's other results run beside it, in two workers (the
    # longest first); the balance search on these characteristics (handed to its worker's cache)
    from pendulab.report.background import measured_for_workers

    raw = measured_for_workers(results, designs)
    n_balance = 20 if quick else BALANCE_SAMPLES
    # first in, first out, the longest first (CPU on the quiet machine: real parts 12.7 s, the
    # search 9.6 s, identification 3.9 s, the rig change 3.2 s): real parts in one worker, the
    # search in the other, then the two short ones where a worker comes free, then the lock-step
    # cases; the page collects identification late, with the others, so nothing waits for it
    sections = {"dc_errors": background.section("dc_errors", config, figs, samples=8 if quick else 20, seed=seed,
                                                t_end_s=5.0 if quick else 8.0),
                "balance": background.section("balance", config, figs, raw, samples=n_balance, seed=seed),
                "identify": background.section("identify", config, figs, quick=quick),
                "rig_change": background.section("rig_change", config, figs, raw, samples=n_balance, seed=seed)}
    atomic_write_bytes(out / "analysis.json", (dumps({"schema_version": SCHEMA_VERSION, **data["analysis"]})
                                               + "\n").encode())
    data["circuit_figures"] = {}
    for name, ch in results.items():
        data["circuit_figures"][name] = _save(plot_characteristic(ch), figs / f"{name}_characteristic")
    data["bode_figures"] = {}
    for name in AC_CIRCUITS:
        b = bode(name, designs[name])
        data["bode_figures"][name] = _save(bode_plot(b), figs / f"bode_{name}")
    data["comparisons"] = [{"circuit": name, **c.to_dict()} for name, ch in results.items()
                           for c in ch.comparisons]

    # 3. the design on both models ----------------------------------------------------------------
    _say(progress, f"[3/{steps}] designing the controller on both plant models")
    data["designs"], made = {}, {}
    for model in ("thesis", "derived"):
        d = made[model] = design_controller(model, poles=list(config.poles), params=rig, summer=False)
        data["designs"][model] = {"K": d.K, "kz_sys": d.kz_sys,
                                  "closed_loop_poles": [[p.real, p.imag] for p in d.closed_loop_poles]}
    cross = closed_loop_poles(made["derived"].A, made["derived"].B, made["thesis"].K)
    data["thesis_K_on_derived_poles"] = [[p.real, p.imag] for p in cross]
    cmp = compare_models(rig, tuple(config.poles))
    data["model_comparison"] = cmp.to_dict()
    data["model_comparison_text"] = cmp.text()

    # 4. the closed loop in every fidelity ---------------------------------------------------------
    _say(progress, f"[4/{steps}] co-simulating (ideal, measured, spice)")
    t_end = 4.0 if quick else 10.0
    designs = _error_free(designs)  # the thesis's analysis: ua741_ideal, its swing Appendix A.5's 10.5 V
    trimmed = {k: v.to_dict() for k, v in background.measure_all(designs, config.circuit_targets()).items()}
    cal = calibrated_params(rig, trimmed)
    base = config.loop_config(params=rig, t_end_s=t_end, characteristics=trimmed, circuits=designs)
    buffered = {**designs, "bridge": designs["bridge"].replace(buffered=True).balanced()}
    # the rig as configured, in each fidelity (the first screen's verdict): its friction, its nominal
    # K_sys, no compensator, and the plant its [design] model names (as `pendulab cosim --config` runs it)
    own_model = config.design_model if config.given is not None and "design.model" in config.given else "thesis"
    as_configured = ("no friction" if config.friction_model == "none" else
                     f"{'dead zone' if config.friction_model == 'deadzone' else 'Coulomb friction'} "
                     f"{100 * config.deadzone_fraction:g} % of T_f"
                     + (" at A.5's thresholds" if config.asymmetric_deadzone else "")) + ", nominal K_sys"
    configured = base.replace(model=own_model, design_model=own_model, integral_gain=config.integral_gain)
    cases = [
        *((f"configured_{f}", f"{f}, the rig as configured ({as_configured})", configured.replace(fidelity=f))
          for f in ("ideal", "measured", "spice")),
        ("fig6_1", "ideal, thesis model, no dead zone (Figure 6-1)",
         base.replace(fidelity="ideal", friction="none")),
        ("fig6_2a", "ideal, thesis model, dead zone 1 % (Figure 6-2a)",
         base.replace(fidelity="ideal", friction="deadzone", deadzone_fraction=0.01)),
        ("fig6_2b", "ideal, thesis model, dead zone 10 % (Figure 6-2b)",
         base.replace(fidelity="ideal", friction="deadzone", deadzone_fraction=0.10)),
        ("derived_thesis_K", "ideal, derived plant, K placed on the thesis model (eq. 2.66), no dead zone",
         base.replace(fidelity="ideal", model="derived", design_model="thesis", friction="none")),
        ("derived_own_K", "ideal, derived plant, K placed on the derived model, no dead zone",
         base.replace(fidelity="ideal", model="derived", friction="none")),
        ("measured", "measured circuits, K_sys from the nominal sensor gains, no dead zone",
         base.replace(fidelity="measured", friction="none")),
        ("measured_cal", "measured circuits, K_sys calibrated to the measured bridge, no dead zone",
         base.replace(fidelity="measured", friction="none", params=cal)),
        ("spice", "ngspice in lock step, nominal K_sys, no dead zone",
         base.replace(fidelity="spice", friction="none")),
        ("spice_cal", "ngspice in lock step, calibrated K_sys, no dead zone",
         base.replace(fidelity="spice", friction="none", params=cal)),
        ("spice_cal_dz", "ngspice in lock step, calibrated K_sys, dead zone 1 %",
         base.replace(fidelity="spice", friction="deadzone", deadzone_fraction=0.01, params=cal)),
        ("spice_buffered", "ngspice in lock step, nominal K_sys, bridge nodes buffered, no dead zone",
         base.replace(fidelity="spice", friction="none", circuits=buffered)),
        ("spice_bench", "ngspice in lock step, calibrated K_sys, the full measured dead zone, "
                        "with the dead-zone compensator of Appendix A.5 (the bench)",
         base.replace(fidelity="spice", friction="deadzone", deadzone_fraction=1.0, compensator=True, params=cal)),
        ("spice_bench_a5", "ngspice in lock step, calibrated K_sys, the dead zone at Appendix A.5's own "
                           "thresholds (+0.12 V / -0.08 V), with the compensator built for them",
         base.replace(fidelity="spice", friction="deadzone", deadzone_fraction=1.0, asymmetric_deadzone=True,
                      compensator=True, params=cal)),
    ]
    data["cosim"] = {}
    gif_case = "fig6_2a"
    # the lock-step runs go to ngspice workers of their own, beside the rest of the report
    # (collected after the Monte Carlo); the entries keep the cases' order
    from pendulab.cosim.loop.lockstep import run_spice_here

    spice_runs = {k: background.submit(run_spice_here, c, timeout_s=max(120.0, 30 * c.t_end_s))
                  for k, _, c in cases if c.fidelity == "spice"}

    def cosim_entry(key, label, cfg, r):
        s = r.summary()
        entry = {"label": label, "fidelity": cfg.fidelity, "model": cfg.model,
                 "friction": cfg.friction, "deadzone_fraction": cfg.deadzone_fraction, **s}
        if cfg.fidelity == "measured" and cfg.characteristics is data["analysis"]:
            entry["characteristics"] = "this report's ngspice measurements (analysis.json)"
        entry["figure"] = _save(plot_cosim(r), figs / f"cosim_{key}")
        r.to_csv(out / "cosim" / f"{key}.csv")
        if key == gif_case:
            animate_cosim(r, figs / f"cosim_{key}.gif", size_in=5.0, dpi=80)
            entry["animation"] = f"figures/cosim_{key}.gif"
        data["cosim"][key] = entry
        _say(progress, f"      {key}: alpha amplitude {s['alpha_amplitude_deg']:.3g} deg"
             + (f", fell ({s['fell_reason']})" if s["fell"] else ""))

    for key, label, cfg in cases:
        data["cosim"][key] = None
        if key not in spice_runs:
            cosim_entry(key, label, cfg, simulate(cfg))

    # 5. the studies ------------------------------------------------------------------------------
    _say(progress, f"[5/{steps}] the dead-zone and damping studies")
    st_end = 15.0 if quick else 30.0
    fractions = (0.0, 0.01, 0.05, 0.1) if quick else (0.0, 0.0025, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2)
    dz = deadzone_study(fractions, base=base.replace(fidelity="ideal", friction="deadzone"), t_end_s=st_end)
    dampings = (0.0, 0.004, 0.008) if quick else (0.0, 0.001, 0.002, 0.004, 0.006, 0.008, 0.01)
    dm = damping_study(dampings, fraction=0.01, base=base.replace(fidelity="ideal", friction="deadzone"),
                       t_end_s=st_end)
    data["studies"] = {}
    for st in (dz, dm):
        data["studies"][st.name] = {**st.to_dict(), "figure": _save(plot_study(st), figs / f"study_{st.name}")}
    full = predict_for_config(base.replace(fidelity="ideal", friction="deadzone", deadzone_fraction=1.0))
    data["df_full_deadzone"] = full.to_dict()

    # 6. Monte Carlo ------------------------------------------------------------------------------
    _say(progress, f"[6/{steps}] Monte-Carlo tolerance analysis ({mc_samples} samples, {workers} workers)")

    said_at = [-1]

    def mc_progress(done, total, failed):
        # each tenth once (a sample's progress is reported per circuit measured: done repeats)
        if progress is not None and done != said_at[0] and (done == total or done % max(1, total // 10) == 0):
            said_at[0] = done
            progress(f"      {done}/{total} samples" + (f", {failed} failed" if failed else ""))

    # both studies on the same ngspice workers (a start costs 0.7 s of CPU); the second reuses every
    # design the first measured (run_montecarlo's reuse: only the trimmed circuits are measured again)
    from pendulab.analysis.runner import Runner

    mc_runners = [Runner(timeout_s=60.0) for _ in range(max(1, workers))]
    try:
        data["montecarlo"] = {}
        for key, cfg_mc, label, trim in (
                ("nominal", config, "K_sys from the rig's nominal sensor gains, parts as drawn", False),
                ("calibrated", config.replace(rig=cal),
                 "K_sys calibrated to the measured bridge, each sample trimmed on the bench (R8 zero, gain pots)",
                 True)):
            _say(progress, f"      {label}")
            said_at[0] = -1
            mc = run_montecarlo(cfg_mc, samples=mc_samples, seed=seed, runners=mc_runners, progress=mc_progress,
                                corners=not quick, trim=trim)
            mc.write(out / "montecarlo" / key, plots=False)
            data["montecarlo"][key] = {
                "label": label, "samples": mc.n_samples, "failed": mc.n_failed, "seed": mc.seed,
                "tolerances": mc.tolerances.to_dict(), "yield": mc.yield_table(), "method": mc.cosim_method,
                "nominal_stable": {m: bool(mc.stable(m, kind="nominal")[0]) for m in ("thesis", "derived")},
                "json": f"montecarlo/{key}/montecarlo.json",
                "histograms": _save(mc.plot_histograms(), figs / f"montecarlo_{key}_histograms"),
                # one figure per circuit: a single grid of every figure is unreadable at a page's width
                "characteristics": {name: _save(mc.plot_characteristics(circuit=name),
                                                figs / f"montecarlo_{key}_characteristics_{name}")
                                    for name in characteristic_circuits(mc)}}
    finally:
        for r in mc_runners:
            r.close()

    # the lock-step cases done by now are drawn while the sections still run (the page keeps the
    # cases' order: each entry's place was taken in step 4)
    for key, label, cfg in cases:
        if key in spice_runs and spice_runs[key].done():
            cosim_entry(key, label, cfg, spice_runs.pop(key).result())
    data["identify"] = _collect(sections["identify"], progress)
    # real parts: the datasheet 741's DC errors, the trim procedure, the rest point's spread
    _say(progress, "      real parts: DC errors and the trim procedure (datasheet 741)")
    data["dc_errors"] = _collect(sections["dc_errors"], progress)

    # balancing the rig as built: the controller search on a small sample
    _say(progress, "      balancing the rig as built (the controller search)")
    from pendulab.report.balance import balance_data

    searched = _collect(sections["balance"], progress).with_rig_change(*_collect(sections["rig_change"], progress))
    data["balance"] = balance_data(searched, lambda fig, stem: _save(fig, figs / stem))

    for key, label, cfg in cases:
        if key in spice_runs:
            cosim_entry(key, label, cfg, spice_runs[key].result())

    # 7. conclusion and page ----------------------------------------------------------------------
    _say(progress, f"[7/{steps}] writing the report")
    data["findings"] = findings(data)
    data["conclusions"] = [f["text"] for f in data["findings"]]
    data["generated_s"] = round(time.time() - started, 1)
    data = to_jsonable(data)
    data["verdict"] = to_jsonable(verdict_data(data))
    atomic_write_bytes(out / "report.json", (dumps(data) + "\n").encode())
    index = out / "index.html"
    atomic_write_bytes(index, render_html(data).encode("utf-8"))
    return index


# -- the page ---------------------------------------------------------------------------------------

def _f(v, spec=".5g"):
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        return "—" if not math.isfinite(v) else format(v, spec)
    return html.escape(str(v))


def _table(tid, head, rows):
    h = "".join(f"<th>{html.escape(c)}</th>" for c in head)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>" for r in rows)
    return f'<table id="{tid}"><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>'


def _img(src, alt, wide=False):
    cls = ' class="wide"' if wide else ""
    return (f'<figure{cls}><img src="{html.escape(src)}" alt="{html.escape(alt)}">'
            f'<figcaption>{html.escape(alt)}</figcaption></figure>')


_SECTIONS = (("verdict", "Verdict: does the rig balance, with what, what to change, what to trim"),
             ("rig", "The rig: parameters and parts"),
             ("circuits", "Circuits against their targets"), ("build", "Build: schematics and bill of materials"),
             ("design", "Plant models and design"),
             ("closed-loop", "Closed loop (error-free 741, ua741_ideal)"), ("studies", "Studies"),
             ("montecarlo", "Monte-Carlo tolerance analysis"),
             ("balance", "Balancing the rig as built"), ("data", "Data"))


def _h2(key):
    return f'<h2 id="{key}">{html.escape(dict(_SECTIONS)[key])}</h2>'


def _findings(key, by_section, title="Findings") -> str:
    texts = by_section.get(key)
    if not texts:
        return ""
    return (f'<div class="findings" id="findings-{key}"><b>{html.escape(title)}</b><ul>'
            + "".join(f"<li>{html.escape(t)}</li>" for t in texts) + "</ul></div>")


def _contents(parts) -> str:
    """The contents: every section the page has (each ``<h2>`` carries an id, or the page is wrong)."""
    page = "\n".join(parts)
    if re.search(r"<h2(?![^>]*\bid=)", page):
        raise ValueError("a report section (<h2>) without an id cannot be listed in the contents")
    found = re.findall(r'<h2 id="([^"]+)">(.*?)</h2>', page)
    return ('<nav id="contents"><b>Contents</b><ol>'
            + "".join(f'<li><a href="#{k}">{t}</a></li>' for k, t in found) + "</ol></nav>")


def _value(v):
    if v is None:
        return "—"
    if isinstance(v, bool):     # a switch of the configuration (asymmetric = false): in words, not Python's False
        return "yes" if v else "no"
    if isinstance(v, list):
        return html.escape(", ".join(_value(x) if not isinstance(x, list) else f"{x[0]:g}{x[1]:+g}j" for x in v))
    if isinstance(v, float):
        return format(v, ".6g")
    return html.escape(str(v))


def render_html(data: dict) -> str:
    """The page, from ``report.json``'s data alone."""
    parts = []
    cs = data["cosim"]
    info = data.get("rig") or {"thesis": data["source"] == "<thesis>", "name": data["source"], "given": []}
    parts.append("<h1>pendulab verification report</h1>")
    rig = "the thesis's rig (Sobhani 2003, thesis_init.m)" if info["thesis"] else \
        f"{data['source']}, merged over the thesis's rig (the file sets: {', '.join(info.get('given') or []) or 'nothing'})"
    parts.append(f"<p>Rig: {html.escape(rig)}. Generated in {_f(data['generated_s'], '.1f')} s"
                 + (" (quick mode: shortened runs)" if data["quick"] else "") + ".</p>")
    contents_at = len(parts)
    # each finding under the section that shows its evidence; the first screen answers (the verdict)
    found = data.get("findings") or [{"section": "verdict", "text": t} for t in data["conclusions"]]
    keys = {k for k, _ in _SECTIONS} | {"identify", "real-parts"}
    by_section: dict = {}
    for f in found:
        by_section.setdefault(f["section"] if f["section"] in keys else "verdict", []).append(f["text"])

    def h2(key):
        return _h2(key) + _findings(key, by_section)

    parts.append(_h2("verdict"))
    parts.append(render_verdict(data.get("verdict") or verdict_data(data), _table)
                 + _findings("verdict", by_section, "In one sentence"))

    parts.append(h2("rig"))
    if data.get("rig_table"):
        parts.append(_table("rig-parameters", ["section", "parameter", "value", "unit", "source", "what it is"],
                            [[html.escape(r["section"]), html.escape(r["key"]), _value(r["value"]),
                              html.escape(r["unit"]), html.escape(r["source"]), html.escape(r["note"])]
                             for r in data["rig_table"]]))
    if data.get("parts_table"):
        parts.append(_table("rig-parts", ["circuit", "part", "value", "unit", "source", "chosen for"],
                            [[html.escape(r["circuit"]), html.escape(r["part"]), _value(r["value"]),
                              html.escape(r["unit"]), html.escape(r["source"]), html.escape(r["note"])]
                             for r in data["parts_table"]]))

    parts.append(h2("circuits"))
    parts.append("<p>Each figure measured in ngspice against its own target: the configuration's target keys, "
                 "or the design's own figure from its parts; the thesis's figure beside it where the design is "
                 "the thesis's.</p>")
    rows = [[html.escape(c["circuit"]), html.escape(c["quantity"]), _f(c["target"]), _f(c["measured"]),
             (_f(c["error_pct"], "+.3f") + " %") if c["tolerance_kind"] == "rel" else _f(c["error"], "+.3g"),
             html.escape(c["unit"]), "yes" if c["ok"] else "<b>NO</b>", html.escape(c["source"]),
             _f(c.get("thesis")), _f(c["thesis_measured"])] for c in data["comparisons"]]
    parts.append(_table("circuits-table", ["circuit", "quantity", "target", "measured", "error", "unit",
                                           "within tolerance", "target from", "thesis", "thesis measured"], rows))
    for name, src in data["bode_figures"].items():
        parts.append(_img(src, f"Bode plot: {name} (ngspice beside the ideal transfer function)"))
    for name, src in data["circuit_figures"].items():
        parts.append(_img(src, f"measured characteristic: {name}"))
    parts.append("<p>Decks: " + ", ".join(f'<a href="{html.escape(p)}">{html.escape(p.split("/")[-1])}</a>'
                                          for p in data["netlists"]) + ".</p>")

    parts += [h2("build") + render_section(data["build"], _table)] if "build" in data else []
    parts.append(h2("design"))
    drows = []
    for model, d in data["designs"].items():
        drows.append([model] + [_f(k) for k in d["K"]] + [_f(k) for k in d["kz_sys"]] +
                     [html.escape(", ".join(f"{p[0]:.4g}{p[1]:+.4g}j" for p in d["closed_loop_poles"]))])
    parts.append(_table("designs", ["model", "K_alpha", "K_alpha_dot", "K_beta", "K_beta_dot",
                                    "Ksys_alpha", "Ksys_alpha_dot", "Ksys_beta", "Ksys_beta_dot",
                                    "closed-loop poles"], drows))
    parts.append("<p>K placed on the eq. (2.66) model, on the derived plant: poles "
                 + html.escape(", ".join(f"{p[0]:.4g}{p[1]:+.4g}j" for p in data["thesis_K_on_derived_poles"]))
                 + ".</p>")
    parts.append(f"<pre id=\"model-comparison\">{html.escape(data['model_comparison_text'])}</pre>")

    parts.append(h2("closed-loop"))
    hero = cs["fig6_2a"]
    parts.append(_img(hero["figure"], hero["label"]))
    if hero.get("animation"):
        parts.append(_img(hero["animation"], "the pendulum on its arcing base, " + hero["label"]))
    crow = [[html.escape(k), html.escape(c["label"]), _f(c["alpha_amplitude_deg"]), _f(c["theta_amplitude_deg"]),
             _f(c["peak_torque_nm"]), _f(c["fell"]), _f(c["settling_time_s"]),
             html.escape(c.get("characteristics", "")), _f(c.get("alpha_peak_deg")), _f(c.get("catch_time_s"))]
            for k, c in cs.items()]
    parts.append(_table("cosim", ["case", "run", "alpha late cycle (deg)", "theta amplitude (deg)",
                                  "peak torque (N m)", "fell", "settling time (s)", "characteristics",
                                  "alpha peak, whole run (deg)", "caught by (s)"], crow))
    for c in cs.values():
        parts.append(_img(c["figure"], c["label"]))

    parts.append(h2("studies"))
    for name, st in data["studies"].items():
        x = st["x_name"]
        srows = [[_f(r[x]), _f(r["threshold_nm"]), _f(r["sim_alpha_amplitude_deg"]),
                  _f(r["df_alpha_amplitude_deg"]), _f(r["thesis_alpha_deg"]), _f(r["fell"])] for r in st["rows"]]
        parts.append(f"<h3>{html.escape(name)}</h3>")
        parts.append(_table(f"study-{name}", [x, "T_f (N m)", "simulated alpha (deg)",
                                              "describing function alpha (deg)", "thesis (deg)", "fell"], srows))
        parts.append(_img(st["figure"], f"{name} study"))

    if "identify" in data:
        from .identify import render_identify

        head, rest = render_identify(data["identify"]).split("</h2>", 1)
        parts.append(head + "</h2>" + _findings("identify", by_section) + rest)

    parts.append(h2("montecarlo"))
    links = []
    for key, mc in data["montecarlo"].items():
        parts.append(f"<h3>{html.escape(mc['label'])}</h3>")
        parts.append(f"<p>{mc['samples']} samples (seed {mc['seed']}), {mc['failed']} failed; tolerances "
                     f"{html.escape(', '.join(f'{k} {v}' for k, v in mc['tolerances'].items()))}. "
                     f"{html.escape(mc['method'] or '')}</p>")
        if mc["yield"]:
            keys = list(mc["yield"][0])
            parts.append(_table(f"yield-{key}", keys, [[_f(r[k]) for k in keys] for r in mc["yield"]]))
        parts.append(_img(mc["histograms"], f"Monte Carlo ({mc['label']}): realised gains, poles and alpha amplitude",
                          wide=True))
        chars = mc["characteristics"]
        for circuit, src in (chars.items() if isinstance(chars, dict) else [("all", chars)]):
            parts.append(_img(src, f"Monte Carlo ({mc['label']}): {circuit}, measured characteristics", wide=True))
        links.append(f'<a href="{html.escape(mc["json"])}">{html.escape(mc["json"])}</a>')
    if "dc_errors" in data:
        from pendulab.report.dcerrors import render_dc_html

        head, rest = render_dc_html(data["dc_errors"], _table, _f).split("</h2>", 1)
        parts.append(head + "</h2>" + _findings("real-parts", by_section) + rest)
    if "balance" in data:
        from pendulab.report.balance import render_balance

        parts.append(h2("balance") + render_balance(data["balance"], _table, _f))
    parts.append(h2("data"))
    parts.append('<p>Data: <a href="report.json">report.json</a>, <a href="analysis.json">analysis.json</a>, '
                 + ", ".join(links) + ".</p>")
    style = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}"
             "nav{background:#f4f4f4;padding:.5em 1em;display:inline-block}"
             "table{border-collapse:collapse;margin:1em 0;font-size:90%}td,th{border:1px solid #bbb;"
             "padding:3px 6px;text-align:right}th{background:#eee}td:first-child,td:nth-child(2){text-align:left}"
             "img{max-width:min(100%,760px)}figure.wide img{max-width:100%}figure{margin:1em 0}"
             "figcaption{font-size:85%;color:#555}.findings{background:#f6f8fb;border-left:3px solid #8aa;"
             "padding:.3em 1em;margin:1em 0}#verdict-table td,#verdict-table th{text-align:left;vertical-align:top}pre{font-size:80%;"
             "overflow-x:auto;background:#f7f7f7;padding:1em}")
    parts.insert(contents_at, _contents(parts))
    return ("<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>pendulab report</title>"
            f"<style>{style}</style></head><body>" + "\n".join(parts) + "</body></html>\n")


