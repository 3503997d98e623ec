"""Generic DNP3 point maps built from a device list.

A device ``(name, kind, outstation)`` gets the points of its kind (see :data:`KIND_POINTS`);
devices sharing an outstation letter share one DNP3 outstation (address 10, 11, ... in sorted
order of the outstation names). Points are named with units: ``vm_pu``, ``p_mw``, ``q_mvar``,
``soc``, ``status``, ``tap_pos``, ``setpoint_mw``, ``closed`` (a branch's breaker).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Literal, get_args

from gridresponder.errors import InputError

DeviceKind = Literal["capacitor", "oltc", "battery", "bus", "branch", "generator", "breaker"]
PointType = Literal["ai", "bi", "ao", "crob"]

MASTER_ADDRESS = 1
#: An engineering workstation's link address (an authorised master besides the SCADA master).
ENGINEERING_ADDRESS = 2
FIRST_OUTSTATION_ADDRESS = 10

#: kind → (analog inputs g30v5, binary inputs g1v2, analog outputs g41v3, CROBs g12v1)
KIND_POINTS: dict[
    str, tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...], tuple[str, ...]]
] = {
    "bus": (("vm_pu", "va_deg"), (), (), ()),
    # a line / transformer at its from (HV) end: flows, breaker status and its trip/close CROB
    "branch": (("p_mw", "q_mvar"), ("closed",), (), ("closed",)),
    "capacitor": (("q_mvar",), ("status",), (), ("status",)),
    "oltc": (("tap_pos", "p_mw", "q_mvar"), (), ("tap_pos",), ()),
    "battery": (("p_mw", "q_mvar", "soc"), (), ("setpoint_mw",), ()),
    "generator": (("p_mw", "q_mvar", "vm_pu"), ("status",), ("setpoint_mw",), ()),
    "breaker": (("p_mw",), ("status",), (), ("status",)),
}

#: kind → the (point type, point) a scalar command of ``CommChannel.send`` writes.
COMMAND_POINT: dict[str, tuple[PointType, str]] = {
    "capacitor": ("crob", "status"),
    "breaker": ("crob", "status"),
    "branch": ("crob", "closed"),
    "oltc": ("ao", "tap_pos"),
    "battery": ("ao", "setpoint_mw"),
    "generator": ("ao", "setpoint_mw"),
}


@dataclass(frozen=True, slots=True)
class DeviceSpec:
    """One field device behind a DNP3 outstation.

    Attributes:
        name: device name as in the rest of the project, e.g. ``"Battery 1"``.
        kind: one of :data:`DeviceKind`.
        outstation: the outstation (substation) name, e.g. ``"C"``.
    """

    name: str
    kind: DeviceKind
    outstation: str


@dataclass(frozen=True, slots=True)
class PointDef:
    """One DNP3 point: the device quantity it carries and its index within its type."""

    device: str
    point: str
    type: PointType
    index: int


@dataclass(frozen=True)
class OutstationMap:
    """The points of one outstation, indexed per point type from 0.

    Attributes:
        name: outstation name (e.g. ``"C"``).
        address: DNP3 link address.
        devices: the devices it serves.
        ai: analog inputs (g30v5) in index order.
        bi: binary inputs (g1v2) in index order.
        ao: analog outputs (g41v3) in index order.
        crob: control relay outputs (g12v1) in index order.
    """

    name: str
    address: int
    devices: tuple[DeviceSpec, ...]
    ai: tuple[PointDef, ...]
    bi: tuple[PointDef, ...]
    ao: tuple[PointDef, ...]
    crob: tuple[PointDef, ...]
    _by_key: dict[tuple[str, str, str], PointDef] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        for group in (self.ai, self.bi, self.ao, self.crob):
            for p in group:
                self._by_key[(p.type, p.device, p.point)] = p

    def lookup(self, type_: PointType, device: str, point: str) -> PointDef | None:
        """The point of ``type_`` carrying ``device``'s ``point``, or None."""
        return self._by_key.get((type_, device, point))

    def to_json(self) -> dict[str, object]:
        """A JSON-ready description (used by the CLI)."""
        return {
            "name": self.name,
            "address": self.address,
            "devices": [[d.name, d.kind] for d in self.devices],
            "points": {
                t: [[p.index, p.device, p.point] for p in getattr(self, t)]
                for t in ("ai", "bi", "ao", "crob")
            },
        }


@dataclass(frozen=True)
class PointMap:
    """Every outstation's points for a device list."""

    devices: tuple[DeviceSpec, ...]
    outstations: tuple[OutstationMap, ...]

    def outstation_of(self, device: str) -> OutstationMap:
        """The outstation serving ``device``.

        Raises:
            InputError: unknown device.
        """
        for om in self.outstations:
            if any(d.name == device for d in om.devices):
                return om
        msg = f"unknown device {device!r}"
        raise InputError(msg)

    def device(self, name: str) -> DeviceSpec:
        """The spec of device ``name`` (InputError when unknown)."""
        for d in self.devices:
            if d.name == name:
                return d
        msg = f"unknown device {name!r}"
        raise InputError(msg)


def as_specs(devices: Iterable[DeviceSpec | Sequence[str]]) -> tuple[DeviceSpec, ...]:
    """Normalise ``(name, kind, outstation)`` tuples to :class:`DeviceSpec`, validating them.

    Raises:
        InputError: unknown kind, empty name, or duplicate device name.
    """
    out: list[DeviceSpec] = []
    kinds = get_args(DeviceKind)
    for d in devices:
        if isinstance(d, DeviceSpec):
            spec = d
        else:
            if len(d) != 3:
                msg = f"device entry {d!r} is not (name, kind, outstation)"
                raise InputError(msg)
            name, kind, station = (str(x) for x in d)
            if kind not in kinds:
                msg = f"device {name!r}: unknown kind {kind!r}; expected one of {kinds}"
                raise InputError(msg)
            spec = DeviceSpec(name, kind, station)  # type: ignore[arg-type]
        if not spec.name or not spec.outstation:
            msg = f"device {spec!r} needs a non-empty name and outstation"
            raise InputError(msg)
        out.append(spec)
    names = [s.name for s in out]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        msg = f"duplicate device names: {sorted(dup)}"
        raise InputError(msg)
    if not out:
        msg = "empty device list"
        raise InputError(msg)
    return tuple(out)


def build_point_map(
    devices: Iterable[DeviceSpec | Sequence[str]],
    first_address: int = FIRST_OUTSTATION_ADDRESS,
) -> PointMap:
    """Build the point map of a device list.

    Args:
        devices: ``(name, kind, outstation)`` tuples or :class:`DeviceSpec`.
        first_address: DNP3 address of the first outstation (in sorted outstation order).

    Returns:
        The :class:`PointMap`; device order inside an outstation follows the input order.
    """
    specs = as_specs(devices)
    maps = []
    for k, station in enumerate(sorted({s.outstation for s in specs})):
        members = tuple(s for s in specs if s.outstation == station)
        lists: dict[PointType, list[PointDef]] = {"ai": [], "bi": [], "ao": [], "crob": []}
        for s in members:
            for t, names in zip(("ai", "bi", "ao", "crob"), KIND_POINTS[s.kind], strict=True):
                for name in names:
                    lst = lists[t]  # type: ignore[index]
                    lst.append(PointDef(s.name, name, t, len(lst)))  # type: ignore[arg-type]
        maps.append(
            OutstationMap(
                station,
                first_address + k,
                members,
                tuple(lists["ai"]),
                tuple(lists["bi"]),
                tuple(lists["ao"]),
                tuple(lists["crob"]),
            )
        )
    return PointMap(specs, tuple(maps))


WSCC9_DEMO_DEVICES: tuple[tuple[str, DeviceKind, str], ...] = (
    ("OLTC 1-4", "oltc", "A"),
    ("OLTC 2-8", "oltc", "B"),
    ("OLTC 3-6", "oltc", "C"),
    ("Battery 1", "battery", "C"),
    ("Capacitor 1", "capacitor", "C"),
    ("Capacitor 2", "capacitor", "C"),
)
