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
    q_mvar = 10.0                         # rating when switched on, MVAr (> 0 capacitive,
                                          # < 0 a shunt reactor)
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

import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from gridresponder.band import VoltageBand
from gridresponder.errors import InputError


@dataclass(frozen=True, slots=True)
class CapacitorSpec:
    """A switched shunt (on/off): a capacitor bank, or a shunt reactor when ``q_mvar < 0``.

    ``q_mvar`` is the reactive power it injects when switched on at 1 p.u., MVAr: positive for
    a capacitor, negative for a reactor (which absorbs). Both are switched alike (a CROB), so
    the rest of the project treats them as one device kind, "capacitor".
    """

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
class RidSpec:
    """How RID models this case: the optional ``[rid]`` table (RID.md §2.1, §8, §9).

    Every field left ``None`` means "the default" (see ``gridresponder.rid.case_rid``). A
    ``[rid.scenario.NAME]`` sub-table overrides fields for one scenario; its
    ``q_limit_overrides`` are merged bus by bus over the case-level ones.

    Attributes:
        day: day of the year (0–363) whose profile sets the loads.
        hour: hour (0–23) to analyse; default the most severe hour of the scenario.
        load_scale: extra multiplier on the hour's loads and dispatch (generation follows load).
        flow_model: ``"dc"`` (GSF/PTDF) or ``"ac"`` for flow rows × P channels.
        slack_bus: case bus number of the single DC slack; default the reference bus.
        q_limit_overrides: ``(bus, q_min_mvar, q_max_mvar)`` for the generators at a bus.
        include_taps: add the OLTC tap channels to the voltage block.
        controllable_gens: case bus numbers whose generators are RID controllers.
        monitored_buses: explicit voltage states (case bus numbers) instead of the violated
            PQ buses (a documented modelling choice, never a silent default).
        scenarios: ``(scenario name, overrides)`` pairs.
    """

    day: int | None = None
    hour: int | None = None
    load_scale: float | None = None
    flow_model: str | None = None
    slack_bus: int | None = None
    q_limit_overrides: tuple[tuple[int, float, float], ...] = ()
    include_taps: bool | None = None
    controllable_gens: tuple[int, ...] | None = None
    monitored_buses: tuple[int, ...] | None = None
    scenarios: tuple[tuple[str, RidSpec], ...] = ()

    def for_scenario(self, name: str) -> RidSpec:
        """The case-level settings with the ``[rid.scenario.NAME]`` overrides applied."""
        over = dict(self.scenarios).get(name)
        if over is None:
            return RidSpec(**{f: getattr(self, f) for f in _RID_FIELDS}, scenarios=())
        merged: dict[str, Any] = {}
        for f in _RID_FIELDS:
            mine, theirs = getattr(self, f), getattr(over, f)
            merged[f] = mine if theirs is None else theirs
        q = {b: (lo, hi) for b, lo, hi in self.q_limit_overrides}
        q.update({b: (lo, hi) for b, lo, hi in over.q_limit_overrides})
        merged["q_limit_overrides"] = tuple((b, lo, hi) for b, (lo, hi) in sorted(q.items()))
        return RidSpec(**merged, scenarios=())


_RID_FIELDS = (
    "day",
    "hour",
    "load_scale",
    "flow_model",
    "slack_bus",
    "q_limit_overrides",
    "include_taps",
    "controllable_gens",
    "monitored_buses",
)


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_finite(v: Any) -> bool:
    """A TOML number that is not NaN or infinite (an integer counts)."""
    return _is_int(v) or (isinstance(v, float) and math.isfinite(v))


def _int_tuple(raw: Any, where: str) -> tuple[int, ...] | None:
    if raw is None:
        return None
    if not isinstance(raw, list) or not all(_is_int(b) for b in raw):
        msg = f"{where}: expected a list of bus numbers, got {raw!r}"
        raise InputError(msg)
    return tuple(int(b) for b in raw)


def parse_rid(raw: dict[str, Any], where: str, *, nested: bool = True) -> RidSpec:
    """Parse and validate a ``[rid]`` table (or one ``[rid.scenario.NAME]`` sub-table).

    Raises:
        InputError: an unknown key, a wrong type or an out-of-range value.
    """
    if not isinstance(raw, dict):
        msg = f"{where}: must be a table"
        raise InputError(msg)
    raw = dict(raw)
    scen_raw = raw.pop("scenario", {}) if nested else {}
    if not isinstance(scen_raw, dict):
        msg = f"{where}: [rid.scenario] must be a table of scenario tables"
        raise InputError(msg)
    q_raw = raw.pop("q_limit_overrides", {})
    try:
        q = tuple(
            sorted((int(b), float(v[0]), float(v[1])) for b, v in q_raw.items() if len(v) == 2)
        )
    except (TypeError, ValueError, AttributeError, KeyError):
        q = None
    if q is None or len(q) != len(q_raw):
        msg = f"{where}: q_limit_overrides must map bus numbers to [q_min_mvar, q_max_mvar]"
        raise InputError(msg)
    if "scenarios" in raw:
        msg = f"{where}: unknown key scenarios (use [rid.scenario.NAME] tables)"
        raise InputError(msg)
    gens = _int_tuple(raw.pop("controllable_gens", None), f"{where}: controllable_gens")
    mon = _int_tuple(raw.pop("monitored_buses", None), f"{where}: monitored_buses")
    base = _build(RidSpec, raw, where)
    scen = tuple(
        (str(k), parse_rid(v, f"{where}.scenario.{k}", nested=False))
        for k, v in sorted(scen_raw.items())
    )
    spec = RidSpec(
        day=base.day,
        hour=base.hour,
        load_scale=base.load_scale,
        flow_model=base.flow_model,
        slack_bus=base.slack_bus,
        q_limit_overrides=q,
        include_taps=base.include_taps,
        controllable_gens=gens,
        monitored_buses=mon,
        scenarios=scen,
    )
    _validate_rid(spec, where)
    return spec


def _validate_rid(r: RidSpec, where: str) -> None:
    bad = None
    if r.day is not None and (not isinstance(r.day, int) or not 0 <= r.day <= 363):
        bad = f"day must be an integer in 0..363, got {r.day!r}"
    elif r.hour is not None and (not isinstance(r.hour, int) or not 0 <= r.hour <= 23):
        bad = f"hour must be an integer in 0..23, got {r.hour!r}"
    elif r.load_scale is not None and (
        not isinstance(r.load_scale, int | float) or not r.load_scale > 0
    ):
        bad = f"load_scale must be > 0, got {r.load_scale!r}"
    elif r.flow_model not in (None, "dc", "ac"):
        bad = f"flow_model must be 'dc' or 'ac', got {r.flow_model!r}"
    elif r.slack_bus is not None and (not isinstance(r.slack_bus, int) or r.slack_bus < 1):
        bad = f"slack_bus must be a bus number >= 1, got {r.slack_bus!r}"
    elif r.include_taps is not None and not isinstance(r.include_taps, bool):
        bad = f"include_taps must be true or false, got {r.include_taps!r}"
    elif not all(math.isfinite(lo) and math.isfinite(hi) for _, lo, hi in r.q_limit_overrides):
        bad = "q_limit_overrides: limits must be finite numbers (MVAr)"
    elif any(lo > hi for _, lo, hi in r.q_limit_overrides):
        bad = "q_limit_overrides: need q_min_mvar <= q_max_mvar"
    if bad:
        msg = f"{where}: {bad}"
        raise InputError(msg)


@dataclass(frozen=True, slots=True)
class CaseSpec:
    """A whole augmentation: base network, removals, devices and profile mapping.

    ``substations``: name → its bus numbers (the SCADA layout). ``wan_uplinks``: substation →
    the substation whose router its WAN link goes to; a substation not listed hangs off the
    control centre's WAN router (so a spec without the table is a star). Each WAN link is a
    hop of ``cyber.topology.WAN_LINK`` (about 5 ms one way).
    """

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
    wan_uplinks: tuple[tuple[str, str], ...] = ()
    rid: RidSpec = field(default_factory=RidSpec)

    @property
    def band(self) -> VoltageBand:
        """The normal voltage band ``[vm_min_pu, vm_max_pu]`` with the project's tolerance."""
        return VoltageBand(self.vm_min_pu, self.vm_max_pu)


#: What a scalar field of a spec dataclass accepts, by its annotation (None also when optional).
_SCALARS: dict[str, tuple[str, Any]] = {
    "float": ("a finite number", _is_finite),
    "int": ("an integer", _is_int),
    "bool": ("true or false", lambda v: isinstance(v, bool)),
    "str": ("a string", lambda v: isinstance(v, str)),
}


def _check_scalars(obj: Any, where: str) -> None:
    """Every scalar field of ``obj`` has its annotated type; floats are finite (no NaN, inf)."""
    for f in fields(obj):
        kind, optional = str(f.type), False
        if kind.endswith(" | None"):
            kind, optional = kind.removesuffix(" | None"), True
        if kind not in _SCALARS:
            continue
        v = getattr(obj, f.name)
        what, ok = _SCALARS[kind]
        if not (ok(v) or (optional and v is None)):
            msg = f"{where}: {f.name} must be {what}, got {v!r}"
            raise InputError(msg)


def _build(cls: Any, raw: dict[str, Any], where: str) -> Any:
    if not isinstance(raw, dict):
        msg = f"{where}: must be a table, got {raw!r}"
        raise InputError(msg)
    names = set(cls.__dataclass_fields__)
    unknown = sorted(set(raw) - names)
    if unknown:
        msg = f"{where}: unknown key(s) {', '.join(unknown)}"
        raise InputError(msg)
    try:
        obj = cls(**raw)
    except TypeError as exc:
        msg = f"{where}: {exc}"
        raise InputError(msg) from None
    _check_scalars(obj, where)
    return obj


def _tables(raw: dict[str, Any], key: str, source: str) -> list[Any]:
    """The ``[[key]]`` array of tables (empty when absent)."""
    items = raw.pop(key, [])
    if not isinstance(items, list):
        msg = f"{source}: {key} must be an array of tables ([[{key}]]), got {items!r}"
        raise InputError(msg)
    return items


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
        for i, c in enumerate(_tables(raw, "capacitor", source))
    )
    oltcs = tuple(
        _build(OltcSpec, o, f"{source}: oltc {i + 1}")
        for i, o in enumerate(_tables(raw, "oltc", source))
    )
    bats = tuple(
        _build(BatterySpec, b, f"{source}: battery {i + 1}")
        for i, b in enumerate(_tables(raw, "battery", source))
    )
    profile = _build(ProfileSpec, raw.pop("profile", {}), f"{source}: [profile]")
    subs_raw = raw.pop("substations", {})
    if not isinstance(subs_raw, dict):
        msg = f"{source}: [substations] must map names to lists of bus numbers"
        raise InputError(msg)
    subs = tuple(
        (str(k), _int_tuple(v, f"{source}: substation {k}") or ()) for k, v in subs_raw.items()
    )
    wan_raw = raw.pop("wan_uplinks", {})
    if not isinstance(wan_raw, dict) or not all(isinstance(v, str) for v in wan_raw.values()):
        msg = f"{source}: [wan_uplinks] must map substation names to substation names"
        raise InputError(msg)
    wan = tuple((str(k), v) for k, v in wan_raw.items())
    rid = parse_rid(raw.pop("rid", {}), f"{source}: [rid]")
    remove = _int_tuple(raw.pop("remove_gen_buses", []), f"{source}: remove_gen_buses") or ()
    vm_raw = raw.pop("vm_setpoints", {})
    try:
        if not all(_is_finite(v) for v in vm_raw.values()):
            raise ValueError
        vm_set = tuple((int(k), float(v)) for k, v in vm_raw.items())
    except (TypeError, ValueError, AttributeError):
        msg = f"{source}: [vm_setpoints] must map bus numbers to finite vm_pu values"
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
        wan_uplinks=wan,
        rid=rid,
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
    for bus, vm in spec.vm_setpoints:
        if not 0.5 <= vm <= 1.5:  # also rejects NaN
            msg = f"{spec.name}: [vm_setpoints] bus {bus}: vm_pu must be in 0.5..1.5, got {vm}"
            raise InputError(msg)
    for o in spec.oltcs:
        if o.positions < 3 or o.positions % 2 == 0:
            msg = f"{o.name}: positions must be an odd number ≥ 3, got {o.positions}"
            raise InputError(msg)
        if not 0 < o.step_percent < 10:
            msg = f"{o.name}: step_percent must be in (0, 10), got {o.step_percent}"
            raise InputError(msg)
    for c in spec.capacitors:
        if c.q_mvar == 0:
            msg = f"{c.name}: q_mvar must be non-zero (> 0 capacitor, < 0 reactor), got 0"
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
    _validate_wan(spec)


def _validate_wan(spec: CaseSpec) -> None:
    """``[wan_uplinks]``: known substations, each chain of uplinks ends at the control centre."""
    subs = {name for name, _ in spec.substations}
    up = dict(spec.wan_uplinks)
    for child, parent in spec.wan_uplinks:
        for s in (child, parent):
            if s not in subs:
                msg = f"{spec.name}: [wan_uplinks] names {s!r}, which is no substation"
                raise InputError(msg)
    for start in up:
        seen, s = {start}, start
        while s in up:
            s = up[s]
            if s in seen:
                msg = f"{spec.name}: [wan_uplinks] has a loop through {s!r}"
                raise InputError(msg)
            seen.add(s)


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
