"""The report's section on identification: the bench procedure, the fits on rehearsal recordings,
and the closed loop across the identified b and T_f (why the two numbers matter).

No bench recordings ship with the toolkit, so the section fits synthetic recordings of the
configured rig (:mod:`pendulab.cosim.identify.simulate`, with noise and offsets), labelled as
such; a lab runs the same fits on its own files with ``pendulab identify``.
"""
from __future__ import annotations

import html
from pathlib import Path

__all__ = ["identify_section", "render_identify"]


def _save(fig, path: Path) -> str:
    from pendulab.report.background import save_png

    return save_png(fig, path)


def identify_section(config, figs: Path, quick: bool = False, seed: int = 1) -> dict:
    """Fit rehearsal recordings of ``config``'s rig and run the study; a JSON-ready dict for the page."""
    from pendulab.cosim.identify import (PROCEDURES, fit_ramp, fit_step, fit_swing, identification_study,
                                         simulate_ramp, simulate_step, simulate_swing)

    rig = config.rig
    recs = {"swing": simulate_swing(rig, seed=seed, t0_s=3.2, source="synthetic swing"),
            "ramp": simulate_ramp(rig, seed=seed, t0_s=1.7, source="synthetic ramp"),
            "step": simulate_step(rig, seed=seed, source="synthetic step")}
    inertia = "config" if config.source_of("pendulum.I_cm") == "config" else "fit"   # as identify swing's auto
    fits = {"swing": fit_swing(recs["swing"], rig, inertia=inertia), "ramp": fit_ramp(recs["ramp"], rig),
            "step": fit_step(recs["step"], rig)}
    out = {"procedures": dict(PROCEDURES), "fits": {}}
    for name, r in fits.items():
        out["fits"][name] = {**r.to_dict(), "figure": _save(r.plot(), figs / f"identify_{name}")}
    study = identification_study(fits["swing"].b, fits["ramp"]["Tf"], config, n_b=5 if quick else 9,
                                 t_end_s=10.0 if quick else 20.0)
    out["study"] = {**study.to_dict(), "figure": _save(study.plot(), figs / "identify_study")}
    return out


def _ci(e):
    return f"{e['value']:.4g} ({e['ci95'][0]:.4g} .. {e['ci95'][1]:.4g}) {html.escape(e['unit'])}"


def render_identify(d: dict) -> str:
    """The section's HTML, from :func:`identify_section`'s dict alone."""
    parts = ["<h2 id=\"identify\">Measuring the rig: hinge damping and motor friction</h2>",
             "<p>The thesis could not measure b (Section 6.1: 0.004 N m s/rad is a guess) and measured T_f "
             "twice with answers that disagree (eq. 5.1, Appendix A.5). <code>pendulab identify</code> fits them "
             "from three bench experiments. The fits below are on <b>synthetic</b> recordings of this rig "
             "(<code>pendulab identify simulate</code>: noise, offsets, an unknown start time), a rehearsal of "
             "the procedure.</p>", "<h3>The bench procedure</h3><ul>"]
    parts += [f"<li>{html.escape(t)}</li>" for t in d["procedures"].values()]
    parts.append("</ul><h3>Fits</h3>")
    rows = []
    for name, f in d["fits"].items():
        for key, e in f["estimates"].items():
            told = key not in f.get("undecided", ())
            rows.append(f"<tr><td>{html.escape(name)}</td><td>{html.escape(key)}</td>"
                        f"<td>{_ci(e) if told else 'cannot tell: ' + _ci(e)}</td>"
                        f"<td>{html.escape(str(f.get('source', '')))}</td></tr>")
    parts.append('<table id="identify-estimates"><thead><tr><th>experiment</th><th>parameter</th>'
                 '<th>value (95 % CI)</th><th>source</th></tr></thead><tbody>' + "".join(rows) + "</tbody></table>")
    for name, f in d["fits"].items():
        flags = "".join(f"<li>{html.escape(x)}</li>" for x in f["flags"])
        parts.append(f"<figure><img src=\"{html.escape(f['figure'])}\" alt=\"{name} fit\"><figcaption>"
                     f"{html.escape(name)}: the recording, the model and the residuals"
                     f"{'; structure OK' if f['structure_ok'] else '; STRUCTURE FLAGGED'}</figcaption></figure>"
                     + (f"<ul>{flags}</ul>" if flags else "")
                     + f"<pre>{html.escape(f['toml'])}</pre>")
    s = d["study"]
    parts.append("<h3>Why it matters: the closed loop across the identified values</h3>")
    parts.append(f"<p id=\"identify-verdict\">{html.escape(s['verdict'])}</p>")
    head = "".join(f"<th>T_f = {t:.3g} N m</th>" for t in s["tf_values"])
    body = []
    for b in s["b_values"]:
        cells = []
        for j in range(len(s["tf_values"])):
            r = next(r for r in s["rows"] if r["b"] == b and r["tf_index"] == j)
            cells.append("<td>fell</td>" if r["fell"] else f"<td>{r['alpha_amplitude_deg']:.3g}</td>")
        body.append(f"<tr><td>{b:.4g}</td>{''.join(cells)}</tr>")
    parts.append(f'<table id="identify-study"><thead><tr><th>plant b (N m s/rad)</th>{head}</tr></thead>'
                 f'<tbody>{"".join(body)}</tbody></table>')
    parts.append(f"<figure><img src=\"{html.escape(s['figure'])}\" alt=\"identification study\"><figcaption>alpha "
                 f"amplitude (deg) of the loop with K placed at the identified b, against the plant's b"
                 f"</figcaption></figure>")
    return "\n".join(parts)
