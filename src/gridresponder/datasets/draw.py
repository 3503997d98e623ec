"""Scenario-days for fusion datasets: cyber, physical, cyber-physical and benign processes.

Each scenario-day draws four *independent* processes (so every combination occurs, and no
cyber feature can stand in for the label):

============== ============ ===================================================================
process        probability  one event, kind uniform among
============== ============ ===================================================================
cyber          ``p_cyber``  ``dos`` (``DeviceUnreachable``), ``port-scan`` (``PortScan``),
                            ``rejected-injection`` (``SetpointInjection`` of a value the device
                            refuses: a tap past its range, a battery past its rating),
                            ``spoof`` (``UnsolicitedSpoof``), ``mitm`` (``MeasurementInjection``
                            of ±0.01–0.08 p.u. on a measured bus: the estimator may catch it)
physical       ``p_physical`` ``outage`` (``Outage`` of an element of the case's outage pool),
                            ``load-loss`` (``LoadLoss`` of 20–80 % at a load bus)
cyber-physical ``p_cp``     ``breaker-trip`` (``BreakerTrip`` of a pool element whose DIRECT_OPERATE
                            has an outstation to go to: a breaker row or a device nearby),
                            ``injection`` (``SetpointInjection`` of a harmful in-range value)
benign         ``p_benign`` ``congestion``, ``restart`` (``OutstationRestart``),
                            ``maintenance`` (``MaintenanceTraffic``), ``dropout``
                            (``TelemetryDropout``)
============== ============ ===================================================================

Hours: onset uniform in 1–22 (the first hour is always event-free), duration uniform in
1..(24 − onset) hours; an injection or spoof is one hour. Devices and buses are drawn
uniformly from the case's controllable devices and its RTU-measured buses. A heavy-load day
that violates with no event is cause *none*: the load comes from the day of the year.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gridresponder.cases import Case
from gridresponder.cases.calendar import HOURS
from gridresponder.cases.scada import ScadaSpec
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
from gridresponder.env.families import outage_pool
from gridresponder.errors import InputError
from gridresponder.plant.attacker import trip_target

CYBER_KINDS = ("dos", "port-scan", "rejected-injection", "spoof", "mitm")
PHYSICAL_KINDS = ("outage", "load-loss")
CP_KINDS = ("breaker-trip", "injection")
BENIGN_KINDS = ("congestion", "restart", "maintenance", "dropout")
MITM_OFFSET_PU = (0.01, 0.08)
LOAD_LOSS_FRACTION = (0.2, 0.8)


@dataclass(frozen=True, slots=True)
class DrawConfig:
    """Probabilities of the four processes (see the module docstring).

    Attributes:
        p_cyber: a cyber-only event.
        p_physical: a physical event.
        p_cp: a cyber-physical event.
        p_benign: a benign confounder.
    """

    p_cyber: float = 0.4
    p_physical: float = 0.3
    p_cp: float = 0.2
    p_benign: float = 0.4

    def __post_init__(self) -> None:
        for name in ("p_cyber", "p_physical", "p_cp", "p_benign"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise InputError(f"{name} must be in [0, 1], got {v}")


@dataclass(frozen=True, slots=True)
class _Targets:
    devices: tuple[str, ...]
    taps: tuple[str, ...]
    batteries: tuple[str, ...]
    measured_buses: tuple[int, ...]
    load_buses: tuple[int, ...]
    outages: tuple[tuple[str, tuple[int, ...]], ...]
    trips: tuple[tuple[str, tuple[int, ...]], ...]


class ScenarioDrawer:
    """Draws scenario-days for one case.

    Args:
        case: the case.
        config: the process probabilities.

    Raises:
        InputError: the case has no controllable device or no element to take out.
    """

    def __init__(self, case: Case, config: DrawConfig | None = None) -> None:
        self.case, self.config = case, config or DrawConfig()
        scada = ScadaSpec.of(case)
        pool = outage_pool(case)
        net = case.net
        loads = sorted({int(case.bus_numbers[list(net.bus.index).index(b)]) for b in net.load.bus})
        self._t = _Targets(
            devices=case.devices.names,
            taps=tuple(o.name for o in case.oltcs),
            batteries=tuple(b.name for b in case.batteries),
            measured_buses=tuple(sorted({r.bus for r in scada.of_kind("bus")})),
            load_buses=tuple(loads),
            outages=tuple((p.element, p.buses) for p in pool),
            trips=tuple(
                (p.element, p.buses)
                for p in pool
                if trip_target(BreakerTrip(p.element, p.buses), case, scada) is not None
            ),
        )
        if not self._t.devices or not self._t.outages:
            raise InputError(f"case {case.name}: a dataset needs devices and an outage pool")

    def draw(self, rng: np.random.Generator, index: int) -> Scenario:
        """Scenario-day ``index``: its name is ``ds<index>``, its description the kinds drawn.

        The scenario's description lists ``process:kind`` tags joined by ``+`` (``normal``
        when nothing was drawn); :func:`family_of` reads it back.
        """
        c = self.config
        tags: list[str] = []
        events: list[Event] = []
        for process, p, kinds, make in (
            ("cyber", c.p_cyber, CYBER_KINDS, self._cyber),
            ("physical", c.p_physical, PHYSICAL_KINDS, self._physical),
            ("cp", c.p_cp, CP_KINDS, self._cp),
            ("benign", c.p_benign, BENIGN_KINDS, self._benign),
        ):
            if rng.random() < p:
                kind = kinds[int(rng.integers(len(kinds)))]
                start = int(rng.integers(1, HOURS - 1))
                end = int(rng.integers(start + 1, HOURS + 1))
                events.append(make(rng, kind, start, end))
                tags.append(f"{process}:{kind}")
        return Scenario(f"ds{index}", "+".join(tags) or "normal", tuple(events))

    def _pick(self, rng: np.random.Generator, items: tuple[str, ...]) -> str:
        return items[int(rng.integers(len(items)))]

    def _cyber(self, rng: np.random.Generator, kind: str, start: int, end: int) -> Event:
        t = self._t
        if kind == "dos":
            return DeviceUnreachable(
                device=self._pick(rng, t.devices), start_hour=start, end_hour=end
            )
        if kind == "port-scan":
            return PortScan(start_hour=start, end_hour=end)
        if kind == "rejected-injection":
            return self._rejected(rng, start)
        if kind == "spoof":
            return UnsolicitedSpoof(device=self._pick(rng, t.devices), start_hour=start)
        bus = t.measured_buses[int(rng.integers(len(t.measured_buses)))]
        offset = float(rng.uniform(*MITM_OFFSET_PU)) * (1.0 if rng.random() < 0.5 else -1.0)
        return MeasurementInjection(bus, round(offset, 4), start, end)

    def _rejected(self, rng: np.random.Generator, start: int) -> Event:
        t = self._t
        refusable = t.taps + t.batteries
        if not refusable:  # capacitors accept any status: nothing to refuse; a DoS instead
            return DeviceUnreachable(device=self._pick(rng, t.devices), start_hour=start,
                                     end_hour=start + 1)  # fmt: skip
        dev = self._pick(rng, refusable)
        if dev in t.taps:
            o = next(x for x in self.case.oltcs if x.name == dev)
            value = float(o.tap_max + 1 + int(rng.integers(5)))
        else:
            b = next(x for x in self.case.batteries if x.name == dev)
            value = float(round(b.p_max_mw * float(rng.uniform(2.0, 10.0)), 2))
        return SetpointInjection(dev, value, start, start + 1)

    def _physical(self, rng: np.random.Generator, kind: str, start: int, end: int) -> Event:
        t = self._t
        if kind == "outage":
            element, buses = t.outages[int(rng.integers(len(t.outages)))]
            return Outage(element, buses, start, end)  # type: ignore[arg-type]
        bus = t.load_buses[int(rng.integers(len(t.load_buses)))]
        return LoadLoss(bus, round(float(rng.uniform(*LOAD_LOSS_FRACTION)), 2), start, end)

    def _cp(self, rng: np.random.Generator, kind: str, start: int, end: int) -> Event:
        t = self._t
        if kind == "breaker-trip" and t.trips:
            element, buses = t.trips[int(rng.integers(len(t.trips)))]
            return BreakerTrip(element, buses, start, end)  # type: ignore[arg-type]
        dev = self._pick(rng, t.devices)
        if dev in t.taps:
            o = next(x for x in self.case.oltcs if x.name == dev)
            value = float(o.tap_max if rng.random() < 0.5 else o.tap_min)
        elif dev in t.batteries:
            b = next(x for x in self.case.batteries if x.name == dev)
            value = float(b.p_max_mw if rng.random() < 0.5 else -b.p_max_mw)
        else:
            value = float(rng.random() < 0.5)
        return SetpointInjection(dev, value, start, end)

    def _benign(self, rng: np.random.Generator, kind: str, start: int, end: int) -> Event:
        dev = self._pick(rng, self._t.devices)
        if kind == "congestion":
            return Congestion(device=dev, start_hour=start, end_hour=end)
        if kind == "restart":
            return OutstationRestart(device=dev, start_hour=start)
        if kind == "maintenance":
            return MaintenanceTraffic(device=dev, start_hour=start, end_hour=end)
        return TelemetryDropout(device=dev, start_hour=start, end_hour=end)


def family_of(scenario: Scenario) -> str:
    """The ``process:kind`` tags of a drawn scenario-day (its description)."""
    return scenario.description


__all__ = [
    "BENIGN_KINDS",
    "CP_KINDS",
    "CYBER_KINDS",
    "PHYSICAL_KINDS",
    "DrawConfig",
    "ScenarioDrawer",
    "family_of",
]
