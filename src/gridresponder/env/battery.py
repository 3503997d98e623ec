"""Battery state of charge: a re-export of :mod:`gridresponder.plant.battery` (one model)."""

from __future__ import annotations

from gridresponder.plant.battery import (
    BatteryBank,
    BatteryLimits,
    feasible_range_mw,
    next_soc,
    project_power_mw,
)

__all__ = ["BatteryBank", "BatteryLimits", "feasible_range_mw", "next_soc", "project_power_mw"]
