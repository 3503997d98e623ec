"""Grid: the fast AC power-flow engine and its pandapower reference."""

from gridresponder.grid.powerflow import PowerFlow, branch_info
from gridresponder.grid.results import BranchInfo, PowerFlowResult
from gridresponder.grid.setpoints import OUTAGE_ELEMENTS, Setpoints, validate_setpoints

__all__ = [
    "OUTAGE_ELEMENTS",
    "BranchInfo",
    "PowerFlow",
    "PowerFlowResult",
    "Setpoints",
    "branch_info",
    "validate_setpoints",
]
