"""The plant: the one true system (grid, devices, scenario, attacker) behind the outstations.

The control centre reaches it only through a :class:`~gridresponder.cyber.sim_channel.MasterWire`
(:meth:`Plant.wire`, or :meth:`LivePlant.master_wire` over TCP); scoring reads :attr:`Plant.log`.
"""

from gridresponder.cyber.sim_channel import MasterWire
from gridresponder.plant.attacker import cyber_trace
from gridresponder.plant.live import LivePlant
from gridresponder.plant.plant import Plant
from gridresponder.plant.records import (
    CommandRecord,
    EventOnset,
    HourTruth,
    MeasurementNoise,
    PlantLog,
)
from gridresponder.plant.wire import SimMasterWire

__all__ = [
    "CommandRecord",
    "EventOnset",
    "HourTruth",
    "LivePlant",
    "MasterWire",
    "MeasurementNoise",
    "Plant",
    "PlantLog",
    "SimMasterWire",
    "cyber_trace",
]
