"""Parts of :mod:`gridresponder.cyber.sim_channel`: settings, per-outstation state, transport."""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

from gridresponder.cyber.attacks import CommandInjection
from gridresponder.cyber.channel import CommandOutcome, Telemetry
from gridresponder.cyber.dnp3.errors import Dnp3DecodeError
from gridresponder.cyber.dnp3.link import decode_frame_cached
from gridresponder.cyber.ids import Alert, Ids, IdsConfig
from gridresponder.cyber.master import (
    MasterConfig,
    MasterSession,
    Request,
    RequestKind,
    TransactionRecord,
)
from gridresponder.cyber.master_fast import FastMasterSession
from gridresponder.cyber.netsim import (
    LAN_LINK,
    SEVERE_FLOOD,
    WAN_LINK,
    Flood,
    LinkParams,
    SimNetwork,
)
from gridresponder.cyber.outstation import Outstation
from gridresponder.cyber.points import OutstationMap
from gridresponder.cyber.traffic import TrafficCounter, TrafficSummary

log = logging.getLogger("gridresponder.cyber.sim_channel")


@dataclass(frozen=True, slots=True)
class Dnp3ChannelConfig:
    """Settings of the simulated DNP3 channel.

    Attributes:
        master: master parameters (timeout, retries).
        wan: substation access (WAN) link parameters.
        lan: LAN hop parameters.
        dos_flood: flood model used by ``set_attacked`` (default: saturating).
        outstation_processing_s: request handling time in an RTU, s.
        ids: IDS parameters.
        startup: run the opendnp3 start-up sequence (integrity poll, clear restart) on reset;
            such a master also clears DEVICE_RESTART again (WRITE g80v1) whenever a later
            class-0 response shows it (an outstation restart), as opendnp3's master does.
        fast: the training fast path (:mod:`gridresponder.cyber.sim_fast`): templated request
            frames, memoised block CRCs, outstations that decode the usual requests in a few
            steps, templates kept across episodes. The same frames on the wire and the same
            outcomes as the codec path (``fast=False``).
        count_traffic: keep the network tap's counts (``Dnp3Channel.drain_traffic``). None:
            on in served mode (a plant's network), off otherwise (the env's channels, codec
            and fast path, pay nothing for it).
        wan_uplinks: ``(substation, its uplink substation)`` pairs: the WAN as a tree of
            ``wan`` hops (:func:`~gridresponder.cyber.topology.build_topology`); empty: a star.
    """

    master: MasterConfig = field(default_factory=MasterConfig)
    wan: LinkParams = WAN_LINK
    lan: LinkParams = LAN_LINK
    dos_flood: Flood = SEVERE_FLOOD
    outstation_processing_s: float = 0.001
    ids: IdsConfig = field(default_factory=IdsConfig)
    startup: bool = True
    fast: bool = False
    count_traffic: bool | None = None
    wan_uplinks: tuple[tuple[str, str], ...] = ()


#: A frame put on the simulated wire: (sender node, receiver node, sent at s, arrived at s or
#: None when lost, the frame's octets). See :attr:`_Transport.tap`.
WireTap = Callable[[str, str, float, float | None, bytes], None]
#: An outstation's fast responder (:meth:`~gridresponder.cyber.outstation_fast.FastOutstation.
#: respond_fast`): the response frames with their user data, or None to use ``respond``.
FastResponder = Callable[[bytes, float], "list[tuple[bytes, bytes | None]] | None"]


@dataclass(slots=True)
class _Station:
    map: OutstationMap
    outstation: Outstation
    session: MasterSession
    rtu: str
    ip: str
    names: tuple[str, ...] = ()
    up: Any = None  # network paths master → RTU and back
    down: Any = None
    last: dict[str, dict[str, float]] = field(default_factory=dict)
    age_s: float = math.inf
    t_read_s: float = 0.0  # time of the last class-0 READ (successful or not)
    rtt_ms: float = 0.0  # of the last class-0 READ (fast path)
    timed_out: bool = False
    respond_fast: FastResponder | None = None  # the outstation's, when it has one (fast path)
    fast_session: FastMasterSession | None = None  # ``session`` on the fast path
    offline: bool = False  # restarting now: it answers nothing (an OutstationRestart)
    clears_restart: bool = False  # the master ran the start-up sequence: it clears IIN1.7


@dataclass(frozen=True, slots=True)
class InjectionOutcome:
    """What became of one attacker frame (the plant logs it).

    Attributes:
        injection: the scheduled injection.
        outstation: its target outstation.
        arrived_s: when its last frame reached the outstation, s (None: lost on the way).
    """

    injection: CommandInjection
    outstation: str
    arrived_s: float | None

    @property
    def reached(self) -> bool:
        """The frames reached the outstation (which decoded and executed them)."""
        return self.arrived_s is not None


def _point_names(omap: OutstationMap, device: str) -> list[str]:
    return [p.point for p in (*omap.ai, *omap.bi) if p.device == device]


class _Transport:
    """Request/response over the simulated network with the master's timeout and retries.

    Attributes:
        traffic: the network tap's counter (see :mod:`gridresponder.cyber.traffic`), or None
            when counting is off.
    """

    config: Dnp3ChannelConfig
    network: SimNetwork
    ids: Ids
    traffic: TrafficCounter | None
    _log: deque[tuple[str, RequestKind, float, float, bool, int, int, int]]
    _master_ip: str
    _processing_s: float
    _master_node: str
    _user_tap: WireTap | None = None
    #: what the transport calls per frame: the user's tap and the traffic counter, or None
    _wire_tap: WireTap | None = None

    @property
    def tap(self) -> WireTap | None:
        """The user's tap: called for every frame put on the simulated wire (None: none).

        Requests, responses, the attacker's and the workstation's frames, in the order they
        are sent. The traffic counter is fed alongside, whatever is set here.
        """
        return self._user_tap

    @tap.setter
    def tap(self, fn: WireTap | None) -> None:
        self._user_tap = fn
        self._compose_tap()

    def _compose_tap(self) -> None:
        """``_wire_tap`` from the user's tap and the traffic counter."""
        user = self._user_tap
        counter = self.traffic
        if counter is None:
            self._wire_tap = user
        elif user is None:
            self._wire_tap = counter.on_wire
        else:
            count = counter.on_wire

            def both(a: str, b: str, sent: float, arr: float | None, f: bytes) -> None:
                user(a, b, sent, arr, f)
                count(a, b, sent, arr, f)

            self._wire_tap = both

    def _transact(self, st: _Station, req: Request, t0: float) -> tuple[bytes | None, float, bool]:
        """One request/response over the network with the master's timeout and retries.

        Returns:
            The response fragment (None on timeout), the RTT in ms (the timeout when it timed
            out) and the timed-out flag; the transaction is logged in :attr:`records`.
        """
        return self._exchange(st, req.kind, req.seq, req.frames, t0, None)

    def _exchange(
        self,
        st: _Station,
        kind: RequestKind,
        seq: int,
        frames: tuple[bytes, ...],
        t0: float,
        fast: FastResponder | None,
        first: int = 1,
    ) -> tuple[bytes | None, float, bool]:
        """:meth:`_transact` of the request ``frames`` (application SEQ ``seq``).

        Args:
            st: the outstation's station.
            kind: request kind (for the log).
            seq: the request's application SEQ (the response must echo it).
            frames: the request's link frames.
            t0: time the first attempt is (or was) sent, s.
            fast: the outstation's fast responder, tried before its ``respond``.
            first: the attempt to start with (> 1: the earlier ones have timed out).
        """
        cfg = self.config.master
        timeout = cfg.response_timeout_s
        t_send = t0
        for _ in range(first - 1):
            t_send += timeout + cfg.retry_period_s
        for attempt in range(first, cfg.max_retries + 2):
            frag, t_resp = self._attempt(st, seq, frames, t_send, fast)
            rtt = t_resp - t_send
            if frag is not None and rtt <= timeout:
                self._log.append(
                    (st.map.name, kind, t_send, rtt * 1e3, False, attempt, frag[2], frag[3])
                )
                return frag, rtt * 1e3, False
            t_send += timeout + cfg.retry_period_s
        attempts = cfg.max_retries + 1
        self._log.append((st.map.name, kind, t0, timeout * 1e3, True, attempts, 0, 0))
        return None, timeout * 1e3, True

    def _attempt(
        self,
        st: _Station,
        seq: int,
        frames: tuple[bytes, ...],
        t_send: float,
        fast: FastResponder | None,
    ) -> tuple[bytes | None, float]:
        """Send the request once; the matching response fragment and its arrival time (or inf).

        The outstation hands back each response frame with its user data, so the master
        reassembles what the outstation encoded without decoding its own simulator's frames
        again (frames without known user data are decoded, CRCs checked). A single-frame
        request over lossless, unflooded paths takes a straight-line path.
        """
        net, ids, session, tap = self.network, self.ids, st.session, self._wire_tap
        up, down = st.up, st.down
        if len(frames) == 1 and up.simple and down.simple:
            f = frames[0]
            arr = net.send_on(up, len(f), t_send)
            assert arr is not None  # a simple path never loses a frame
            if tap is not None:
                tap(self._master_node, st.rtu, t_send, arr, f)
            ids.inspect_frame(arr, self._master_ip, st.ip, f)
            if st.offline:
                return None, math.inf
            replies = fast(f, arr) if fast is not None else None
            if replies is None:
                replies = st.outstation.respond(f, arr)
            if len(replies) == 1:
                rf, ud = replies[0]
                if ud is not None and rf[3] == 0x44:
                    t_out = arr + self._processing_s
                    t_resp = net.send_on(down, len(rf), t_out)
                    if tap is not None:
                        tap(st.rtu, self._master_node, t_out, t_resp, rf)
                    got = session.feed_user_data(ud)
                    if got is not None and len(got) >= 4 and (got[0] & 0x0F) == seq:
                        return got, t_resp  # type: ignore[return-value]
                    return None, math.inf
            return self._replies(st, seq, replies, arr + self._processing_s)
        arrived = t_send
        replies = []
        for f in frames:
            arr = net.send_on(up, len(f), t_send)
            if tap is not None:
                tap(self._master_node, st.rtu, t_send, arr, f)
            if arr is None:
                return None, math.inf
            arrived = arr
            ids.inspect_frame(arr, self._master_ip, st.ip, f)
            if st.offline:
                continue  # restarting: it takes the frames and answers nothing
            got_fast = fast(f, arr) if fast is not None else None
            replies += got_fast if got_fast is not None else st.outstation.respond(f, arr)
        if st.offline:
            return None, math.inf
        return self._replies(st, seq, replies, arrived + self._processing_s)

    def _replies(
        self, st: _Station, seq: int, replies: list[tuple[bytes, bytes | None]], t_out: float
    ) -> tuple[bytes | None, float]:
        """Carry response frames back to the master; the last matching fragment and time."""
        frag, t_resp = None, math.inf
        session, tap = st.session, self._wire_tap
        for rf, ud in replies:
            arr = self.network.send_on(st.down, len(rf), t_out)
            if tap is not None:
                tap(st.rtu, self._master_node, t_out, arr, rf)
            if arr is None:
                break
            try:
                if ud is not None and rf[3] == 0x44:
                    got = session.feed_user_data(ud)
                else:
                    got = session.feed_frame_raw(decode_frame_cached(rf))
            except Dnp3DecodeError as exc:  # pragma: no cover - our own frames
                log.warning("master: bad response from %s: %s", st.map.name, exc)
                continue
            if got is not None and len(got) >= 4 and (got[0] & 0x0F) == seq:
                frag, t_resp = got, arr
        return frag, t_resp


@runtime_checkable
class MasterWire(Protocol):
    """The SCADA network as the control centre's DNP3 master sees it (simulated or live).

    Nothing behind it (the plant, its truth, the scenario) is reachable through it: what comes
    back is what arrived over the wire.
    """

    def send(self, commands: Mapping[str, float]) -> dict[str, CommandOutcome]:
        """DIRECT_OPERATE per outstation (device → value), with the master's timeout/retries."""
        ...

    def poll(self) -> dict[str, Telemetry]:
        """Class-0 READ of every outstation now: device → values as received, age, RTT."""
        ...

    def drain_alerts(self) -> list[Alert]:
        """IDS alerts of the network tap since the previous call."""
        ...

    def traffic(self) -> TrafficSummary:
        """The network tap's counts since the previous call (packets, octets, DNP3 frames)."""
        ...

    @property
    def records(self) -> list[TransactionRecord]:
        """The master's transaction log, oldest first."""
        ...
