"""Monte-Carlo tolerance analysis: random parts -> ngspice -> realised loop gains -> poles, yield.

For each sample every circuit's parts are drawn within their tolerances, every circuit is
measured in ngspice (:func:`pendulab.analysis.characteristics.measure`; up to 16 samples' copies of a
circuit in one deck, :mod:`pendulab.analysis.batch`, planned by :mod:`.batching`), and from the
measured characteristics come the gains the loop really has::

    K_realised_i = -Ka Km e g_i s_i                            (u = -K x, Appendix B.3 inverted)

with g_i the summer's measured gain on input i, e the range limit's measured gain into the
servo input (its series resistor against the amplifier's input resistance), and s_i the sensor
chain's gain: Kp for alpha, Kt for alpha_dot (neither is a circuit), the bridge's measured slope
[V/rad] for beta, and that slope times the differentiator's fitted kd_s for beta_dot (its
inversion taken as undone, as Appendix B.3 intends). The closed-loop poles eig(A - B K) on the
thesis's (eq. 2.66) and the derived linear model give the stability yield, and the batched
co-simulation (:mod:`pendulab.cosim.loop`, fidelity ``measured``: each sample's own
measured circuits) with the configuration's dead zone (1 % of T_f, Figure 6-2(a)) gives the
distribution of the alpha amplitude.

Which parts vary (by the field metadata of each design, ``dataclasses.fields(design)``):

* ``unit == "farads"``: capacitors, tolerance ``C``;
* ``unit == "ohms"`` and a pot -- named ``P<n>`` (the summer's gain pots), containing ``pot``
  (the beta pot ``r_pot``), or having a ``<name>_wiper`` field (the bridge's R8): tolerance
  ``pot`` on the end-to-end resistance, the wiper held where it was set;
* any other ``unit == "ohms"``: resistors, tolerance ``R``.

Excluded: ``range_limit.R_load``, the servo amplifier's input resistance (not a part one buys).
Wipers, supply and regulator voltages, and bench settings (sweeps, test levels) do not vary.
Distributions: ``uniform`` within +/- tol, or ``normal`` with tol = 3 sigma (untruncated).

Worst-case corners beside the random samples (each run through ngspice like a sample):

* ``all +tol`` and ``all -tol``: every varying part at its upper / lower limit;
* ``K_<state> up`` / ``down`` for each of the four gains: each part that the gain's first-order
  formula contains is put at the limit that raises (lowers) it, the others nominal. The formulas
  (loading neglected) are |g_i| = Rf / (R_i + w_i P_i) for the summer, the bridge slope
  K_bp R12/(R9 + R12) (1 + R11/R10), and kd = R2 C1; the direction of each part is found by
  evaluating the formula at +tol and -tol.

Determinism: sample ``i`` draws from ``SeedSequence(seed, spawn_key=(i,))``, so its parts do not
depend on the number of samples, the number of workers or the completion order; results are
ordered by sample index.

A run of a few samples, as ``examples/`` and ``tests/test_montecarlo.py`` make it::

    result = run_montecarlo(samples=4, seed=1)
    result.yield_table()[1]["fraction"]     # closed loop stable on the thesis model
"""
from __future__ import annotations

__all__ = [
    "MonteCarloResult",
    "SampleSpec",
    "SampleOutcome",
    "run_montecarlo",
    "varying_parts",
    "part_class",
    "sample_specs",
    "corner_specs",
    "evaluate_sample",
    "realised_gains",
    "CosimSpec",
    "parse_tolerances",
    "MONTECARLO_SCHEMA_VERSION",
    "STATES",
    "MODELS",
    "trim_designs",
]

from pendulab.cosim.studies.montecarlo.sampling import (MODELS, MONTECARLO_SCHEMA_VERSION, STATES, SampleSpec,
    corner_specs, part_class, sample_specs, trim_designs, varying_parts)
from pendulab.cosim.studies.montecarlo.samples import SampleOutcome, evaluate_sample
from pendulab.cosim.studies.montecarlo.gains import CosimSpec, realised_gains
from pendulab.cosim.studies.montecarlo.result import MonteCarloResult
from pendulab.cosim.studies.montecarlo.run import parse_tolerances, run_montecarlo
