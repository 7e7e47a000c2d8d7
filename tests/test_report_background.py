"""The report's background work: a rig configuration travels to a worker and comes back equal,
and measured characteristics handed to a process's cache are not measured again."""
import pickle


def test_a_configuration_travels_to_a_worker_equal():
    """A lab's RigConfig goes to the report's worker process as it is (pickled) and comes back equal."""
    import copy

    from pendulab.cosim.config import THESIS_CONFIG, Tolerances
    from pendulab.report.background import Background

    lab = THESIS_CONFIG.replace(
        deadzone_fraction=0.2, poles=(-3.0, -4.0, -8 + 1j, -8 - 1j),
        tolerances=Tolerances(R=0.05, C=0.1, pot=0.2, distribution="normal"),
        circuits={"differentiator": {"kd_s": 0.02, "r_series": "E24"}, "summer": {"opamp": "ideal"}},
        source="lab.toml", given=("pendulum.L",))
    bg = Background(workers=1)
    try:
        for cfg in (THESIS_CONFIG, lab):
            back = pickle.loads(pickle.dumps(cfg))
            assert back == cfg and back.source == cfg.source and back.given == cfg.given
            there = bg.submit(copy.copy, cfg, timeout_s=120.0).result()  # through the worker and back
            assert there == cfg and there.given == cfg.given
            assert there.circuit_designs() == cfg.circuit_designs()
    finally:
        bg.close()


def test_seeded_characteristics_are_not_measured_again():
    from pendulab.analysis.cache import cache_info, clear_cache
    from pendulab.analysis.characteristics import measure_all
    from pendulab.circuits.differentiator import Differentiator
    from pendulab.report.background import seed_cache

    design = Differentiator(R1=12e3)
    clear_cache()
    first = measure_all(["differentiator"], designs={"differentiator": design})["differentiator"]
    clear_cache()
    seed_cache([("differentiator", design, first)])
    seeded = cache_info()
    again = measure_all(["differentiator"], designs={"differentiator": design})["differentiator"]
    assert cache_info()["misses"] == seeded["misses"] and cache_info()["hits"] == seeded["hits"] + 1
    assert again is first
    clear_cache()
