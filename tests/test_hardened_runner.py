"""Issue 16, the runner: no stale result, no session-ending deck, no orphan, errors that say where.

Every test runs ngspice for real, in the runner's worker process.
"""
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from pendulab.analysis.ngspice import ConvergenceError, NetlistError
from pendulab.analysis.runner import Runner, WorkerCrash, check_deck, describe_status

OP_DECK = "op deck\nV1 a 0 DC 2\nR1 a b 1k\nR2 b 0 1k\n.op\n.end\n"
# a transient that runs for minutes: a 1 ns step over 10 s
SLOW_TRAN = "slow tran\nVIN in 0 SIN(0 1 1meg)\nR1 in out 1k\nC1 out 0 1n\n.tran 1n 10 0 1n\n.end\n"
FAST_TRAN = "fast tran\nVIN in 0 PULSE(0 1 0 1u 1u 1m 2m)\nR1 in out 1k\nC1 out 0 1u\n.tran 10u 2m\n.end\n"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is dead
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


def test_no_stale_result_after_a_keyboard_interrupt():
    """Interrupt a long .tran, then simulate an .op deck: the .op's own result comes back."""
    def interrupt(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGALRM, interrupt)
    try:
        with Runner(timeout_s=60) as r:
            signal.setitimer(signal.ITIMER_REAL, 1.5)
            with pytest.raises(KeyboardInterrupt):
                r.simulate(SLOW_TRAN)
            signal.setitimer(signal.ITIMER_REAL, 0)
            data = r.simulate(OP_DECK)
            assert [p.kind for p in data.plots] == ["op"]
            assert data.op.value("b") == pytest.approx(1.0)
            # and again: every later run is its own deck's
            assert [p.kind for p in r.simulate(FAST_TRAN).plots] == ["tran"]
            assert [p.kind for p in r.simulate(OP_DECK).plots] == ["op"]
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def test_a_reply_to_another_request_is_discarded():
    """A reply carrying another request's id (a late one) never becomes this run's result."""
    with Runner(timeout_s=60) as r:
        r.simulate(OP_DECK)                       # start the worker
        r._conn.send((-7, "simulate", FAST_TRAN))  # a request whose reply nobody waits for
        data = r.simulate(OP_DECK)
        assert [p.kind for p in data.plots] == ["op"]


@pytest.mark.parametrize("control", ["quit", "exit", "  QUIT", "op; quit", "exit 0"])
def test_a_deck_that_ends_the_session_is_refused_before_it_runs(control):
    deck = f"t\nV1 a 0 1\nR1 a 0 1k\n.op\n.control\nrun\n{control}\n.endc\n.end\n"
    with Runner(timeout_s=60) as r:
        with pytest.raises(NetlistError, match="may not end the ngspice session") as info:
            r.simulate(deck)
        assert info.value.line == control.strip()
        assert r.pid is None  # refused before any worker started
        # the next innocent run is unaffected (it used to fail with WorkerCrash)
        assert r.simulate(OP_DECK).op.value("b") == pytest.approx(1.0)


def test_quit_outside_a_control_block_is_not_a_command():
    # a node or element called "quit" is no session end
    assert check_deck("t\nRquit quit 0 1k\n.op\n.end\n")


def test_unknown_element_names_the_element_and_the_line(runner):
    with pytest.raises(NetlistError) as info:
        runner.simulate("t\nV1 a 0 1\nR1 a 0 1k\nZfoo a 0 1\n.op\n.end\n")
    assert info.value.line == "zfoo a 0 1"
    assert info.value.element == "zfoo"
    assert "zfoo a 0 1" in str(info.value) and "element zfoo" in str(info.value)
    assert "Unable to find definition" in info.value.message


def test_a_failed_op_is_called_the_operating_point_and_names_the_element(runner):
    deck = "t\nV1 a 0 1\nD1 a 0 dd\n.model dd D(IS=1e-300 N=0.001)\nR1 a 0 1k\n.op\n.end\n"
    with pytest.raises(ConvergenceError) as info:
        runner.simulate(deck)
    assert info.value.analysis == "operating-point"
    assert "DC" not in str(info.value).split(":")[0]
    assert info.value.element == "d1"
    assert info.value.line == "D1 a 0 dd"


def test_a_singular_op_names_the_node_and_a_line_that_uses_it(runner):
    with pytest.raises(ConvergenceError) as info:
        runner.simulate("t\nI1 0 a 1\nR1 a b 1k\nC1 b 0 1u\n.op\n.end\n")
    assert info.value.analysis == "operating-point"
    assert info.value.element == "a"
    assert info.value.line == "I1 0 a 1"


def test_worker_crash_says_the_real_signal():
    with Runner(timeout_s=60) as r:
        r.simulate(OP_DECK)
        pid = r.pid

        def kill_soon():
            time.sleep(1.0)
            os.kill(pid, signal.SIGSEGV)

        import threading

        t = threading.Thread(target=kill_soon)
        t.start()
        with pytest.raises(WorkerCrash) as info:
            r.simulate(SLOW_TRAN)
        t.join()
        assert info.value.status == -signal.SIGSEGV
        assert "killed by signal SIGSEGV (11)" in str(info.value)
        assert "None" not in str(info.value)
        assert r.simulate(OP_DECK).op.value("b") == pytest.approx(1.0)


def test_describe_status():
    assert describe_status(-9) == "killed by signal SIGKILL (9)"
    assert describe_status(3) == "exit status 3"


_PARENT = textwrap.dedent("""
    import sys
    from analysis.runner import Runner
    r = Runner(timeout_s=600)
    r.simulate(%r)
    print(r.pid, flush=True)
    r.simulate(%r)   # minutes of work: the parent is killed during it
""")


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
@pytest.mark.parametrize("in_thread", [False, True])
def test_worker_dies_with_its_parent_quietly(sig, in_thread):
    code = _PARENT % (OP_DECK, SLOW_TRAN)
    if in_thread:  # started from a pool thread: the parent watch, not PR_SET_PDEATHSIG
        code = ("import threading\ndef body():\n" + textwrap.indent(code, "    ")
                + "\nt = threading.Thread(target=body); t.start(); t.join()\n")
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True)
    try:
        worker = int(parent.stdout.readline())
        time.sleep(0.5)  # the worker is inside ngspice's transient now
        assert _alive(worker)
        parent.send_signal(sig)
        parent.wait(10)
        deadline = time.monotonic() + 5
        while _alive(worker) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _alive(worker), "the ngspice worker outlived its parent"
        err = parent.stderr.read()  # the worker shares it: EOF once both are gone
        assert "Traceback" not in err and "BrokenPipe" not in err
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
        parent.stdout.close()
        parent.stderr.close()


def _children(pid: int) -> list[int]:
    out = []
    try:
        for task in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{task}/children") as f:
                out += [int(x) for x in f.read().split()]
    except OSError:
        pass
    return out


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_killing_a_spice_cosim_leaves_no_worker(tmp_path, sig):
    """The issue's case: ``pendulab cosim --fidelity spice``'s parent killed; its worker follows."""
    parent = subprocess.Popen([sys.executable, "-m", "pendulab", "cosim", "--fidelity", "spice", "--t-end", "20",
                               "--no-animation", "--out", str(tmp_path / "o")],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        workers = []
        while not workers and time.monotonic() < deadline and parent.poll() is None:
            time.sleep(0.1)
            workers = _children(parent.pid)
        assert workers, "the cosim started no ngspice worker"
        time.sleep(1.0)  # inside the lock-step run
        parent.send_signal(sig)
        parent.wait(10)
        deadline = time.monotonic() + 5
        while any(_alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not any(_alive(w) for w in workers), "an ngspice worker outlived its parent"
        err = parent.stderr.read()
        assert "Traceback" not in err and "BrokenPipe" not in err, err
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
        parent.stderr.close()


def test_code_in_a_worker_runs_its_decks_on_the_workers_own_ngspice():
    # a report section or a Monte-Carlo task already runs in a worker: its own default runner
    # there was a second worker (0.7 s to start, every deck and result through a pipe); now it is
    # the worker's own ngspice, with the same numbers, and no process is started
    from pendulab.analysis.runner import default_runner
    from pendulab.circuits.chain import Chain
    from pendulab.cosim.studies.dcrest import spice_rest_point
    from pendulab.cosim.studies.realparts import cached_real_parts

    assert isinstance(default_runner(), Runner)            # here, in the parent: a worker
    rp = cached_real_parts("ua741")
    d = rp.designs
    chain = Chain(bridge=d["bridge"], differentiator=d["differentiator"], summer=d["summer"],
                  deadzone=d["deadzone"], range_limit=d["range_limit"], use_deadzone=False)
    here = spice_rest_point(chain, rp.params, rp.model)
    with Runner() as r:
        there = r.call(spice_rest_point, chain, rp.params, rp.model)
        assert _children(r.pid) == []                     # no worker inside the worker
    assert there == here
    assert here.iterations >= 1 and not here.range_limit
