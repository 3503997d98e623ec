"""What the control centre received this hour, as typed readings.

The engine talks to the field only through a :class:`MasterWire`: the DNP3 master's view of
the SCADA network (simulated or live TCP). A poll returns one
:class:`~gridresponder.cyber.channel.Telemetry` per device (values as received: noisy, stale
after a timeout, NaN when never heard), each with the RTT and the timed-out flag of its
outstation's last transaction. This module turns that into

* a :class:`CyberReading`: per-device RTT and timeouts, the devices the master cannot reach
  (inferred from its own timeouts, never from a scenario), the IDS alerts of the hour;
* a :class:`GridReading`: the state-estimation measurements (bus ``vm_pu``/``va_deg``, branch
  ``p_mw``/``q_mvar`` on the from side, each with the metering σ of its class), the device
  settings the telemetry reports, battery SoC, and the branches whose breaker reads open.

Device names and what they refer to come from the case's SCADA spec
(:class:`gridresponder.cases.scada.ScadaSpec`, the one device → outstation map, which the
control centre knows as configuration): bus rows (``"Bus 7"``), branch rows (``"Line 4-5"``),
and the controllable devices (``"Capacitor 1"``, ``"OLTC 1-4"``, ``"Battery 1"``). Fresh values only
(``age_s == 0``) become measurements: a stale reading is history, not the hour's state.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

from gridresponder.cases import Case
from gridresponder.cases.scada import ScadaSpec
from gridresponder.cyber.channel import CommandOutcome, Telemetry
from gridresponder.cyber.ids import Alert
from gridresponder.cyber.master import TransactionRecord
from gridresponder.cyber.traffic import TrafficSummary
from gridresponder.respond.estimate_types import DeviceSettings, Measurement


class MasterWire(Protocol):
    """The DNP3 master's side of the SCADA network: all the control centre can reach."""

    def send(self, commands: Mapping[str, float]) -> dict[str, CommandOutcome]:
        """DIRECT_OPERATE each device (name → value); one outcome per device."""
        ...

    def poll(self) -> dict[str, Telemetry]:
        """Class-0 read of every outstation now; one telemetry record per device."""
        ...

    def drain_alerts(self) -> list[Alert]:
        """IDS alerts raised on the network tap since the last call."""
        ...

    def traffic(self) -> TrafficSummary:
        """The network tap's counts since the last call (packets, octets, DNP3 frames)."""
        ...

    @property
    def records(self) -> list[TransactionRecord]:
        """The master's transaction log (RTT, retries, IIN bits), oldest first."""
        ...


@dataclass(frozen=True, slots=True)
class MeteringAccuracy:
    """Standard deviations the estimator assumes per measurement class.

    Attributes:
        vm_sigma_pu: bus voltage magnitude, p.u.
        va_sigma_deg: bus voltage angle, degrees.
        pq_sigma_mw: branch active / reactive flow, MW / MVAr.
    """

    vm_sigma_pu: float = 0.002
    va_sigma_deg: float = 0.05
    pq_sigma_mw: float = 0.3


@dataclass(frozen=True, slots=True)
class LinkRule:
    """When the master treats a device's link as lost although its poll was answered.

    A flood lets an occasional frame through, late: a device whose poll answered more than
    ``factor`` times slower than the median of the hour's answered polls, and slower than
    ``min_ms``, is not commanded (its command would most likely be lost) and counts as
    unreachable.

    Attributes:
        factor: RTT over the hour's median RTT beyond which a link is degraded.
        min_ms: the smallest RTT that counts as degraded, ms.
    """

    factor: float = 4.0
    min_ms: float = 60.0


@dataclass(frozen=True, slots=True)
class AlertRecord:
    """One IDS alert as the engine stores it."""

    sid: int
    msg: str
    priority: int
    line: str


@dataclass(frozen=True, slots=True)
class CyberReading:
    """The hour's cyber state as the master saw it.

    Attributes:
        device_rtt_ms: controllable device → RTT of its outstation's last transaction, ms.
        device_timed_out: controllable device → its last poll timed out.
        unreachable: controllable devices the master could not reach this hour (timed out,
            or answered over a degraded link, :class:`LinkRule`).
        alerts: IDS alerts since the previous hour.
        rtt_ms: largest RTT over the controllable devices, ms.
        timed_out: any controllable device timed out.
    """

    device_rtt_ms: Mapping[str, float]
    device_timed_out: Mapping[str, bool]
    unreachable: frozenset[str]
    alerts: tuple[AlertRecord, ...]
    rtt_ms: float
    timed_out: bool


@dataclass(frozen=True, slots=True)
class GridReading:
    """The hour's physical telemetry, ready for the state estimator.

    Attributes:
        measurements: fresh analog measurements with their σ.
        settings: device settings as reported (last value received; nominal if never).
        soc: (n_bat,) battery SoC as reported (fraction; the initial SoC if never).
        open_branches: ``(element, pandapower index)`` whose breaker reads open.
        stale: devices whose values are not fresh this hour.
    """

    measurements: tuple[Measurement, ...]
    settings: DeviceSettings
    soc: tuple[float, ...]
    open_branches: frozenset[tuple[str, int]]
    stale: frozenset[str]


def _fresh(t: Telemetry | None) -> bool:
    return t is not None and not t.timed_out and t.age_s == 0.0


def _value(t: Telemetry | None, point: str, default: float) -> float:
    if t is None:
        return default
    v = t.values.get(point, math.nan)
    return float(v) if math.isfinite(v) else default


class TelemetryReader:
    """Turns a poll into :class:`CyberReading` and :class:`GridReading` for one case.

    Args:
        case: the case (its devices, buses and branches; no scenario).
        accuracy: the metering σ the estimator assumes.
    """

    def __init__(
        self,
        case: Case,
        accuracy: MeteringAccuracy | None = None,
        link: LinkRule | None = None,
    ) -> None:
        self.case = case
        self.accuracy = accuracy or MeteringAccuracy()
        self.link = link or LinkRule()
        self.scada = ScadaSpec.of(case)
        self._branches = {r.device: r.element for r in self.scada.of_kind("branch")}
        self._buses = {r.device: int(r.element[1]) for r in self.scada.of_kind("bus")}
        self._bus_index = {
            int(b): int(i) for i, b in zip(case.net.bus.index, case.bus_numbers, strict=True)
        }

    def cyber(self, telemetry: Mapping[str, Telemetry], alerts: list[Alert]) -> CyberReading:
        """Per-device RTT and reachability (controllable devices), and the hour's alerts."""
        rtt: dict[str, float] = {}
        out: dict[str, bool] = {}
        for name in self.case.devices.names:
            t = telemetry.get(name)
            out[name] = t is None or t.timed_out
            rtt[name] = float(t.rtt_ms) if t is not None else math.inf
        records = tuple(
            AlertRecord(int(a.sid), a.msg, int(a.priority), a.to_fast_alert()) for a in alerts
        )
        finite = [r for r in rtt.values() if math.isfinite(r)]
        answered = sorted(rtt[n] for n, t in out.items() if not t and math.isfinite(rtt[n]))
        median = answered[len(answered) // 2] if answered else math.inf
        slow = max(self.link.min_ms, self.link.factor * median)
        return CyberReading(
            rtt,
            out,
            frozenset(n for n, t in out.items() if t or rtt[n] > slow),
            records,
            max(finite, default=0.0),
            any(out.values()),
        )

    def grid(self, telemetry: Mapping[str, Telemetry]) -> GridReading:
        """Measurements, reported settings, SoC and open breakers of one poll."""
        c, acc = self.case, self.accuracy
        meas: list[Measurement] = []
        stale: set[str] = set()
        opened: set[tuple[str, int]] = set()
        for name, t in telemetry.items():
            if not _fresh(t):
                stale.add(name)
                if name not in self._branches:
                    continue
            if name in self._buses:
                bus = self._bus_index.get(self._buses[name])
                if bus is None:
                    continue
                for point, kind, sigma in (
                    ("vm_pu", "v", acc.vm_sigma_pu),
                    ("va_deg", "va", acc.va_sigma_deg),
                ):
                    v = t.values.get(point, math.nan)
                    if math.isfinite(v):
                        meas.append(Measurement(kind, "bus", bus, None, float(v), sigma,  # type: ignore[arg-type]
                                                f"{name} {point}"))  # fmt: skip
            elif name in self._branches:
                element, idx = self._branches[name]
                closed = t.values.get("closed", math.nan)
                if math.isfinite(closed) and closed < 0.5:
                    opened.add((element, idx))
                if name in stale:
                    continue
                for point, kind in (("p_mw", "p"), ("q_mvar", "q")):
                    v = t.values.get(point, math.nan)
                    if math.isfinite(v):
                        meas.append(Measurement(kind, element, idx, "from", float(v),  # type: ignore[arg-type]
                                                acc.pq_sigma_mw, f"{name} {point}"))  # fmt: skip
        settings = DeviceSettings(
            tuple(_value(telemetry.get(x.name), "status", 0.0) >= 0.5 for x in c.capacitors),
            tuple(int(round(_value(telemetry.get(x.name), "tap_pos", 0.0))) for x in c.oltcs),
            tuple(_value(telemetry.get(x.name), "p_mw", 0.0) for x in c.batteries),
            tuple(_value(telemetry.get(x.name), "q_mvar", 0.0) for x in c.batteries),
        )
        soc = tuple(_value(telemetry.get(b.name), "soc", b.soc_init) for b in c.batteries)
        return GridReading(tuple(meas), settings, soc, frozenset(opened), frozenset(stale))


def settings_of(case: Case, settings: DeviceSettings) -> dict[str, float]:
    """Device name → setting (capacitor 0/1, tap position, battery MW) of ``settings``."""
    out: dict[str, float] = {}
    out.update({x.name: float(on) for x, on in zip(case.capacitors, settings.cap_on, strict=True)})
    out.update({x.name: float(t) for x, t in zip(case.oltcs, settings.tap_pos, strict=True)})
    out.update(
        {x.name: float(p) for x, p in zip(case.batteries, settings.battery_p_mw, strict=True)}
    )
    return out


def with_settings(case: Case, base: DeviceSettings, values: Mapping[str, float]) -> DeviceSettings:
    """``base`` with ``values`` (device name → setting) on top."""
    cap = [
        values.get(x.name, float(on)) >= 0.5
        for x, on in zip(case.capacitors, base.cap_on, strict=True)
    ]
    tap = [int(round(values.get(x.name, t))) for x, t in zip(case.oltcs, base.tap_pos, strict=True)]
    p = [
        float(values.get(x.name, v)) for x, v in zip(case.batteries, base.battery_p_mw, strict=True)
    ]
    return DeviceSettings(tuple(cap), tuple(tap), tuple(p), base.battery_q_mvar)


__all__ = [
    "AlertRecord",
    "CyberReading",
    "LinkRule",
    "GridReading",
    "MasterWire",
    "MeteringAccuracy",
    "TelemetryReader",
    "settings_of",
    "with_settings",
]
