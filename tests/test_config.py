"""The rig configuration (cosim/config.py) and ``pendulab config show``, through the real dispatcher."""
import argparse
import dataclasses
import tomllib

import pytest

from pendulab.cli.main import main
from pendulab.cosim.config import (THESIS_CONFIG, ConfigError, RigConfig, Tolerances, add_config_argument,
                          config_from_dict, config_from_toml, load_config, read_config)
from pendulab.cosim.plant.params import M_PENDULUM_TABLE_4_2, THESIS_RIG


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def thesis_tables() -> dict:
    """The thesis configuration as the tables of a TOML file (a fresh copy to edit)."""
    return tomllib.loads(THESIS_CONFIG.to_toml(comments=False))


def write_toml(tmp_path, text, name="rig.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# -- round trip ------------------------------------------------------------------------------------

@pytest.mark.parametrize("flags", [(), ("--no-comments",)], ids=["comments", "no-comments"])
def test_config_show_round_trips(capsys, flags):
    code, out, err = run(capsys, "config", "show", *flags)
    assert code == 0 and err == ""
    assert config_from_toml(out) == THESIS_CONFIG
    assert tomllib.loads(out)["pendulum"]["m"] == THESIS_RIG.m


def test_bare_config_command_shows_the_thesis_rig(capsys):
    code, out, _ = run(capsys, "config")
    assert code == 0 and config_from_toml(out) == THESIS_CONFIG


def test_a_labs_config_round_trips_through_show(capsys, tmp_path):
    cfg = THESIS_CONFIG.replace(
        rig=dataclasses.replace(THESIS_RIG, m=M_PENDULUM_TABLE_4_2, b=0.0),
        friction_model="coulomb", deadzone_fraction=0.1, design_model="derived",
        poles=(-3.0, -4.0, -8 + 1j, -8 - 1j),
        tolerances=Tolerances(R=0.05, C=0.1, pot=0.2, distribution="normal"),
        circuits={"differentiator": {"kd_s": 0.02, "r_series": "E24"}, "summer": {"Rf": 120e3, "opamp": "ideal"},
                  "bridge": {"R6": 510.0}, "range_limit": {"angle_limit_deg": 40.0}})
    path = write_toml(tmp_path, cfg.to_toml())
    code, out, err = run(capsys, "config", "show", "--config", path)
    assert code == 0, err
    back = config_from_toml(out)
    assert back == cfg and back.rig.m == M_PENDULUM_TABLE_4_2 and back.poles[2] == -8 + 1j
    assert back.circuits["differentiator"]["r_series"] == "E24"


def test_a_partial_table_keeps_its_defaults():
    data = thesis_tables()
    del data["pendulum"]["g"], data["friction"]["model"], data["design"], data["tolerances"]
    cfg = config_from_dict(data)
    assert cfg == THESIS_CONFIG


# -- the configuration reaches the designs -------------------------------------------------------------

def test_circuit_targets_and_parts_reach_the_designs():
    cfg = THESIS_CONFIG.replace(circuits={"differentiator": {"kd_s": 0.02}, "deadzone": {"R8": 11e3},
                                          "bridge": {"R6": 560.0}, "summer": {"opamp": "ideal"}})
    d = cfg.circuit_designs()
    assert d["differentiator"].kd_s == pytest.approx(0.02, rel=0.02)
    assert d["deadzone"].R8 == 11e3
    # the bridge is zeroed again with R8 after its parts change (section 5.1)
    thesis_bridge = THESIS_CONFIG.circuit_designs()["bridge"]
    assert d["bridge"].R6 == 560.0 and d["bridge"].R8_wiper != thesis_bridge.R8_wiper
    assert d["summer"].opamp.model == "ideal"


def test_the_summer_is_sized_for_the_configs_own_design():
    cfg = THESIS_CONFIG.replace(poles=(-3.0, -3.0, -9.0, -9.0))
    summer = cfg.circuit_designs()["summer"]
    for got, want in zip(summer.gains, -cfg.design.kz_sys):
        assert got == pytest.approx(want, rel=2e-3)
    thesis = THESIS_CONFIG.circuit_designs()["summer"]
    for got, want in zip(thesis.gains, -THESIS_CONFIG.design.kz_sys):
        assert got == pytest.approx(want, rel=2e-3)


def test_load_config_and_add_config_argument(tmp_path):
    parser = argparse.ArgumentParser()
    add_config_argument(parser)
    assert load_config(parser.parse_args([])) is THESIS_CONFIG
    path = write_toml(tmp_path, THESIS_CONFIG.replace(deadzone_fraction=0.1).to_toml())
    cfg = load_config(parser.parse_args(["--config", str(path)]))
    assert cfg.deadzone_fraction == 0.1 and cfg.source == str(path)
    assert read_config(path) == cfg


# -- errors: one line naming the key, the value and what was expected; exit status 2 ------------------

def _edit(fn):
    data = thesis_tables()
    data.setdefault("circuits", {})
    fn(data)
    return data


def _toml(data) -> str:
    cfg_lines = []

    def emit(prefix, table):
        scalars = {k: v for k, v in table.items() if not isinstance(v, dict)}
        subs = {k: v for k, v in table.items() if isinstance(v, dict)}
        if prefix:
            cfg_lines.append(f"[{prefix}]")
        from pendulab.cosim.config import _toml_value

        for k, v in scalars.items():
            cfg_lines.append(f"{k} = {_toml_value(v)}")
        for k, v in subs.items():
            emit(f"{prefix}.{k}" if prefix else k, v)

    emit("", data)
    return "\n".join(cfg_lines) + "\n"


ERROR_CASES = [
    (lambda d: d.__setitem__("colour", "red"), ["unknown key 'colour'", "top level"]),
    (lambda d: d["pendulum"].__setitem__("mass", 1.0), ["unknown key [pendulum] mass", "known keys: L, m, g"]),
    (lambda d: d["pendulum"].__setitem__("m", -0.0636), ["[pendulum] m must be a positive", "kg", "-0.0636"]),
    (lambda d: d["base"].__setitem__("M", -1.0), ["[base] M must be a non-negative", "-1.0"]),
    (lambda d: d["sensors"].__setitem__("Kt", "0.0286"), ["[sensors] Kt must be a number", "'0.0286'"]),
    (lambda d: d["friction"].__setitem__("model", "sticky"), ["[friction] model must be one of", "'sticky'"]),
    (lambda d: d["friction"].__setitem__("deadzone_fraction", -0.5), ["deadzone_fraction", "-0.5"]),
    (lambda d: d["design"].__setitem__("poles", [[-2.0, 1.5], -2.0, -10.0, -10.0]),
     ["[design] poles must be closed under complex conjugation"]),
    (lambda d: d["design"].__setitem__("poles", ["fast", -2.0, -10.0, -10.0]), ["[design] poles", "'fast'"]),
    (lambda d: d["design"].__setitem__("model", "cart"), ["[design] model must be one of", "'cart'"]),
    (lambda d: d["design"].__setitem__("method", "lqr"), ["unknown key [design] method"]),
    (lambda d: d["tolerances"].__setitem__("R", 1.5), ["[tolerances] tolerance R must be a fraction", "1.5"]),
    (lambda d: d["tolerances"].__setitem__("L", 0.1), ["unknown key [tolerances] L", "known keys: R, C, pot"]),
    (lambda d: d["tolerances"].__setitem__("distribution", "cauchy"), ["distribution", "'cauchy'"]),
    (lambda d: d["circuits"].__setitem__("amplifier", {"R1": 1.0}), ["unknown circuit [circuits.amplifier]",
                                                                     "differentiator"]),
    (lambda d: d["circuits"].__setitem__("differentiator", {"R9": 1e3}),
     ["unknown key [circuits.differentiator] R9", "kd_s", "C1"]),
    (lambda d: d["circuits"].__setitem__("differentiator", {"R1": -10.0}),
     ["[circuits.differentiator] R1 must be a positive", "-10"]),
    (lambda d: d["circuits"].__setitem__("summer", {"opamp": "lm358"}), ["opamp must be one of", "'lm358'"]),
    # an array where a part's name belongs (found by the fuzzer: an internal error before)
    (lambda d: d["circuits"].__setitem__("bridge", {"opamp": []}), ["[circuits.bridge] opamp must be one of", "got []"]),
    (lambda d: d["circuits"].__setitem__("differentiator", {"kd_s": -1.0}), ["[circuits.differentiator]", "kd_s"]),
    (lambda d: d.__setitem__("schema_version", 2), ["schema_version must be 1", "2"]),
]
ERROR_IDS = ["unknown-top", "unknown-pendulum-key", "negative-mass", "negative-base-mass", "string-number", "friction-model", "negative-fraction", "poles-conjugate",
             "poles-type", "design-model", "design-unknown", "tolerance-range", "tolerance-unknown",
             "distribution", "unknown-circuit", "unknown-part", "negative-part", "opamp", "opamp-array", "bad-target",
             "schema"]


@pytest.mark.parametrize("edit, needles", ERROR_CASES, ids=ERROR_IDS)
def test_bad_config_is_one_line_and_exit_2(capsys, tmp_path, edit, needles):
    data = _edit(edit)
    path = write_toml(tmp_path, _toml(data))
    for command in (("config", "show"), ("montecarlo", "--samples", "1")):
        code, out, err = run(capsys, *command, "--config", path)
        assert code == 2, (command, err)
        assert out == ""
        lines = err.splitlines()
        assert len(lines) == 1, err
        assert lines[0].startswith(f"pendulab: error: {path}")
        for needle in needles:
            assert needle in lines[0], (needle, lines[0])


def test_error_cases_are_valid_toml_and_otherwise_fine():
    # the error rows above edit exactly one thing: the unedited writer gives a good file
    assert config_from_toml(_toml(thesis_tables())) == THESIS_CONFIG


@pytest.mark.parametrize("text, needle", [
    ("[pendulum\nL = 1", "is not valid TOML"),
], ids=["syntax"])
def test_unparseable_or_empty_file(capsys, tmp_path, text, needle):
    path = write_toml(tmp_path, text)
    code, _, err = run(capsys, "config", "show", "--config", path)
    assert code == 2 and len(err.splitlines()) == 1 and needle in err


def test_missing_file_is_one_line(capsys, tmp_path):
    code, _, err = run(capsys, "config", "show", "--config", tmp_path / "nope.toml")
    assert code == 2 and len(err.splitlines()) == 1 and "cannot read" in err and "nope.toml" in err


@pytest.mark.parametrize("kwargs, exc, needle", [
    ({"friction_model": "glue"}, ConfigError, "[friction] model"),
    ({"poles": (1, 2, 3)}, ConfigError, "4 values"),
    ({"circuits": {"summer": {"Rx": 1.0}}}, ConfigError, "unknown key [circuits.summer] Rx"),
], ids=["friction", "pole-count", "summer-key"])
def test_rigconfig_validates_in_python_too(kwargs, exc, needle):
    with pytest.raises(exc) as info:
        RigConfig(**kwargs)
    assert needle in str(info.value)


@pytest.mark.parametrize("kwargs, needle", [
    ({"R": -0.01}, "tolerance R must be a fraction in [0, 1)"),
    ({"C": True}, "tolerance C"),
    ({"distribution": "triangular"}, "distribution must be one of uniform, normal"),
], ids=["negative", "bool", "distribution"])
def test_tolerances_validate(kwargs, needle):
    with pytest.raises(ValueError) as info:
        Tolerances(**kwargs)
    assert needle in str(info.value)


def test_circuit_switches_are_booleans():
    from pendulab.cosim.config import ConfigError, THESIS_CONFIG, config_from_toml

    text = THESIS_CONFIG.to_toml().replace("[circuits.bridge]\n", "[circuits.bridge]\nbuffered = true\n")
    cfg = config_from_toml(text)
    assert cfg.circuit_designs()["bridge"].buffered is True
    assert config_from_toml(cfg.to_toml()) == cfg
    with pytest.raises(ConfigError, match="buffered must be true or false"):
        config_from_toml(text.replace("buffered = true", "buffered = 1"))


@pytest.mark.parametrize("text", ["", "[pendulum]\nL = 0.05\n[circuits.differentiator]\nkd_s = 0.02\n"
                                      "[circuits.summer]\nopamp = \"ideal\"\n"], ids=["thesis", "lab"])
def test_a_configuration_pickles_to_an_equal_one(text):
    """A RigConfig travels to a worker process (its tables are read-only views, which do not pickle
    as they are): back as an equal configuration, its tables still read-only, its provenance kept."""
    import pickle
    from types import MappingProxyType

    cfg = config_from_toml(text, source="lab.toml") if text else THESIS_CONFIG
    cfg.circuit_designs()  # the cached designs stay behind
    back = pickle.loads(pickle.dumps(cfg))
    assert back == cfg and back is not cfg
    assert (back.source, back.given) == (cfg.source, cfg.given)
    assert isinstance(back.circuits, MappingProxyType)
    assert all(isinstance(t, MappingProxyType) for t in back.circuits.values())
    assert {k: dict(v) for k, v in back.circuits.items()} == {k: dict(v) for k, v in cfg.circuits.items()}
    assert back.circuit_designs() == cfg.circuit_designs()
    with pytest.raises(TypeError):
        back.circuits["bridge"] = {}
