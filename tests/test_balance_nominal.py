"""The spice verification's nominal sample runs on the same datasheet chain as the drawn samples
(cosim/balance/search.py, _nominal_sample): with no op-amp rows the spice fidelity fell back to the
default chain's op-amps, and the identified interval's catch design peaked at 8.49 deg there
against 3.58 deg on the datasheet chain (3.53 deg measured)."""
from __future__ import annotations

from pendulab.cosim.balance.search import _nominal_sample, thesis_candidate
from pendulab.cosim.balance.scoring import sample_config
from pendulab.cosim.balance.uncertainty import Uncertainty, draw_samples
from pendulab.cosim.config import THESIS_CONFIG


def test_the_nominal_sample_has_the_samples_op_amps_at_zero_error_and_a_perfect_trim():
    u = Uncertainty(b_range=(0.0036, 0.0044), tilt_max_deg=1.5)
    rig = THESIS_CONFIG.rig
    like = draw_samples(u, 1, 0, rig)[0]
    nom = _nominal_sample(u, rig, 0, like)
    assert [(b, i) for b, i, _ in nom.opamp_errors] == [(b, i) for b, i, _ in like.opamp_errors]
    assert all(e.vos_v == 0 and e.ib_a == 0 and e.ios_a == 0 for _, _, e in nom.opamp_errors)
    assert nom.trim[0] == 0 and nom.trim[1] == 0 and all(tc == 0 for _, _, tc in nom.trim[2])
    cs = sample_config(thesis_candidate(rig), nom, u, "spice", None, rig, None)
    assert {"bridge", "differentiator", "summer", "range_limit"} <= set(cs.circuits)   # the datasheet chain
    # without op-amp errors in the samples the nominal has none either
    bare = _nominal_sample(Uncertainty(opamp=None), rig, 0, draw_samples(Uncertainty(opamp=None), 1, 0, rig)[0])
    assert bare.opamp_errors == () and bare.trim == ()
