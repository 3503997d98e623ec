"""The DNP3 device map of a case: a re-export of :mod:`gridresponder.cases.scada`.

One map for the whole project (see that module for the layout): one outstation per
controllable device, one bus/substation RTU per substation.
"""

from __future__ import annotations

from gridresponder.cases.scada import (
    BUS_OUTSTATION,
    DEFAULT_SUBSTATION,
    DeviceRow,
    ScadaRow,
    ScadaSpec,
    bus_device,
    device_substations,
    dnp3_devices,
    outstation_name,
    substation_buses,
    substation_for_bus,
)

__all__ = [
    "BUS_OUTSTATION",
    "DEFAULT_SUBSTATION",
    "DeviceRow",
    "ScadaRow",
    "ScadaSpec",
    "bus_device",
    "device_substations",
    "dnp3_devices",
    "outstation_name",
    "substation_buses",
    "substation_for_bus",
]
