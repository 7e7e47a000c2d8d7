"""Each analog circuit of the thesis as a parametrised design that renders its own netlist."""
from .bridge import Bridge
from .catalog import CIRCUITS, NETLIST_DIR, check_netlists, default_design, render_all, write_netlists
from .chain import Chain
from .deadzone import DeadZone
from .differentiator import Differentiator
from .models import NPN, OpAmp, Relay
from .opamps import DEFAULT_PART, PARTS, DatasheetOpAmp, OpAmpErrors, datasheet_part
from .position_controller import PositionController
from .range_limit import RangeLimit
from .spice import AC, DC, OP, TRAN, Deck
from .summer import Summer

__all__ = ["Bridge", "Chain", "CIRCUITS", "DatasheetOpAmp", "DEFAULT_PART", "DeadZone", "Differentiator", "NETLIST_DIR", "NPN",
           "OpAmp", "OpAmpErrors", "PARTS", "PositionController", "RangeLimit", "Relay", "Summer", "AC", "DC", "OP",
           "TRAN", "Deck", "check_netlists", "datasheet_part", "default_design", "render_all", "write_netlists"]
