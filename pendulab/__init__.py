"""pendulab: analog-circuit design and verification for the arcing-base inverted pendulum.

Everything installs under this one name:

``pendulab.circuits``
    each circuit of the thesis as a frozen dataclass of SI part values that renders its deck
    (folder ``circuits/``);
``pendulab.netlists``
    the generated decks, shipped with the package (folder ``netlists/``);
``pendulab.analysis``
    the ngspice runner and the measured characteristics (folder ``analysis/``);
``pendulab.cosim``
    the plant, the controller, the closed loop and the studies (folder ``cosim/``);
``pendulab.plots``, ``pendulab.report``, ``pendulab.cli``
    the face: figures, the HTML report and the ``pendulab`` command (folder ``pendulab/``).
"""
from importlib.metadata import PackageNotFoundError, version as _version

try:
    __version__ = _version("pendulab")
except PackageNotFoundError:  # pragma: no cover - running from a source tree that is not installed
    __version__ = "0+unknown"

__all__ = ["__version__"]
