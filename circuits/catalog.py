"""The thesis's circuits by name and their default (thesis) designs.

:data:`CIRCUITS` is the thesis's chain (what ``pendulab analyze`` measures and a rig
configuration's ``[circuits.*]`` tables set); :data:`CONTROLLER_STAGES` the stages a balancing
design may add (``pendulab balance``: an integrator, the cascade's position-command stage). Both
are rendered into ``netlists/`` and checked by ``pendulab netlists --check``
(:mod:`pendulab.circuits.decks`).
"""
from __future__ import annotations

from pendulab.circuits.bridge import Bridge
from pendulab.circuits.deadzone import DeadZone
from pendulab.circuits.differentiator import Differentiator
from pendulab.circuits.integrator import Integrator
from pendulab.circuits.position_command import PositionCommand
from pendulab.circuits.position_controller import PositionController
from pendulab.circuits.range_limit import RangeLimit
from pendulab.circuits.summer import Summer

__all__ = ["CIRCUITS", "CONTROLLER_STAGES", "default_design", "circuit_names", "designs_with_opamp", "without_dc_errors"]

#: name -> design class; the name is also the deck's file stem in ``netlists/``
CIRCUITS = {
    "bridge": Bridge,
    "differentiator": Differentiator,
    "summer": Summer,
    "range_limit": RangeLimit,
    "deadzone": DeadZone,
    "position_controller": PositionController,
}

#: name -> design class of the stages a balancing design adds (not part of the thesis's chain)
CONTROLLER_STAGES = {
    "integrator": Integrator,
    "position_command": PositionCommand,
}


def circuit_names() -> list[str]:
    return list(CIRCUITS)


def _check_circuit(name: str) -> str:
    if name not in CIRCUITS and name not in CONTROLLER_STAGES:
        known = ", ".join([*CIRCUITS, *CONTROLLER_STAGES])
        raise ValueError(f"unknown circuit {name!r}; known circuits: {known}")
    return name


def default_design(name: str):
    """The thesis's design of circuit ``name``.

    Where the thesis gives the parts (the bridge's differential amplifier, Appendix A.3) they are
    kept; where it gives only targets, the parts are sized from them by ``pendulab.circuits.sizing``.
    """
    cls = {**CIRCUITS, **CONTROLLER_STAGES}[_check_circuit(name)]
    if cls is Bridge:
        # R9..R12 as built (98.1 kOhm is not an E96 value); only R8's setting is computed
        return Bridge.balanced()
    for ctor in ("from_targets", "from_gains"):
        if hasattr(cls, ctor):
            return getattr(cls, ctor)()
    return cls()


def designs_with_opamp(opamp: str, names=None) -> dict:
    """The thesis's designs of ``names`` (default: the chain, :data:`CIRCUITS`) with every op-amp the
    one called ``opamp`` (:func:`pendulab.circuits.opamps.opamp_names`): ``"ua741_ideal"`` is the
    chain without DC errors, which the thesis's own analysis assumed."""
    from pendulab.circuits.opamps import opamp_from_name

    op = opamp_from_name(opamp)
    return {n: default_design(n).replace(opamp=op) for n in (names or CIRCUITS)}


def without_dc_errors(designs: dict) -> dict:
    """``designs`` (circuit name -> design) with each datasheet op-amp's offset and bias currents at
    zero: the same part otherwise (its gain, swing, input resistance). For a study that draws each
    op-amp's DC errors itself (``pendulab balance``) and must not count the typical ones twice."""
    from pendulab.circuits.opamps import DatasheetOpAmp, OpAmpErrors

    out = {}
    for name, d in designs.items():
        op = getattr(d, "opamp", None)
        out[name] = d.replace(opamp=op.replace(drawn=OpAmpErrors())) if isinstance(op, DatasheetOpAmp) else d
    return out
