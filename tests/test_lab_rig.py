"""A lab's own rig end to end (issue 11): its circuits measured and used by every fidelity, each
circuit judged against its own targets, a sizing pasted into a config of one section."""
import json

import pytest

from pendulab.cli.main import main


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _cosim(capsys, tmp_path, fidelity, *extra):
    code, out, err = run(capsys, "cosim", "--fidelity", fidelity, "--t-end", "3", "--calibrate", "--no-animation",
                         "--json", "--out", tmp_path / f"o_{fidelity}", "-q", "--opamp", "ua741_ideal", *extra)
    # (the error-free 741: the untrimmed datasheet offsets, the default, move the rest point to the range limit)
    assert code == 0, err
    return json.loads(out)


@pytest.fixture(scope="module")
def lab_toml(tmp_path_factory):
    """``size differentiator --kd 0.02 --w1 50 --toml``, the section alone as a lab's config."""
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["size", "differentiator", "--kd", "0.02", "--w1", "50", "--toml"]) == 0
    path = tmp_path_factory.mktemp("lab") / "lab.toml"
    path.write_text(buf.getvalue(), encoding="utf-8")
    return path


def test_the_sized_section_alone_is_a_config_merged_over_the_thesis_rig(capsys, lab_toml):
    text = lab_toml.read_text()
    assert "[circuits.differentiator]" in text and "[pendulum]" not in text
    assert "kd_s = 0.02" in text and "w1_rad_s = 50.0" in text and "R1 = " in text
    code, out, err = run(capsys, "config", "show", "--config", lab_toml)
    assert code == 0, err
    assert "merged over the thesis's rig" in out and "circuits.differentiator.kd_s" in out
    from pendulab.cosim.config import THESIS_CONFIG, read_config

    cfg = read_config(lab_toml)
    # the rig is the thesis's but for the gain the lab's circuit determines: K_d = R2 C1 (issue 23)
    d = cfg.circuit_designs()["differentiator"]
    assert cfg.rig == THESIS_CONFIG.rig.with_overrides(Kd=d.R2 * d.C1) and cfg.circuit_targets() == {
        "differentiator": {"kd_s": 0.02, "w1_rad_s": 50.0, "w2_rad_s": 352.0}}
    assert cfg.circuit_designs()["differentiator"].kd_s == pytest.approx(0.02, rel=0.01)


def test_analyze_judges_the_labs_circuit_against_its_own_targets(capsys, lab_toml):
    code, out, err = run(capsys, "analyze", "differentiator", "--config", lab_toml, "--strict", "--json")
    assert code == 0, err
    rows = {r["quantity"]: r for r in json.loads(out)["differentiator"]["comparisons"]}
    assert rows["kd_s"]["target"] == 0.02 and rows["w1_rad_s"]["target"] == 50.0
    assert rows["kd_s"]["source"] == "config [circuits.differentiator] kd_s"
    # measured by ngspice, within the 2 % tolerance of the lab's own targets (not the thesis's 0.0105)
    assert all(r["ok"] for r in rows.values())
    assert rows["kd_s"]["measured"] == pytest.approx(0.02, rel=0.02)
    assert rows["kd_s"]["thesis"] is None      # not the thesis's design: no thesis figure beside
    code, out, err = run(capsys, "analyze", "differentiator", "--config", lab_toml)
    assert code == 0 and "config [circuits.differentiator] kd_s" in out and "NO" not in out


def test_strict_names_each_circuit_that_misses_its_targets(capsys, tmp_path):
    # targets of a lab, parts left as the thesis's (R2 C1 = 0.0105 s): a miss of ~ -48 %
    path = tmp_path / "miss.toml"
    path.write_text("[circuits.differentiator]\nkd_s = 0.02\nR1 = 10.5e3\nC1 = 1e-6\nR2 = 10.5e3\nC2 = 270e-9\n"
                    "[circuits.range_limit]\nangle_limit_deg = 30.0\nRref_top = 49.9e3\nRref_bot = 10.2e3\n")
    # the error-free 741: with the datasheet part (the default) the untrimmed bridge misses its zero too
    code, out, err = run(capsys, "analyze", "differentiator", "range_limit", "bridge", "--config", path, "--strict",
                         "--opamp", "ua741_ideal")
    assert code == 1
    assert len(err.splitlines()) == 1 and err.startswith("pendulab: analyze --strict:")
    assert "differentiator misses kd_s" in err and "range_limit misses trip_pos_deg" in err
    assert "bridge" not in err
    assert "NO" in out
    # without --strict the table is shown and the status is 0
    assert run(capsys, "analyze", "differentiator", "--config", path)[0] == 0


def test_the_thesis_rig_keeps_its_thesis_figures_beside(capsys):
    code, out, err = run(capsys, "analyze", "differentiator", "--json", "--strict")
    assert code == 0, err
    rows = {r["quantity"]: r for r in json.loads(out)["differentiator"]["comparisons"]}
    assert rows["w1_rad_s"]["thesis"] == 95.9 and rows["w1_rad_s"]["thesis_source"].endswith("Appendix A.4")
    # the E-series parts give 95.2 rad/s: the design's own figure is the target
    assert rows["w1_rad_s"]["target"] == pytest.approx(95.24, abs=0.01)


def test_a_lab_circuit_changes_the_measured_and_the_spice_loop_alike(capsys, tmp_path, lab_toml):
    lab = {f: _cosim(capsys, tmp_path, f, "--config", lab_toml) for f in ("ideal", "measured", "spice")}
    thesis = {f: _cosim(capsys, tmp_path, f) for f in ("measured", "spice")}
    for f in ("measured", "spice"):
        assert not lab[f]["fell"] and not thesis[f]["fell"], f
        assert "differentiator" in lab[f]["characteristics"]
    assert "(thesis)" not in lab["measured"]["characteristics"].split("differentiator")[1].split(",")[0]
    # measured and spice agree on the lab's rig (3.16 vs 3.15 deg seen) ...
    assert lab["measured"]["alpha_amplitude_deg"] == pytest.approx(lab["spice"]["alpha_amplitude_deg"], rel=0.05)
    # ... and the lab's differentiator moves both away from the thesis rig's (2.30 / 2.25 deg) alike
    for f in ("measured", "spice"):
        ratio = lab[f]["alpha_amplitude_deg"] / thesis[f]["alpha_amplitude_deg"]
        assert ratio > 1.2, (f, ratio)
    assert lab["ideal"]["characteristics"].startswith("ideal gains")


def test_each_distinct_design_is_measured_once():
    from pendulab.analysis.cache import cache_info, design_key
    from pendulab.analysis.characteristics import measure_cached
    from pendulab.circuits.differentiator import Differentiator

    d = Differentiator.from_targets(kd_s=0.015)
    before = cache_info()
    a = measure_cached("differentiator", d)
    b = measure_cached("differentiator", Differentiator(**d.parts()))   # another object, same parts
    after = cache_info()
    assert design_key(d) == design_key(Differentiator(**d.parts()))
    assert after["misses"] - before["misses"] <= 1 and after["hits"] - before["hits"] >= 1
    assert a.figures == b.figures
    c = measure_cached("differentiator", d, targets={"kd_s": 0.03})
    assert c.comparisons[0].target == 0.03 and not c.comparisons[0].ok and c.figures == a.figures


def test_bridge_sizers_take_every_parameter_and_default_to_the_bridge_as_built(capsys):
    from pendulab.circuits.bridge import Bridge

    code, out, err = run(capsys, "size", "bridge-balance", "--r-pot", "5e3", "--json")
    assert code == 0, err
    d = json.loads(out)
    assert d["parts"]["R6"] == 470.0 and d["parts"]["R8"] == 1000.0
    assert d["parts"]["R8_wiper"] != pytest.approx(Bridge.balanced().R8_wiper, abs=1e-6)   # the 5 k pot moved it
    code, out, _ = run(capsys, "size", "bridge-balance", "--json")
    assert json.loads(out)["parts"]["R8_wiper"] == pytest.approx(Bridge.balanced().R8_wiper, abs=1e-12)


def test_bridge_slope_sizer_meets_its_slope_in_ngspice(capsys, tmp_path):
    code, out, err = run(capsys, "size", "bridge-slope", "--slope", "0.1", "--toml")
    assert code == 0, err
    path = tmp_path / "slope.toml"
    path.write_text(out)
    code, out, err = run(capsys, "analyze", "bridge", "--config", path, "--strict", "--json", "--opamp", "ua741_ideal")
    assert code == 0, err     # (the datasheet 741's untrimmed offset would miss the zero: R8 is trimmed on the bench)
    row = next(r for r in json.loads(out)["bridge"]["comparisons"] if r["quantity"] == "bridge_gain_v_per_deg")
    assert row["target"] == 0.1 and row["source"].startswith("config")
    assert row["measured"] == pytest.approx(0.1, rel=0.02)


def test_every_sizer_option_of_the_library_is_on_the_command_line():
    import inspect

    from pendulab.cli import size

    for kind, (key, build) in size.KINDS.items():
        parser = size._OptionError(prog=f"pendulab size {kind}")
        fn, renames = build(parser)
        dests = {renames.get(a.dest, a.dest) for a in parser._actions}
        missing = [n for n in inspect.signature(fn).parameters if n not in dests]
        assert not missing, (kind, missing)


@pytest.mark.parametrize("kind, argv", [
    ("diffamp", ["--gain", "5"]),
    ("bridge-balance", ["--r-pot", "5e3", "--beta0-deg", "10"]),
    ("bridge-slope", ["--slope", "0.12", "--r-pot", "20e3"]),
    ("summer", []),
    ("deadzone", ["--v-off-pos", "1.0"]),
    ("range-reference", ["--angle-limit-deg", "30"]),
], ids=["diffamp", "bridge-balance", "bridge-slope", "summer", "deadzone", "range-reference"])
def test_every_toml_section_reads_back_and_builds_the_sized_parts(capsys, tmp_path, kind, argv):
    from pendulab.circuits.sizing.toml import SECTION_OF
    from pendulab.cosim.config import read_config

    code, out, err = run(capsys, "size", kind, *argv, "--toml")
    assert code == 0, err
    path = tmp_path / "s.toml"
    path.write_text(out)
    cfg = read_config(path)
    code, js, _ = run(capsys, "size", kind, *argv, "--json")
    sized = json.loads(js)["parts"]
    circuit = next(v for k, v in SECTION_OF.items() if k.replace("_", "-") == kind or
                   (kind == "range-reference" and k == "range_reference"))
    design = cfg.circuit_designs()[circuit]
    names = {"w": "R8_wiper", "Rtop": "Rref_top", "Rbot": "Rref_bot"}
    for part, value in sized.items():
        if part.startswith(("invert", "P")) or (circuit == "summer" and part.startswith("w")):
            continue
        # a wiper is written to 4 decimals (docs/config.md), as the sizing's table shows it
        tol = 5e-5 if names.get(part, part).endswith("_wiper") else None
        assert getattr(design, names.get(part, part)) == pytest.approx(value, abs=tol), part
    if circuit == "summer":   # a summer is its parts: the gains it was sized for are a comment
        assert cfg.controller_source == "parts" and "# gains = " in out
    else:
        assert cfg.circuit_targets()[circuit]


def test_cosim_honours_the_configs_design_model(capsys, tmp_path):
    path = tmp_path / "derived.toml"
    path.write_text('[design]\nmodel = "derived"\n')
    for config, want in ((None, None), (path, "derived")):
        extra = ["--config", path] if config else []
        code, out, err = run(capsys, "cosim", "--model", "derived", "--t-end", "1", "--no-animation", "--out",
                             tmp_path / "c", "-q", *extra)
        assert code == 0, err
        written = json.loads((tmp_path / "c" / "cosim.json").read_text())
        assert written["config"]["design_model"] == want
    code, out, err = run(capsys, "cosim", "--t-end", "1", "--no-animation", "--out", tmp_path / "c",
                         "--config", path)
    assert "K placed on the derived model" in out
