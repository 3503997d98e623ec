"""Contingencies and scenarios: typed events on a 24-hour timeline.

An event is active for hours ``start_hour <= h < end_hour``. A :class:`Scenario` is a named
list of events; :func:`resolve` turns it into per-hour arrays against a case (pandapower
indices, load factors, unreachable devices) so the environment's hot loop does no lookups.

Predefined scenarios (``scenario_names()``): every case has ``normal``, ``line-outage`` and
``load-loss``; ``wscc9`` has ``dos-battery1``; ``ieee24`` (and ``ieee24-rid``) have ``uc1``
(transformer 24–3 tripped) and ``uc2`` (generator 22 and transformer 24–3 tripped), the
paper's use cases, triggered by a malicious DIRECT_OPERATE. Events start at 06:00 (the morning
ramp), so every day shows the grid before and after.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from gridresponder.cases.registry import Case
from gridresponder.errors import InputError

HOURS = 24


@dataclass(frozen=True, slots=True)
class Outage:
    """A line, transformer or generator out of service (a physical fault or a relay trip).

    ``buses`` is the branch's two bus numbers (either order) or the generator's bus.
    """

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

    element: Literal["line", "trafo", "gen"]
    buses: tuple[int, ...]
    start_hour: int = 0
    end_hour: int = HOURS


@dataclass(frozen=True, slots=True)
class SetpointInjection:
    """A malicious command that forces a device to ``value`` (cap 0/1, tap position, MW)."""

    device: str
    value: float
    start_hour: int = 0
    end_hour: int = HOURS


@dataclass(frozen=True, slots=True)
class LoadLoss:
    """A fraction of the load at a bus is lost (feeder trip, customer disconnection)."""

    bus: int
    fraction: float
    start_hour: int = 0
    end_hour: int = HOURS


@dataclass(frozen=True, slots=True)
class DeviceUnreachable:
    """Denial of service: the control centre cannot reach ``device``.

    The device holds its last setpoint and its telemetry goes stale.
    """

    device: str
    start_hour: int = 0
    end_hour: int = HOURS


Event = Outage | BreakerTrip | SetpointInjection | LoadLoss | DeviceUnreachable


@dataclass(frozen=True, slots=True)
class Scenario:
    """A named timeline of events over one day."""

    name: str
    description: str
    events: tuple[Event, ...] = ()

    @property
    def cyber(self) -> bool:
        """Does the scenario include a cyber event (DoS or malicious command)?"""
        return any(
            isinstance(e, DeviceUnreachable | BreakerTrip | SetpointInjection) for e in self.events
        )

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
    """

    scenario: Scenario
    outages: tuple[frozenset[tuple[str, int]], ...]
    load_factor: npt.NDArray[np.float64]
    unreachable: tuple[frozenset[str], ...]
    injections: tuple[dict[str, float], ...]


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
    load_factor = np.ones((HOURS, len(case.net.load)))
    names = set(case.devices.names)
    for k, e in enumerate(scenario.events):
        what = f"scenario {scenario.name}, event {k + 1}"
        hours = _hours(e, what)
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
    )


_START = 6
_IEEE24 = ("ieee24", "ieee24-rid")
_LIBRARY: dict[str, dict[str, Scenario]] = {
    "dos-battery1": {
        "wscc9": Scenario(
            "dos-battery1",
            "DoS on Battery 1's outstation from 06:00: it holds its setpoint, telemetry stale.",
            (DeviceUnreachable("Battery 1", _START),),
        )
    },
    "uc1": {
        c: Scenario(
            "uc1",
            "UC1: a malicious DIRECT_OPERATE trips transformer 24-3 at 06:00.",
            (BreakerTrip("trafo", (24, 3), _START),),
        )
        for c in _IEEE24
    },
    "uc2": {
        c: Scenario(
            "uc2",
            "UC2: malicious DIRECT_OPERATEs trip generator 22 and transformer 24-3 at 06:00.",
            (BreakerTrip("gen", (22,), _START), BreakerTrip("trafo", (24, 3), _START)),
        )
        for c in _IEEE24
    },
    "line-outage": {
        "wscc9": Scenario(
            "line-outage", "Line 6-7 faults and trips at 06:00.", (Outage("line", (6, 7), _START),)
        ),
        **{
            c: Scenario(
                "line-outage",
                "Line 3-9 faults and trips at 06:00.",
                (Outage("line", (3, 9), _START),),
            )
            for c in _IEEE24
        },
    },
    "load-loss": {
        "wscc9": Scenario(
            "load-loss",
            "60 % of the load at bus 7 is lost at 06:00 (feeder trip).",
            (LoadLoss(7, 0.6, _START),),
        ),
        **{
            c: Scenario(
                "load-loss",
                "60 % of the load at bus 18 is lost at 06:00 (feeder trip).",
                (LoadLoss(18, 0.6, _START),),
            )
            for c in _IEEE24
        },
    },
}


def scenario_names(case_name: str | None = None) -> tuple[str, ...]:
    """Predefined scenario names (for one case, or all)."""
    names = ["normal"] + [
        n for n, by_case in _LIBRARY.items() if case_name is None or case_name in by_case
    ]
    return tuple(names)


def get_scenario(case_name: str, name: str) -> Scenario:
    """The predefined scenario ``name`` for ``case_name``.

    Raises:
        InputError: unknown scenario, or one not defined for that case.
    """
    if name == "normal":
        return Scenario("normal", "No event: a normal day.")
    if name not in _LIBRARY:
        msg = f"unknown scenario '{name}' (known: {', '.join(scenario_names())})"
        raise InputError(msg)
    by_case = _LIBRARY[name]
    if case_name not in by_case:
        msg = f"scenario '{name}' is defined for {', '.join(sorted(by_case))}, not {case_name}"
        raise InputError(msg)
    return by_case[case_name]
