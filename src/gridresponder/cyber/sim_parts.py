"""Parts of :mod:`gridresponder.cyber.sim_channel`: settings, per-outstation state, transport."""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Mapping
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
        startup: run the opendnp3 start-up sequence (integrity poll, clear restart) on reset.
    """

    master: MasterConfig = field(default_factory=MasterConfig)
    wan: LinkParams = WAN_LINK
    lan: LinkParams = LAN_LINK
    dos_flood: Flood = SEVERE_FLOOD
    outstation_processing_s: float = 0.001
    ids: IdsConfig = field(default_factory=IdsConfig)
    startup: bool = True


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
    """Request/response over the simulated network with the master's timeout and retries."""

    config: Dnp3ChannelConfig
    network: SimNetwork
    ids: Ids
    _log: deque[tuple[str, RequestKind, float, float, bool, int, int, int]]
    _master_ip: str
    _processing_s: float

    def _transact(self, st: _Station, req: Request, t0: float) -> tuple[bytes | None, float, bool]:
        """One request/response over the network with the master's timeout and retries.

        Returns:
            The response fragment (None on timeout), the RTT in ms (the timeout when it timed
            out) and the timed-out flag; the transaction is logged in :attr:`records`.
        """
        cfg = self.config.master
        timeout = cfg.response_timeout_s
        t_send = t0
        for attempt in range(1, cfg.max_retries + 2):
            frag, t_resp = self._attempt(st, req, t_send)
            rtt = t_resp - t_send
            if frag is not None and rtt <= timeout:
                self._log.append(
                    (st.map.name, req.kind, t_send, rtt * 1e3, False, attempt, frag[2], frag[3])
                )
                return frag, rtt * 1e3, False
            t_send += timeout + cfg.retry_period_s
        attempts = cfg.max_retries + 1
        self._log.append((st.map.name, req.kind, t0, timeout * 1e3, True, attempts, 0, 0))
        return None, timeout * 1e3, True

    def _attempt(self, st: _Station, req: Request, t_send: float) -> tuple[bytes | None, float]:
        """Send ``req`` once; the matching response fragment and its arrival time (or inf).

        The outstation hands back each response frame with its user data, so the master
        reassembles what the outstation encoded without decoding its own simulator's frames
        again (frames without known user data are decoded, CRCs checked). A single-frame
        request over lossless, unflooded paths takes a straight-line path.
        """
        net, ids, session = self.network, self.ids, st.session
        up, down = st.up, st.down
        frames = req.frames
        if len(frames) == 1 and up.simple and down.simple:
            f = frames[0]
            arr = net.send_on(up, len(f), t_send)
            assert arr is not None  # a simple path never loses a frame
            ids.inspect_frame(arr, self._master_ip, st.ip, f)
            replies = st.outstation.respond(f, arr)
            if len(replies) == 1:
                rf, ud = replies[0]
                if ud is not None and rf[3] == 0x44:
                    t_resp = net.send_on(down, len(rf), arr + self._processing_s)
                    got = session.feed_user_data(ud)
                    if got is not None and len(got) >= 4 and (got[0] & 0x0F) == req.seq:
                        return got, t_resp  # type: ignore[return-value]
                    return None, math.inf
            return self._replies(st, req, replies, arr + self._processing_s)
        arrived = t_send
        replies = []
        for f in frames:
            arr = net.send_on(up, len(f), t_send)
            if arr is None:
                return None, math.inf
            arrived = arr
            ids.inspect_frame(arr, self._master_ip, st.ip, f)
            replies += st.outstation.respond(f, arr)
        return self._replies(st, req, replies, arrived + self._processing_s)

    def _replies(
        self, st: _Station, req: Request, replies: list[tuple[bytes, bytes | None]], t_out: float
    ) -> tuple[bytes | None, float]:
        """Carry response frames back to the master; the last matching fragment and time."""
        frag, t_resp = None, math.inf
        session = st.session
        for rf, ud in replies:
            arr = self.network.send_on(st.down, len(rf), t_out)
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
            if got is not None and len(got) >= 4 and (got[0] & 0x0F) == req.seq:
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

    @property
    def records(self) -> list[TransactionRecord]:
        """The master's transaction log, oldest first."""
        ...
