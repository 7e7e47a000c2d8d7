"""Each analog circuit of the thesis as a parametrised design that renders its own netlist."""
from .bridge import Bridge
from .catalog import CIRCUITS, NETLIST_DIR, check_netlists, default_design, render_all, write_netlists
from .chain import Chain
from .deadzone import DeadZone
from .differentiator import Differentiator
from .models import NPN, OpAmp, Relay
from .position_controller import PositionController
from .range_limit import RangeLimit
from .spice import AC, DC, OP, TRAN, Deck
from .summer import Summer

__all__ = ["Bridge", "Chain", "CIRCUITS", "DeadZone", "Differentiator", "NETLIST_DIR", "NPN",
           "OpAmp", "PositionController", "RangeLimit", "Relay", "Summer", "AC", "DC", "OP",
           "TRAN", "Deck", "check_netlists", "default_design", "render_all", "write_netlists"]
