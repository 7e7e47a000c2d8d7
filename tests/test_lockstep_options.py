"""The lock step's integration options (Gear, trtol 50): what they fix and that the run stays put.

With sensor noise each exchange steps the held sources and excites every op-amp's closed-loop
transient; under ngspice's default trapezoidal rule the datasheet-741 chain then took about seven
accepted and three rejected time points an exchange (docs/lockstep-cost.md). These tests run
ngspice for real on a short noisy run of the default chain.
"""
import numpy as np
import pytest

from pendulab.cosim.loop import lockstep
from pendulab.cosim.loop.lockstep import LOCKSTEP_OPTIONS, with_lockstep_options

DECK = "title\nV1 a 0 external\nR1 a 0 1k\n.save v(a)\n.tran 0.001 1 0 0.001\n.end\n"


def test_the_options_go_before_the_tran_line():
    lines = with_lockstep_options(DECK).splitlines()
    assert lines[lines.index(LOCKSTEP_OPTIONS) + 1].startswith(".tran")
    assert lines.count(LOCKSTEP_OPTIONS) == 1


@pytest.mark.parametrize("deck", [DECK.replace(".save", ".options method=trap\n.save"), "title\nR1 a 0 1k\n.end\n"],
                         ids=["sets-its-own-method", "no-tran"])
def test_a_deck_that_sets_its_method_or_has_no_tran_is_left_alone(deck):
    assert with_lockstep_options(deck) == deck


#: a converged run: Gear at reltol 1e-5 (about 25 points an exchange here)
CONVERGED = ".options method=gear reltol=1e-5"


def _noisy_run(sensor, monkeypatch, options):
    """A 0.6 s noisy lock step of the default chain with ``options`` (None: ngspice's defaults) in place
    of :data:`LOCKSTEP_OPTIONS`: (result, the lock step's trace)."""
    from pendulab.cosim.loop import LoopConfig

    traces = []
    real = lockstep.run_lockstep

    def counting(*a, **kw):
        tr = real(*a, **kw)
        traces.append(tr)
        return tr

    monkeypatch.setattr(lockstep, "run_lockstep", counting)
    if options != LOCKSTEP_OPTIONS:
        monkeypatch.setattr(lockstep, "with_lockstep_options",
                            lambda deck: deck if options is None else deck.replace("\n.tran", f"\n{options}\n.tran"))
    cfg = LoopConfig(fidelity="spice", model="derived", friction="deadzone", deadzone_fraction=0.01, params=sensor,
                     x0=(0.02, 0.0, 0.0, 0.0), t_end_s=0.6, noise_std=(1e-3, 2e-3, 0.01), seed=3)
    r = lockstep.run_spice_here(cfg, compiled=False)
    monkeypatch.undo()
    return r, traces[0]


def test_a_noisy_run_takes_fewer_points_and_is_no_further_from_a_converged_one(sensor, monkeypatch):
    # about 3 s of CPU: the converged run takes 15,000 points
    new, tr_new = _noisy_run(sensor, monkeypatch, LOCKSTEP_OPTIONS)
    old, tr_old = _noisy_run(sensor, monkeypatch, None)
    ref, _ = _noisy_run(sensor, monkeypatch, CONVERGED)
    assert len(new.t) == len(old.t) == len(ref.t) and new.fell == old.fell == ref.fell
    # seen: 2.7 and 3.3 points an exchange (the balance's rig change, 20 s: 3.1 and 6.8, rejections
    # 0.5 and 3 an exchange)
    assert tr_new.accepted_points < 0.9 * tr_old.accepted_points
    err_new, err_old = (np.degrees(np.abs(r.x[:, 0] - ref.x[:, 0]).max()) for r in (new, old))
    # seen: 0.025 and 0.032 deg (the 1 ms exchange itself is 0.6 deg from a 0.25 ms one)
    assert err_new <= err_old < 0.05
