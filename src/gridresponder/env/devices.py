"""The DNP3 device map of a case: one outstation per controllable device, per substation.

Every controllable device (capacitors, OLTCs, batteries, in the case's order) gets its own
outstation named ``"<substation>/<device>"`` (e.g. ``"C/Battery 1"``), so a DoS on one device's
outstation (``dos-battery1``) cuts off that device only. Each substation also gets one
bus-measurement outstation ``"<substation>/buses"`` carrying ``vm_pu`` and ``va_deg`` of the
substation's buses (devices ``"Bus <n>"``).

Substation of a device: ``Case.substation_of(bus)`` (an OLTC by its HV bus). A bus the spec
puts in no substation goes to ``default_substation`` when given, else to the substation nearest
to it in the network graph (fewest branches; ties in spec order), else (a case without any
substations) to :data:`DEFAULT_SUBSTATION`.

On the simulated network (``gridresponder.cyber.netsim.build_topology``) every outstation is
an RTU node behind its substation's switch: WSCC-9 has 3 control-centre nodes + 3 substations ×
(router, firewall, switch) + 6 device outstations + 3 bus outstations = **21 nodes**.
"""

from __future__ import annotations

from collections import deque

from gridresponder.cases import Case
from gridresponder.errors import InputError

#: The substation of devices when the case names no substations at all.
DEFAULT_SUBSTATION = "S0"
#: Suffix of each substation's bus-measurement outstation.
BUS_OUTSTATION = "buses"

DeviceRow = tuple[str, str, str]


def bus_device(bus: int) -> str:
    """Device name of a bus measurement (``"Bus 3"``)."""
    return f"Bus {bus}"


def outstation_name(substation: str, device: str) -> str:
    """Outstation name of a device: ``"<substation>/<device>"``."""
    return f"{substation}/{device}"


def _neighbours(case: Case) -> dict[int, list[int]]:
    """Bus graph over lines and transformers (case bus numbers)."""
    adj: dict[int, list[int]] = {int(b): [] for b in case.bus_numbers}
    net = case.net
    for table, a, b in (("line", "from_bus", "to_bus"), ("trafo", "hv_bus", "lv_bus")):
        t = net[table]
        for u, v in zip(t[a].to_numpy().tolist(), t[b].to_numpy().tolist(), strict=True):
            adj.setdefault(u + 1, []).append(v + 1)
            adj.setdefault(v + 1, []).append(u + 1)
    return adj


def substation_for_bus(case: Case, bus: int, default_substation: str | None = None) -> str:
    """The substation a device on ``bus`` belongs to (see module docstring).

    Raises:
        InputError: ``bus`` is not a bus of the case.
    """
    if bus not in set(case.bus_numbers.tolist()):
        msg = f"{case.name}: bus {bus} does not exist"
        raise InputError(msg)
    sub = case.substation_of(bus)
    if sub is not None:
        return sub
    if default_substation is not None:
        return default_substation
    if not case.spec.substations:
        return DEFAULT_SUBSTATION
    order = {name: k for k, (name, _) in enumerate(case.spec.substations)}
    adj = _neighbours(case)
    seen = {bus}
    frontier = deque([bus])
    while frontier:
        found: list[str] = []
        nxt: deque[int] = deque()
        for u in frontier:
            for v in adj.get(u, []):
                if v not in seen:
                    seen.add(v)
                    nxt.append(v)
                    s = case.substation_of(v)
                    if s is not None:
                        found.append(s)
        if found:
            return min(found, key=order.__getitem__)
        frontier = nxt
    return DEFAULT_SUBSTATION


def device_substations(
    case: Case, default_substation: str | None = None
) -> tuple[tuple[str, str, str, int], ...]:
    """``(device, kind, substation, bus)`` of every controllable device, in case order."""
    rows: list[tuple[str, str, str, int]] = []
    for c in case.capacitors:
        rows.append(
            (c.name, "capacitor", substation_for_bus(case, c.bus, default_substation), c.bus)
        )
    for o in case.oltcs:
        sub = substation_for_bus(case, o.hv_bus, default_substation)
        rows.append((o.name, "oltc", sub, o.hv_bus))
    for b in case.batteries:
        rows.append((b.name, "battery", substation_for_bus(case, b.bus, default_substation), b.bus))
    return tuple(rows)


def substation_buses(
    case: Case, default_substation: str | None = None
) -> tuple[tuple[str, tuple[int, ...]], ...]:
    """Measured buses per substation: the spec's buses plus those of the devices placed there.

    Substations in spec order (then any further ones in device order); buses ascending.
    """
    buses: dict[str, set[int]] = {name: set(b) for name, b in case.spec.substations}
    for _, _, sub, bus in device_substations(case, default_substation):
        buses.setdefault(sub, set()).add(bus)
    return tuple((s, tuple(sorted(b))) for s, b in buses.items() if b)


def dnp3_devices(
    case: Case, *, buses: bool = True, default_substation: str | None = None
) -> tuple[DeviceRow, ...]:
    """The ``(name, kind, outstation)`` device list of ``case`` for the DNP3 layer.

    Args:
        case: the case.
        buses: also list the bus measurements (kind ``"bus"``, one outstation
            ``"<substation>/buses"`` per substation).
        default_substation: substation of devices on buses the spec puts in none (default:
            the nearest substation in the network graph).

    Returns:
        Controllable devices first (capacitors, OLTCs, batteries in case order), kind in
        ``capacitor | oltc | battery``, one outstation each; then the bus rows when asked for.
    """
    rows: list[DeviceRow] = [
        (name, kind, outstation_name(sub, name))
        for name, kind, sub, _ in device_substations(case, default_substation)
    ]
    if buses:
        for sub, bs in substation_buses(case, default_substation):
            rows += [(bus_device(b), "bus", outstation_name(sub, BUS_OUTSTATION)) for b in bs]
    return tuple(rows)
