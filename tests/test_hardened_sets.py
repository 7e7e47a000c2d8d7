"""Issue 28 item 5: every multi-file output whole or not at all. Staged beside its folder and
moved in as one; a failure half-way (a full disk), Ctrl-C or SIGTERM leaves the earlier set; the
staging folder a SIGKILL leaves is removed by the next run."""
import errno
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from pendulab.circuits.atomic import atomic_directory, atomic_files, remove_stale_staging
from pendulab.cli.main import main

PENDULAB = [os.path.join(os.path.dirname(sys.executable), "pendulab")]


def _full_disk(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


def _leftovers(folder):
    return sorted(p.name for p in folder.parent.iterdir() if p.name.startswith(f".{folder.name}."))


def test_cosim_out_on_a_full_disk_keeps_the_earlier_set(tmp_path, monkeypatch, capsys):
    out = tmp_path / "cosim"
    assert main(["cosim", "--t-end", "0.3", "--no-animation", "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    import pendulab.cosim.loop.figures as plots

    monkeypatch.setattr(plots, "save_figure", _full_disk)   # the csv and json written, then the disk fills
    assert main(["cosim", "--t-end", "0.4", "--no-animation", "--out", str(out)]) == 2
    assert "No space left on device" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before     # the earlier set, whole
    assert _leftovers(out) == []


def test_identify_out_on_a_full_disk_writes_none_of_its_set_and_keeps_the_others(tmp_path, monkeypatch, capsys):
    from pendulab.cosim.identify import simulate_ramp, simulate_swing

    swing, ramp = tmp_path / "swing.csv", tmp_path / "ramp.csv"
    simulate_swing().to_csv(swing)
    simulate_ramp().to_csv(ramp)
    out = tmp_path / "identify"
    assert main(["identify", "ramp", str(ramp), "--out", str(out)]) == 0
    ramp_files = {p.name: p.read_bytes() for p in out.iterdir()}
    assert {"identify_ramp.json", "identify_ramp.toml", "identify_ramp.png"} <= set(ramp_files)
    import pendulab.cosim.loop.figures as plots

    monkeypatch.setattr(plots, "save_figure", _full_disk)
    assert main(["identify", "swing", str(swing), "--out", str(out)]) == 2
    capsys.readouterr()
    assert {p.name: p.read_bytes() for p in out.iterdir()} == ramp_files   # no half swing set
    assert _leftovers(out) == []
    monkeypatch.undo()
    assert main(["identify", "swing", str(swing), "--out", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"identify_swing.json", "identify_swing.toml", "identify_swing.png"} <= names and set(ramp_files) <= names


def test_a_dead_writers_staging_folder_is_removed_by_the_next_run(tmp_path):
    out = tmp_path / "report"
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f".report.{dead.pid}-abc123.tmp"
    stale.mkdir()
    (stale / "half.html").write_text("half")
    stale_old = tmp_path / f".report.{dead.pid}-abc123.old"
    stale_old.mkdir()
    live = tmp_path / f".report.{os.getppid()}-def456.tmp"   # a writer still running: left alone
    live.mkdir()
    with atomic_directory(out, marker="report.json") as tmp:
        (tmp / "report.json").write_text("{}")
    assert not stale.exists() and not stale_old.exists() and live.exists()
    assert (out / "report.json").read_text() == "{}"
    assert remove_stale_staging(out) == []


def test_atomic_files_moves_a_set_in_beside_what_is_there(tmp_path):
    out = tmp_path / "set"
    out.mkdir()
    (out / "other.txt").write_text("kept")
    with pytest.raises(KeyboardInterrupt):
        with atomic_files(out) as tmp:
            (tmp / "a.json").write_text("1")
            raise KeyboardInterrupt
    assert sorted(p.name for p in out.iterdir()) == ["other.txt"] and _leftovers(out) == []
    with atomic_files(out) as tmp:
        (tmp / "a.json").write_text("1")
        (tmp / "sub").mkdir()
        (tmp / "sub" / "b.txt").write_text("2")
    assert sorted(p.name for p in out.iterdir()) == ["a.json", "other.txt", "sub"] and _leftovers(out) == []


@pytest.mark.slow   # about 10 s: a report started, then terminated while it writes
def test_sigterm_cleans_the_reports_staging_folder(tmp_path):
    out = tmp_path / "report"
    p = subprocess.Popen(PENDULAB + ["report", "--samples", "2", "--out", str(out)], stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not _leftovers(out) and p.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    assert p.poll() is None and _leftovers(out), "the report never staged"
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 143 and err.strip().splitlines()[-1] == "pendulab: terminated", err
    assert _leftovers(out) == [] and not out.exists()
