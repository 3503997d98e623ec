"""Sans-IO DNP3 master session: builds request frames and interprets responses.

One :class:`MasterSession` talks to one outstation. It hands out :class:`Request` objects (real
encoded frames, cached per sequence number where the content does not change) and turns
response fragments into measurements and command results. Transports (the simulated network,
asyncio TCP) own the clock: they call :meth:`MasterSession.feed_frame` with what arrives and
apply :class:`MasterConfig`'s response timeout and retries.
"""

from __future__ import annotations

import struct
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

from gridresponder.cyber.dnp3.app import Apdu, AppControl, FunctionCode, decode_apdu
from gridresponder.cyber.dnp3.link import LinkFrame, encode_frame
from gridresponder.cyber.dnp3.objects import (
    OP_LATCH_OFF,
    OP_LATCH_ON,
    AnalogInput,
    AnalogOutput,
    BinaryInput,
    Crob,
    IinBit,
    ObjectBlock,
    ObjectHeader,
    Point,
    class_block,
    prefixed_block,
)
from gridresponder.cyber.dnp3.transport import Reassembler, segment_apdu
from gridresponder.cyber.master_parts import _BIT, _class0_layout, _GroupedLayout
from gridresponder.cyber.points import COMMAND_POINT, MASTER_ADDRESS, OutstationMap
from gridresponder.errors import InputError

RequestKind = Literal[
    "integrity", "class0", "direct_operate", "select", "operate", "clear_restart", "disable_unsol"
]
_CTRL_REQUEST = 0xC4  # DIR | PRM | UNCONFIRMED_USER_DATA
_INTEGRITY = tuple(class_block(c) for c in (1, 2, 3, 0))
_CLASS0 = (class_block(0),)


@dataclass(frozen=True, slots=True)
class MasterConfig:
    """Master behaviour (defaults from opendnp3 ``MasterParams``).

    Attributes:
        address: the master's link address.
        response_timeout_s: a transaction fails when no response arrives within this, s.
        max_retries: extra attempts after a timeout (opendnp3 re-runs the task instead: 0).
        retry_period_s: wait after a timeout before a retry, s (opendnp3 taskRetryPeriod 5 s).
    """

    address: int = MASTER_ADDRESS
    response_timeout_s: float = 5.0
    max_retries: int = 0
    retry_period_s: float = 5.0

    def __post_init__(self) -> None:
        if not 0 <= self.address <= 0xFFEF:
            raise InputError(f"master address {self.address} outside 0–65519")
        if self.response_timeout_s <= 0 or self.retry_period_s < 0 or self.max_retries < 0:
            raise InputError("master timeout must be > 0, retries and retry period ≥ 0")


@dataclass(frozen=True, slots=True)
class Request:
    """One request ready to send.

    Attributes:
        kind: what it is.
        seq: application sequence number (the response echoes it).
        frames: the link frames, in order.
        points: command objects carried (empty for polls).
    """

    kind: RequestKind
    seq: int
    frames: tuple[bytes, ...]
    points: tuple[Point, ...] = ()
    body: bytes = b""

    @property
    def size_octets(self) -> int:
        """Octets on the wire."""
        return sum(len(f) for f in self.frames)


@dataclass(frozen=True, slots=True)
class TransactionRecord:
    """What one request/response transaction did (the master's RTT log entry).

    Attributes:
        outstation: outstation name.
        kind: request kind.
        start_s: time the (first) request frame was written, s.
        rtt_ms: time to the matching response, ms (the timeout when it timed out).
        timed_out: True when no matching response arrived in time (after all retries).
        attempts: attempts made (1 + retries used).
        iin1: IIN1 of the response (0 on timeout).
        iin2: IIN2 of the response (0 on timeout).
    """

    outstation: str
    kind: RequestKind
    start_s: float
    rtt_ms: float
    timed_out: bool
    attempts: int
    iin1: int = 0
    iin2: int = 0


class MasterSession:
    """Master side of one master–outstation association (sans-IO).

    Args:
        omap: the outstation's point map (for names; may be the peer's documented map).
        config: master parameters.
    """

    def __init__(self, omap: OutstationMap, config: MasterConfig | None = None) -> None:
        self.map = omap
        self.config = config or MasterConfig()
        self.address = self.config.address
        self.outstation = omap.address
        self._aseq = 0
        self._tseq = 0
        self._reasm = Reassembler()
        self._cmd_cache: dict[tuple[tuple[str, float], ...], tuple[ObjectBlock, ...]] = {}
        self._layout: tuple[bytes, int, bytes, struct.Struct, list[tuple[str, str]]] | None = None
        self._cache: dict[tuple[str, int, int, tuple[ObjectBlock, ...]], Request] = {}
        self._polls: list[Request | None] = [None] * (16 * 64)
        self._do_cache: dict[tuple[int, int, tuple[tuple[str, float], ...]], Request] = {}
        self._grouped: _GroupedLayout | None = None

    def _next(self) -> tuple[int, int]:
        aseq, tseq = self._aseq, self._tseq
        self._aseq = (aseq + 1) & 0x0F
        return aseq, tseq

    def _build(self, kind: RequestKind, fc: int, objects: tuple[ObjectBlock, ...]) -> Request:
        aseq, tseq = self._next()
        apdu = Apdu(AppControl(seq=aseq), fc, objects).encode()
        chunks = segment_apdu(apdu, tseq)
        self._tseq = (tseq + len(chunks)) & 0x3F
        frames = tuple(
            encode_frame(_CTRL_REQUEST, self.outstation, self.address, c) for c in chunks
        )
        points = tuple(p for b in objects for p in b.points)
        return Request(kind, aseq, frames, points, apdu[2:])

    def _cached(self, kind: RequestKind, fc: int, objects: tuple[ObjectBlock, ...]) -> Request:
        key = (kind, self._aseq, self._tseq, objects)
        req = self._cache.get(key)
        if req is None:
            req = self._build(kind, fc, objects)
            self._cache[key] = req
            return req
        self._aseq = (self._aseq + 1) & 0x0F
        self._tseq = (self._tseq + len(req.frames)) & 0x3F
        return req

    # ---- requests ---------------------------------------------------------------------------

    def integrity_poll(self) -> Request:
        """READ class 1, 2, 3, 0 (g60v2, v3, v4, v1; qualifier 0x06)."""
        return self._cached("integrity", FunctionCode.READ, _INTEGRITY)

    def class0_poll(self) -> Request:
        """READ class 0 (g60v1 q06); one cached request per (application, transport) SEQ."""
        key = (self._aseq << 6) | self._tseq
        req = self._polls[key]
        if req is None:
            req = self._polls[key] = self._build("class0", FunctionCode.READ, _CLASS0)
            return req
        self._aseq = (self._aseq + 1) & 0x0F
        self._tseq = (self._tseq + 1) & 0x3F
        return req

    def direct_operate_commands(self, commands: Mapping[str, float]) -> Request:
        """DIRECT_OPERATE of device → value (see :meth:`command_points`), cached per SEQ.

        Raises:
            InputError: unknown device, or a device kind that takes no command.
        """
        key = (self._aseq, self._tseq, tuple(commands.items()))
        req = self._do_cache.get(key)
        if req is None:
            if len(self._do_cache) > 4096:
                self._do_cache.clear()
            objects = self.command_points(commands)
            req = self._do_cache[key] = self._build(
                "direct_operate", FunctionCode.DIRECT_OPERATE, objects
            )
            return req
        self._aseq = (self._aseq + 1) & 0x0F
        self._tseq = (self._tseq + len(req.frames)) & 0x3F
        return req

    def clear_restart(self) -> Request:
        """WRITE g80v1 index 7 = 0 (clear DEVICE_RESTART)."""
        blk = ObjectBlock(ObjectHeader(80, 1, 0x00, start=7, stop=7), (IinBit(7, False),))
        return self._cached("clear_restart", FunctionCode.WRITE, (blk,))

    def disable_unsolicited(self) -> Request:
        """DISABLE_UNSOLICITED for classes 1–3."""
        objs = tuple(class_block(c) for c in (1, 2, 3))
        return self._cached("disable_unsol", FunctionCode.DISABLE_UNSOLICITED, objs)

    def command_points(self, commands: Mapping[str, float]) -> tuple[ObjectBlock, ...]:
        """Command objects for device → value (the device kind's command point).

        Capacitors/breakers get a CROB LATCH_ON (value ≥ 0.5) or LATCH_OFF; OLTCs, batteries
        and generators a g41v3 analog output.

        Raises:
            InputError: unknown device, or a device kind that takes no command.
        """
        key = tuple(commands.items())
        hit = self._cmd_cache.get(key)
        if hit is not None:
            return hit
        crobs: list[Point] = []
        aos: list[Point] = []
        kinds = {d.name: d.kind for d in self.map.devices}
        for device, value in commands.items():
            kind = kinds.get(device)
            if kind is None:
                raise InputError(f"device {device!r} is not on outstation {self.map.name}")
            cp = COMMAND_POINT.get(kind)
            if cp is None:
                raise InputError(f"device {device!r} ({kind}) takes no command")
            pdef = self.map.lookup(cp[0], device, cp[1])
            if pdef is None:  # pragma: no cover - the map always has it
                raise InputError(f"device {device!r} has no {cp[1]} output")
            if cp[0] == "crob":
                crobs.append(Crob(pdef.index, OP_LATCH_ON if value >= 0.5 else OP_LATCH_OFF))
            else:
                aos.append(AnalogOutput(pdef.index, float(value)))
        blocks = []
        if crobs:
            blocks.append(prefixed_block(12, 1, tuple(crobs)))
        if aos:
            blocks.append(prefixed_block(41, 3, tuple(aos)))
        if len(self._cmd_cache) > 1024:
            self._cmd_cache.clear()
        self._cmd_cache[key] = out = tuple(blocks)
        return out

    def direct_operate(self, objects: tuple[ObjectBlock, ...]) -> Request:
        """DIRECT_OPERATE carrying ``objects`` (from :meth:`command_points`)."""
        if len(self._cache) > 4096:
            self._cache.clear()
        return self._cached("direct_operate", FunctionCode.DIRECT_OPERATE, objects)

    def select(self, objects: tuple[ObjectBlock, ...]) -> Request:
        """SELECT (first half of select-before-operate)."""
        return self._build("select", FunctionCode.SELECT, objects)

    def operate(self, objects: tuple[ObjectBlock, ...]) -> Request:
        """OPERATE (must follow the SELECT with the next sequence number)."""
        return self._build("operate", FunctionCode.OPERATE, objects)

    # ---- responses --------------------------------------------------------------------------

    def feed_frame(self, frame: LinkFrame) -> Apdu | None:
        """Process one link frame from the outstation; returns a complete response or None.

        Raises:
            Dnp3DecodeError: malformed transport or application data.
        """
        frag = self.feed_frame_raw(frame)
        return None if frag is None else decode_apdu(frag)

    def feed_frame_raw(self, frame: LinkFrame) -> bytes | None:
        """Like :meth:`feed_frame` but returns the undecoded fragment octets."""
        if frame.source != self.outstation or frame.prm is False or frame.function != 4:
            return None
        return self._reasm.push(frame.user_data)

    def feed_user_data(self, user_data: bytes) -> bytes | None:
        """Push the user data of an unconfirmed user-data frame known to be from the outstation.

        For transports that already hold the decoded frame (the simulated network hands over
        the outstation's own user data); returns a completed fragment or None.
        """
        r = self._reasm
        if user_data[:1] and user_data[0] & 0xC0 == 0xC0 and not r.pending:
            if len(user_data) - 1 <= r.max_apdu:
                return user_data[1:]  # single-segment fragment (Reassembler's common case)
        return r.push(user_data)

    def device_values(self, frag: bytes) -> list[tuple[str, dict[str, float]]] | None:
        """Per device (map order) point → value of a class-0 response in our layout.

        Same layout check as :meth:`fast_measurements` (every header octet compared); None
        for any other layout (then use :func:`decode_apdu` + :meth:`measurements`).
        """
        g = self._grouped
        if g is None:
            g = self._grouped = _GroupedLayout(self.map)
        if len(frag) != g.size:
            return None
        if g.n_bi:
            ai_at = g.bi_at + g.n_bi
            if frag[4 : g.bi_at] != g.bi_head or frag[ai_at : g.ai_values_at] != g.ai_head:
                return None
            flat = [_BIT[b] for b in frag[g.bi_at : ai_at]]
            flat += g.ai_struct.unpack_from(frag, g.ai_values_at)[1::2]
        elif frag[4 : g.ai_values_at] != g.ai_head:
            return None
        else:
            flat = g.ai_struct.unpack_from(frag, g.ai_values_at)[1::2]  # type: ignore[assignment]
        if g.single is not None:
            return [(g.single, dict(zip(g.single_points, flat, strict=True)))]
        return [(dev, {p: flat[k] for p, k in pts}) for dev, pts in g.groups]

    def fast_measurements(self, frag: bytes) -> dict[str, dict[str, float]] | None:
        """Decode a class-0 response laid out exactly as our outstation sends it.

        Checks every header octet against the expected layout (g1v2 q00 0..n-1, then g30v5
        q00 0..m-1) and unpacks the values in one ``struct`` call; returns None when the
        fragment has another layout (then use :func:`decode_apdu` + :meth:`measurements`).
        """
        lay = self._layout
        if lay is None:
            lay = self._layout = _class0_layout(self.map)
        bi_head, n_bi, ai_head, ai_struct, names = lay
        if len(frag) != 4 + len(bi_head) + n_bi + len(ai_head) + ai_struct.size:
            return None
        pos = 4 + len(bi_head)
        if frag[4:pos] != bi_head or frag[pos + n_bi : pos + n_bi + len(ai_head)] != ai_head:
            return None
        out: dict[str, dict[str, float]] = {}
        k = 0
        for b in frag[pos : pos + n_bi]:
            dev, pt = names[k]
            out.setdefault(dev, {})[pt] = 1.0 if b & 0x80 else 0.0
            k += 1
        vals = ai_struct.unpack_from(frag, pos + n_bi + len(ai_head))
        for v in vals[1::2]:
            dev, pt = names[k]
            out.setdefault(dev, {})[pt] = v
            k += 1
        return out

    def measurements(self, apdu: Apdu) -> dict[str, dict[str, float]]:
        """Device → point → value from a poll response (binary inputs as 0.0/1.0)."""
        out: dict[str, dict[str, float]] = {}
        ai, bi = self.map.ai, self.map.bi
        for blk in apdu.objects:
            for p in blk.points:
                if isinstance(p, AnalogInput) and p.index < len(ai):
                    d = ai[p.index]
                    out.setdefault(d.device, {})[d.point] = p.value
                elif isinstance(p, BinaryInput) and p.index < len(bi):
                    d = bi[p.index]
                    out.setdefault(d.device, {})[d.point] = 1.0 if p.value else 0.0
        return out

    def command_statuses(self, apdu: Apdu) -> dict[str, int]:
        """Device → echoed command status (0 = SUCCESS) from a command response."""
        out: dict[str, int] = {}
        for blk in apdu.objects:
            for p in blk.points:
                if isinstance(p, Crob) and p.index < len(self.map.crob):
                    out[self.map.crob[p.index].device] = p.status
                elif isinstance(p, AnalogOutput) and p.index < len(self.map.ao):
                    out[self.map.ao[p.index].device] = p.status
        return out
