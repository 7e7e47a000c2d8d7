"""Issue 28 item 3, each reproducer in its own terms: bounds checked once at the boundary in the
same words, estimates that are not finite refused, public constructors that validate."""
import csv

import numpy as np
import pytest


@pytest.mark.parametrize("argv, says", [
    (["balance", "--workers", "100000"], "--workers must be an integer between 1 and 256, got 100000"),
    (["balance", "--workers", "0"], "--workers must be an integer between 1 and 256, got 0"),
    (["balance", "--samples", "10000000000"], "--samples must be an integer between 1 and 100000, got 10000000000"),
    (["montecarlo", "--samples", "10000000000"], "--samples must be an integer between 1 and 100000, got 10000000000"),
    (["montecarlo", "--workers", "100000"], "--workers must be an integer between 1 and 256, got 100000"),
    (["balance", "--dask", "garbage"], "--dask must be a scheduler address"),
    (["trim", "--samples", "10000000000"], "--samples must be an integer between 0 and 100000"),
    (["identify", "simulate", "ramp", "--tau-c=-1"], "--tau-c applies to the swing experiment, not ramp"),
    (["identify", "simulate", "swing", "--tau-c=-1"], "--tau-c must be a non-negative finite number"),
    (["identify", "simulate", "step", "--c", "0.1", "--b", "0.001"], "--b applies to the swing experiment"),
    (["identify", "simulate", "swing", "--rate", "1e12"], "--rate must be a sampling rate in (0, 100000] Hz"),
    (["identify", "simulate", "swing", "--noise", "1e9"], "--noise must be a noise std in [0, 10] V"),
    (["identify", "simulate", "swing", "--t0", "1e300"], "--t0 must be a start time"),
    (["identify", "simulate", "swing", "--seed", "99999999999999999999"], "--seed must be an integer between 0"),
], ids=lambda v: " ".join(v) if isinstance(v, list) else "")
def test_a_number_out_of_range_is_one_line_and_exit_2(argv, says, run_cli, tmp_path):
    code, lines = run_cli(argv + (["--out", str(tmp_path / "x.csv")] if argv[:2] == ["identify", "simulate"] else []))
    assert code == 2 and len(lines) == 1 and says in lines[0], lines


@pytest.mark.parametrize("var, value, says", [
    ("PENDULAB_BATCH_THREADS", "x", "PENDULAB_BATCH_THREADS must be an integer between 1 and 256 (threads), got 'x'"),
    ("PENDULAB_BATCH_THREADS", "0", "between 1 and 256"),
    ("PENDULAB_BATCH_THREADS", "100000", "between 1 and 256"),
])
@pytest.mark.parametrize("argv", [["cosim", "--t-end", "0.05"], ["montecarlo", "--samples", "1"], ["design"]],
                         ids=["cosim", "montecarlo", "design"])
def test_a_bad_environment_variable_is_exit_2_in_every_command(var, value, says, argv, run_cli, monkeypatch):
    code, lines = run_cli(argv, {var: value})
    assert code == 2 and len(lines) == 1 and says in lines[0], lines


def test_the_environment_variables_are_checked_where_read_too(monkeypatch):
    from pendulab.cosim import envvars

    monkeypatch.setenv("PENDULAB_BATCH_THREADS", " 3 ")
    assert envvars.batch_threads() == 3
    monkeypatch.setenv("PENDULAB_BATCH_THREADS", "-2")
    with pytest.raises(ValueError, match="PENDULAB_BATCH_THREADS"):
        envvars.batch_threads()


def test_identify_step_without_servo_drive_is_refused_not_printed_as_inf(run_cli, tmp_path):
    from pendulab.cosim.identify import simulate_step

    rec = simulate_step()
    path = tmp_path / "nodrive.csv"
    rec.to_csv(path)
    rows = list(csv.reader(path.read_text().splitlines()))
    i = rows[0].index("servo_v")
    for r in rows[1:]:
        r[i] = "0.0"
    with path.open("w", newline="") as f:
        csv.writer(f).writerows(rows)
    code, lines = run_cli(["identify", "step", str(path)])
    out = run_cli.out          # what the command printed
    assert code == 2 and len(lines) == 1 and "servo_v carries no drive" in lines[0], lines
    assert "inf" not in out


@pytest.mark.parametrize("dither, ok", [((0.1, 5e-324), False), ((0.1, 0.0), False), ((1e300, 1.0), False),
                                        ((float("nan"), 1.0), False), ((0.1, 1.0), True), ((0.05, 1e-3), True)])
def test_loop_config_dither_is_bounded(dither, ok):
    from pendulab.cosim.loop.loopconfig import LoopConfig

    if ok:
        assert LoopConfig(dither=dither).dither == dither
    else:
        with pytest.raises(ValueError, match=r"dither must be None or \(amplitude in \(0, 100\] V"):
            LoopConfig(dither=dither)


@pytest.mark.parametrize("kwargs, says", [
    (dict(title="t", body="R1 a 0 1k"), "Deck.body must be a tuple of text lines, got str"),
    (dict(title="t", body=("R1 a 0 1k",), analyses=(3,)), "Deck.analyses must be a tuple of OP, DC, AC and TRAN"),
    (dict(title="t", body=("R1 a 0 1k",), analyses="op"), "Deck.analyses must be a tuple"),
    (dict(title="t\n.control", body=()), "Deck.title must be one line"),
    (dict(title=3, body=()), "Deck.title must be text"),
    (dict(title="t", body=(".control\nquit\n.endc",)), "Deck.body[0]"),
    (dict(title="t", body=(3,)), "Deck.body[0] must be netlist text"),
    (dict(title="t", body=(), prints=("v(out) ; quit",)), "Deck.prints[0] must name a vector"),
    (dict(title="t", body=(), options=("quit",)), "Deck.options[0] must be a .options"),
    (dict(title="t", body=(), comments=("a\nb",)), "Deck.comments[0] must be one line"),
], ids=lambda v: "" if isinstance(v, dict) else v[:30])
def test_deck_validates_its_fields(kwargs, says):
    from pendulab.circuits.spice import Deck

    with pytest.raises(ValueError) as exc:
        Deck(**kwargs)
    assert says in str(exc.value)


def test_a_valid_deck_from_lists_is_frozen_as_tuples():
    from pendulab.circuits.spice import OP, Deck

    d = Deck("t", ["R1 a 0 1k"], [OP()])
    assert d.body == ("R1 a 0 1k",) and isinstance(d.analyses, tuple)
    assert d.text().splitlines()[1] == "R1 a 0 1k"


@pytest.mark.parametrize("t, says", [
    ([-1.7e308, 1.7e308], "t_s must be seconds"),
    ([1e300, 1.0000001e300, 1.0000002e300], "t_s must be seconds"),
    ([0.0, 1e7], "spanning at most"),
    ([1e9, 1e9 + 1e-6, 1e9 + 2e-6], "too far from zero to resolve"),
])
def test_a_recordings_time_is_checked_after_its_shift(t, says):
    from pendulab.cosim.identify.recording import Recording, RecordingError

    with pytest.raises(RecordingError, match=says):
        Recording.from_arrays(t, alpha_v=[0.0] * len(t))


def test_a_unix_time_stamp_is_still_a_start_time():
    from pendulab.cosim.identify.recording import Recording

    r = Recording.from_arrays([1.7e9 + i * 1e-3 for i in range(5)], alpha_v=[0.0] * 5)
    assert r.t0_s == 1.7e9 and r.t_s[0] == 0.0 and abs(r.t_s[-1] - 4e-3) < 1e-6


def test_a_csv_field_over_128_kib_is_a_clean_error(tmp_path, run_cli):
    path = tmp_path / "big.csv"
    path.write_text("t_s,alpha_v\n0," + "1" * 200_000 + "\n0.1,0\n")
    code, lines = run_cli(["identify", "swing", str(path)])
    assert code == 2 and len(lines) == 1 and "field larger than field limit" in lines[0], lines


@pytest.mark.parametrize("make", ["fifo", "dev-zero", "too-big"])
def test_a_recording_that_is_not_a_bounded_regular_file_is_refused(make, tmp_path, run_cli):
    # /dev/zero was read until the machine ran out of memory (the long fuzz profile found it)
    import os

    from pendulab.cosim.identify import recording

    path = tmp_path / "rec.csv"
    if make == "fifo":
        os.mkfifo(path)
    elif make == "dev-zero":
        path.symlink_to("/dev/zero")
    else:
        with path.open("wb") as f:
            f.truncate(recording.MAX_FILE_BYTES + 1)   # sparse: no disk used
    code, lines = run_cli(["identify", "swing", str(path)])
    says = "larger than 256 MiB" if make == "too-big" else "not a regular file"
    assert code == 2 and len(lines) == 1 and says in lines[0], lines
