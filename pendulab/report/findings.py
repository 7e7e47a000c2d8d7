"""The report's findings: plain sentences drawn from its own numbers, each filed under its section.

:func:`findings` reads ``report.json``'s data (nothing else) and words what it found for the rig in
hand, quoting its numbers, the thesis's figures beside them where they apply; each sentence carries
the id of the page section it belongs under (``design``, ``closed-loop``, ``real-parts``, ...), so
that the page can show it there and its first screen need not list them all.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["findings", "conclusions"]


class _Findings(list):
    """A list of sentences that files each under ``section`` as it is appended."""

    section = "conclusion"

    def __init__(self):
        super().__init__()
        self.sections = []

    def append(self, text):
        super().append(text)
        self.sections.append(self.section)

    def extend(self, texts):
        for t in texts:
            self.append(t)

    def __iadd__(self, texts):
        self.extend(texts)
        return self

    def rows(self) -> list[dict]:
        return [{"section": s, "text": t} for s, t in zip(self.sections, self)]


def _max_re(poles):
    return max(p[0] for p in poles)


def conclusions(data: dict) -> list[str]:
    """Plain sentences drawn from the report's own results, worded for the rig in hand (each quotes
    its numbers; the thesis's figures stand beside them where they apply)."""
    return [f["text"] for f in findings(data)]


class _Rig:
    """What the sentences say of the rig in hand: its name, whether it is the thesis's, its figures."""

    def __init__(self, data: dict):
        self.info = data.get("rig") or {"thesis": data.get("source") == "<thesis>", "name": "the rig",
                                        "kbp_kb_v_per_deg": 0.014529 * 9.81, "Tf_nm": 0.0306}
        self.thesis = bool(self.info["thesis"])
        self.name = self.info["name"]
        self.Name = self.name[0].upper() + self.name[1:]

    def beside(self, text: str) -> str:
        return f" (the thesis: {text})" if self.thesis else f" (the thesis's rig: {text})"


def findings(data: dict) -> list[dict]:
    """:func:`conclusions`' sentences, each with the page section it belongs under:
    ``[{"section": "closed-loop", "text": "..."}, ...]`` (the page shows each under its section)."""
    out = _Findings()
    rig = _Rig(data)
    for section, step in (("design", _design), ("studies", _studies), ("closed-loop", _bench),
                          ("circuits", _circuits), ("montecarlo", _montecarlo)):
        out.section = section
        step(out, data, rig)
    out.section = "real-parts"
    if "dc_errors" in data:
        from pendulab.report.dcerrors import dc_conclusions

        out += dc_conclusions(data["dc_errors"])
    out.section = "identify"
    _identify(out, data)
    out.section = "balance"
    if "balance" in data:
        from pendulab.report.balance import balance_conclusions

        out += balance_conclusions(data["balance"])
    out.section = "verdict"
    out.append("What it would take: remove the dead zone (a torque loop around the motor, Section 6.2) or "
               "compensate it to within the fraction above; calibrate K_sys to the sensor chain as built, or "
               "buffer the bridge; place the poles on a model that includes the hinge reaction"
               + ("; trim the chain's DC offsets (the trim procedure below)" if "dc_errors" in data else "")
               + ("; and keep the hinge damping well away from b*, where no controller reaches the falling "
                  "mode (the lighter pendulum below)." if "balance" in data else "."))
    return out.rows()


def _design(out, data, rig):
    """K on eq. (2.66) and on the derived plant."""
    cs = data["cosim"]
    d_own = data["designs"]["thesis"]["closed_loop_poles"]
    cross = data["thesis_K_on_derived_poles"]
    out.append(
        f"On the linear model of eq. (2.66), the gain K placed for {rig.name} puts the poles where designed "
        f"(largest real part {_max_re(d_own):.3g} 1/s), and the ideal loop settles "
        f"(as Figure 6-1: |alpha| over the second half ≤ {cs['fig6_1']['alpha_amplitude_deg']:.2g}°). "
        f"On the plant derived from first principles, which keeps the hinge damping's reaction on the "
        f"base, the same gain leaves a pole at {_max_re(cross):+.3g} 1/s: "
        + ("the pendulum falls" if cs["derived_thesis_K"]["fell"] else
           f"alpha oscillates by {cs['derived_thesis_K']['alpha_amplitude_deg']:.3g}°")
        + ". Placing K on the derived model "
        + ("balances it" if not cs["derived_own_K"]["fell"] else "does not balance it either") + ".")


def _studies(out, data, rig):
    """The dead zone's limit cycle, simulated and by the describing function."""
    cs = data["cosim"]
    a1, a10 = cs["fig6_2a"]["alpha_amplitude_deg"], cs["fig6_2b"]["alpha_amplitude_deg"]
    full = data.get("df_full_deadzone") or {}
    dz_rows = data["studies"]["deadzone"]["rows"]
    per_fraction = [r["df_alpha_amplitude_deg"] / r["deadzone_fraction"] for r in dz_rows
                    if r["deadzone_fraction"] and r.get("df_alpha_amplitude_deg")]
    tf = rig.info["Tf_nm"]
    sentence = (f"The motor's dead zone alone is enough: at 1 % of {rig.name}'s T_f = {tf:.3g} N·m the ideal loop "
                f"holds a limit cycle of ±{a1:.2g}° in alpha and at 10 % ±{a10:.2g}°"
                + rig.beside("about ±2° and ±20°, Figure 6-2") + ".")
    if per_fraction:
        k = float(np.median(per_fraction))
        sentence += (f" The describing function predicts the amplitude in proportion to T_f "
                     f"({k / 100:.3g}° per 1 %)")
        if full.get("exists"):
            sentence += (f"; at the full dead zone ({tf:.3g} N·m) it predicts ±{full['alpha_amplitude_deg']:.3g}°"
                         + (", far past the ±45° range limit, so the rig as built could not balance"
                            if full["alpha_amplitude_deg"] > 45 else ""))
        sentence += (f". For |alpha| below 1° the dead zone would have to be under {100 / k:.2g} % of "
                     f"T_f, i.e. the friction must be compensated to better than that.")
    out.append(sentence)


def _bench(out, data, rig):
    """The ngspice loop with the full dead zone and the compensator, on T_f and on A.5's thresholds."""
    cs = data["cosim"]
    bench = cs.get("spice_bench")
    if bench is not None:
        found = ", as the thesis found (section 5.2)" if rig.thesis else " (on the thesis's rig it did not either, section 5.2)"
        out.append(f"On the bench, with the full dead zone and the Appendix A.5 compensator in {rig.name}'s chain, "
                   "the ngspice loop " + (f"falls ({bench['fell_reason']}, after {bench['fall_time_s']:.2g} s)"
                                          if bench["fell"] else f"holds ±{bench['alpha_amplitude_deg']:.2g}°")
                   + (f": preloading does not rescue it{found}." if bench["fell"] else "."))
    a5 = cs.get("spice_bench_a5")
    if a5 is not None and bench is not None:
        held = f"holds ±{a5['alpha_amplitude_deg']:.2g}°" if not a5["fell"] else \
            f"falls too ({a5['fell_reason']}, after {a5['fall_time_s']:.2g} s)"
        out.append("That verdict rests on which dead zone the motor has. The thesis measured it twice: as "
                   "T_f either way (eq. 5.1), and as the +0.12 V / -0.08 V thresholds the "
                   f"compensator was built for (Appendix A.5). With the latter the ngspice loop {held}"
                   + (": matched to the friction, the compensator keeps this loop up, so the bench's "
                      "failure points at a friction unlike the compensator's preload."
                      if not a5["fell"] and bench["fell"] else "."))


def _circuits(out, data, rig):
    """The circuits against their targets, and the bridge's slope against the nominal K_sys."""
    cs = data["cosim"]
    comp = {(c["circuit"], c["quantity"]): c for c in data["comparisons"]}
    missed = sorted({c["circuit"] for c in data["comparisons"] if not c["ok"]})
    out.append(f"{rig.Name}'s circuits measure within tolerance of their own targets"
               + (f", except {', '.join(missed)}" if missed else "")
               + " (each target from the configuration, or the design's own figures; table below).")
    bg = comp.get(("bridge", "bridge_gain_v_per_deg"))
    if not bg or bg["measured"] is None:
        return
    nominal = rig.info["kbp_kb_v_per_deg"]
    err = 100.0 * (bg["measured"] / nominal - 1.0)
    m, mc_ = cs["measured"], cs["measured_cal"]
    out.section = "closed-loop"
    out.append(
        f"The bridge's overall slope is {bg['measured']:.4g} V/deg against the K_bp·K_b = {nominal:.4g} V/deg "
        f"the rig's nominal K_sys divides by ({err:+.1f} %)"
        + (", because the diff amp loads the pot's wiper" if err < -1 else "")
        + ". With that nominal K_sys the measured-circuit loop "
        + (f"falls ({m['fell_reason']})" if m["fell"] else f"holds ±{m['alpha_amplitude_deg']:.2g}°")
        + ", and with K_sys calibrated to the measured bridge and differentiator it "
        + ("settles" if not mc_["fell"] and mc_["settling_time_s"] is not None else
           ("stands" if not mc_["fell"] else f"falls ({mc_['fell_reason']})"))
        + "; ngspice in lock step agrees ("
        + ("falls" if cs["spice"]["fell"] else "stands") + " / "
        + ("falls" if cs["spice_cal"]["fell"] else "stands") + ").")
    if "spice_buffered" in cs:
        b = cs["spice_buffered"]
        out.append("The hardware fix: with voltage followers on both bridge nodes (the bridge's "
                   "`buffered` option) the ngspice loop with the nominal K_sys "
                   + (f"falls ({b['fell_reason']})" if b["fell"] else
                      ("settles" if b["settling_time_s"] is not None else
                       f"stands, ±{b['alpha_amplitude_deg']:.2g}°")) + ".")


def _montecarlo(out, data, rig):
    """Each Monte Carlo's stability yield on eq. (2.66)."""
    for mc in data["montecarlo"].values():
        rows = {r["criterion"]: r for r in mc["yield"]}
        stable = next((r for k, r in rows.items() if "stable" in k and "thesis" in k), None)
        if stable is None or not stable["of"]:
            continue
        tol = ", ".join(f"{k} {v}" for k, v in mc["tolerances"].items())
        nominal = mc.get("nominal_stable", {}).get("thesis")
        out.append(f"Monte Carlo, {mc['label']} (tolerances {tol}): {stable['passed']} of {stable['of']} "
                   f"samples give a stable loop on the eq. (2.66) model ({100 * stable['fraction']:.0f} %)"
                   + ("; the nominal parts already fail, before any tolerance" if nominal is False else
                      "; the nominal parts are stable, so the spread of the parts decides") + ".")


def _identify(out, data):
    """How well b must be known, and how well the swing experiment knows it."""
    st = data.get("identify", {}).get("study")
    if st and isinstance(st["stable_b_range"][0], (int, float)) and math.isfinite(st["stable_b_range"][0]):
        b, lo = st["b"], st["stable_b_range"][0]
        half = 100 * (b["ci95"][1] - b["ci95"][0]) / 2 / b["value"]
        out.append(f"How well b must be known: K placed at b = {b['value']:.3g} N m s/rad keeps the loop stable only "
                   f"for a plant b above {lo:.3g} ({100 * (lo / b['value'] - 1):+.0f} %); the swing experiment "
                   f"(pendulab identify) pins b to +/-{half:.1g} % on a rehearsal recording"
                   + (", inside that margin." if st["balances_across_ci"] else ", and the loop still fails inside "
                      "that interval."))
