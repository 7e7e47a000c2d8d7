"""Issue 28 item 4: every TOML the toolkit prints for a user to paste escapes the text it did not
choose (a recording's file name, a configuration's source): pasted and loaded, it adds no key."""
import tomllib

import pytest

from pendulab.circuits.tomltext import comment_text, toml_string
from pendulab.cli.main import main

HOSTILE = 'lab"\n[motor]\nKa = 0\n#\x00\x7f\\'


@pytest.mark.parametrize("text", [HOSTILE, "plain.csv", "é😀", "tab\there", "\r\n", "\\u0041"])
def test_a_string_and_a_comment_read_back_as_the_text(text):
    doc = tomllib.loads(f"k = {toml_string(text)}  # {comment_text(text)}\n")
    assert doc == {"k": text}


def _pasted(out: str) -> dict:
    section = out.split("config section to paste:\n", 1)[1]
    return tomllib.loads(section)


def test_identify_swing_on_a_hostile_file_name_pastes_as_its_own_section(tmp_path, capsys):
    from pendulab.cosim.identify import simulate_swing

    name = "swing\n[motor]\nKa = 0\n.csv"
    path = tmp_path / name
    simulate_swing().to_csv(path)
    assert main(["identify", "swing", str(path)]) == 0
    doc = _pasted(capsys.readouterr().out)
    assert "motor" not in doc and set(doc) <= {"friction", "pendulum", "identified"}, doc   # the name's [motor] Ka = 0 is not a key
    assert set(doc["friction"]) == {"b"} and set(doc.get("pendulum", {})) <= {"L", "I_cm"}, doc
    assert name in doc["identified"]["b"]["source"], doc   # the name kept whole, inside its string


def test_identify_ramp_on_a_hostile_file_name_pastes_as_its_own_section(tmp_path, capsys):
    from pendulab.cosim.identify import simulate_ramp

    path = tmp_path / 'ramp"\n[pendulum]\nL = 9\n.csv'
    simulate_ramp().to_csv(path)
    assert main(["identify", "ramp", str(path)]) == 0
    doc = _pasted(capsys.readouterr().out)
    assert "pendulum" not in doc and set(doc["motor"]) == {"Tf", "c"}, doc


def test_a_config_from_a_hostile_path_writes_toml_that_reads_back(tmp_path):
    from pendulab.cosim.config import THESIS_CONFIG, config_from_toml, read_config

    path = tmp_path / "rig\n[motor]\nKa = 0\n.toml"
    path.write_text("[friction]\nb = 0.001\n")
    config = read_config(path)
    text = config.to_toml()
    doc = tomllib.loads(text)
    assert doc["motor"] == tomllib.loads(THESIS_CONFIG.to_toml())["motor"]
    assert config_from_toml(text).rig == config.rig
