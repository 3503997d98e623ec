"""Live DNP3 over asyncio TCP on loopback: outstation server(s) and a master client.

One server port can host several outstations (frames are dispatched on the destination
address). The server's IDS sees every connection (SYN rule) and every octet (stream rules).
A bounded connection flood (:func:`flood_connections`) exercises DoS on loopback only. A
server's ``blocked`` hook models a flooded access link: while it returns True, arriving
frames are dropped before they reach the outstation (the master times out).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

from gridresponder.cyber.dnp3.app import Apdu
from gridresponder.cyber.dnp3.errors import Dnp3DecodeError
from gridresponder.cyber.dnp3.link import LinkFrame, LinkStreamParser, encode_frame
from gridresponder.cyber.ids import Ids
from gridresponder.cyber.master import MasterConfig, MasterSession, Request
from gridresponder.cyber.outstation import Outstation
from gridresponder.cyber.points import OutstationMap
from gridresponder.cyber.traffic import TrafficCounter
from gridresponder.errors import InputError

log = logging.getLogger(__name__)
LOOPBACK = "127.0.0.1"
DEFAULT_PORT = 20000


def _check_loopback(host: str) -> None:
    if host not in (LOOPBACK, "localhost", "::1"):
        raise InputError(f"live DNP3 is loopback only; got host {host!r}")


@dataclass
class OutstationServer:
    """Serves outstations on one TCP port (sans-IO cores driven by asyncio).

    Attributes:
        outstations: the outstations, dispatched by link destination address.
        host: bind address (loopback only).
        port: TCP port (0: any free port; read ``port`` after :meth:`start`).
        ids: the IDS watching the port.
        blocked: while it returns True, frames arriving are dropped (a flooded link).
        dropped_frames: frames dropped so far.
    """

    outstations: Sequence[Outstation]
    host: str = LOOPBACK
    port: int = DEFAULT_PORT
    ids: Ids = field(default_factory=Ids)
    blocked: Callable[[], bool] | None = None
    connections: int = 0
    dropped_frames: int = 0
    _server: asyncio.base_events.Server | None = None
    _live: set[asyncio.StreamWriter] = field(default_factory=set)

    async def start(self) -> None:
        """Bind and start accepting connections."""
        _check_loopback(self.host)
        self._by_addr = {o.address: o for o in self.outstations}
        self._server = await asyncio.start_server(self._client, self.host, self.port)
        self.port = self._server.sockets[0].getsockname()[1]

    async def stop(self) -> None:
        """Stop accepting and close the listening socket."""
        if self._server is not None:
            self._server.close()
            with contextlib.suppress(Exception):
                await asyncio.wait_for(self._server.wait_closed(), 1.0)
            self._server = None

    async def kill(self) -> None:
        """Stop listening and drop every open connection (a dead RTU)."""
        await self.stop()
        for w in list(self._live):
            w.close()

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        peer = writer.get_extra_info("peername")
        src = f"{peer[0]}:{peer[1]}" if peer else "?"
        dst = f"{self.host}:{self.port}"
        self.connections += 1
        self._live.add(writer)
        self.ids.observe_syn(time.monotonic(), src, dst)
        parser = LinkStreamParser()
        try:
            while True:
                data = await reader.read(4096)
                if not data:
                    break
                if self.blocked is not None and self.blocked():
                    self.dropped_frames += 1
                    continue
                now = time.monotonic()
                self.ids.inspect_stream(now, src, dst, data)
                out: list[bytes] = []
                for item in parser.feed(data):
                    if isinstance(item, LinkFrame):
                        o = self._by_addr.get(item.destination)
                        targets = [o] if o is not None else []
                        if item.destination >= 0xFFFD:
                            targets = list(self.outstations)
                        for tgt in targets:
                            out += tgt.handle_frame(item, now)
                    else:
                        for o in self.outstations:
                            o.record_error(item, now)
                if out:
                    writer.write(b"".join(out))
                    await writer.drain()
        except (ConnectionError, asyncio.IncompleteReadError):
            pass
        finally:
            self._live.discard(writer)
            self.ids.close_flow(src, dst)
            writer.close()
            with contextlib.suppress(Exception):
                await writer.wait_closed()


@dataclass(frozen=True, slots=True)
class LiveResult:
    """One live transaction: decoded response (None on timeout) and RTT in ms."""

    apdu: Apdu | None
    rtt_ms: float
    timed_out: bool


class LiveMaster:
    """A DNP3 master over one TCP connection.

    Args:
        omap: the outstation's point map (address and point names).
        port: server port on 127.0.0.1.
        config: master parameters (response timeout).
        traffic: when given, counts every frame the master writes and every frame it reads.
    """

    def __init__(
        self,
        omap: OutstationMap,
        port: int,
        config: MasterConfig | None = None,
        *,
        traffic: TrafficCounter | None = None,
    ) -> None:
        self.session = MasterSession(omap, config)
        self.port = port
        self.config = self.session.config
        self.traffic = traffic
        self.rtt_ms: list[float] = []
        self.decode_errors = 0
        self._parser = LinkStreamParser()
        self._reader: asyncio.StreamReader | None = None
        self._writer: asyncio.StreamWriter | None = None

    @property
    def connected(self) -> bool:
        """True while the TCP connection is open (connected and not closing)."""
        return self._writer is not None and not self._writer.is_closing()

    async def connect(self, *, reset_link: bool = False) -> None:
        """Open the TCP connection (optionally RESET_LINK_STATES and wait for the ACK)."""
        self._reader, self._writer = await asyncio.open_connection(LOOPBACK, self.port)
        if reset_link:
            s = self.session
            self._writer.write(encode_frame(0xC0, s.outstation, s.address))
            await self._writer.drain()
            await asyncio.wait_for(self._next_frame(), self.config.response_timeout_s)

    async def close(self) -> None:
        """Close the connection."""
        if self._writer is not None:
            self._writer.close()
            with contextlib.suppress(Exception):
                await self._writer.wait_closed()
            self._writer = None

    async def _next_frame(self) -> LinkFrame:
        assert self._reader is not None
        pending: list[LinkFrame] = getattr(self, "_pending", [])
        while not pending:
            data = await self._reader.read(4096)
            if not data:
                raise ConnectionError("outstation closed the connection")
            for item in self._parser.feed(data):
                if isinstance(item, LinkFrame):
                    pending.append(item)
                    if self.traffic is not None:
                        self.traffic.link(item)
                else:
                    self.decode_errors += 1
        self._pending = pending
        return pending.pop(0)

    async def transact(self, req: Request) -> LiveResult:
        """Send ``req``; wait for the response with its SEQ (response timeout applies)."""
        assert self._writer is not None
        t0 = time.perf_counter()
        if self.traffic is not None:
            for f in req.frames:
                self.traffic.frame(f)
        self._writer.write(b"".join(req.frames))
        await self._writer.drain()

        async def wait() -> Apdu:
            while True:
                frame = await self._next_frame()
                try:
                    apdu = self.session.feed_frame(frame)
                except Dnp3DecodeError:
                    self.decode_errors += 1
                    continue
                if apdu is not None and apdu.is_response and apdu.control.seq == req.seq:
                    return apdu

        try:
            apdu = await asyncio.wait_for(wait(), self.config.response_timeout_s)
        except TimeoutError:
            return LiveResult(None, self.config.response_timeout_s * 1e3, True)
        rtt = (time.perf_counter() - t0) * 1e3
        self.rtt_ms.append(rtt)
        return LiveResult(apdu, rtt, False)

    async def poll(self) -> tuple[dict[str, dict[str, float]], LiveResult]:
        """Class-0 poll: device → point → value, and the transaction."""
        res = await self.transact(self.session.class0_poll())
        return ({} if res.apdu is None else self.session.measurements(res.apdu)), res


async def flood_connections(
    port: int, *, max_connections: int = 100, max_duration_s: float = 2.0, host: str = LOOPBACK
) -> int:
    """Open (and drop) up to ``max_connections`` TCP connections within ``max_duration_s``.

    A bounded, loopback-only connection flood; returns the number of connections opened.
    """
    _check_loopback(host)
    if max_connections > 10_000 or max_duration_s > 60:
        raise InputError("flood bounded to 10000 connections and 60 s")
    t_end = time.monotonic() + max_duration_s
    n = 0
    while n < max_connections and time.monotonic() < t_end:
        try:
            _, w = await asyncio.open_connection(host, port)
        except OSError:
            break
        n += 1
        w.close()
    return n


def outstations_for(maps: Iterable[OutstationMap]) -> list[Outstation]:
    """One sans-IO outstation per map (convenience for servers)."""
    return [Outstation(m) for m in maps]
