"""The communication interface between the physical world and the control centre.

The environment (and later the response engine) sends every command and reads every
measurement through a :class:`CommChannel`. Three implementations share this contract:

* :class:`IdealChannel` — every command is delivered, telemetry is fresh, RTT is constant.
* :class:`DosChannel` — devices under a denial-of-service attack cannot be commanded (they hold
  their last setpoint) and their telemetry goes stale; RTT is the timeout.
* :class:`~gridresponder.cyber.sim_channel.Dnp3Channel` — real DNP3 frames over a simulated network.

Devices are named as everywhere else in GridResponder (``"Battery 1"``, ``"Capacitor 2"``,
``"OLTC 1-4"``). Points are device quantities named with units (``"p_mw"``, ``"vm_pu"``,
``"status"``, ``"tap_pos"``, ``"soc"``). This module is pure (no physics imports).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True, slots=True)
class CommandOutcome:
    """What happened to one command.

    Attributes:
        device: device name, e.g. ``"Battery 1"``.
        value: the setpoint that was asked for (capacitor 0/1, tap position, battery MW).
        delivered: True when the device acknowledged and applied the command.
        rtt_ms: round-trip time of the command transaction in ms (the timeout if it timed out).
        timed_out: True when no answer came within the master's response timeout.
    """

    device: str
    value: float
    delivered: bool
    rtt_ms: float
    timed_out: bool


@dataclass(frozen=True, slots=True)
class Telemetry:
    """The control centre's view of one device after a poll.

    Attributes:
        device: device name.
        values: point name → last value received (stale when the poll failed).
        age_s: seconds since ``values`` were last refreshed (0 when this poll succeeded).
        rtt_ms: round-trip time of this poll in ms (the timeout if it timed out).
        timed_out: True when this poll got no answer.
    """

    device: str
    values: Mapping[str, float]
    age_s: float
    rtt_ms: float
    timed_out: bool


@runtime_checkable
class CommChannel(Protocol):
    """Contract every channel implements.

    A step of the control loop is: ``set_attacked(...)`` with the devices under attack this
    hour, ``send(commands)``, advance the physics, then ``poll(truth, dt_s)``.
    """

    def reset(self, devices: Iterable[str], rng: np.random.Generator) -> None:
        """Start a new episode for the given devices; all reachable, no telemetry yet."""
        ...

    def set_attacked(self, devices: Iterable[str]) -> None:
        """Declare the devices under denial-of-service from now on (empty: none)."""
        ...

    def send(self, commands: Mapping[str, float]) -> dict[str, CommandOutcome]:
        """Send one setpoint per device; returns one outcome per commanded device."""
        ...

    def poll(self, truth: Mapping[str, Mapping[str, float]], dt_s: float) -> dict[str, Telemetry]:
        """Poll every device; ``truth`` is what each outstation measures now.

        Args:
            truth: device → point → value measured at the device.
            dt_s: simulated seconds since the previous poll (ages stale telemetry).
        """
        ...


_IDEAL_RTT_MS = 15.0


@dataclass(slots=True)
class IdealChannel:
    """A perfect network: every command delivered, every poll fresh, constant RTT.

    Args:
        rtt_ms: the round-trip time reported for every transaction, ms.
    """

    rtt_ms: float = _IDEAL_RTT_MS
    _devices: tuple[str, ...] = ()

    def reset(self, devices: Iterable[str], rng: np.random.Generator) -> None:  # noqa: D102
        self._devices = tuple(devices)

    def set_attacked(self, devices: Iterable[str]) -> None:  # noqa: D102
        if tuple(devices):
            msg = "IdealChannel cannot be attacked; use DosChannel"
            raise ValueError(msg)

    def send(self, commands: Mapping[str, float]) -> dict[str, CommandOutcome]:  # noqa: D102
        return {
            d: CommandOutcome(d, float(v), True, self.rtt_ms, False) for d, v in commands.items()
        }

    def poll(  # noqa: D102
        self, truth: Mapping[str, Mapping[str, float]], dt_s: float
    ) -> dict[str, Telemetry]:
        return {d: Telemetry(d, dict(p), 0.0, self.rtt_ms, False) for d, p in truth.items()}


@dataclass(slots=True)
class DosChannel:
    """Denial of service: attacked devices time out, hold their setpoint, go stale.

    Args:
        rtt_ms: RTT of a healthy transaction, ms.
        timeout_ms: the master's response timeout, reported as the RTT of a failed one, ms.
    """

    rtt_ms: float = _IDEAL_RTT_MS
    timeout_ms: float = 5000.0
    _attacked: frozenset[str] = frozenset()
    _last: dict[str, Telemetry] = field(default_factory=dict)

    def reset(self, devices: Iterable[str], rng: np.random.Generator) -> None:  # noqa: D102
        self._attacked = frozenset()
        self._last = {}

    def set_attacked(self, devices: Iterable[str]) -> None:  # noqa: D102
        self._attacked = frozenset(devices)

    def send(self, commands: Mapping[str, float]) -> dict[str, CommandOutcome]:  # noqa: D102
        out = {}
        for d, v in commands.items():
            hit = d in self._attacked
            rtt = self.timeout_ms if hit else self.rtt_ms
            out[d] = CommandOutcome(d, float(v), not hit, rtt, hit)
        return out

    def poll(  # noqa: D102
        self, truth: Mapping[str, Mapping[str, float]], dt_s: float
    ) -> dict[str, Telemetry]:
        out: dict[str, Telemetry] = {}
        for d, points in truth.items():
            prev = self._last.get(d)
            if d in self._attacked:
                values = dict(prev.values) if prev else {k: float("nan") for k in points}
                age = (prev.age_s + dt_s) if prev else float("inf")
                out[d] = Telemetry(d, values, age, self.timeout_ms, True)
            else:
                out[d] = Telemetry(d, dict(points), 0.0, self.rtt_ms, False)
            self._last[d] = out[d]
        return out
