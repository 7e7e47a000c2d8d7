"""Issue 28 item 5, at the command line: ``cosim --out``, ``identify --out`` and ``balance --out``
stage their set beside the target. A SIGTERM sent while the set is being written (from outside,
as a user's ``kill`` does) exits 143 with one line, removes the staging folder and leaves the
earlier set as it was. What a SIGKILL leaves behind is removed by the next run of the command.
(``report``: tests/test_hardened_sets.py; the schematics, KiCad and BOM: issue 25's tests.)"""
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from pendulab.cli.main import main

#: runs ``main(argv)`` with the figure writer stalled inside the staging block: the moment a
#: signal is sent, the set is half written. It touches ``ready`` when it gets there.
_STALLED = textwrap.dedent("""
    import pathlib, sys, time
    import pendulab.cosim.loop.figures as plots

    def stall(*args, **kwargs):
        pathlib.Path(sys.argv[1]).write_text("in the staging folder")
        time.sleep(600)

    plots.save_figure = stall
    from pendulab.cli.main import main
    sys.exit(main(sys.argv[2:]))
""")


def _leftovers(folder):
    return sorted(p.name for p in folder.parent.iterdir() if p.name.startswith(f".{folder.name}."))


def _snapshot(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _stalled(argv, ready, sig):
    """Start ``pendulab argv`` stalled while it writes its set, send ``sig``; (status, stderr)."""
    p = subprocess.Popen([sys.executable, "-c", _STALLED, str(ready), *argv], stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not ready.exists() and p.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert ready.exists(), f"{argv} never reached its staging folder: {p.poll()} {p.stderr.read() if p.poll() is not None else ''}"
        p.send_signal(sig)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    ready.unlink()
    return p.returncode, err


def _check_signals(argv, out, tmp_path, capsys):
    """The earlier set survives a SIGTERM and a SIGKILL half-way; the next run removes the SIGKILL's
    staging folder and writes its set."""
    assert main(argv) == 0
    capsys.readouterr()
    before = _snapshot(out)
    assert before
    ready = tmp_path / "ready"
    code, err = _stalled(argv, ready, signal.SIGTERM)
    assert code == 143 and err.strip().splitlines()[-1] == "pendulab: terminated", err
    assert "Traceback" not in err
    assert _leftovers(out) == [] and _snapshot(out) == before      # cleaned, and the earlier set whole
    code, _ = _stalled(argv, ready, signal.SIGKILL)
    assert code == -signal.SIGKILL
    left = _leftovers(out)
    assert len(left) == 1 and _snapshot(out) == before            # a SIGKILL cannot clean: its folder stays
    assert main(argv) == 0                                        # ... until the next run of the command
    assert _leftovers(out) == []
    assert set(_snapshot(out)) == set(before)


@pytest.mark.slow   # about 15 s: two co-simulations in child processes, signalled while they write
def test_cosim_out_survives_sigterm_and_sigkill_while_writing(tmp_path, capsys):
    out = tmp_path / "cosim"
    _check_signals(["cosim", "--t-end", "0.3", "--no-animation", "--out", str(out)], out, tmp_path, capsys)


@pytest.mark.slow   # about 15 s: two identifications in child processes, signalled while they write
def test_identify_out_survives_sigterm_and_sigkill_while_writing(tmp_path, capsys):
    from pendulab.cosim.identify import simulate_swing

    swing = tmp_path / "swing.csv"
    simulate_swing(t_end_s=2.0).to_csv(swing)
    out = tmp_path / "identify"
    out.mkdir()
    (out / "notes.txt").write_text("the lab's own file, beside the sets")
    _check_signals(["identify", "swing", str(swing), "--out", str(out)], out, tmp_path, capsys)
    assert (out / "notes.txt").read_text() == "the lab's own file, beside the sets"


class _Searched:
    """In place of a balance search's result (minutes of search): what the writing does with it.
    Its set is a file, a folder, and then a SIGTERM to this process half-way, or a full disk."""

    def __init__(self, then):
        self.then = then

    def write(self, folder):
        (folder / "balance.json").write_text('{"new": true}')
        (folder / "decks").mkdir()
        (folder / "decks" / "chain.cir").write_text("* half\n")
        self.then()
        return [folder / "balance.json"]


def test_balance_out_is_staged_whole_under_sigterm_and_a_full_disk(tmp_path, monkeypatch, capsys):
    import errno

    import pendulab.cosim.balance.search as search

    out = tmp_path / "balance"
    out.mkdir()
    (out / "balance.json").write_text('{"earlier": true}')
    (out / "decks").mkdir()
    (out / "decks" / "chain.cir").write_text("* earlier\n")
    before = _snapshot(out)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f".balance.{dead.pid}-killed.tmp"   # what a SIGKILLed balance leaves
    stale.mkdir()
    (stale / "balance.json").write_text("half")

    def terminate():
        os.kill(os.getpid(), signal.SIGTERM)   # main()'s handler: the same path as a kill from outside
        time.sleep(1)

    def full():
        raise OSError(errno.ENOSPC, "No space left on device")

    argv = ["balance", "--samples", "1", "--out", str(out)]
    for then, code, line in ((terminate, 143, "pendulab: terminated"),
                             (full, 2, "pendulab: error: [Errno 28] No space left on device")):
        monkeypatch.setattr(search, "search_balance", lambda *a, _then=then, **k: _Searched(_then))
        assert main(argv) == code
        assert capsys.readouterr().err.strip().splitlines()[-1] == line
        assert _snapshot(out) == before and _leftovers(out) == []   # the stale folder went with the first
