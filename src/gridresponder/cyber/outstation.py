"""Sans-IO DNP3 outstation: bytes (or link frames) in, response frames out.

The outstation holds a :class:`~gridresponder.cyber.points.OutstationMap` database and answers
READ (class 0 / integrity polls, or a group's static data), DIRECT_OPERATE, SELECT/OPERATE
(select timeout 10 s), WRITE g80v1 (clear DEVICE_RESTART), and at link level ACKs
RESET_LINK_STATES / TEST_LINK_STATES and answers REQUEST_LINK_STATUS. Any other function gets
IIN2 NO_FUNC_CODE_SUPPORT. Commands go to ``on_command(device, point, value)`` so the owner
(the grid simulator) changes the physics. It executes commands from any source address (an
injected command is an attack the IDS must see, not something the outstation can tell).
"""

from __future__ import annotations

import logging
from collections import OrderedDict
from collections.abc import Callable

from gridresponder.cyber.database import _BI_OCTET, PointDatabase
from gridresponder.cyber.dnp3.app import IIN1, IIN2, FunctionCode, decode_apdu
from gridresponder.cyber.dnp3.errors import Dnp3DecodeError
from gridresponder.cyber.dnp3.link import (
    BROADCAST_ADDRESSES,
    LinkFrame,
    LinkStreamParser,
    PrimaryFunction,
    decode_frame_cached,
    encode_frame,
    encode_frame_cached,
)
from gridresponder.cyber.dnp3.objects import (
    AnalogOutput,
    CommandStatus,
    Crob,
    IinBit,
    ObjectBlock,
    ObjectHeader,
    Point,
)
from gridresponder.cyber.dnp3.transport import MAX_PAYLOAD, Reassembler, segment_apdu
from gridresponder.cyber.outstation_parts import (  # noqa: E402
    CommandEvent,
    OutstationStats,
    _echo,
)
from gridresponder.cyber.points import OutstationMap, PointDef

log = logging.getLogger(__name__)

#: (device, point, value) → status of the command.
CommandHandler = Callable[[str, str, float], CommandStatus]

_CTRL_RESPONSE = 0x44  # PRM | UNCONFIRMED_USER_DATA, DIR = 0
_CTRL_ACK = 0x00
_CTRL_LINK_STATUS = 0x0B
_COMMAND_FCS = frozenset({0x03, 0x04, 0x05, 0x06})
_SUPPORTED = frozenset({0x00, 0x01, 0x02, 0x03, 0x04, 0x05, 0x06})
#: READ class 0, and the integrity poll (class 1, 2, 3, 0): same answer without event buffers.
_POLL_BODIES = frozenset(
    {bytes.fromhex("01 3C 01 06"), bytes.fromhex("01 3C 02 06 3C 03 06 3C 04 06 3C 01 06")}
)
#: A learned request: source, application SEQ, command objects (None: poll), their octets.
_Plan = tuple[int, int, tuple[ObjectBlock, ...] | None, bytes]
_UNSEEN: _Plan = (-1, -1, None, b"")
_CLASS0_READ = (ObjectBlock(ObjectHeader(60, 1, 0x06)),)


class Outstation(PointDatabase):
    """One DNP3 outstation (sans-IO).

    Args:
        omap: the outstation's points and address.
        on_command: called for every operated point; returns the command status. Default:
            accept and write the value into the database (status / set-point readback).
        before_read: called before every READ is answered (a plant that defers its solve
            until someone looks brings the database up to date here).
        select_timeout_s: SELECT arms for this long (opendnp3 default 10 s).
        max_apdu: largest fragment accepted, octets.
    """

    def __init__(
        self,
        omap: OutstationMap,
        *,
        on_command: CommandHandler | None = None,
        before_read: Callable[[], None] | None = None,
        select_timeout_s: float = 10.0,
        max_apdu: int = 2048,
    ) -> None:
        self.address = omap.address
        self.on_command = on_command
        self.before_read = before_read
        self.select_timeout_s = select_timeout_s
        self.max_apdu = max_apdu
        self.stats = OutstationStats()
        self.errors: list[tuple[float, Dnp3DecodeError]] = []
        self.commands: list[CommandEvent] = []
        self.restart = True
        PointDatabase.__init__(self, omap)
        self._tseq = 0
        self._reasm: dict[int, Reassembler] = {}
        self._parsers: dict[object, LinkStreamParser] = {}
        self._sent: dict[bytes, bytes] | None = None
        self._echoes: dict[tuple[bytes, int, bool], list[tuple[bytes, bytes | None]]] = {}
        self._selected: tuple[int, int, bytes, float] | None = None  # src, seq, objs, time
        self._plans: dict[bytes, _Plan | None] = {}  # request frame → fast-path plan
        self._apdu_cache: OrderedDict[bytes, tuple[int, int, tuple[ObjectBlock, ...]]] = (
            OrderedDict()
        )

    # ---- byte / frame entry points ----------------------------------------------------------

    def handle_bytes(self, data: bytes, now_s: float, peer: object = None) -> list[bytes]:
        """Feed stream octets from ``peer`` (one parser per peer); returns frames to send."""
        parser = self._parsers.get(peer)
        if parser is None:
            parser = self._parsers[peer] = LinkStreamParser()
        out: list[bytes] = []
        for item in parser.feed(data):
            if isinstance(item, LinkFrame):
                out += self.handle_frame(item, now_s)
            else:
                self.record_error(item, now_s)
        return out

    def handle_datagram(self, frame: bytes, now_s: float) -> list[bytes]:
        """Process exactly one frame's octets (simulated network delivers whole frames)."""
        try:
            lf = decode_frame_cached(frame)
        except Dnp3DecodeError as exc:
            self.record_error(exc, now_s)
            return []
        return self.handle_frame(lf, now_s)

    def respond(self, frame: bytes, now_s: float) -> list[tuple[bytes, bytes | None]]:
        """Like :meth:`handle_datagram`, pairing each response frame with its link user data.

        The user data (``None`` for frames without any, e.g. an ACK) spares the receiver a
        decode of octets this outstation has just encoded. A request frame seen before (a
        single-segment class-0 / integrity READ or DIRECT_OPERATE) takes a fast path with the
        same response octets, effects and counters, and no re-decoding.
        """
        plan = self._plans.get(frame, _UNSEEN)
        if plan is not None and plan is not _UNSEEN:
            src, seq, objects, body = plan
            r = self._reasm.get(src)
            if r is None or not r.pending:
                st = self.stats
                st.frames_in += 1
                st.requests += 1
                if objects is None:
                    st.responses += 1
                    t = self._tseq
                    head = bytes((0xC0 | t, 0xC0 | seq, 0x81, 0x80 if self.restart else 0, 0))
                    ud = head + self.static_objects()
                    if len(ud) <= MAX_PAYLOAD + 1:
                        self._tseq = (t + 1) & 0x3F
                        return [(encode_frame(_CTRL_RESPONSE, src, self.address, ud), ud)]
                    st.responses -= 1
                    return self._pairs(self._frames(self._read(seq, _CLASS0_READ), src))
                statuses = [self._operate(p, src, 0x05, now_s) for b in objects for p in b.points]
                if any(statuses):
                    echo = _echo(objects, iter(statuses))
                    self._sent = {}
                    return self._pairs(self._frames(self._response(seq, echo, 0), src))
                key = (frame, self._tseq, self.restart)  # all SUCCESS: the echo is the body
                pairs = self._echoes.get(key)
                if pairs is None:
                    self._sent = {}
                    pairs = self._pairs(self._frames(self._response(seq, body, 0), src))
                    if len(self._echoes) >= 4096:
                        self._echoes.clear()
                    self._echoes[key] = pairs
                else:
                    st.responses += 1
                    self._tseq = (self._tseq + len(pairs)) & 0x3F
                return list(pairs)
        self._sent = {}
        try:
            frames = self.handle_datagram(frame, now_s)
        except BaseException:
            self._sent = None
            raise
        if plan is _UNSEEN and len(self._plans) < 4096:
            self._plans[frame] = self._learn(frame)
        return self._pairs(frames)

    def _pairs(self, frames: list[bytes]) -> list[tuple[bytes, bytes | None]]:
        sent = self._sent or {}
        self._sent = None
        return [(f, sent.get(f)) for f in frames]

    def _learn(self, frame: bytes) -> _Plan | None:
        """The fast-path plan of a single-segment READ (class 0 / integrity) or DIRECT_OPERATE."""
        try:
            lf = decode_frame_cached(frame)
        except Dnp3DecodeError:
            return None
        ud = lf.user_data
        if not (
            lf.destination == self.address
            and lf.control & 0x4F == 0x44
            and len(ud) >= 3
            and ud[0] & 0xC0 == 0xC0
            and ud[1] & 0xF0 == 0xC0
        ):
            return None
        src, seq, apdu = lf.source, ud[1] & 0x0F, ud[1:]
        if ud[2:] in _POLL_BODIES:
            return (src, seq, None, b"")
        if ud[2] != FunctionCode.DIRECT_OPERATE or len(apdu) > self.max_apdu:
            return None
        try:
            _, _, objects = self._decode(apdu)
        except Dnp3DecodeError:
            return None
        if any(getattr(p, "status", 0) for b in objects for p in b.points):
            return None
        return (src, seq, objects, apdu[2:])

    def forget_peer(self, peer: object) -> None:
        """Drop the stream parser of a closed connection."""
        self._parsers.pop(peer, None)

    def handle_frame(self, frame: LinkFrame, now_s: float) -> list[bytes]:
        """Process one decoded link frame; returns the response frames (maybe none)."""
        self.stats.frames_in += 1
        dest = frame.destination
        if dest != self.address and dest not in BROADCAST_ADDRESSES:
            self.stats.frames_ignored += 1
            return []
        if not frame.prm:
            self.stats.frames_ignored += 1
            return []
        fn = frame.function
        src = frame.source
        if fn == PrimaryFunction.RESET_LINK_STATES or fn == PrimaryFunction.TEST_LINK_STATES:
            return [encode_frame(_CTRL_ACK, src, self.address)]
        if fn == PrimaryFunction.REQUEST_LINK_STATUS:
            return [encode_frame(_CTRL_LINK_STATUS, src, self.address)]
        out: list[bytes] = []
        if fn == PrimaryFunction.CONFIRMED_USER_DATA:
            out.append(encode_frame(_CTRL_ACK, src, self.address))
        elif fn != PrimaryFunction.UNCONFIRMED_USER_DATA:
            self.stats.frames_ignored += 1
            return []
        reasm = self._reasm.get(src)
        if reasm is None:
            reasm = self._reasm[src] = Reassembler(self.max_apdu)
        try:
            apdu = reasm.push(frame.user_data)
        except Dnp3DecodeError as exc:
            self.record_error(exc, now_s)
            return out
        if apdu is None:
            return out
        response = self.handle_apdu(apdu, src, now_s, broadcast=dest in BROADCAST_ADDRESSES)
        if response is not None:
            out += self._frames(response, src, cache=apdu[1] != FunctionCode.READ)
        return out

    def _frames(self, apdu: bytes, dest: int, *, cache: bool = False) -> list[bytes]:
        chunks = segment_apdu(apdu, self._tseq)
        self._tseq = (self._tseq + len(chunks)) & 0x3F
        self.stats.responses += 1
        enc = encode_frame_cached if cache else encode_frame
        frames = [enc(_CTRL_RESPONSE, dest, self.address, c) for c in chunks]
        sent = self._sent
        if sent is not None:  # respond() pairs each frame with its user data
            for f, c in zip(frames, chunks, strict=True):
                sent[f] = c
        return frames

    def record_error(self, exc: Dnp3DecodeError, now_s: float) -> None:
        """Count and keep one decode error (the last 500-1000 kept, logged at debug)."""
        self.stats.decode_errors[type(exc).__name__] += 1
        self.errors.append((now_s, exc))
        if len(self.errors) > 1000:
            del self.errors[:500]
        log.debug("outstation %d: %s", self.address, exc)

    # ---- application layer ------------------------------------------------------------------

    def _decode(self, apdu: bytes) -> tuple[int, int, tuple[ObjectBlock, ...]]:
        """Decode (cached: identical requests such as polls decode once)."""
        hit = self._apdu_cache.get(apdu)
        if hit is not None:
            return hit
        a = decode_apdu(apdu)
        res = (a.control.to_byte(), a.function, a.objects)
        self._apdu_cache[apdu] = res
        if len(self._apdu_cache) > 256:
            self._apdu_cache.popitem(last=False)
        return res

    def handle_apdu(
        self, apdu: bytes, source: int, now_s: float, *, broadcast: bool = False
    ) -> bytes | None:
        """Process one request fragment; returns the response fragment (None: no response)."""
        if len(apdu) >= 2 and apdu[1] not in _SUPPORTED:
            self.stats.requests += 1
            seq = apdu[0] & 0x0F
            return self._response(seq, b"", IIN2.NO_FUNC_CODE_SUPPORT)
        try:
            ac, fc, objects = self._decode(apdu)
        except Dnp3DecodeError as exc:
            self.record_error(exc, now_s)
            if len(apdu) >= 2:
                return self._response(apdu[0] & 0x0F, b"", IIN2.PARAMETER_ERROR)
            return None
        self.stats.requests += 1
        seq = ac & 0x0F
        if fc == FunctionCode.CONFIRM:
            return None
        if fc == FunctionCode.READ:
            return self._read(seq, objects)
        if fc == FunctionCode.WRITE:
            return self._write(seq, objects)
        body = apdu[2:]
        if fc == FunctionCode.SELECT:
            self._selected = (source, seq, body, now_s)
            statuses = [self._check(p) for blk in objects for p in blk.points]
            return self._response(seq, _echo(objects, iter(statuses)), 0)
        if fc == FunctionCode.OPERATE:
            sel = self._selected
            self._selected = None
            ok = (
                sel is not None
                and sel[0] == source
                and sel[1] == ((seq - 1) & 0x0F)
                and sel[2] == body
                and now_s - sel[3] <= self.select_timeout_s
            )
            if not ok:
                statuses = [CommandStatus.NO_SELECT for blk in objects for _ in blk.points]
                return self._response(seq, _echo(objects, iter(statuses)), 0)
        statuses = [self._operate(p, source, fc, now_s) for blk in objects for p in blk.points]
        if fc == FunctionCode.DIRECT_OPERATE_NR or broadcast:
            return None
        if not any(statuses) and all(
            getattr(p, "status", 0) == 0 for b in objects for p in b.points
        ):
            return self._response(seq, body, 0)  # the echo of all-SUCCESS is the request body
        return self._response(seq, _echo(objects, iter(statuses)), 0)

    def _response(self, seq: int, objects: bytes, iin2: int) -> bytes:
        iin1 = IIN1.DEVICE_RESTART if self.restart else 0
        head = bytes((0xC0 | (seq & 0x0F), FunctionCode.RESPONSE, iin1, iin2))
        return head + objects

    def _read(self, seq: int, objects: tuple[ObjectBlock, ...]) -> bytes:
        if self.before_read is not None:
            self.before_read()
        data = b""
        iin2 = 0
        for blk in objects:
            g, v = blk.header.group, blk.header.variation
            if g == 60 and v in (2, 3, 4):
                continue  # no event buffers: class 1–3 polls return nothing
            if g == 60 and v == 1:
                data += self.static_objects()
            elif g == 30 and v in (0, 5) and blk.header.qualifier == 0x06:
                if self._ai_flat:
                    data += self._ai_head + self._ai_struct.pack(*self._ai_flat)
            elif g == 1 and v in (0, 2) and blk.header.qualifier == 0x06:
                if self._bi:
                    data += self._bi_head + bytes(self._bi).translate(_BI_OCTET)
            else:
                iin2 |= IIN2.OBJECT_UNKNOWN
        return self._response(seq, data, iin2)

    def _write(self, seq: int, objects: tuple[ObjectBlock, ...]) -> bytes:
        iin2 = 0
        for blk in objects:
            for p in blk.points:
                if isinstance(p, IinBit) and p.index == 7 and not p.value:
                    self.restart = False
                else:
                    iin2 |= IIN2.PARAMETER_ERROR
            if not blk.points:
                iin2 |= IIN2.OBJECT_UNKNOWN
        return self._response(seq, b"", iin2)

    def _target(self, p: Point) -> PointDef | None:
        if isinstance(p, Crob):
            return self.map.crob[p.index] if p.index < len(self.map.crob) else None
        if isinstance(p, AnalogOutput):
            return self.map.ao[p.index] if p.index < len(self.map.ao) else None
        return None

    def _check(self, p: Point) -> CommandStatus:
        return CommandStatus.SUCCESS if self._target(p) is not None else CommandStatus.NOT_SUPPORTED

    def _operate(self, p: Point, source: int, fc: int, now_s: float) -> CommandStatus:
        target = self._target(p)
        if target is None:
            return CommandStatus.NOT_SUPPORTED
        value = (1.0 if p.closes else 0.0) if isinstance(p, Crob) else float(p.value)  # type: ignore[union-attr]
        if self.on_command is not None:
            status = CommandStatus(self.on_command(target.device, target.point, value))
        else:
            status = CommandStatus.SUCCESS
        if status == CommandStatus.SUCCESS:
            self.stats.commands_applied += 1
            if isinstance(p, AnalogOutput):
                self._ao[p.index] = value
            self.update(target.device, target.point, value)
        self.commands.append(
            CommandEvent(now_s, source, fc, target.device, target.point, value, int(status))
        )
        if len(self.commands) > 1000:
            del self.commands[:500]
        return status
