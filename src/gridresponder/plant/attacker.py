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
* ``Outage`` and ``LoadLoss`` are physical only (no trace); ``MeasurementInjection`` is the
  plant's business too (the RTU reports the offset voltage, no frame of its own).
"""

from __future__ import annotations

import logging

from gridresponder.cases import Case
from gridresponder.cases.scada import ScadaSpec
from gridresponder.cases.scenarios import (
    BreakerTrip,
    DeviceUnreachable,
    Scenario,
    SetpointInjection,
    resolve,
)
from gridresponder.cyber.attacks import CommandInjection, DosAttack
from gridresponder.cyber.netsim import SEVERE_FLOOD, Flood

log = logging.getLogger(__name__)

#: Seconds after the event's start hour at which the attacker's frame goes out.
INJECTION_OFFSET_S = 0.5
CyberAction = DosAttack | CommandInjection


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
    return tuple(out)
