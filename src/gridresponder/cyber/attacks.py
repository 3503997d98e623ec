"""Attacks and other network phenomena as data the scenario can schedule.

Times are simulated seconds (since midnight on a plant's day). Each is scheduled with
``Dnp3Channel.schedule`` (normal and served mode) and applied by simulated time:

Attacks:

* :class:`DosAttack` floods the link into an outstation (or any directed link) between
  ``start_s`` and ``end_s``: queueing delay and drops per :class:`~.netsim.Flood` (calibrated
  to the Igbe DoS RTTs, or saturating) and a SYN rate the IDS counts.
* :class:`CommandInjection` makes the attacker node send a DIRECT_OPERATE from a non-master
  address; the outstation executes it and the IDS sees it.
* :class:`PortScan`: the attacker node sends TCP SYN probes to many ports of every outstation
  RTU (the IDS's portscan rule, 122:1; the network tap counts the packets; no effect on RTT).
* :class:`UnsolicitedSpoof`: the attacker sends UNSOLICITED_RESPONSE (fc 0x82) frames to the
  master with an outstation's link address as their source (the IDS's storm rule, 1:1111203).

Benign phenomena (no IDS rule fires on them):

* :class:`OutstationRestart`: an outstation stops answering for ``down_s``, then answers with
  IIN1.7 DEVICE_RESTART until the master clears it (its database is kept).
* :class:`Congestion`: a mild queue on a link (delay, a little loss), no SYN flood.
* :class:`MaintenanceTraffic`: an authorised engineering workstation reads an outstation.
* :class:`TelemetryDropout`: an outstation's access link loses every frame, both ways.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from gridresponder.cyber.netsim import CONGESTION_FLOOD, SEVERE_FLOOD, Flood
from gridresponder.cyber.points import ENGINEERING_ADDRESS
from gridresponder.errors import InputError

__all__ = [
    "ATTACKER_ADDRESS",
    "ENGINEERING_ADDRESS",
    "CommandInjection",
    "Congestion",
    "DosAttack",
    "MaintenanceTraffic",
    "OutstationRestart",
    "Phenomenon",
    "PortScan",
    "TelemetryDropout",
    "UnsolicitedSpoof",
]

#: The attacker's DNP3 link address.
ATTACKER_ADDRESS = 66


def _check_span(what: str, start_s: float, end_s: float) -> None:
    if math.isnan(start_s) or math.isinf(start_s):
        raise InputError(f"{what}: start_s must be finite, got {start_s}")
    if math.isnan(end_s) or end_s < start_s:
        raise InputError(f"{what} ends ({end_s}) before it starts ({start_s})")


def _check_target(what: str, outstation: str | None, link: tuple[str, str] | None) -> None:
    if (outstation is None) == (link is None):
        raise InputError(f"{what} needs exactly one of outstation= or link=")
    if outstation is not None and not outstation:
        raise InputError(f"{what}: outstation must be a non-empty name")


def _check_positive(what: str, name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"{what}: {name} must be a finite number > 0, got {value}")


@dataclass(frozen=True, slots=True)
class DosAttack:
    """Denial of service on an outstation or a link.

    Attributes:
        outstation: outstation name whose access link is flooded (or None with ``link``).
        link: a directed link ``(from_node, to_node)`` to flood instead.
        start_s: simulated start time, s.
        end_s: simulated end time, s (inf: until cleared).
        flood: delay/drop model of the flooded queue.
        syn_rate_pps: SYN packets per second the flood sends (what the IDS counts).
    """

    outstation: str | None = None
    link: tuple[str, str] | None = None
    start_s: float = 0.0
    end_s: float = math.inf
    flood: Flood = field(default_factory=lambda: SEVERE_FLOOD)
    syn_rate_pps: float = 2000.0

    def __post_init__(self) -> None:
        if (self.outstation is None) == (self.link is None):
            raise InputError("DosAttack needs exactly one of outstation= or link=")
        if self.end_s < self.start_s:
            raise InputError(f"DosAttack ends ({self.end_s}) before it starts ({self.start_s})")

    def active(self, t_s: float) -> bool:
        """True while the attack runs at simulated time ``t_s``."""
        return self.start_s <= t_s < self.end_s


@dataclass(frozen=True, slots=True)
class CommandInjection:
    """An injected DIRECT_OPERATE from the attacker node.

    Attributes:
        device: device to command (its outstation is the target).
        value: the command value (breaker/capacitor: 0 = trip/open, 1 = close).
        at_s: simulated time of the injection, s.
        source_address: the attacker's DNP3 link address (not the master's).
    """

    device: str
    value: float
    at_s: float = 0.0
    source_address: int = ATTACKER_ADDRESS


@dataclass(frozen=True, slots=True)
class PortScan:
    """The attacker node probes TCP ports of every outstation RTU (a SYN scan).

    Probe ``k`` goes out at ``start_s + k / rate_pps`` (while before ``end_s``) to the pair
    ``k`` of a sweep over the RTUs (in point-map order) and ports 1–1024: port 1 of every
    RTU, then port 2, ... (:data:`~gridresponder.cyber.phenomena.SCAN_PORTS`). The probes are
    packets on the network tap and connection attempts the IDS's portscan rule (122:1) tracks;
    they are not DNP3 frames and take no queue space the master's frames would wait behind.

    Attributes:
        start_s: first probe, s.
        end_s: no probe at or after this, s (inf: until the channel's clock stops).
        rate_pps: probes per second.
    """

    start_s: float
    end_s: float = math.inf
    rate_pps: float = 20.0

    def __post_init__(self) -> None:
        _check_span("PortScan", self.start_s, self.end_s)
        _check_positive("PortScan", "rate_pps", self.rate_pps)

    def active(self, t_s: float) -> bool:
        """True while the scan runs at simulated time ``t_s``."""
        return self.start_s <= t_s < self.end_s


@dataclass(frozen=True, slots=True)
class UnsolicitedSpoof:
    """The attacker sends UNSOLICITED_RESPONSE frames that claim to come from an outstation.

    ``count`` frames, one every ``interval_s`` from ``at_s``, from the attacker node to the
    master, each a real DNP3 link frame (unconfirmed user data, source = the outstation's link
    address, destination = the master's) carrying an application fragment with function code
    0x82 (UNS set, no objects). The master takes no data from them; the network tap counts
    them (``frames_by_fc[0x82]``) and the IDS's storm rule (1:1111203) fires at the
    ``IdsConfig.unsol_count``-th within 10 s.

    Attributes:
        outstation: the outstation impersonated.
        at_s: time of the first frame, s.
        count: frames sent.
        interval_s: time between frames, s.
    """

    outstation: str
    at_s: float
    count: int = 10
    interval_s: float = 0.5

    def __post_init__(self) -> None:
        if not self.outstation:
            raise InputError("UnsolicitedSpoof: outstation must be a non-empty name")
        if not math.isfinite(self.at_s):
            raise InputError(f"UnsolicitedSpoof: at_s must be finite, got {self.at_s}")
        if isinstance(self.count, bool) or not isinstance(self.count, int) or self.count < 1:
            raise InputError(f"UnsolicitedSpoof: count must be an integer >= 1, got {self.count}")
        _check_positive("UnsolicitedSpoof", "interval_s", self.interval_s)


@dataclass(frozen=True, slots=True)
class OutstationRestart:
    """Benign: an outstation restarts (power cycle, firmware update) at ``at_s``.

    For ``down_s`` it answers nothing (the master's requests time out; its database, the
    plant's device state behind it, is kept: only its answering stops). From ``at_s +
    down_s`` on it answers with IIN1.7 DEVICE_RESTART set until a master clears the bit with
    a WRITE g80v1 (the channel's master does so on the first class-0 response that shows it,
    see ``Dnp3Channel``).

    Attributes:
        outstation: the outstation.
        at_s: the restart, s.
        down_s: how long it does not answer, s.
    """

    outstation: str
    at_s: float
    down_s: float = 120.0

    def __post_init__(self) -> None:
        if not self.outstation:
            raise InputError("OutstationRestart: outstation must be a non-empty name")
        if not math.isfinite(self.at_s):
            raise InputError(f"OutstationRestart: at_s must be finite, got {self.at_s}")
        _check_positive("OutstationRestart", "down_s", self.down_s)

    def down(self, t_s: float) -> bool:
        """True while the outstation does not answer at simulated time ``t_s``."""
        return self.at_s <= t_s < self.at_s + self.down_s


@dataclass(frozen=True, slots=True)
class Congestion:
    """Benign: queueing delay and a little loss on a link, without a SYN-flood signature.

    Other traffic shares the link (a backhaul burst, a file transfer): the frames crossing it
    wait per ``flood`` (default :data:`~gridresponder.cyber.netsim.CONGESTION_FLOOD`: 20–60
    ms, 1 % tail drop), no SYN reaches the IDS, and the network tap at the control centre
    sees no extra packet (the cross traffic is on the substation's side).

    Attributes:
        outstation: outstation whose access link (substation switch → RTU) is congested.
        link: a directed link ``(from_node, to_node)`` instead.
        start_s: start, s.
        end_s: end, s (inf: until cleared).
        flood: the queue's delay/drop model.
    """

    outstation: str | None = None
    link: tuple[str, str] | None = None
    start_s: float = 0.0
    end_s: float = math.inf
    flood: Flood = field(default_factory=lambda: CONGESTION_FLOOD)

    def __post_init__(self) -> None:
        _check_target("Congestion", self.outstation, self.link)
        _check_span("Congestion", self.start_s, self.end_s)

    def active(self, t_s: float) -> bool:
        """True while the link is congested at simulated time ``t_s``."""
        return self.start_s <= t_s < self.end_s


@dataclass(frozen=True, slots=True)
class MaintenanceTraffic:
    """Benign: an engineering workstation reads an outstation (class-0 READs).

    Read ``k`` goes out at ``start_s + k / reads_per_s`` (while before ``end_s``) from the
    workstation in the control centre (its frames enter the network at the control centre's
    switch) with link source address ``source_address``; the outstation answers it as it
    answers the master. An authorised address (in ``IdsConfig.masters``) and a READ: no IDS
    rule fires; the network tap counts its frames under ``frames_by_source[source_address]``.

    Attributes:
        outstation: the outstation read.
        start_s: first read, s.
        end_s: no read at or after this, s.
        reads_per_s: reads per second.
        source_address: the workstation's DNP3 link address.
    """

    outstation: str
    start_s: float
    end_s: float
    reads_per_s: float = 0.2
    source_address: int = ENGINEERING_ADDRESS

    def __post_init__(self) -> None:
        if not self.outstation:
            raise InputError("MaintenanceTraffic: outstation must be a non-empty name")
        _check_span("MaintenanceTraffic", self.start_s, self.end_s)
        _check_positive("MaintenanceTraffic", "reads_per_s", self.reads_per_s)
        if not 0 <= self.source_address <= 0xFFEF:
            raise InputError(
                f"MaintenanceTraffic: source_address {self.source_address} outside 0–65519"
            )


@dataclass(frozen=True, slots=True)
class TelemetryDropout:
    """Benign: an outstation's access link loses every frame, both ways (a dead modem, a cut).

    The master's requests and the outstation's answers are lost (TCP gives up on them), so its
    polls time out and commands are not delivered; no SYN, no IDS alert.

    Attributes:
        outstation: the outstation.
        start_s: start, s.
        end_s: end, s.
    """

    outstation: str
    start_s: float
    end_s: float

    def __post_init__(self) -> None:
        if not self.outstation:
            raise InputError("TelemetryDropout: outstation must be a non-empty name")
        _check_span("TelemetryDropout", self.start_s, self.end_s)

    def active(self, t_s: float) -> bool:
        """True while the link is dead at simulated time ``t_s``."""
        return self.start_s <= t_s < self.end_s


#: Everything ``Dnp3Channel.schedule`` takes.
Phenomenon = (
    DosAttack
    | CommandInjection
    | PortScan
    | UnsolicitedSpoof
    | OutstationRestart
    | Congestion
    | MaintenanceTraffic
    | TelemetryDropout
)
