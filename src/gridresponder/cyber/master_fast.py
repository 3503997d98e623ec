"""The master's fast path: templated request frames, kept across episodes.

A class-0 READ, an integrity poll or the clear-restart WRITE differs from the previous one
only in its sequence numbers and CRCs, so :class:`MasterTemplates` keeps each one per
(application SEQ, transport SEQ) once the codec has encoded it (1024 at most per kind and
outstation). A DIRECT_OPERATE is laid out from a per-device-set template (object headers and
indices fixed, the values packed with one ``struct`` call) and framed with memoised block CRCs
(:class:`~gridresponder.cyber.dnp3.fastlink.FrameHeaders`). Every frame is octet for octet what
:class:`~gridresponder.cyber.master.MasterSession` sends (tests/cyber/test_fast_path.py).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

from gridresponder.cyber.dnp3.app import FunctionCode
from gridresponder.cyber.dnp3.fastlink import FrameHeaders
from gridresponder.cyber.dnp3.objects import (
    OP_LATCH_OFF,
    OP_LATCH_ON,
    AnalogOutput,
    Crob,
    IinBit,
    ObjectBlock,
    ObjectHeader,
    class_block,
)
from gridresponder.cyber.dnp3.transport import MAX_PAYLOAD
from gridresponder.cyber.master import _CTRL_REQUEST, MasterConfig, MasterSession, RequestKind
from gridresponder.cyber.master_parts import _BIT, _GroupedLayout
from gridresponder.cyber.points import COMMAND_POINT, OutstationMap

_INTEGRITY = tuple(class_block(c) for c in (1, 2, 3, 0))
_CLASS0 = (class_block(0),)
_CLEAR_RESTART = (ObjectBlock(ObjectHeader(80, 1, 0x00, start=7, stop=7), (IinBit(7, False),)),)
_U16 = struct.Struct("<H")
#: DIRECT_OPERATE request octets (AC, FC) ahead of the objects: at most one transport segment.
_MAX_BODY = MAX_PAYLOAD - 2


class CommandTemplate:
    """The object octets of a DIRECT_OPERATE for one ordered set of devices.

    As :meth:`MasterSession.command_points` lays them out: the CROBs (g12v1 q28, LATCH_ON when
    the value is ≥ 0.5, else LATCH_OFF) first, then the analog outputs (g41v3 q28, float32).

    Args:
        blocks: the codec's object blocks for the devices (any values: only the layout is used).
        positions: per CROB, then per analog output, the position of its value in the
            command's value list.
    """

    __slots__ = ("_ao_head", "_ao_struct", "_crob_head", "_crobs", "_aos", "_single")

    def __init__(self, blocks: tuple[ObjectBlock, ...], positions: Sequence[int]) -> None:
        crobs = [p for b in blocks for p in b.points if isinstance(p, Crob)]
        aos = [p for b in blocks for p in b.points if isinstance(p, AnalogOutput)]
        pos = list(positions)
        # (value position, LATCH_ON octets, LATCH_OFF octets) per CROB: index u16 + 11 octets
        self._crobs = [
            (
                pos[k],
                _U16.pack(p.index) + _crob(OP_LATCH_ON),
                _U16.pack(p.index) + _crob(OP_LATCH_OFF),
            )
            for k, p in enumerate(crobs)
        ]
        self._crob_head = b"\x0c\x01\x28" + _U16.pack(len(crobs)) if crobs else b""
        self._aos = [(pos[len(crobs) + k], p.index) for k, p in enumerate(aos)]
        self._ao_head = b"\x29\x03\x28" + _U16.pack(len(aos)) if aos else b""
        self._ao_struct = struct.Struct("<" + "HfB" * len(aos))
        self._single: tuple[bytes, bytes] | None = None
        if len(crobs) == 1 and not aos:
            _, on, off = self._crobs[0]
            self._single = (self._crob_head + on, self._crob_head + off)

    def body(self, values: Sequence[float]) -> bytes:
        """The object octets for ``values`` (one per device, in the template's device order).

        Raises:
            OverflowError: an analog set-point outside the float32 range (as the codec).
        """
        single = self._single
        if single is not None:
            return single[0] if values[self._crobs[0][0]] >= 0.5 else single[1]
        out = b""
        if self._crobs:
            out = self._crob_head + b"".join(
                on if values[k] >= 0.5 else off for k, on, off in self._crobs
            )
        if self._aos:
            args: list[float | int] = []
            for k, index in self._aos:
                args += (index, float(values[k]), 0)
            out += self._ao_head + self._ao_struct.pack(*args)
        return out


def _crob(code: int) -> bytes:
    """g12v1 object octets of a latch CROB as the codec sends it (count 1, times 0, status 0)."""
    return struct.pack("<BBIIB", code, 1, 0, 0, 0)


class MasterTemplates:
    """What the fast path keeps across episodes for one master–outstation pair (pure memo).

    Args:
        omap: the outstation's point map.
        config: the master's parameters (its address goes into the frames).
    """

    def __init__(self, omap: OutstationMap, config: MasterConfig) -> None:
        self.headers = FrameHeaders(_CTRL_REQUEST, omap.address, config.address)
        self.frames: dict[RequestKind, list[bytes | None]] = {
            "class0": [None] * 1024,
            "integrity": [None] * 1024,
            "clear_restart": [None] * 1024,
        }
        self.commands: dict[tuple[str, ...], CommandTemplate] = {}
        self.layout = _GroupedLayout(omap)


_OBJECTS: dict[RequestKind, tuple[FunctionCode, tuple[ObjectBlock, ...]]] = {
    "class0": (FunctionCode.READ, _CLASS0),
    "integrity": (FunctionCode.READ, _INTEGRITY),
    "clear_restart": (FunctionCode.WRITE, _CLEAR_RESTART),
}


class FastMasterSession(MasterSession):
    """A :class:`MasterSession` that also hands out templated single-frame requests.

    The templated requests use the same sequence counters as the codec's, so the two kinds of
    request can be mixed freely.

    Args:
        omap: the outstation's point map.
        config: master parameters.
        templates: the pair's templates from a previous episode (new ones when None).
    """

    def __init__(
        self,
        omap: OutstationMap,
        config: MasterConfig | None = None,
        templates: MasterTemplates | None = None,
    ) -> None:
        super().__init__(omap, config)
        self.templates = templates if templates is not None else MasterTemplates(omap, self.config)
        self._grouped = self.templates.layout
        self._class0 = self.templates.frames["class0"]

    def fixed_frame(self, kind: RequestKind) -> tuple[bytes, int]:
        """The next ``"class0"``, ``"integrity"`` or ``"clear_restart"`` request frame.

        Returns:
            The frame and its application SEQ (the response echoes it).
        """
        aseq, tseq = self._aseq, self._tseq
        key = (aseq << 6) | tseq
        table = self.templates.frames[kind]
        f = table[key]
        if f is None:
            fc, objects = _OBJECTS[kind]
            f = table[key] = self._build(kind, fc, objects).frames[0]
            return f, aseq
        self._aseq = (aseq + 1) & 0x0F
        self._tseq = (tseq + 1) & 0x3F
        return f, aseq

    def poll_frame(self) -> tuple[bytes, int]:
        """:meth:`fixed_frame` of ``"class0"`` (the READ of every step)."""
        aseq, tseq = self._aseq, self._tseq
        f = self._class0[(aseq << 6) | tseq]
        if f is None:
            return self.fixed_frame("class0")
        self._aseq = (aseq + 1) & 0x0F
        self._tseq = (tseq + 1) & 0x3F
        return f, aseq

    def accept(self, user_data: bytes, seq: int) -> bytes | None:
        """:meth:`feed_user_data` of a response frame's user data, kept when it echoes ``seq``.

        Returns:
            The completed fragment when it is a response (≥ 4 octets) to the request with
            application SEQ ``seq``, else None.
        """
        r = self._reasm
        if (
            user_data
            and user_data[0] & 0xC0 == 0xC0
            and not r.pending
            and len(user_data) - 1 <= r.max_apdu
        ):
            got: bytes | None = user_data[1:]
        else:
            got = r.push(user_data)
        if got is None or len(got) < 4 or (got[0] & 0x0F) != seq:
            return None
        return got

    def held(self, frag: bytes) -> dict[str, dict[str, float]] | None:
        """Device → point → value of a class-0 response in our layout, else None.

        The octets checked are :meth:`device_values`'s (every header octet of our layout).
        """
        g = self._grouped
        assert g is not None
        if len(frag) != g.size:
            return None
        off = g.ai_values_at
        if g.n_bi:
            ai_at = g.bi_at + g.n_bi
            if frag[4 : g.bi_at] != g.bi_head or frag[ai_at:off] != g.ai_head:
                return None
            flat = [_BIT[b] for b in frag[g.bi_at : ai_at]]
            flat += g.ai_struct.unpack_from(frag, off)[1::2]
        elif frag[4:off] != g.ai_head:
            return None
        else:
            flat = g.ai_struct.unpack_from(frag, off)[1::2]  # type: ignore[assignment]
        if g.single is not None:
            return {g.single: dict(zip(g.single_points, flat, strict=True))}
        return {dev: {p: flat[k] for p, k in pts} for dev, pts in g.groups}

    def command_template(self, devices: tuple[str, ...]) -> CommandTemplate:
        """The DIRECT_OPERATE template of ``devices`` (in this order; built once).

        Raises:
            InputError: a device not on this outstation, or one that takes no command.
        """
        tpl = self.templates.commands.get(devices)
        if tpl is None:
            blocks = self.command_points(dict.fromkeys(devices, 0.0))
            kinds = {d.name: d.kind for d in self.map.devices}
            crob_first = sorted(
                range(len(devices)), key=lambda k: COMMAND_POINT[kinds[devices[k]]][0] != "crob"
            )
            tpl = self.templates.commands[devices] = CommandTemplate(blocks, crob_first)
        return tpl

    def direct_operate_frame(
        self, devices: tuple[str, ...], values: Sequence[float]
    ) -> tuple[bytes, int, bytes] | None:
        """DIRECT_OPERATE of ``devices[k]`` → ``values[k]`` as one templated frame.

        Returns:
            The frame, its application SEQ and its object octets (an all-SUCCESS response
            echoes them); None when the request needs more than one transport segment (then
            use :meth:`direct_operate_commands`; nothing has changed).

        Raises:
            InputError: as :meth:`command_template`.
        """
        tpl = self.command_template(devices)
        aseq = self._aseq
        try:
            body = tpl.body(values)
        except OverflowError:
            self._aseq = (aseq + 1) & 0x0F  # the codec had taken its SEQ before it failed
            raise
        if len(body) > _MAX_BODY:
            return None
        tseq = self._tseq
        self._aseq = (aseq + 1) & 0x0F
        self._tseq = (tseq + 1) & 0x3F
        ud = bytes((0xC0 | tseq, 0xC0 | aseq, FunctionCode.DIRECT_OPERATE)) + body
        return self.templates.headers.frame(ud), aseq, body
