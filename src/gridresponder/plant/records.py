"""What the plant records as a day runs (read by honest scoring after the run).

:class:`PlantLog` holds frozen records appended hour by hour: the truth of every hour
(:class:`HourTruth`), every command frame that left a master or the attacker
(:class:`CommandRecord`, so commands whose frames never reached their outstation are
countable) and the onset hour of every scenario event (:class:`EventOnset`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt

from gridresponder.errors import InputError

CommandSource = Literal["master", "attacker"]


@dataclass(frozen=True, slots=True)
class MeasurementNoise:
    """Seeded Gaussian noise and deadbands of the analogs the outstations report.

    A reported value changes only when the new noisy measurement differs from the value last
    reported by more than the deadband (report by exception, as field RTUs do). Status, tap
    position, state of charge and battery set-point readbacks are exact.

    Attributes:
        vm_sigma_pu: σ of bus voltage magnitudes, p.u.
        va_sigma_deg: σ of bus voltage angles, degrees.
        pq_sigma_mw: σ of active / reactive flows and injections, MW (MVAr).
        vm_deadband_pu: deadband of voltage magnitudes, p.u.
        pq_deadband_mw: deadband of flows and injections, MW (MVAr).
        va_deadband_deg: deadband of voltage angles, degrees (a fifth of their σ, as the
            magnitudes' is a quarter of theirs).
    """

    vm_sigma_pu: float = 0.002
    va_sigma_deg: float = 0.05
    pq_sigma_mw: float = 0.3
    vm_deadband_pu: float = 0.0005
    pq_deadband_mw: float = 0.1
    va_deadband_deg: float = 0.01

    def __post_init__(self) -> None:
        vals = (
            self.vm_sigma_pu,
            self.va_sigma_deg,
            self.pq_sigma_mw,
            self.vm_deadband_pu,
            self.pq_deadband_mw,
            self.va_deadband_deg,
        )
        if not all(np.isfinite(v) and v >= 0 for v in vals):
            raise InputError("MeasurementNoise sigmas and deadbands must be finite and >= 0")

    @classmethod
    def off(cls) -> MeasurementNoise:
        """No noise and no deadband: outstations report the solved values."""
        return cls(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class HourTruth:
    """The true state of one hour, recorded at :meth:`~gridresponder.plant.Plant.end_hour`.

    Attributes:
        hour: hour of the day, 0–23.
        converged: the power flow of the hour's final state converged.
        vm_pu: (n_bus,) true voltage magnitudes, p.u. (NaN when diverged).
        losses_mw: active losses, MW.
        load_mw: active demand served, MW.
        settings: device → its setting at the end of the hour (capacitor 0/1, tap position,
            battery delivered MW), every controllable device.
        soc: (n_bat,) states of charge after the hour, fractions.
        active_events: indices into ``scenario.events`` of the events active this hour.
    """

    hour: int
    converged: bool
    vm_pu: npt.NDArray[np.float64]
    losses_mw: float
    load_mw: float
    settings: Mapping[str, float]
    soc: npt.NDArray[np.float64]
    active_events: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class CommandRecord:
    """One command carried by a DNP3 frame, from the master or the attacker.

    Attributes:
        hour: the plant's hour when it was sent.
        t_s: simulated send time, s since midnight.
        source: ``"master"`` (the control centre) or ``"attacker"``.
        outstation: the target outstation.
        device: the commanded device.
        point: the command point (``status``, ``tap_pos``, ``setpoint_mw``, ``closed``).
        value: the value asked for.
        reached: an outstation decoded it (False: the frame was lost or timed out on the way).
        applied: the plant applied it (the device accepted it).
        status: the DNP3 command status the device returned (0 SUCCESS; -1 when not reached).
    """

    hour: int
    t_s: float
    source: CommandSource
    outstation: str
    device: str
    point: str
    value: float
    reached: bool
    applied: bool
    status: int


@dataclass(frozen=True, slots=True)
class EventOnset:
    """When a scenario event first took effect.

    Attributes:
        event: index into ``scenario.events``.
        kind: the event's class name (``DeviceUnreachable``, ``BreakerTrip``, ...).
        hour: the hour it started.
    """

    event: int
    kind: str
    hour: int


@dataclass(slots=True)
class PlantLog:
    """The plant's records, appended as the day runs (the records themselves are frozen).

    Attributes:
        hours: one :class:`HourTruth` per finished hour, in order.
        commands: every command frame, in send order.
        onsets: every event's onset, in the order they started.
        natures: each scenario event's nature (``cyber``, ``physical``, ``cyber_physical``,
            ``benign``), in the scenario's event order.
    """

    hours: list[HourTruth] = field(default_factory=list)
    commands: list[CommandRecord] = field(default_factory=list)
    onsets: list[EventOnset] = field(default_factory=list)
    natures: tuple[str, ...] = ()

    def unreached(self, source: CommandSource = "master") -> tuple[CommandRecord, ...]:
        """Commands from ``source`` whose frames never reached their outstation."""
        return tuple(c for c in self.commands if c.source == source and not c.reached)
