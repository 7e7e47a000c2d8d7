"""The thesis's circuits by name, their default (thesis) designs, and the committed decks.

:data:`CIRCUITS` is the thesis's chain (what ``pendulab analyze`` measures and a rig
configuration's ``[circuits.*]`` tables set); :data:`CONTROLLER_STAGES` the stages a balancing
design may add (``pendulab balance``: an integrator, the cascade's position-command stage). Both
are rendered into ``netlists/`` and checked by ``pendulab netlists --check``.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .bridge import Bridge
from .deadzone import DeadZone
from .differentiator import Differentiator
from .integrator import Integrator
from .position_command import PositionCommand
from .position_controller import PositionController
from .range_limit import RangeLimit
from .summer import Summer

__all__ = ["CIRCUITS", "CONTROLLER_STAGES", "NETLIST_DIR", "atomic_write_bytes", "default_design", "render_all", "write_netlists",
           "check_netlists", "circuit_names"]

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

#: the committed decks, beside the packages
NETLIST_DIR = Path(__file__).resolve().parent.parent / "netlists"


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
    kept; where it gives only targets, the parts are sized from them by ``circuits.sizing``.
    """
    cls = {**CIRCUITS, **CONTROLLER_STAGES}[_check_circuit(name)]
    if cls is Bridge:
        # R9..R12 as built (98.1 kOhm is not an E96 value); only R8's setting is computed
        return Bridge.balanced()
    for ctor in ("from_targets", "from_gains"):
        if hasattr(cls, ctor):
            return getattr(cls, ctor)()
    return cls()


def render_all(designs: dict | None = None) -> dict[str, str]:
    """File name -> deck text for every circuit (the thesis designs unless ``designs`` given)."""
    designs = designs or {}
    out = {}
    for name in [*CIRCUITS, *CONTROLLER_STAGES]:
        design = designs.get(name) or default_design(name)
        out[f"{name}.cir"] = design.netlist()
    from .chain import Chain  # the connected analog chain for the lock-step co-simulation

    out["chain.cir"] = (designs.get("chain") or Chain.default()).netlist()
    return out


def atomic_write_bytes(path: Path | str, data: bytes):
    """Write ``data`` to ``path`` through a temporary file and a rename: never half a file.

    The one implementation in the project (``analysis.jsonio`` re-exports it); it lives here, the
    lowest layer, because writing the decks needs it and ``circuits`` imports nothing above it.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_netlists(directory: Path | str = NETLIST_DIR, designs: dict | None = None) -> list[Path]:
    """Regenerate every deck into ``directory`` (each written atomically); return the paths."""
    directory = Path(directory)
    paths = []
    for fname, text in render_all(designs).items():
        path = directory / fname
        atomic_write_bytes(path, text.encode("ascii"))
        paths.append(path)
    return paths


def check_netlists(directory: Path | str = NETLIST_DIR, designs: dict | None = None) -> list[str]:
    """Names of the decks in ``directory`` that differ from what the code generates (or are missing)."""
    directory = Path(directory)
    stale = []
    for fname, text in render_all(designs).items():
        path = directory / fname
        if not path.is_file() or path.read_text(encoding="ascii") != text:
            stale.append(fname)
    return stale
