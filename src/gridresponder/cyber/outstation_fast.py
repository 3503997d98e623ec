"""The outstation's fast path: decode the master's usual requests in a few steps.

:meth:`FastOutstation.respond_fast` handles the requests a simulated training run sends every
step: a single-segment class-0 READ or integrity poll, a DIRECT_OPERATE and the clear-restart
WRITE. The first time it meets a frame it checks and decodes it whole (start octets, header
and every block CRC, LENGTH, addresses, link function, transport and application headers, the
objects: :func:`~gridresponder.cyber.dnp3.fastlink.parse_frame` and the codec's
:func:`~gridresponder.cyber.dnp3.objects.decode_blocks`) and keeps what it decoded, keyed by
the frame's octets (a pure function of them), in :class:`OutstationMemo`, which outlives the
episode. A training run's frames repeat: a command's objects take a few discrete values and
the sequence numbers around them repeat from episode to episode.

It executes commands as :meth:`Outstation._operate` does (``on_command``, the database, the
command log, the counters) and answers with the octets the codec path sends. Anything else,
or anything malformed, it declines (returns None, having changed nothing) and the caller hands
the frame to :meth:`Outstation.respond`, which records the error the codec finds.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Final

from gridresponder.cyber.dnp3.app import FunctionCode
from gridresponder.cyber.dnp3.errors import Dnp3DecodeError
from gridresponder.cyber.dnp3.fastlink import FrameHeaders, parse_frame
from gridresponder.cyber.dnp3.objects import (
    OP_LATCH_ON,
    OP_PULSE_ON,
    AnalogOutput,
    CommandStatus,
    Crob,
    IinBit,
    ObjectBlock,
    ObjectHeader,
    decode_blocks,
    encode_block,
)
from gridresponder.cyber.dnp3.transport import MAX_PAYLOAD
from gridresponder.cyber.outstation import _CTRL_RESPONSE, _POLL_BODIES, CommandHandler, Outstation
from gridresponder.cyber.outstation_parts import CommandEvent, _echo
from gridresponder.cyber.points import OutstationMap, PointDef

#: WRITE g80v1 q00 7..7 = 0 (clear DEVICE_RESTART): function code and objects.
_CLEAR_RESTART_BODY = bytes((FunctionCode.WRITE,)) + encode_block(
    ObjectBlock(ObjectHeader(80, 1, 0x00, start=7, stop=7), (IinBit(7, False),))
)
_POLL: Final = 0
_OPERATE: Final = 1
_CLEAR: Final = 2
#: One decoded command point: (device, point, value, analog-output index or -1, analog-input
#: slot in the flat database or -1, binary-input index or -1); device None: no such output.
_Op = tuple[str | None, str, float, int, int, int]
#: A decoded request: kind, source, application SEQ, command objects' octets, the decoded
#: command points (plain values only, so the garbage collector does not track a plan).
_Plan = tuple[int, int, int, bytes, tuple[_Op, ...]]
_MAX_PLANS = 4096
_SUCCESS = CommandStatus.SUCCESS
_NOT_SUPPORTED = CommandStatus.NOT_SUPPORTED
_NO_OP: _Op = (None, "", 0.0, -1, -1, -1)
#: g41v3 object with its 2-octet index prefix: index, float32 value, status.
_AO3 = struct.Struct("<HfB")
_CLOSES = frozenset({OP_LATCH_ON, OP_PULSE_ON})


class OutstationMemo:
    """What the fast path keeps across episodes for one outstation (pure memo).

    Attributes:
        plans: request frame octets → what they decode to (None: not for the fast path).
        headers: response frame headers by destination address.
    """

    def __init__(self) -> None:
        self.plans: dict[bytes, _Plan | None] = {}
        self.headers: dict[int, FrameHeaders] = {}


class FastOutstation(Outstation):
    """An :class:`Outstation` with :meth:`respond_fast` (same behaviour, fewer steps).

    Args:
        omap: the outstation's points and address.
        on_command: as :class:`Outstation`.
        before_read: as :class:`Outstation`.
        memo: this outstation's memo from a previous episode (a new one when None); it must
            come from an outstation with the same map.
    """

    def __init__(
        self,
        omap: OutstationMap,
        *,
        on_command: CommandHandler | None = None,
        before_read: Callable[[], None] | None = None,
        memo: OutstationMemo | None = None,
    ) -> None:
        super().__init__(omap, on_command=on_command, before_read=before_read)
        self.memo = memo if memo is not None else OutstationMemo()

    # ---- decoding a frame met for the first time ----------------------------------------------

    def _learn_fast(self, frame: bytes) -> _Plan | None:
        """Decode ``frame`` whole; its plan, or None when the fast path does not take it."""
        parsed = parse_frame(frame)
        if parsed is None:
            return None
        control, dest, src, ud = parsed
        if (
            dest != self.address
            or control & 0x4F != 0x44
            or len(ud) < 3
            or ud[0] & 0xC0 != 0xC0
            or ud[1] & 0xF0 != 0xC0
            or len(ud) - 1 > self.max_apdu
        ):
            return None
        seq = ud[1] & 0x0F
        if ud[2] == FunctionCode.READ:
            return (_POLL, src, seq, b"", ()) if ud[2:] in _POLL_BODIES else None
        if ud[2:] == _CLEAR_RESTART_BODY:
            return (_CLEAR, src, seq, b"", ())
        if ud[2] != FunctionCode.DIRECT_OPERATE:
            return None
        body = ud[3:]
        ops = self._command_ops(body)
        return None if ops is None else (_OPERATE, src, seq, body, ops)

    def _command_ops(self, body: bytes) -> tuple[_Op, ...] | None:
        """The command points of DIRECT_OPERATE objects, decoded; None: decline.

        Decodes the q28 g12v1 (CROB) and g41v3 blocks the master sends with ``struct``; any
        other object goes through the codec's :func:`decode_blocks`. Declined: malformed
        objects, no points, or a non-zero status in the request (the codec's general path).
        """
        ops: list[_Op] = []
        pos, n = 0, len(body)
        while pos < n:
            if n - pos < 5 or body[pos + 2] != 0x28:
                return self._command_ops_codec(body)
            g, v = body[pos], body[pos + 1]
            count = body[pos + 3] | (body[pos + 4] << 8)
            pos += 5
            if g == 12 and v == 1:
                if n - pos < 13 * count:
                    return None
                for _ in range(count):
                    if body[pos + 12]:
                        return None
                    index = body[pos] | (body[pos + 1] << 8)
                    value = 1.0 if (body[pos + 2] & 0x0F) in _CLOSES else 0.0
                    ops.append(self._op(self.map.crob, index, value, -1))
                    pos += 13
            elif g == 41 and v == 3:
                if n - pos < 7 * count:
                    return None
                for _ in range(count):
                    index, f32, status = _AO3.unpack_from(body, pos)
                    if status:
                        return None
                    ops.append(self._op(self.map.ao, index, f32, index))
                    pos += 7
            else:
                return self._command_ops_codec(body)
        return tuple(ops) if ops else None

    def _command_ops_codec(self, body: bytes) -> tuple[_Op, ...] | None:
        """:meth:`_command_ops` through the codec (other objects or qualifiers)."""
        try:
            objects = decode_blocks(body, header_only=False)
        except Dnp3DecodeError:
            return None
        points = [p for b in objects for p in b.points]
        if not points or any(getattr(p, "status", 0) for p in points):
            return None
        ops: list[_Op] = []
        for p in points:
            if isinstance(p, Crob):
                ops.append(self._op(self.map.crob, p.index, 1.0 if p.closes else 0.0, -1))
            elif isinstance(p, AnalogOutput):
                ops.append(self._op(self.map.ao, p.index, float(p.value), p.index))
            else:
                ops.append(_NO_OP)
        return tuple(ops)

    def _op(self, outputs: tuple[PointDef, ...], index: int, value: float, ao: int) -> _Op:
        """One decoded command point as :meth:`Outstation._operate` applies it."""
        if index >= len(outputs):
            return _NO_OP
        target = outputs[index]
        ai = self._ai_index.get((target.device, target.point))
        bi = self._bi_index.get((target.device, target.point))
        return (
            target.device,
            target.point,
            value,
            ao,
            -1 if ai is None else 2 * ai + 1,
            -1 if bi is None else bi,
        )

    # ---- the fast path ------------------------------------------------------------------------

    def respond_fast(self, frame: bytes, now_s: float) -> list[tuple[bytes, bytes | None]] | None:
        """:meth:`Outstation.respond` for the usual requests; None (nothing done) otherwise.

        Args:
            frame: one link frame's octets.
            now_s: arrival time, s.

        Returns:
            The response frames paired with their user data, or None: use :meth:`respond`.
        """
        plans = self.memo.plans
        plan = plans.get(frame, False)
        if plan is False:
            plan = self._learn_fast(frame)
            if len(plans) >= _MAX_PLANS:
                plans.clear()
            plans[frame] = plan
        if plan is None:
            return None
        kind, src, seq, body, ops = plan  # type: ignore[misc]
        if self._reasm:
            r = self._reasm.get(src)
            if r is not None and r.pending:
                return None
        st = self.stats
        if kind == _POLL:
            if self.before_read is not None:
                self.before_read()
            body = self.static_objects()
            if len(body) > MAX_PAYLOAD - 4:
                return None  # a multi-segment response: the codec path
            st.frames_in += 1
            st.requests += 1
            iin1 = 0x80 if self.restart else 0
        elif kind == _OPERATE:
            st.frames_in += 1
            st.requests += 1
            statuses = self._apply(ops, src, now_s)
            if statuses is not None or len(body) > MAX_PAYLOAD - 4:
                if statuses is not None:
                    objects = decode_blocks(body, header_only=False)
                    body = _echo(objects, iter(statuses))
                self._sent = {}
                return self._pairs(self._frames(self._response(seq, body, 0), src))
            iin1 = 0x80 if self.restart else 0
        else:
            st.frames_in += 1
            st.requests += 1
            self.restart = False
            iin1 = 0
        st.responses += 1
        t = self._tseq
        self._tseq = (t + 1) & 0x3F
        out = bytes((0xC0 | t, 0xC0 | seq, 0x81, iin1, 0)) + body
        heads = self.memo.headers.get(src)
        if heads is None:
            heads = self.memo.headers[src] = FrameHeaders(_CTRL_RESPONSE, src, self.address)
        return [(heads.frame(out), out)]

    def _apply(self, ops: tuple[_Op, ...], source: int, now_s: float) -> list[CommandStatus] | None:
        """Operate the decoded points as :meth:`Outstation._operate`; None when all SUCCESS."""
        statuses: list[CommandStatus] | None = None
        handler = self.on_command
        log = self.commands
        for k, (device, point, value, ao, ai, bi) in enumerate(ops):
            if device is None:
                status = _NOT_SUPPORTED
            else:
                status = (
                    _SUCCESS if handler is None else CommandStatus(handler(device, point, value))
                )
                if status is _SUCCESS:
                    self.stats.commands_applied += 1
                    if ao >= 0:
                        self._ao[ao] = value
                    if ai >= 0:
                        self._ai_flat[ai] = value
                    if bi >= 0:
                        self._bi[bi] = value >= 0.5
                log.append(CommandEvent(now_s, source, 0x05, device, point, value, int(status)))
                if len(log) > 1000:
                    del log[:500]
            if statuses is not None:
                statuses.append(status)
            elif status is not _SUCCESS:
                statuses = [_SUCCESS] * k
                statuses.append(status)
        return statuses
