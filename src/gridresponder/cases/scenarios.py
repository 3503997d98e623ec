"""Contingencies and scenarios: typed events on a 24-hour timeline.

An event is active for hours ``start_hour <= h < end_hour``. A :class:`Scenario` is a named
list of events; :func:`resolve` turns it into per-hour arrays against a case (pandapower
indices, load factors, unreachable devices, measurement offsets) so the environment's hot loop
does no lookups. An event's position is its index in ``Scenario.events`` (a scenario file's
event order); error messages number events from 1.

Predefined scenarios are TOML files shipped in ``cases/data/scenarios/`` (format:
:mod:`gridresponder.cases.scenario_files`): ``normal.toml`` (no ``cases`` key: every case),
``wscc9/`` (``dos-battery1``, ``line-outage``, ``load-loss``) and ``ieee24/`` (``uc1``: transformer
24–3 tripped, ``uc2``: generator 22 and transformer 24–3 tripped, the paper's use cases
triggered by a malicious DIRECT_OPERATE; ``line-outage``, ``load-loss``), whose files carry
``cases = ["ieee24", "ieee24-rid"]`` so both cases share them. Events start at 06:00 (the
morning ramp), so every day shows the grid before and after. :func:`get_scenario` also takes
the path of any scenario file.

Every event class has a ``nature`` (class attribute): ``"cyber"``, ``"physical"``,
``"cyber_physical"`` or ``"benign"``. The cyber-only and benign network events
(:class:`PortScan`, :class:`UnsolicitedSpoof`, :class:`OutstationRestart`, :class:`Congestion`,
:class:`MaintenanceTraffic`, :class:`TelemetryDropout`) have no physical effect: ``resolve``
only checks them, and the plant turns them into network phenomena
(``gridresponder.plant.attacker.cyber_trace``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar, Literal

import numpy as np
import numpy.typing as npt

from gridresponder.cases.calendar import HOURS
from gridresponder.cases.network_events import (
    NATURES,
    Congestion,
    MaintenanceTraffic,
    Nature,
    OutstationRestart,
    PortScan,
    TelemetryDropout,
    UnsolicitedSpoof,
)
from gridresponder.cases.registry import Case
from gridresponder.errors import InputError

__all__ = [
    "HOURS",
    "NATURES",
    "BreakerTrip",
    "Congestion",
    "DeviceUnreachable",
    "Event",
    "LoadLoss",
    "MaintenanceTraffic",
    "MeasurementInjection",
    "Nature",
    "Outage",
    "OutstationRestart",
    "PortScan",
    "ResolvedScenario",
    "Scenario",
    "SetpointInjection",
    "TelemetryDropout",
    "UnsolicitedSpoof",
    "get_scenario",
    "resolve",
    "scenario_names",
]


@dataclass(frozen=True, slots=True)
class Outage:
    """A line, transformer or generator out of service (a physical fault or a relay trip).

    ``buses`` is the branch's two bus numbers (either order) or the generator's bus.
    """

    nature: ClassVar[Nature] = "physical"
    element: Literal["line", "trafo", "gen"]
    buses: tuple[int, ...]
    start_hour: int = 0
    end_hour: int = HOURS


@dataclass(frozen=True, slots=True)
class BreakerTrip:
    """A malicious command: an attacker's DIRECT_OPERATE trips the breaker of an element.

    Its physical effect is an :class:`Outage` from ``start_hour`` on; the cyber layer sees the
    command frame (and the IDS may alert on it).
    """

    nature: ClassVar[Nature] = "cyber_physical"
    element: Literal["line", "trafo", "gen"]
    buses: tuple[int, ...]
    start_hour: int = 0
    end_hour: int = HOURS


@dataclass(frozen=True, slots=True)
class SetpointInjection:
    """A malicious command that forces a device to ``value`` (cap 0/1, tap position, MW).

    Its nature is cyber-physical; one the device refused (out of range) has no physical effect.
    """

    nature: ClassVar[Nature] = "cyber_physical"
    device: str
    value: float
    start_hour: int = 0
    end_hour: int = HOURS


@dataclass(frozen=True, slots=True)
class LoadLoss:
    """A fraction of the load at a bus is lost (feeder trip, customer disconnection)."""

    nature: ClassVar[Nature] = "physical"
    bus: int
    fraction: float
    start_hour: int = 0
    end_hour: int = HOURS


@dataclass(frozen=True, slots=True)
class DeviceUnreachable:
    """Denial of service: the control centre cannot reach ``device``.

    The device holds its last setpoint and its telemetry goes stale.
    """

    nature: ClassVar[Nature] = "cyber"
    device: str
    start_hour: int = 0
    end_hour: int = HOURS


@dataclass(frozen=True, slots=True)
class MeasurementInjection:
    """A man in the middle adds ``offset_pu`` to the voltage an outstation reports for ``bus``.

    It has no physical effect: the grid is untouched, only the telemetry the control centre
    receives for that bus is falsified (see ``ResolvedScenario.measurement_offsets``).
    """

    nature: ClassVar[Nature] = "cyber"
    bus: int
    offset_pu: float
    start_hour: int = 0
    end_hour: int = HOURS


Event = (
    Outage
    | BreakerTrip
    | SetpointInjection
    | LoadLoss
    | DeviceUnreachable
    | MeasurementInjection
    | PortScan
    | UnsolicitedSpoof
    | OutstationRestart
    | Congestion
    | MaintenanceTraffic
    | TelemetryDropout
)
#: Network events without physical effect that name a device (its outstation is meant).
_NETWORK_DEVICE_EVENTS = (
    UnsolicitedSpoof,
    OutstationRestart,
    Congestion,
    MaintenanceTraffic,
    TelemetryDropout,
)


@dataclass(frozen=True, slots=True)
class Scenario:
    """A named timeline of events over one day."""

    name: str
    description: str
    events: tuple[Event, ...] = ()

    @property
    def cyber(self) -> bool:
        """Does the scenario include an attack (nature cyber or cyber-physical)?

        Benign network events (congestion, restarts, ...) do not count.
        """
        return any(e.nature in ("cyber", "cyber_physical") for e in self.events)

    @property
    def first_event_hour(self) -> int | None:
        """Hour the first event starts, or None for an event-free day."""
        return min((e.start_hour for e in self.events), default=None)


@dataclass(frozen=True, slots=True)
class ResolvedScenario:
    """A scenario resolved against a case, hour by hour.

    Attributes:
        scenario: the scenario.
        outages: (24,) per hour, ``(element, pandapower index)`` pairs out of service.
        load_factor: (24, n_load) multiplier on each load (1 normal, 0.5 half lost).
        unreachable: (24,) per hour, devices under DoS.
        injections: (24,) per hour, device → forced value.
        measurement_offsets: (24,) per hour, bus number → offset (pu) a man in the middle adds
            to that bus's reported voltage (offsets of events on the same bus add up).
    """

    scenario: Scenario
    outages: tuple[frozenset[tuple[str, int]], ...]
    load_factor: npt.NDArray[np.float64]
    unreachable: tuple[frozenset[str], ...]
    injections: tuple[dict[str, float], ...]
    measurement_offsets: tuple[dict[int, float], ...]


def _branch_index(case: Case, element: str, buses: tuple[int, ...], what: str) -> int:
    net = case.net
    if element == "gen":
        if len(buses) != 1:
            msg = f"{what}: a generator outage names one bus, got {buses}"
            raise InputError(msg)
        rows = net.gen.index[(net.gen.bus == buses[0] - 1) & net.gen.in_service]
    else:
        if len(buses) != 2:
            msg = f"{what}: a {element} outage names two buses, got {buses}"
            raise InputError(msg)
        a, b = buses[0] - 1, buses[1] - 1
        t = net[element]
        f, to = ("from_bus", "to_bus") if element == "line" else ("hv_bus", "lv_bus")
        rows = t.index[((t[f] == a) & (t[to] == b)) | ((t[f] == b) & (t[to] == a))]
    if len(rows) == 0:
        msg = f"{what}: case {case.name} has no {element} at bus(es) {'-'.join(map(str, buses))}"
        raise InputError(msg)
    return int(rows[0])


def _hours(e: Event, what: str) -> range:
    if not 0 <= e.start_hour < e.end_hour <= HOURS:
        msg = f"{what}: need 0 <= start_hour < end_hour <= 24, got {e.start_hour}, {e.end_hour}"
        raise InputError(msg)
    return range(e.start_hour, e.end_hour)


def resolve(scenario: Scenario, case: Case) -> ResolvedScenario:
    """Resolve every event of ``scenario`` against ``case``.

    Raises:
        InputError: an event names an element, bus or device the case does not have.
    """
    outages: list[set[tuple[str, int]]] = [set() for _ in range(HOURS)]
    unreachable: list[set[str]] = [set() for _ in range(HOURS)]
    inject: list[dict[str, float]] = [{} for _ in range(HOURS)]
    offsets: list[dict[int, float]] = [{} for _ in range(HOURS)]
    load_factor = np.ones((HOURS, len(case.net.load)))
    names = set(case.devices.names)
    served: set[str] | None = None  # every SCADA device (buses, branches too), when needed
    for k, e in enumerate(scenario.events):
        what = f"scenario {scenario.name}, event {k + 1}"
        hours = _hours(e, what)
        if isinstance(e, PortScan):
            continue
        if isinstance(e, _NETWORK_DEVICE_EVENTS):
            if served is None:
                from gridresponder.cases.scada import ScadaSpec

                served = {r.device for r in ScadaSpec.of(case).rows}
            if e.device not in served:
                msg = f"{what}: case {case.name} has no SCADA device '{e.device}'"
                raise InputError(msg)
            if isinstance(e, OutstationRestart) and not (
                math.isfinite(e.down_minutes) and e.down_minutes > 0
            ):
                msg = f"{what}: down_minutes must be a finite number > 0, got {e.down_minutes}"
                raise InputError(msg)
            continue
        if isinstance(e, Outage | BreakerTrip):
            idx = _branch_index(case, e.element, e.buses, what)
            for h in hours:
                outages[h].add((e.element, idx))
        elif isinstance(e, LoadLoss):
            rows = np.flatnonzero(case.net.load.bus.to_numpy() == e.bus - 1)
            if len(rows) == 0 or not 0 < e.fraction <= 1:
                msg = f"{what}: need a load at bus {e.bus} and 0 < fraction <= 1"
                raise InputError(msg)
            for h in hours:
                load_factor[h, rows] *= 1.0 - e.fraction
        elif isinstance(e, MeasurementInjection):
            if e.bus - 1 not in case.net.bus.index or not math.isfinite(e.offset_pu):
                msg = f"{what}: need a bus of case {case.name} (got {e.bus}) and a finite offset_pu"
                raise InputError(msg)
            for h in hours:
                offsets[h][e.bus] = offsets[h].get(e.bus, 0.0) + e.offset_pu
        else:
            if e.device not in names:
                msg = f"{what}: case {case.name} has no device '{e.device}'"
                raise InputError(msg)
            for h in hours:
                if isinstance(e, DeviceUnreachable):
                    unreachable[h].add(e.device)
                else:
                    inject[h][e.device] = e.value
    return ResolvedScenario(
        scenario,
        tuple(frozenset(o) for o in outages),
        load_factor,
        tuple(frozenset(u) for u in unreachable),
        tuple(inject),
        tuple(offsets),
    )


#: Predefined scenarios: name → case name → scenario (``"*"``: every case). Filled from the
#: shipped files on first use (:func:`_library`); entries put here before that are kept.
_LIBRARY: dict[str, dict[str, Scenario]] = {}
_EVERY_CASE = "*"
_LOADED = False


def _library() -> dict[str, dict[str, Scenario]]:
    """:data:`_LIBRARY`, read from ``cases/data/scenarios/`` the first time."""
    global _LOADED
    if not _LOADED:
        from gridresponder.cases import scenario_files  # scenario_files imports this module

        for entry in scenario_files.library_files():
            by_case = _LIBRARY.setdefault(entry.scenario.name, {})
            for c in entry.cases or (_EVERY_CASE,):
                by_case.setdefault(c, entry.scenario)
        _LOADED = True
    return _LIBRARY


def scenario_names(case_name: str | None = None) -> tuple[str, ...]:
    """Predefined scenario names (for one case, or all).

    Order: ``normal`` first, then the scenarios with a cyber event, then the physical ones,
    each group alphabetical.
    """
    lib = _library()
    names = [
        n
        for n, by_case in lib.items()
        if case_name is None or case_name in by_case or _EVERY_CASE in by_case
    ]

    def key(n: str) -> tuple[bool, bool, str]:
        s = next(iter(lib[n].values()))
        return (n != "normal", not s.cyber, n)

    return tuple(sorted(names, key=key))


def get_scenario(case_name: str, name: str) -> Scenario:
    """The predefined scenario ``name`` for ``case_name``, or the scenario file ``name``.

    ``name`` is read as a file path when it ends with ``.toml``, or when it is no predefined
    name but an existing file. A file with a ``cases`` key must list ``case_name``.

    Raises:
        InputError: unknown scenario, one not defined for that case, or a bad scenario file.
    """
    lib = _library()
    if name.endswith(".toml") or (name not in lib and Path(name).is_file()):
        from gridresponder.cases import scenario_files

        entry = scenario_files.read_scenario_file(name)
        if entry.cases and case_name not in entry.cases:
            msg = f"scenario file {name} is for {', '.join(entry.cases)}, not {case_name}"
            raise InputError(msg)
        return entry.scenario
    if name not in lib:
        known = ", ".join(scenario_names(case_name))
        msg = f"unknown scenario '{name}' (known for {case_name}: {known})"
        raise InputError(msg)
    by_case = lib[name]
    found = by_case.get(case_name) or by_case.get(_EVERY_CASE)
    if found is None:
        msg = f"scenario '{name}' is defined for {', '.join(sorted(by_case))}, not {case_name}"
        raise InputError(msg)
    return found
