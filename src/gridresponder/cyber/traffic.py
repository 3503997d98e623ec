"""The network tap at the control centre: packets, octets and DNP3 frames counted.

:class:`TrafficCounter` is fed by a channel with every frame or packet that crosses the
control centre's side of the SCADA network: the master's requests and the outstations'
answers, the engineering workstation's reads and their answers, the attacker's frames
(injected commands, spoofed unsolicited responses), and the attacker's SYN-flood and scan
packets. A frame sent from the control centre's side (the master, the workstation, the
attacker, who all sit behind the control centre's WAN router) is counted when it is sent,
whether or not it arrives; a frame sent towards it is counted when it arrives.

Each DNP3 frame is one TCP segment: one packet of ``len(frame) + TCP_IP_OCTETS`` octets.
A SYN (flood or scan probe) is a packet of :data:`SYN_OCTETS`. A frame counts under its link
source address; it counts under an application function code when it carries the first
transport segment of a fragment (link frames without user data, e.g. link ACKs, and the
later segments of a multi-segment fragment have no function code of their own).

:meth:`TrafficCounter.drain` hands the counts since the previous drain over as a frozen
:class:`TrafficSummary`.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from dataclasses import dataclass

from gridresponder.cyber.dnp3.link import LinkFrame, frame_size
from gridresponder.errors import InputError

#: IPv4 (20) + TCP (20) header octets around each DNP3 frame.
TCP_IP_OCTETS = 40
#: Octets of one TCP SYN packet (IPv4 + TCP headers with the usual 20 octets of options).
SYN_OCTETS = 60


@dataclass(frozen=True, slots=True)
class TrafficSummary:
    """What the network tap counted over one span.

    Attributes:
        span_s: simulated (or plant) seconds the counts cover.
        frames_by_fc: DNP3 application function code → frames (first segments only), sorted
            by code; read-only by convention.
        frames_by_source: DNP3 link source address → frames, sorted by address.
        packets: every packet (DNP3 frames, SYNs of floods and scans).
        octets: octets of those packets (TCP/IP headers included).
    """

    span_s: float
    frames_by_fc: Mapping[int, int]
    frames_by_source: Mapping[int, int]
    packets: int
    octets: int

    def __post_init__(self) -> None:
        if not self.span_s >= 0:
            raise InputError(f"TrafficSummary: span_s must be >= 0, got {self.span_s}")
        if self.packets < 0 or self.octets < 0:
            raise InputError("TrafficSummary: packets and octets must be >= 0")

    @property
    def frames(self) -> int:
        """DNP3 frames counted (every one has a link source address)."""
        return sum(self.frames_by_source.values())

    @property
    def packets_per_s(self) -> float:
        """Packet rate over the span, 1/s (0 for an empty span)."""
        return self.packets / self.span_s if self.span_s > 0 else 0.0

    @property
    def octets_per_s(self) -> float:
        """Octet rate over the span, octets/s (0 for an empty span)."""
        return self.octets / self.span_s if self.span_s > 0 else 0.0

    def merged(self, other: TrafficSummary) -> TrafficSummary:
        """Counts of two taps over the same span added (the span: the longer of the two)."""
        return TrafficSummary(
            max(self.span_s, other.span_s),
            _freeze(_add(self.frames_by_fc, other.frames_by_fc)),
            _freeze(_add(self.frames_by_source, other.frames_by_source)),
            self.packets + other.packets,
            self.octets + other.octets,
        )


def _add(a: Mapping[int, int], b: Mapping[int, int]) -> dict[int, int]:
    out = dict(a)
    for k, v in b.items():
        out[k] = out.get(k, 0) + v
    return out


def _freeze(d: dict[int, int]) -> Mapping[int, int]:
    """A sorted copy (a plain dict, so that a summary pickles; treat it as read-only)."""
    return dict(sorted(d.items()))


class TrafficCounter:
    """Counts what crosses the control centre's side of the network (see module docstring).

    Args:
        control_centre: the network nodes on the control centre's side (frames they send are
            counted when sent, frames to them when they arrive).
        start_s: the clock when counting starts, s.
    """

    __slots__ = ("_by_fc", "_by_source", "_cc", "_since_s", "octets", "packets")

    def __init__(self, control_centre: Collection[str] = (), start_s: float = 0.0) -> None:
        self._cc = frozenset(control_centre)
        self._since_s = start_s
        self._by_fc: dict[int, int] = {}
        self._by_source: dict[int, int] = {}
        self.packets = 0
        self.octets = 0

    def on_wire(
        self, sender: str, receiver: str, sent_s: float, arrived_s: float | None, frame: bytes
    ) -> None:
        """A frame on the simulated wire (a ``WireTap``): counted per the module docstring."""
        if arrived_s is None and sender not in self._cc:
            return
        self.frame(frame)

    def frame(self, frame: bytes) -> None:
        """Count one DNP3 link frame's octets (as on the wire)."""
        self.packets += 1
        self.octets += len(frame) + TCP_IP_OCTETS
        if len(frame) < 10:
            return
        src = frame[6] | (frame[7] << 8)
        by_src = self._by_source
        by_src[src] = by_src.get(src, 0) + 1
        # primary user data (link function 3 or 4) whose transport octet has FIR: FC at 12
        ctrl = frame[3]
        if len(frame) > 12 and ctrl & 0x40 and (ctrl & 0x0F) in (3, 4) and frame[10] & 0x40:
            fc = frame[12]
            self._by_fc[fc] = self._by_fc.get(fc, 0) + 1

    def link(self, lf: LinkFrame) -> None:
        """Count one decoded link frame (a stream transport's view of the octets)."""
        ud = lf.user_data
        self.packets += 1
        self.octets += frame_size(len(ud)) + TCP_IP_OCTETS
        self._by_source[lf.source] = self._by_source.get(lf.source, 0) + 1
        if lf.prm and (lf.control & 0x0F) in (3, 4) and len(ud) >= 3 and ud[0] & 0x40:
            self._by_fc[ud[2]] = self._by_fc.get(ud[2], 0) + 1

    def syn(self, count: int) -> None:
        """Count ``count`` TCP SYN packets (flood or scan)."""
        if count > 0:
            self.packets += count
            self.octets += count * SYN_OCTETS

    def drain(self, now_s: float) -> TrafficSummary:
        """The counts since the previous drain (or the start) up to ``now_s``; then zero."""
        out = TrafficSummary(
            max(0.0, float(now_s - self._since_s)),
            _freeze(self._by_fc),
            _freeze(self._by_source),
            self.packets,
            self.octets,
        )
        self._since_s = now_s
        self._by_fc, self._by_source = {}, {}
        self.packets = self.octets = 0
        return out
