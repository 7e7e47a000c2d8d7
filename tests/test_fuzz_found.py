"""Defects the long fuzz profile (``make fuzz``) found, one test each (issue 28, item 7)."""
import dataclasses

import pytest

from pendulab.cli.main import main


@pytest.mark.timeout(120)   # before the fix: no answer in minutes, or a MemoryError
@pytest.mark.parametrize("key, value", [("I_cm", 67), ("I_cm", 8254909.2), ("m", 72)])
def test_identify_plan_of_a_swing_that_lasts_for_hours_is_one_line_and_exit_2(tmp_path, capsys, key, value):
    # found by the outputs target: a heavy pendulum on the thesis's b swings for days; the plan
    # simulated every candidate for all of it (a hang, or 91 TiB asked for)
    cfg = tmp_path / "heavy.toml"
    cfg.write_text(f"[pendulum]\n{key} = {value}\n")
    assert main(["identify", "plan", "--config", str(cfg)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "settle within 60 s" in err[0] and "[pendulum] m, L and I_cm" in err[0], err


def test_plan_swing_refuses_a_swing_past_its_limit_and_plans_one_within_it():
    from pendulab.cosim.identify.plan import MAX_MOTION_S, _motion_s, plan_swing
    from pendulab.cosim.plant.params import THESIS_RIG

    slow = dataclasses.replace(THESIS_RIG, b=1e-5)    # lightly damped: minutes of swinging
    assert _motion_s(slow, 45.0, 1e-3) > MAX_MOTION_S
    with pytest.raises(ValueError, match=r"would last .* s before it settles"):
        plan_swing(slow)
    plan = plan_swing(THESIS_RIG)
    assert plan.duration_s <= MAX_MOTION_S + 3 and plan.reachable
