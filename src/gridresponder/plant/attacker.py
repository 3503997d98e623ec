"""A scenario's cyber events as network and attacker phenomena (the one place that maps them).

:func:`cyber_trace` turns the events of a scenario into what the SCADA network carries:

* ``DeviceUnreachable`` → a :class:`~gridresponder.cyber.attacks.DosAttack` (severe flood by
  default) on the access link of the outstation serving the device, from ``3600·start_hour``
  to ``3600·end_hour`` s;
* ``SetpointInjection`` → a :class:`~gridresponder.cyber.attacks.CommandInjection`: a
  DIRECT_OPERATE from the attacker's address to the device's outstation at
  ``3600·start_hour + 0.5`` s (the outstation decodes it and the plant applies it);
* ``BreakerTrip`` → an injection to the outstation nearest the element: the CROB ``closed`` =
  0 of the branch's row on its bus RTU when the SCADA spec has one; otherwise (a generator) the
  device nearest the element as the response engine chose it so far (an OLTC on both buses, a
  battery or capacitor on one), commanded to 0. Its physical outage is the plant's, from the
  scenario timeline.
* ``PortScan`` → a :class:`~gridresponder.cyber.attacks.PortScan` of every outstation from
  ``3600·start_hour`` to ``3600·end_hour`` s;
* ``UnsolicitedSpoof`` → an :class:`~gridresponder.cyber.attacks.UnsolicitedSpoof` burst in the
  name of the device's outstation from ``3600·start_hour + 0.5`` s (as an injection);
* ``OutstationRestart`` → an :class:`~gridresponder.cyber.attacks.OutstationRestart` of the
  device's outstation at ``3600·start_hour`` s, down ``60·down_minutes`` s (the hour's first
  poll finds it down, as a DoS from that hour);
* ``Congestion``, ``MaintenanceTraffic``, ``TelemetryDropout`` → the phenomenon of the same
  name on (or, maintenance: reading) the device's outstation from ``3600·start_hour`` to
  ``3600·end_hour`` s;
* ``Outage`` and ``LoadLoss`` are physical only (no trace); ``MeasurementInjection`` is the
  plant's business too (the RTU reports the offset voltage, no frame of its own).

The device of an event is found in the SCADA spec (``scada.outstation_of``), which serves
buses and branches too.
"""

from __future__ import annotations

import logging

from gridresponder.cases import Case
from gridresponder.cases import scenarios as sc
from gridresponder.cases.scada import ScadaSpec
from gridresponder.cases.scenarios import (
    BreakerTrip,
    DeviceUnreachable,
    Scenario,
    SetpointInjection,
    resolve,
)
from gridresponder.cyber import attacks as ca
from gridresponder.cyber.attacks import CommandInjection, DosAttack, Phenomenon
from gridresponder.cyber.netsim import SEVERE_FLOOD, Flood

log = logging.getLogger(__name__)

#: Seconds after the event's start hour at which the attacker's frame goes out.
INJECTION_OFFSET_S = 0.5
#: What :func:`cyber_trace` hands the network (every kind ``Dnp3Channel.schedule`` takes).
CyberAction = Phenomenon


def trip_target(event: BreakerTrip, case: Case, scada: ScadaSpec) -> str | None:
    """The device whose outstation a breaker trip's DIRECT_OPERATE goes to (None: none near).

    Raises:
        InputError: the event names an element the case does not have.
    """
    if event.element != "gen":
        one = resolve(Scenario("trip", "", (event,)), case)
        ((element, index),) = one.outages[event.start_hour]
        dev = scada.branch_device(element, index)
        if dev is not None:
            return dev
    buses = set(event.buses)
    near = [o.name for o in case.oltcs if {o.hv_bus, o.lv_bus} == buses]
    near += [b.name for b in case.batteries if b.bus in buses]
    near += [c.name for c in case.capacitors if c.bus in buses]
    return near[0] if near else None


def cyber_trace(
    scenario: Scenario, case: Case, scada: ScadaSpec, *, flood: Flood = SEVERE_FLOOD
) -> tuple[CyberAction, ...]:
    """The network and attacker actions of ``scenario`` (see module docstring), in event order.

    Args:
        scenario: the scenario.
        case: the case it runs on.
        scada: the case's SCADA spec (which outstation serves what).
        flood: the flood of a ``DeviceUnreachable`` event.

    Raises:
        InputError: an event names a device or element the case does not have.
    """
    out: list[CyberAction] = []
    for e in scenario.events:
        t0 = 3600.0 * e.start_hour
        if isinstance(e, DeviceUnreachable):
            station = scada.outstation_of(e.device)
            out.append(
                DosAttack(outstation=station, start_s=t0, end_s=3600.0 * e.end_hour, flood=flood)
            )
        elif isinstance(e, SetpointInjection):
            scada.row(e.device)
            out.append(CommandInjection(e.device, float(e.value), at_s=t0 + INJECTION_OFFSET_S))
        elif isinstance(e, BreakerTrip):
            target = trip_target(e, case, scada)
            if target is None:
                log.info(
                    "no outstation near %s %s: its trip leaves no DNP3 trace", e.element, e.buses
                )
                continue
            out.append(CommandInjection(target, 0.0, at_s=t0 + INJECTION_OFFSET_S))
        elif isinstance(e, sc.PortScan):
            out.append(ca.PortScan(t0, 3600.0 * e.end_hour))
        else:
            phenomenon = _network_phenomenon(e, t0, scada)
            if phenomenon is not None:
                out.append(phenomenon)
    return tuple(out)


def _network_phenomenon(e: sc.Event, t0: float, scada: ScadaSpec) -> CyberAction | None:
    """The phenomenon of a device-bearing network event (None: an event without a trace)."""
    t1 = 3600.0 * e.end_hour
    if isinstance(e, sc.UnsolicitedSpoof):
        return ca.UnsolicitedSpoof(scada.outstation_of(e.device), t0 + INJECTION_OFFSET_S)
    if isinstance(e, sc.OutstationRestart):
        return ca.OutstationRestart(scada.outstation_of(e.device), t0, 60.0 * e.down_minutes)
    if isinstance(e, sc.Congestion):
        return ca.Congestion(outstation=scada.outstation_of(e.device), start_s=t0, end_s=t1)
    if isinstance(e, sc.MaintenanceTraffic):
        return ca.MaintenanceTraffic(scada.outstation_of(e.device), t0, t1)
    if isinstance(e, sc.TelemetryDropout):
        return ca.TelemetryDropout(scada.outstation_of(e.device), t0, t1)
    return None
