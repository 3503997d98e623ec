"""Scenarios as TOML files: read, validate, write.

A scenario file::

    name = "dos-oltc28"
    description = "DoS on the OLTC 2-8 outstation from 10:00"
    cases = ["wscc9"]                 # optional: the cases it is defined for (default: any)
    [[event]]
    kind = "device_unreachable"
    device = "OLTC 2-8"
    start_hour = 10
    end_hour = 24                     # optional, default 24

Event kinds and their keys (besides ``kind``, ``start_hour`` and the optional ``end_hour``):

* ``outage``, ``breaker_trip``: ``element`` (``line``, ``trafo`` or ``gen``) and ``buses``
  (the branch's two bus numbers, or the generator's one bus);
* ``device_unreachable``: ``device``;
* ``setpoint_injection``: ``device`` and ``value`` (cap 0/1, tap position, battery MW);
* ``load_loss``: ``bus`` and ``fraction`` (0 < fraction <= 1);
* ``measurement_injection``: ``bus`` and ``offset_pu`` (added to the voltage an outstation
  reports for that bus);
* ``port_scan``: nothing else (the attacker scans every outstation);
* ``congestion``, ``maintenance_traffic``, ``telemetry_dropout``: ``device`` (its outstation's
  link, or the outstation read);
* ``unsolicited_spoof``: ``device`` (whose outstation is impersonated), and no ``end_hour``
  (a burst in ``start_hour``);
* ``outstation_restart``: ``device`` and optionally ``down_minutes`` (> 0, default 2), and no
  ``end_hour`` (the restart is at ``start_hour``).

Events keep the file's order: the k-th ``[[event]]`` table is ``scenario.events[k - 1]`` and
messages call it "event k". Every key is checked here (types, ranges, unknown keys); whether
the named devices, buses and branches exist is checked against a case by
:func:`gridresponder.cases.scenarios.resolve`. Any problem is a one-line
:class:`~gridresponder.errors.InputError` naming the file and the field.
"""

from __future__ import annotations

import functools
import json
import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Literal

from gridresponder.cases.calendar import HOURS
from gridresponder.cases.scenarios import (
    BreakerTrip,
    Congestion,
    DeviceUnreachable,
    Event,
    LoadLoss,
    MaintenanceTraffic,
    MeasurementInjection,
    Outage,
    OutstationRestart,
    PortScan,
    Scenario,
    SetpointInjection,
    TelemetryDropout,
    UnsolicitedSpoof,
)
from gridresponder.errors import InputError

#: Event kind (the ``kind`` key) → the keys it takes besides ``kind`` and the hours (all
#: required but ``outstation_restart``'s ``down_minutes``).
EVENT_KEYS: dict[str, tuple[str, ...]] = {
    "outage": ("element", "buses"),
    "breaker_trip": ("element", "buses"),
    "device_unreachable": ("device",),
    "setpoint_injection": ("device", "value"),
    "load_loss": ("bus", "fraction"),
    "measurement_injection": ("bus", "offset_pu"),
    "port_scan": (),
    "unsolicited_spoof": ("device",),
    "outstation_restart": ("device", "down_minutes"),
    "congestion": ("device",),
    "maintenance_traffic": ("device",),
    "telemetry_dropout": ("device",),
}
#: Kinds at one instant: they take ``start_hour`` but no ``end_hour``.
INSTANT_KINDS = frozenset({"unsolicited_spoof", "outstation_restart"})
_KIND_OF: dict[type, str] = {
    Outage: "outage",
    BreakerTrip: "breaker_trip",
    DeviceUnreachable: "device_unreachable",
    SetpointInjection: "setpoint_injection",
    LoadLoss: "load_loss",
    MeasurementInjection: "measurement_injection",
    PortScan: "port_scan",
    UnsolicitedSpoof: "unsolicited_spoof",
    OutstationRestart: "outstation_restart",
    Congestion: "congestion",
    MaintenanceTraffic: "maintenance_traffic",
    TelemetryDropout: "telemetry_dropout",
}
_TOP_KEYS = ("name", "description", "cases", "event")
_ELEMENTS: dict[str, Literal["line", "trafo", "gen"]] = {
    "line": "line",
    "trafo": "trafo",
    "gen": "gen",
}


@dataclass(frozen=True, slots=True)
class ScenarioFile:
    """A scenario as read from a file.

    Attributes:
        scenario: the scenario (events in the file's order).
        cases: the case names it is defined for; empty: any case.
        source: the file it came from (as named in error messages).
    """

    scenario: Scenario
    cases: tuple[str, ...]
    source: str


def _show(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


class _Table:
    """One TOML table with typed getters whose errors name the file and the field."""

    def __init__(self, raw: dict[str, object], where: str) -> None:
        self.raw, self.where = raw, where

    def fail(self, problem: str) -> InputError:
        return InputError(f"{self.where}: {problem}")

    def check_keys(self, known: Sequence[str], what: str) -> None:
        unknown = sorted(set(self.raw) - set(known))
        if unknown:
            names = ", ".join(f"'{k}'" for k in unknown)
            raise self.fail(f"unknown key {names} (known for {what}: {', '.join(known)})")

    def get(self, key: str) -> object:
        if key not in self.raw:
            raise self.fail(f"missing key '{key}'")
        return self.raw[key]

    def string(self, key: str) -> str:
        v = self.get(key)
        if not isinstance(v, str) or not v.strip():
            raise self.fail(f"{key} must be a non-empty string, got {_show(v)}")
        return v

    def integer(self, key: str) -> int:
        v = self.get(key)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.fail(f"{key} must be an integer, got {_show(v)}")
        return v

    def number(self, key: str) -> float:
        v = self.get(key)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise self.fail(f"{key} must be a finite number, got {_show(v)}")
        return float(v)

    def bus(self, key: str) -> int:
        v = self.integer(key)
        if v < 1:
            raise self.fail(f"{key} must be a bus number >= 1, got {v}")
        return v


def _buses(t: _Table, element: str) -> tuple[int, ...]:
    """``buses``: one bus number for a generator, two for a branch."""
    buses = t.get("buses")
    n = 1 if element == "gen" else 2
    if not (
        isinstance(buses, list)
        and len(buses) == n
        and all(type(b) is int and b >= 1 for b in buses)
    ):
        raise t.fail(f"buses of a {element} must be a list of {n} bus number(s) >= 1")
    return tuple(buses)


def _event(raw: object, where: str) -> Event:
    if not isinstance(raw, dict):
        msg = f"{where}: must be a table ([[event]]), got {_show(raw)}"
        raise InputError(msg)
    t = _Table(raw, where)
    kind = t.get("kind")
    if kind not in EVENT_KEYS:
        msg = f"{where}: unknown kind {_show(kind)} (known: {', '.join(EVENT_KEYS)})"
        raise InputError(msg)
    assert isinstance(kind, str)
    if kind in INSTANT_KINDS:
        t.check_keys(("kind", *EVENT_KEYS[kind], "start_hour"), kind)
        start = t.integer("start_hour")
        if not 0 <= start < HOURS:
            raise t.fail(f"need 0 <= start_hour < {HOURS}, got {start}")
        if kind == "unsolicited_spoof":
            return UnsolicitedSpoof(t.string("device"), start)
        if "down_minutes" not in raw:
            return OutstationRestart(t.string("device"), start)
        down = t.number("down_minutes")
        if down <= 0:
            raise t.fail(f"down_minutes must be > 0, got {down}")
        return OutstationRestart(t.string("device"), start, down)
    t.check_keys(("kind", *EVENT_KEYS[kind], "start_hour", "end_hour"), kind)
    start = t.integer("start_hour")
    end = t.integer("end_hour") if "end_hour" in raw else HOURS
    if not 0 <= start < end <= HOURS:
        raise t.fail(f"need 0 <= start_hour < end_hour <= {HOURS}, got {start}, {end}")
    if kind == "port_scan":
        return PortScan(start, end)
    if kind == "congestion":
        return Congestion(t.string("device"), start, end)
    if kind == "maintenance_traffic":
        return MaintenanceTraffic(t.string("device"), start, end)
    if kind == "telemetry_dropout":
        return TelemetryDropout(t.string("device"), start, end)
    if kind in ("outage", "breaker_trip"):
        name = t.string("element")
        if name not in _ELEMENTS:
            raise t.fail(f"unknown element {_show(name)} (known: {', '.join(_ELEMENTS)})")
        element = _ELEMENTS[name]
        cls = Outage if kind == "outage" else BreakerTrip
        return cls(element, _buses(t, element), start, end)
    if kind == "device_unreachable":
        return DeviceUnreachable(t.string("device"), start, end)
    if kind == "setpoint_injection":
        return SetpointInjection(t.string("device"), t.number("value"), start, end)
    if kind == "load_loss":
        bus, fraction = t.bus("bus"), t.number("fraction")
        if not 0 < fraction <= 1:
            raise t.fail(f"fraction must be in (0, 1], got {fraction}")
        return LoadLoss(bus, fraction, start, end)
    return MeasurementInjection(t.bus("bus"), t.number("offset_pu"), start, end)


def parse_scenario(raw: dict[str, object], source: str) -> ScenarioFile:
    """Validate a parsed TOML document and build its scenario.

    Args:
        raw: the document (``tomllib`` output).
        source: the file name used in error messages.

    Raises:
        InputError: a missing, unknown or malformed key.
    """
    where = f"scenario file {source}"
    t = _Table(raw, where)
    t.check_keys(_TOP_KEYS, "a scenario file")
    name = t.string("name")
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise t.fail(f"description must be a string, got {_show(description)}")
    cases: tuple[str, ...] = ()
    if "cases" in raw:
        c = raw["cases"]
        if not isinstance(c, list) or not c or not all(isinstance(x, str) and x for x in c):
            raise t.fail("cases must be a non-empty list of case names")
        if len(set(c)) != len(c):
            raise t.fail(f"cases lists a case twice: {c}")
        cases = tuple(c)
    events_raw = raw.get("event", [])
    if not isinstance(events_raw, list):
        raise t.fail("event must be an array of tables ([[event]])")
    events = tuple(_event(e, f"{where}, event {k + 1}") for k, e in enumerate(events_raw))
    return ScenarioFile(Scenario(name, description, events), cases, source)


def parse_scenario_text(text: str, source: str) -> ScenarioFile:
    """Parse and validate the TOML text of a scenario file.

    Raises:
        InputError: a TOML syntax error or invalid content.
    """
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        msg = f"scenario file {source}: TOML syntax error: {exc}".replace("\n", " ")
        raise InputError(msg) from None
    return parse_scenario(raw, source)


def read_scenario_file(path: str | Path) -> ScenarioFile:
    """Read a scenario file with its ``cases`` key.

    Raises:
        InputError: unreadable file, TOML syntax error or invalid content.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        msg = f"cannot read scenario file {path}: {exc}".replace("\n", " ")
        raise InputError(msg) from None
    return parse_scenario_text(text, str(path))


def load_scenario_file(path: str | Path) -> Scenario:
    """The scenario of the TOML file at ``path``.

    Raises:
        InputError: unreadable file, TOML syntax error or invalid content.
    """
    return read_scenario_file(path).scenario


def _toml_str(s: str) -> str:
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def _toml_value(v: object) -> str:
    if isinstance(v, str):
        return _toml_str(v)
    if isinstance(v, tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def scenario_to_toml(scenario: Scenario, cases: Sequence[str] = ()) -> str:
    """The scenario file text of ``scenario`` (optionally limited to ``cases``).

    :func:`load_scenario_file` reads it back to an equal scenario.

    Raises:
        InputError: the scenario cannot be written as a valid file (e.g. an empty name, an
            hour outside 0..24, a non-finite value).
    """
    lines = [f"name = {_toml_str(scenario.name)}"]
    lines.append(f"description = {_toml_str(scenario.description)}")
    if cases:
        lines.append(f"cases = [{', '.join(_toml_str(c) for c in cases)}]")
    for e in scenario.events:
        kind = _KIND_OF[type(e)]
        lines += ["", "[[event]]", f"kind = {_toml_str(kind)}"]
        hours = ("start_hour",) if kind in INSTANT_KINDS else ("start_hour", "end_hour")
        for key in (*EVENT_KEYS[kind], *hours):
            lines.append(f"{key} = {_toml_value(getattr(e, key))}")
    text = "\n".join(lines) + "\n"
    parse_scenario_text(text, f"written for scenario {scenario.name!r}")
    return text


def _toml_files(folder: Traversable, prefix: str) -> list[tuple[str, Traversable]]:
    out: list[tuple[str, Traversable]] = []
    for item in sorted(folder.iterdir(), key=lambda x: x.name):
        if item.is_dir():
            out += _toml_files(item, f"{prefix}{item.name}/")
        elif item.name.endswith(".toml"):
            out.append((prefix + item.name, item))
    return out


@functools.lru_cache(maxsize=1)
def library_files() -> tuple[ScenarioFile, ...]:
    """Every predefined scenario shipped in ``cases/data/scenarios/`` (sorted by path).

    A file's name is its scenario's name; no two files define one name for the same case.

    Raises:
        InputError: a shipped file is invalid, misnamed or duplicated (a packaging error).
    """
    root = resources.files("gridresponder.cases") / "data" / "scenarios"
    out: list[ScenarioFile] = []
    seen: dict[tuple[str, str], str] = {}
    for rel, item in _toml_files(root, ""):
        entry = parse_scenario_text(item.read_text(encoding="utf-8"), rel)
        stem = rel.rsplit("/", 1)[-1].removesuffix(".toml")
        if entry.scenario.name != stem:
            msg = f"scenario file {rel}: name {entry.scenario.name!r} differs from the file name"
            raise InputError(msg)
        for c in entry.cases or ("*",):
            if (stem, c) in seen:
                msg = f"scenario file {rel}: '{stem}' for {c} is also in {seen[stem, c]}"
                raise InputError(msg)
            seen[stem, c] = rel
        out.append(entry)
    return tuple(out)
