"""The SCADA spec of a case: every DNP3 outstation point the plant serves, one device map.

Both sides of the plant | control-centre wall build the same :class:`ScadaSpec` from the case
alone (``ScadaSpec.of(case)``; no scenario): the plant to serve it, the control centre to map
each received point onto its own model. Today the spec is derived; a case may override it later.

Outstations (names ``"<substation>/<device>"``):

* one per controllable device (capacitors, OLTCs, batteries, in case order), so a DoS on one
  device's outstation cuts off that device only: capacitor ``status`` / ``q_mvar``, OLTC
  ``tap_pos`` / ``p_mw`` / ``q_mvar`` (entering its HV end), battery ``p_mw`` / ``q_mvar`` /
  ``soc``;
* one bus/substation RTU per substation, ``"<substation>/buses"``: ``vm_pu`` and ``va_deg`` of
  each of the substation's buses (devices ``"Bus <n>"``) and, for every line (by its
  ``from_bus``) and transformer (by its ``hv_bus``) whose from-bus it measures, the branch's
  from-side ``p_mw`` / ``q_mvar`` and its breaker status ``closed`` (binary input; the CROB of
  the same name trips or closes it). Branch devices are named as
  ``grid.PowerFlow.branch_names(case)`` names them (``"Line 4-5"``, ``"Transformer 24-3"``);
  the transformer of an OLTC, whose name the OLTC device already carries, is
  ``"OLTC 1-4 (branch)"``, and a second parallel line ``"Line 15-21 (2)"``.

Substation of a device: ``Case.substation_of(bus)`` (an OLTC by its HV bus). A bus the spec puts
in no substation goes to ``default_substation`` when given, else to the substation nearest to it
in the network graph (fewest branches; ties in spec order), else (a case without any
substations) to :data:`DEFAULT_SUBSTATION`.

Layouts of the shipped cases:

* **wscc9** — 9 outstations: 6 device outstations (``A/Capacitor 2``, ``A/OLTC 1-4``,
  ``B/Capacitor 1``, ``B/OLTC 2-8``, ``C/Battery 1``, ``C/OLTC 3-6``) and 3 RTUs:
  ``A/buses`` (buses 1, 4, 9; Line 4-5, Line 9-4, OLTC 1-4 (branch)), ``B/buses`` (buses 2, 7,
  8; Line 7-8, Line 8-9, OLTC 2-8 (branch)), ``C/buses`` (buses 3, 6; Line 6-7, OLTC 3-6
  (branch)). Bus 5 is in no substation and carries no device, so it is not measured and
  Line 5-6 (from bus 5) has no row: 8 of the 9 branches are served.
* **ieee24** — 21 outstations: 19 device outstations (10 capacitors, 5 OLTCs, 4 batteries)
  and 2 RTUs: ``S138/buses`` (buses 1–10, the 12 lines from them) and ``S230/buses`` (buses
  11–24, the 21 lines and 5 transformers from them); all 24 buses and 38 branches.

On the simulated network (``gridresponder.cyber.netsim.build_topology``) every outstation is an
RTU node behind its substation's switch: WSCC-9 has 3 control-centre nodes + 3 substations ×
(router, firewall, switch) + 9 outstations = **21 nodes**. The WAN between the substation
routers is the case spec's ``[wan_uplinks]`` tree (:attr:`ScadaSpec.wan_uplinks`; the
generated case118 and illinois200 have one, up to 5 WAN hops deep), else a star.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Literal

from gridresponder.cases.registry import Case
from gridresponder.errors import InputError

#: The substation of devices when the case names no substations at all.
DEFAULT_SUBSTATION = "S0"
#: Suffix of each substation's bus/substation RTU.
BUS_OUTSTATION = "buses"

DeviceRow = tuple[str, str, str]
ScadaKind = Literal["capacitor", "oltc", "battery", "bus", "branch"]
#: ``("bus", bus number)``, ``("line" | "trafo", pandapower index)`` or
#: ``("capacitor" | "oltc" | "battery", device index in case order)``.
ElementRef = tuple[str, int]


def bus_device(bus: int) -> str:
    """Device name of a bus measurement (``"Bus 3"``)."""
    return f"Bus {bus}"


def outstation_name(substation: str, device: str) -> str:
    """Outstation name of a device: ``"<substation>/<device>"``."""
    return f"{substation}/{device}"


def branch_names(case: Case) -> tuple[tuple[str, int, str, int], ...]:
    """``(element, pandapower index, name, from bus)`` of every line, then every transformer.

    Names as ``grid.PowerFlow.branch_names`` gives them: ``"Line f-t"``, a transformer's own
    name or ``"Transformer h-l"``; the from bus is a line's ``from_bus``, a trafo's ``hv_bus``
    (case bus numbers).
    """
    net = case.net
    out: list[tuple[str, int, str, int]] = []
    for i, row in net.line.iterrows():
        f, t = int(row.from_bus) + 1, int(row.to_bus) + 1
        out.append(("line", int(i), f"Line {f}-{t}", f))  # type: ignore[call-overload]
    for i, row in net.trafo.iterrows():
        h, lo = int(row.hv_bus) + 1, int(row.lv_bus) + 1
        nm = row["name"]
        name = nm if isinstance(nm, str) and nm else f"Transformer {h}-{lo}"
        out.append(("trafo", int(i), name, h))  # type: ignore[call-overload]
    return tuple(out)


def branch_devices(case: Case, devices: frozenset[str]) -> tuple[str, ...]:
    """Device names of the branch rows, in :func:`branch_names` order, unique.

    A branch keeps its branch name unless a controllable device has it (an OLTC's transformer:
    ``"OLTC 1-4 (branch)"``) or an earlier branch has it (a parallel line: ``"Line 15-21 (2)"``).
    """
    taken = set(devices)
    out: list[str] = []
    for _, _, name, _ in branch_names(case):
        dev = f"{name} (branch)" if name in devices else name
        k = 2
        base = dev
        while dev in taken:
            dev = f"{base} ({k})"
            k += 1
        taken.add(dev)
        out.append(dev)
    return tuple(out)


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
    """The ``(name, kind, outstation)`` device and bus list of ``case`` (no branch rows).

    Args:
        case: the case.
        buses: also list the bus measurements (kind ``"bus"``, one outstation
            ``"<substation>/buses"`` per substation).
        default_substation: substation of devices on buses the spec puts in none (default:
            the nearest substation in the network graph).

    Returns:
        Controllable devices first (capacitors, OLTCs, batteries in case order), kind in
        ``capacitor | oltc | battery``, one outstation each; then the bus rows when asked for.
        :meth:`ScadaSpec.device_rows` adds the branch rows the plant serves.
    """
    rows: list[DeviceRow] = [
        (name, kind, outstation_name(sub, name))
        for name, kind, sub, _ in device_substations(case, default_substation)
    ]
    if buses:
        for sub, bs in substation_buses(case, default_substation):
            rows += [(bus_device(b), "bus", outstation_name(sub, BUS_OUTSTATION)) for b in bs]
    return tuple(rows)


@dataclass(frozen=True, slots=True)
class ScadaRow:
    """One device of an outstation and what it refers to in the case's model.

    Attributes:
        device: device name as served (``"Battery 1"``, ``"Bus 4"``, ``"Line 4-5"``).
        kind: ``capacitor | oltc | battery | bus | branch`` (its points: ``cyber.points``).
        outstation: the serving outstation, ``"<substation>/<device>"`` or
            ``"<substation>/buses"``.
        substation: the substation (cyber zone).
        bus: the bus the row is measured at (case bus number): the bus itself, a branch's
            from bus (line ``from_bus``, trafo ``hv_bus``), a device's bus (OLTC: HV bus).
        element: see :data:`ElementRef`.
    """

    device: str
    kind: ScadaKind
    outstation: str
    substation: str
    bus: int
    element: ElementRef


@dataclass(frozen=True, slots=True)
class ScadaSpec:
    """Every outstation point the plant serves for a case (see module docstring).

    Attributes:
        case_name: the case the spec was built for.
        rows: devices first (case order), then per substation its buses, then its branches.
        wan_uplinks: substation → the substation its WAN link goes to (the case spec's
            ``[wan_uplinks]``; absent: the control centre).
    """

    case_name: str
    rows: tuple[ScadaRow, ...]
    wan_uplinks: tuple[tuple[str, str], ...] = ()

    @classmethod
    def of(cls, case: Case, default_substation: str | None = None) -> ScadaSpec:
        """The derived SCADA spec of ``case`` (the module docstring's layout)."""
        rows: list[ScadaRow] = []
        counters = {"capacitor": 0, "oltc": 0, "battery": 0}
        for name, kind, sub, bus in device_substations(case, default_substation):
            k = counters[kind]
            counters[kind] = k + 1
            rows.append(
                ScadaRow(name, kind, outstation_name(sub, name), sub, bus, (kind, k))  # type: ignore[arg-type]
            )
        branches = branch_names(case)
        names_of = branch_devices(case, frozenset(r.device for r in rows))
        for sub, bs in substation_buses(case, default_substation):
            rtu = outstation_name(sub, BUS_OUTSTATION)
            rows += [ScadaRow(bus_device(b), "bus", rtu, sub, b, ("bus", b)) for b in bs]
            here = set(bs)
            rows += [
                ScadaRow(dev, "branch", rtu, sub, fb, (el, idx))
                for (el, idx, _, fb), dev in zip(branches, names_of, strict=True)
                if fb in here
            ]
        names = [r.device for r in rows]
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            msg = f"{case.name}: SCADA device names are not unique: {dup}"
            raise InputError(msg)
        return cls(case.name, tuple(rows), case.spec.wan_uplinks)

    @property
    def outstations(self) -> tuple[str, ...]:
        """Outstation names, sorted (the DNP3 address order)."""
        return tuple(sorted({r.outstation for r in self.rows}))

    def device_rows(self) -> tuple[DeviceRow, ...]:
        """``(name, kind, outstation)`` of every row, for ``cyber.points.build_point_map``."""
        return tuple((r.device, r.kind, r.outstation) for r in self.rows)

    def row(self, device: str) -> ScadaRow:
        """The row of ``device``.

        Raises:
            InputError: no such device.
        """
        for r in self.rows:
            if r.device == device:
                return r
        msg = f"{self.case_name}: no SCADA device {device!r}"
        raise InputError(msg)

    def outstation_of(self, device: str) -> str:
        """The outstation serving ``device`` (InputError when unknown)."""
        return self.row(device).outstation

    def of_kind(self, kind: ScadaKind) -> tuple[ScadaRow, ...]:
        """The rows of one kind, in spec order."""
        return tuple(r for r in self.rows if r.kind == kind)

    def branch_device(self, element: str, index: int) -> str | None:
        """The device name of branch ``(element, pandapower index)`` if it has a row."""
        for r in self.rows:
            if r.kind == "branch" and r.element == (element, index):
                return r.device
        return None
