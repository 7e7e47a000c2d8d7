"""A controller that balances the rig as built: structures, the rig's uncertainty, yield, search.

:mod:`~pendulab.cosim.balance.structures` designs the candidates on the derived plant,
:mod:`~pendulab.cosim.balance.uncertainty` draws the rigs and starts they are judged on (their op-amps'
errors referred to the servo input by :mod:`~pendulab.cosim.balance.opamp_offsets`),
:mod:`~pendulab.cosim.balance.scoring` runs them (batched, optionally on dask.distributed) and
:mod:`~pendulab.cosim.balance.search` ranks them, verifies the best in ngspice and writes what a lab
builds (``pendulab balance``).
"""
from pendulab.cosim.balance.structures import (GAIN_BAND, STRUCTURES, Candidate, cascade_stages, integral_gain_for,
                                               robust_gains, stability_margins, uncontrollable_damping)
from pendulab.cosim.balance.opamp_offsets import OffsetMap, draw_opamp_errors, servo_offset_map
from pendulab.cosim.balance.uncertainty import ALPHA_LIMIT_DEG, Sample, SampleScore, Uncertainty, draw_samples, score_batch
from pendulab.cosim.balance.scoring import YieldResult, evaluate_candidate, sample_config, wilson_interval

__all__ = ["GAIN_BAND", "STRUCTURES", "Candidate", "cascade_stages", "robust_gains", "stability_margins",
           "uncontrollable_damping", "ALPHA_LIMIT_DEG", "Sample", "SampleScore", "Uncertainty", "draw_samples",
           "score_batch", "YieldResult", "evaluate_candidate", "sample_config", "wilson_interval",
           "integral_gain_for", "OffsetMap", "draw_opamp_errors", "servo_offset_map"]
