"""--config FILE on every command: a lab's own rig changes what each command computes."""
import json

import pytest

from pendulab.cli.main import main


@pytest.fixture(scope="module")
def lab_toml(tmp_path_factory):
    from pendulab.cosim.config import THESIS_CONFIG

    text = THESIS_CONFIG.to_toml().replace("m = 0.0636", "m = 0.08", 1)
    assert "m = 0.08" in text
    path = tmp_path_factory.mktemp("lab") / "lab.toml"
    path.write_text(text)
    return str(path)


def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_design_uses_the_config(lab_toml, capsys):
    thesis = _json(capsys, ["design", "--json"])
    lab = _json(capsys, ["design", "--json", "--config", lab_toml])
    assert lab["K"] != pytest.approx(thesis["K"], rel=1e-3)
    poles = sorted(complex(*p).real for p in lab["closed_loop_poles"])
    assert poles == pytest.approx([-10, -10, -2, -2], abs=1e-4)  # a repeated pole is sensitive


def test_cosim_uses_the_config(lab_toml, tmp_path, capsys):
    argv = ["cosim", "--t-end", "2", "--no-animation", "--json", "--friction", "none"]
    thesis = _json(capsys, argv + ["--out", str(tmp_path / "a")])
    lab = _json(capsys, argv + ["--out", str(tmp_path / "b"), "--config", lab_toml])
    assert lab["peak_torque_nm"] != pytest.approx(thesis["peak_torque_nm"], rel=1e-3)


def test_size_summer_takes_the_configs_gains(lab_toml, capsys):
    thesis = _json(capsys, ["size", "summer", "--json"])
    lab = _json(capsys, ["size", "summer", "--json", "--config", lab_toml])
    assert lab["targets"] != thesis["targets"]


def test_netlists_with_a_config_need_a_folder(lab_toml, tmp_path, capsys):
    assert main(["netlists", "--config", lab_toml]) == 2
    assert "--config needs --dir" in capsys.readouterr().err
    assert main(["netlists", "--config", lab_toml, "--dir", str(tmp_path)]) == 0
    assert main(["netlists", "--config", lab_toml, "--dir", str(tmp_path), "--check"]) == 0
    # the lab's summer differs from the thesis's committed one
    from pendulab.circuits import NETLIST_DIR

    assert (tmp_path / "summer.cir").read_text() != (NETLIST_DIR / "summer.cir").read_text()


@pytest.mark.parametrize("argv", [["analyze", "deadzone"], ["bode", "differentiator"], ["study", "damping"],
                                  ["design"], ["cosim"], ["size", "summer"], ["montecarlo"], ["report"],
                                  ["config", "show"]],
                         ids=lambda a: a[0])
def test_missing_config_file_is_one_line(argv, tmp_path, capsys):
    assert main(argv + ["--config", str(tmp_path / "nope.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nope.toml" in err[0]
