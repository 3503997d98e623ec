"""Network events of a scenario without physical effect: scans, spoofing, benign confounders.

Part of :mod:`gridresponder.cases.scenarios` (which re-exports them; see there for
``Event`` and ``resolve``). Each has a ``nature`` (:data:`Nature`); the device-bearing ones
name a SCADA device whose outstation the phenomenon hits (``ScadaSpec.outstation_of``). The
plant maps them to network phenomena (``gridresponder.plant.attacker.cyber_trace``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, Literal

from gridresponder.cases.calendar import HOURS

__all__ = [
    "NATURES",
    "Congestion",
    "MaintenanceTraffic",
    "Nature",
    "OutstationRestart",
    "PortScan",
    "TelemetryDropout",
    "UnsolicitedSpoof",
]

#: What an event is: an attack without physical effect, a physical event, an attack with one,
#: or a benign network event.
Nature = Literal["cyber", "physical", "cyber_physical", "benign"]
NATURES: tuple[Nature, ...] = ("cyber", "physical", "cyber_physical", "benign")


@dataclass(frozen=True, slots=True)
class PortScan:
    """The attacker scans the TCP ports of every outstation (no physical effect)."""

    nature: ClassVar[Nature] = "cyber"
    start_hour: int = 0
    end_hour: int = HOURS


@dataclass(frozen=True, slots=True)
class UnsolicitedSpoof:
    """The attacker sends unsolicited responses in the name of ``device``'s outstation.

    A burst at ``start_hour`` (active that hour only); no physical effect.
    """

    nature: ClassVar[Nature] = "cyber"
    device: str
    start_hour: int = 0

    @property
    def end_hour(self) -> int:
        """The hour after the burst's."""
        return self.start_hour + 1


@dataclass(frozen=True, slots=True)
class OutstationRestart:
    """Benign: ``device``'s outstation restarts at ``start_hour`` (down ``down_minutes``).

    Active from ``start_hour`` to the hour it answers again (at least one hour).
    """

    nature: ClassVar[Nature] = "benign"
    device: str
    start_hour: int = 0
    down_minutes: float = 2.0

    @property
    def end_hour(self) -> int:
        """The first hour after the restart's down time, at most 24."""
        down_h = self.down_minutes / 60.0 if math.isfinite(self.down_minutes) else HOURS
        return min(HOURS, self.start_hour + max(1, math.ceil(down_h)))


@dataclass(frozen=True, slots=True)
class Congestion:
    """Benign: queueing delay on the access link of ``device``'s outstation."""

    nature: ClassVar[Nature] = "benign"
    device: str
    start_hour: int = 0
    end_hour: int = HOURS


@dataclass(frozen=True, slots=True)
class MaintenanceTraffic:
    """Benign: an engineering workstation reads ``device``'s outstation."""

    nature: ClassVar[Nature] = "benign"
    device: str
    start_hour: int = 0
    end_hour: int = HOURS


@dataclass(frozen=True, slots=True)
class TelemetryDropout:
    """Benign: the access link of ``device``'s outstation loses every frame."""

    nature: ClassVar[Nature] = "benign"
    device: str
    start_hour: int = 0
    end_hour: int = HOURS
