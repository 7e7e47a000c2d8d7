"""The thesis's circuits by name and their default (thesis) designs."""
from __future__ import annotations

from pendulab.circuits.bridge import Bridge
from pendulab.circuits.deadzone import DeadZone
from pendulab.circuits.differentiator import Differentiator
from pendulab.circuits.position_controller import PositionController
from pendulab.circuits.range_limit import RangeLimit
from pendulab.circuits.summer import Summer

__all__ = ["CIRCUITS", "default_design", "circuit_names"]

#: name -> design class; the name is also the deck's file stem in ``netlists/``
CIRCUITS = {
    "bridge": Bridge,
    "differentiator": Differentiator,
    "summer": Summer,
    "range_limit": RangeLimit,
    "deadzone": DeadZone,
    "position_controller": PositionController,
}

def circuit_names() -> list[str]:
    return list(CIRCUITS)


def _check_circuit(name: str) -> str:
    if name not in CIRCUITS:
        raise ValueError(f"unknown circuit {name!r}; known circuits: {', '.join(CIRCUITS)}")
    return name


def default_design(name: str):
    """The thesis's design of circuit ``name``.

    Where the thesis gives the parts (the bridge's differential amplifier, Appendix A.3) they are
    kept; where it gives only targets, the parts are sized from them by ``pendulab.circuits.sizing``.
    """
    cls = CIRCUITS[_check_circuit(name)]
    if cls is Bridge:
        # R9..R12 as built (98.1 kOhm is not an E96 value); only R8's setting is computed
        return Bridge.balanced()
    for ctor in ("from_targets", "from_gains"):
        if hasattr(cls, ctor):
            return getattr(cls, ctor)()
    return cls()
