"""Each analog circuit of the thesis as a parametrised design that renders its own netlist."""
from .bridge import Bridge
from .catalog import CIRCUITS, CONTROLLER_STAGES, NETLIST_DIR, check_netlists, default_design, render_all, write_netlists
from .chain import Chain
from .deadzone import DeadZone
from .differentiator import Differentiator
from .integrator import Integrator
from .models import NPN, OpAmp, Relay
from .position_command import PositionCommand
from .position_controller import PositionController
from .range_limit import RangeLimit
from .spice import AC, DC, OP, TRAN, Deck
from .summer import Summer

__all__ = ["Bridge", "Chain", "CIRCUITS", "CONTROLLER_STAGES", "DeadZone", "Differentiator", "Integrator",
           "NETLIST_DIR", "NPN", "OpAmp", "PositionCommand", "PositionController", "RangeLimit", "Relay", "Summer", "AC", "DC", "OP",
           "TRAN", "Deck", "check_netlists", "default_design", "render_all", "write_netlists"]
