"""Augmentation specs: which Volt-Var devices to add to a pandapower network.

A spec is a TOML document (the two shipped cases, ``wscc9`` and ``ieee24``, are such specs in
``cases/data/``) parsed into frozen dataclasses. Bus numbers in a spec are the case's own
1-based numbers (pandapower index + 1), never pandapower's 0-based indices.

Example::

    name = "mygrid"
    base = "case14"                       # a pandapower.networks function
    [[capacitor]]
    name = "Capacitor 1"
    bus = 9
    q_mvar = 10.0                         # rating when switched on, MVAr (capacitive)
    [[oltc]]
    name = "OLTC 4-7"
    hv_bus = 4
    lv_bus = 7                            # an existing transformer between these buses
    [[battery]]
    name = "Battery 1"
    bus = 3
    p_max_mw = 20.0
    e_max_mwh = 80.0
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gridresponder.errors import InputError


@dataclass(frozen=True, slots=True)
class CapacitorSpec:
    """A switchable shunt capacitor (on/off)."""

    name: str
    bus: int
    q_mvar: float


@dataclass(frozen=True, slots=True)
class OltcSpec:
    """An on-load tap changer on the transformer ``hv_bus``–``lv_bus``.

    ``convert_line`` turns the line between the two buses into a transformer of the same
    impedance and rating first (the WSCC-9 generator branches are lines in pandapower's case9).
    Tap positions run ``-(positions // 2) … +(positions // 2)`` on the HV side; position 0 is the
    case's own ratio.
    """

    name: str
    hv_bus: int
    lv_bus: int
    positions: int = 33
    step_percent: float = 0.625
    convert_line: bool = False


@dataclass(frozen=True, slots=True)
class BatterySpec:
    """A battery energy storage unit (inverter P/Q) at a bus.

    ``efficiency`` is one-way (applied on charge and on discharge). SoC is a fraction of
    ``e_max_mwh``.
    """

    name: str
    bus: int
    p_max_mw: float
    e_max_mwh: float
    q_max_mvar: float = 0.0
    soc_min: float = 0.1
    soc_max: float = 0.9
    soc_init: float = 0.5
    efficiency: float = 0.95


@dataclass(frozen=True, slots=True)
class ProfileSpec:
    """How the normalized RTS-79 profile maps onto this case's loads.

    The load multiplier is ``load_min + (load_max - load_min) * x`` for the normalized system
    profile ``x ∈ [0, 1]``; each bus load is further scaled by an independent factor uniform in
    ``[1 - bus_variation, 1 + bus_variation]`` drawn every hour.
    """

    load_min: float = 0.6
    load_max: float = 1.3
    bus_variation: float = 0.05


@dataclass(frozen=True, slots=True)
class CaseSpec:
    """A whole augmentation: base network, removals, devices and profile mapping."""

    name: str
    base: str
    description: str = ""
    provenance: str = ""
    remove_gen_buses: tuple[int, ...] = ()
    vm_setpoints: tuple[tuple[int, float], ...] = ()
    capacitors: tuple[CapacitorSpec, ...] = ()
    oltcs: tuple[OltcSpec, ...] = ()
    batteries: tuple[BatterySpec, ...] = ()
    vm_min_pu: float = 0.95
    vm_max_pu: float = 1.05
    profile: ProfileSpec = field(default_factory=ProfileSpec)
    substations: tuple[tuple[str, tuple[int, ...]], ...] = ()


def _build(cls: Any, raw: dict[str, Any], where: str) -> Any:
    names = set(cls.__dataclass_fields__)
    unknown = sorted(set(raw) - names)
    if unknown:
        msg = f"{where}: unknown key(s) {', '.join(unknown)}"
        raise InputError(msg)
    try:
        return cls(**raw)
    except TypeError as exc:
        msg = f"{where}: {exc}"
        raise InputError(msg) from None


def parse_spec(raw: dict[str, Any], source: str = "spec") -> CaseSpec:
    """Turn a parsed TOML table into a validated :class:`CaseSpec`.

    Raises:
        InputError: a missing or unknown key, a wrong type or an out-of-range value.
    """
    raw = dict(raw)
    for key in ("name", "base"):
        if not isinstance(raw.get(key), str):
            msg = f"{source}: '{key}' (a string) is required"
            raise InputError(msg)
    caps = tuple(
        _build(CapacitorSpec, c, f"{source}: capacitor {i + 1}")
        for i, c in enumerate(raw.pop("capacitor", []))
    )
    oltcs = tuple(
        _build(OltcSpec, o, f"{source}: oltc {i + 1}") for i, o in enumerate(raw.pop("oltc", []))
    )
    bats = tuple(
        _build(BatterySpec, b, f"{source}: battery {i + 1}")
        for i, b in enumerate(raw.pop("battery", []))
    )
    profile = _build(ProfileSpec, raw.pop("profile", {}), f"{source}: [profile]")
    subs_raw = raw.pop("substations", {})
    subs = tuple((str(k), tuple(int(b) for b in v)) for k, v in subs_raw.items())
    remove = tuple(int(b) for b in raw.pop("remove_gen_buses", []))
    vm_raw = raw.pop("vm_setpoints", {})
    try:
        vm_set = tuple((int(k), float(v)) for k, v in vm_raw.items())
    except (TypeError, ValueError, AttributeError):
        msg = f"{source}: [vm_setpoints] must map bus numbers to vm_pu values"
        raise InputError(msg) from None
    spec = _build(CaseSpec, raw, source)
    spec = CaseSpec(
        name=spec.name,
        base=spec.base,
        description=spec.description,
        provenance=spec.provenance,
        remove_gen_buses=remove,
        vm_setpoints=vm_set,
        capacitors=caps,
        oltcs=oltcs,
        batteries=bats,
        vm_min_pu=spec.vm_min_pu,
        vm_max_pu=spec.vm_max_pu,
        profile=profile,
        substations=subs,
    )
    validate_spec(spec)
    return spec


def validate_spec(spec: CaseSpec) -> None:
    """Check ranges and uniqueness that do not need the network (bus checks come later)."""
    names = (
        [c.name for c in spec.capacitors]
        + [o.name for o in spec.oltcs]
        + [b.name for b in spec.batteries]
    )
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        msg = f"{spec.name}: duplicate device name(s) {', '.join(dupes)}"
        raise InputError(msg)
    if not 0 < spec.vm_min_pu < spec.vm_max_pu:
        msg = f"{spec.name}: need 0 < vm_min_pu < vm_max_pu, got {spec.vm_min_pu}, {spec.vm_max_pu}"
        raise InputError(msg)
    for o in spec.oltcs:
        if o.positions < 3 or o.positions % 2 == 0:
            msg = f"{o.name}: positions must be an odd number ≥ 3, got {o.positions}"
            raise InputError(msg)
        if not 0 < o.step_percent < 10:
            msg = f"{o.name}: step_percent must be in (0, 10), got {o.step_percent}"
            raise InputError(msg)
    for c in spec.capacitors:
        if c.q_mvar <= 0:
            msg = f"{c.name}: q_mvar must be > 0 (capacitive rating), got {c.q_mvar}"
            raise InputError(msg)
    for b in spec.batteries:
        if b.p_max_mw <= 0 or b.e_max_mwh <= 0 or b.q_max_mvar < 0:
            msg = f"{b.name}: need p_max_mw > 0, e_max_mwh > 0, q_max_mvar ≥ 0"
            raise InputError(msg)
        if not 0 <= b.soc_min <= b.soc_init <= b.soc_max <= 1:
            msg = f"{b.name}: need 0 ≤ soc_min ≤ soc_init ≤ soc_max ≤ 1"
            raise InputError(msg)
        if not 0 < b.efficiency <= 1:
            msg = f"{b.name}: efficiency must be in (0, 1], got {b.efficiency}"
            raise InputError(msg)
    p = spec.profile
    if not 0 < p.load_min <= p.load_max or not 0 <= p.bus_variation < 1:
        msg = f"{spec.name}: need 0 < load_min ≤ load_max and 0 ≤ bus_variation < 1"
        raise InputError(msg)


def load_spec(path: str | Path) -> CaseSpec:
    """Read and validate a TOML spec file.

    Raises:
        InputError: unreadable file, TOML syntax error or invalid content.
    """
    p = Path(path)
    try:
        raw = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        msg = f"spec file not found: {p}"
        raise InputError(msg) from None
    except tomllib.TOMLDecodeError as exc:
        msg = f"malformed spec {p.name}: {exc}"
        raise InputError(msg) from None
    return parse_spec(raw, p.name)
