"""The generated decks: rendered from the designs, shipped in ``netlists/``, written and checked.

The decks ship inside the package (``pendulab/netlists`` in a wheel; the repository's ``netlists/``
in a source checkout, which is where both point in an editable install). :data:`SHIPPED_DIR` is that
folder. ``pendulab netlists`` writes into it only in a source checkout; installed from a wheel it
writes into the working directory's ``netlists/`` (:func:`default_netlist_dir`), and ``--check``
compares against the shipped decks.
"""
from __future__ import annotations

from pathlib import Path

from pendulab.circuits.atomic import atomic_write_bytes
from pendulab.circuits.catalog import CIRCUITS, CONTROLLER_STAGES, default_design
from pendulab.circuits.chain import Chain

__all__ = ["SHIPPED_DIR", "NETLIST_DIR", "default_netlist_dir", "is_source_checkout", "render_all",
           "write_netlists", "check_netlists"]

#: the decks that ship with the package (beside ``circuits/``, in a checkout and in a wheel alike)
SHIPPED_DIR = Path(__file__).resolve().parent.parent / "netlists"
#: the committed decks of a source checkout (the same folder; the name the rest of the code uses)
NETLIST_DIR = SHIPPED_DIR


def is_source_checkout() -> bool:
    """True when the package runs from the repository (editable install): ``netlists/`` is then the
    committed folder beside ``pyproject.toml``, and regenerating it is the developer's job."""
    return (SHIPPED_DIR.parent / "pyproject.toml").is_file() and (SHIPPED_DIR.parent / "circuits").is_dir()


def default_netlist_dir() -> Path:
    """Where ``pendulab netlists`` writes by default: the checkout's ``netlists/``, or, installed
    from a wheel, ``netlists/`` in the working directory (never into site-packages)."""
    return SHIPPED_DIR if is_source_checkout() else Path.cwd() / "netlists"


def render_all(designs: dict | None = None) -> dict[str, str]:
    """File name -> deck text for every circuit (the thesis designs unless ``designs`` given)."""
    designs = designs or {}
    out = {}
    for name in [*CIRCUITS, *CONTROLLER_STAGES]:
        design = designs.get(name) or default_design(name)
        out[f"{name}.cir"] = design.netlist()
    out["chain.cir"] = (designs.get("chain") or Chain.default()).netlist()
    return out


def write_netlists(directory: Path | str = SHIPPED_DIR, designs: dict | None = None) -> list[Path]:
    """Regenerate every deck into ``directory`` (each written atomically); return the paths."""
    directory = Path(directory)
    paths = []
    for fname, text in render_all(designs).items():
        path = directory / fname
        atomic_write_bytes(path, text.encode("ascii"))
        paths.append(path)
    return paths


def check_netlists(directory: Path | str = SHIPPED_DIR, designs: dict | None = None) -> list[str]:
    """Names of the decks in ``directory`` that differ from what the code generates (or are missing)."""
    directory = Path(directory)
    stale = []
    for fname, text in render_all(designs).items():
        path = directory / fname
        if not path.is_file() or path.read_text(encoding="ascii") != text:
            stale.append(fname)
    return stale
