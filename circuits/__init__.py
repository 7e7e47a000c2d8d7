"""Each analog circuit of the thesis as a parametrised design that renders its own netlist."""
from pendulab.circuits.bridge import Bridge
from pendulab.circuits.catalog import CIRCUITS, CONTROLLER_STAGES, default_design
from pendulab.circuits.decks import NETLIST_DIR, SHIPPED_DIR, check_netlists, default_netlist_dir, render_all, write_netlists
from pendulab.circuits.chain import Chain
from pendulab.circuits.deadzone import DeadZone
from pendulab.circuits.differentiator import Differentiator
from pendulab.circuits.integrator import Integrator
from pendulab.circuits.models import NPN, OpAmp, Relay
from pendulab.circuits.opamps import DEFAULT_PART, PARTS, DatasheetOpAmp, OpAmpErrors, datasheet_part
from pendulab.circuits.position_command import PositionCommand
from pendulab.circuits.position_controller import PositionController
from pendulab.circuits.range_limit import RangeLimit
from pendulab.circuits.spice import AC, DC, OP, TRAN, Deck
from pendulab.circuits.summer import Summer

__all__ = ["Bridge", "Chain", "CIRCUITS", "CONTROLLER_STAGES", "DatasheetOpAmp", "DEFAULT_PART", "DeadZone",
           "Differentiator", "Integrator", "NETLIST_DIR", "NPN", "OpAmp", "OpAmpErrors", "PARTS", "PositionCommand",
           "PositionController", "RangeLimit", "Relay", "Summer", "AC", "DC", "OP", "TRAN", "Deck", "SHIPPED_DIR",
           "default_netlist_dir", "check_netlists", "datasheet_part", "default_design", "render_all", "write_netlists"]
