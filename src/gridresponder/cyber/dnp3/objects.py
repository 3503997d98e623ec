"""DNP3 object headers, qualifiers and the point objects this project uses.

Supported: g1v2 (also g1v1 decode), g30v5 (also g30v1/2/3/4/6 decode), g12v1 CROB,
g41v3 (also g41v1/2/4), g60v1–4 class polls, g80v1 IIN bits. Qualifiers 0x00, 0x01, 0x06, 0x07,
0x08, 0x17, 0x28. All multi-octet fields are little-endian.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum

from gridresponder.cyber.dnp3.errors import BadQualifier, Truncated, UnknownObject


class Qualifier(IntEnum):
    """Object header qualifier codes (prefix code in bits 6–4, range code in bits 3–0)."""

    START_STOP_8 = 0x00
    START_STOP_16 = 0x01
    ALL_OBJECTS = 0x06
    COUNT_8 = 0x07
    COUNT_16 = 0x08
    COUNT_8_INDEX_8 = 0x17
    COUNT_16_INDEX_16 = 0x28


class CommandStatus(IntEnum):
    """Status octet of command objects (opendnp3 ``CommandStatus``)."""

    SUCCESS = 0
    TIMEOUT = 1
    NO_SELECT = 2
    FORMAT_ERROR = 3
    NOT_SUPPORTED = 4
    ALREADY_ACTIVE = 5
    HARDWARE_ERROR = 6
    LOCAL = 7
    OUT_OF_RANGE = 12  # IEEE 1815-2012 / opendnp3 CommandStatus (value outside the device's range)


# CROB control code: operation type (bits 3-0) and trip/close code (bits 7-6).
OP_NUL, OP_PULSE_ON, OP_PULSE_OFF, OP_LATCH_ON, OP_LATCH_OFF = 0, 1, 2, 3, 4
TCC_CLOSE, TCC_TRIP = 0x40, 0x80
CROB_QUEUE, CROB_CLEAR = 0x10, 0x20

# g1v2 / g30 flag bits
FLAG_ONLINE, FLAG_RESTART, FLAG_COMM_LOST = 0x01, 0x02, 0x04
FLAG_OVERRANGE, FLAG_REFERENCE_ERR = 0x20, 0x40
BINARY_STATE = 0x80


@dataclass(frozen=True, slots=True)
class BinaryInput:
    """g1v2 binary input with flags (or g1v1 packed, flags=ONLINE assumed on decode)."""

    index: int
    value: bool
    flags: int = FLAG_ONLINE


@dataclass(frozen=True, slots=True)
class AnalogInput:
    """g30 analog input; ``value`` in engineering units (float32 on g30v5)."""

    index: int
    value: float
    flags: int = FLAG_ONLINE


@dataclass(frozen=True, slots=True)
class Crob:
    """g12v1 control relay output block (11 octets on the wire).

    Attributes:
        index: point index.
        code: control code (operation type | QUEUE | CLEAR | trip/close).
        count: number of operations.
        on_time_ms: pulse on time, ms.
        off_time_ms: pulse off time, ms.
        status: :class:`CommandStatus` (0 in requests; filled in by the outstation's echo).
    """

    index: int
    code: int
    count: int = 1
    on_time_ms: int = 0
    off_time_ms: int = 0
    status: int = 0

    @property
    def closes(self) -> bool:
        """True when the code means energise/close (LATCH_ON, PULSE_ON, or CLOSE)."""
        tcc = self.code & 0xC0
        if tcc == TCC_TRIP:
            return False
        if tcc == TCC_CLOSE:
            return True
        return (self.code & 0x0F) in (OP_LATCH_ON, OP_PULSE_ON)


@dataclass(frozen=True, slots=True)
class AnalogOutput:
    """g41 analog output block: value and command status."""

    index: int
    value: float
    status: int = 0


@dataclass(frozen=True, slots=True)
class IinBit:
    """g80v1 internal-indication bit (index 7 = DEVICE_RESTART)."""

    index: int
    value: bool


Point = BinaryInput | AnalogInput | Crob | AnalogOutput | IinBit

_FIXED: dict[tuple[int, int], struct.Struct] = {
    (1, 2): struct.Struct("<B"),
    (30, 1): struct.Struct("<Bi"),
    (30, 2): struct.Struct("<Bh"),
    (30, 3): struct.Struct("<i"),
    (30, 4): struct.Struct("<h"),
    (30, 5): struct.Struct("<Bf"),
    (30, 6): struct.Struct("<Bd"),
    (12, 1): struct.Struct("<BBIIB"),
    (41, 1): struct.Struct("<iB"),
    (41, 2): struct.Struct("<hB"),
    (41, 3): struct.Struct("<fB"),
    (41, 4): struct.Struct("<dB"),
}
_PACKED = frozenset({(1, 1), (80, 1)})
_RANGED = frozenset({0x00, 0x01})
_COUNTED = frozenset({0x07, 0x08})
_PREFIXED = frozenset({0x17, 0x28})


def object_size(group: int, variation: int) -> int:
    """Octets of one object of a fixed-size group/variation (0 for packed-bit objects)."""
    if (group, variation) in _PACKED:
        return 0
    s = _FIXED.get((group, variation))
    if s is None:
        msg = f"unknown object g{group}v{variation}"
        raise UnknownObject(msg)
    return s.size


@dataclass(frozen=True, slots=True)
class ObjectHeader:
    """Object header: group, variation, qualifier and its range field.

    Attributes:
        group: object group (e.g. 30).
        variation: object variation (e.g. 5).
        qualifier: qualifier code (see :class:`Qualifier`).
        start: first index (start/stop qualifiers).
        stop: last index, inclusive (start/stop qualifiers).
        count: number of objects (count qualifiers, with or without index prefix).
    """

    group: int
    variation: int
    qualifier: int
    start: int = 0
    stop: int = 0
    count: int = 0

    @property
    def n_objects(self) -> int:
        """Objects described by the range field (0 for qualifier 0x06)."""
        if self.qualifier in _RANGED:
            return self.stop - self.start + 1
        if self.qualifier == Qualifier.ALL_OBJECTS:
            return 0
        return self.count

    def encode(self) -> bytes:
        """Header octets (3 + range field)."""
        q = self.qualifier
        head = bytes((self.group, self.variation, q))
        if q == 0x00:
            return head + bytes((self.start, self.stop))
        if q == 0x01:
            return head + struct.pack("<HH", self.start, self.stop)
        if q == 0x06:
            return head
        if q in (0x07, 0x17):
            return head + bytes((self.count,))
        if q in (0x08, 0x28):
            return head + struct.pack("<H", self.count)
        msg = f"unsupported qualifier {q:#04x}"
        raise BadQualifier(msg)


@dataclass(frozen=True, slots=True)
class ObjectBlock:
    """An object header and its objects (``points`` empty for header-only blocks)."""

    header: ObjectHeader
    points: tuple[Point, ...] = ()

    def encode(self) -> bytes:
        """Header and object data octets."""
        return encode_block(self)


def _point_fields(group: int, variation: int, p: Point) -> tuple[int | float, ...]:
    if isinstance(p, BinaryInput):
        return ((p.flags & 0x7F) | (BINARY_STATE if p.value else 0),)
    if isinstance(p, AnalogInput):
        if variation in (1, 2, 3, 4):
            v = int(round(p.value))
            return (v,) if variation in (3, 4) else (p.flags, v)
        return (p.flags, p.value)
    if isinstance(p, Crob):
        return (p.code, p.count, p.on_time_ms, p.off_time_ms, p.status)
    if isinstance(p, AnalogOutput):
        out: float | int = p.value if variation in (3, 4) else int(round(p.value))
        return (out, p.status)
    msg = f"cannot encode {type(p).__name__} as g{group}v{variation}"
    raise UnknownObject(msg)


def encode_block(block: ObjectBlock) -> bytes:
    """Encode an object block; ranged headers must list contiguous indices start..stop."""
    h = block.header
    g, v, q = h.group, h.variation, h.qualifier
    out = bytearray(h.encode())
    if not block.points:
        return bytes(out)
    if (g, v) in _PACKED:
        if q not in _RANGED:
            msg = f"packed g{g}v{v} needs a start/stop qualifier"
            raise BadQualifier(msg)
        bits = bytearray((h.n_objects + 7) // 8)
        for p in block.points:
            if getattr(p, "value", False):
                i = p.index - h.start
                bits[i // 8] |= 1 << (i % 8)
        return bytes(out + bits)
    s = _FIXED.get((g, v))
    if s is None:
        msg = f"unknown object g{g}v{v}"
        raise UnknownObject(msg)
    for p in block.points:
        if q == 0x17:
            out.append(p.index)
        elif q == 0x28:
            out += struct.pack("<H", p.index)
        out += s.pack(*_point_fields(g, v, p))
    return bytes(out)


def _decode_point(g: int, v: int, index: int, f: tuple[int | float, ...]) -> Point:
    if g == 1:
        b = int(f[0])
        return BinaryInput(index, bool(b & BINARY_STATE), b & 0x7F)
    if g == 30:
        if v in (3, 4):
            return AnalogInput(index, float(f[0]), FLAG_ONLINE)
        return AnalogInput(index, float(f[1]), int(f[0]))
    if g == 12:
        return Crob(index, int(f[0]), int(f[1]), int(f[2]), int(f[3]), int(f[4]))
    return AnalogOutput(index, float(f[0]), int(f[1]))


def _read_header(data: bytes, pos: int) -> tuple[ObjectHeader, int]:
    if len(data) < pos + 3:
        msg = f"object header truncated at offset {pos}"
        raise Truncated(msg)
    g, v, q = data[pos], data[pos + 1], data[pos + 2]
    pos += 3
    if q == 0x06:
        return ObjectHeader(g, v, q), pos
    need = {0x00: 2, 0x01: 4, 0x07: 1, 0x17: 1, 0x08: 2, 0x28: 2}.get(q)
    if need is None:
        msg = f"unsupported qualifier {q:#04x} on g{g}v{v}"
        raise BadQualifier(msg)
    if len(data) < pos + need:
        msg = f"range field of g{g}v{v} q{q:#04x} truncated"
        raise Truncated(msg)
    if q == 0x00:
        start, stop = data[pos], data[pos + 1]
    elif q == 0x01:
        start, stop = struct.unpack_from("<HH", data, pos)
    else:
        count = data[pos] if need == 1 else data[pos] | (data[pos + 1] << 8)
        return ObjectHeader(g, v, q, count=count), pos + need
    if stop < start:
        msg = f"range stop {stop} < start {start} on g{g}v{v}"
        raise BadQualifier(msg)
    return ObjectHeader(g, v, q, start=start, stop=stop), pos + need


def decode_blocks(data: bytes, *, header_only: bool) -> tuple[ObjectBlock, ...]:
    """Decode the object section of an APDU.

    Args:
        data: the octets after the application header.
        header_only: True for READ requests (headers carry no object data).

    Returns:
        The blocks in wire order.

    Raises:
        Truncated, BadQualifier, UnknownObject: malformed or unsupported objects.
    """
    blocks: list[ObjectBlock] = []
    pos = 0
    n = len(data)
    while pos < n:
        h, pos = _read_header(data, pos)
        g, v, q = h.group, h.variation, h.qualifier
        if header_only or q == 0x06 or g == 60:
            if q in _PREFIXED and not header_only:
                msg = f"g{g}v{v} with index-prefixed qualifier carries no data here"
                raise BadQualifier(msg)
            blocks.append(ObjectBlock(h))
            continue
        count = h.n_objects
        if (g, v) in _PACKED:
            if q not in _RANGED:
                msg = f"packed g{g}v{v} needs a start/stop qualifier, got {q:#04x}"
                raise BadQualifier(msg)
            nbytes = (count + 7) // 8
            if n < pos + nbytes:
                msg = f"g{g}v{v} packed bits truncated: need {nbytes} octets"
                raise Truncated(msg)
            pts: list[Point] = []
            for i in range(count):
                bit = bool(data[pos + i // 8] & (1 << (i % 8)))
                idx = h.start + i
                pts.append(IinBit(idx, bit) if g == 80 else BinaryInput(idx, bit))
            pos += nbytes
            blocks.append(ObjectBlock(h, tuple(pts)))
            continue
        s = _FIXED.get((g, v))
        if s is None:
            msg = f"unknown object g{g}v{v}"
            raise UnknownObject(msg)
        prefix = 1 if q == 0x17 else 2 if q == 0x28 else 0
        step = s.size + prefix
        if n < pos + count * step:
            msg = f"g{g}v{v} data truncated: {count} objects need {count * step} octets"
            raise Truncated(msg)
        pts = []
        for i in range(count):
            if prefix == 1:
                idx = data[pos]
            elif prefix == 2:
                idx = data[pos] | (data[pos + 1] << 8)
            else:
                idx = h.start + i
            pts.append(_decode_point(g, v, idx, s.unpack_from(data, pos + prefix)))
            pos += step
        blocks.append(ObjectBlock(h, tuple(pts)))
    return tuple(blocks)


def ranged_block(group: int, variation: int, points: tuple[Point, ...]) -> ObjectBlock:
    """A start/stop block over ``points`` (contiguous ascending indices); q00 if indices < 256."""
    start, stop = points[0].index, points[-1].index
    if stop - start + 1 != len(points):
        msg = "ranged block needs contiguous point indices"
        raise BadQualifier(msg)
    q = Qualifier.START_STOP_8 if stop < 256 else Qualifier.START_STOP_16
    return ObjectBlock(ObjectHeader(group, variation, q, start=start, stop=stop), points)


def prefixed_block(group: int, variation: int, points: tuple[Point, ...]) -> ObjectBlock:
    """A count-with-2-octet-index (q28) block, as opendnp3's master sends commands."""
    header = ObjectHeader(group, variation, Qualifier.COUNT_16_INDEX_16, count=len(points))
    return ObjectBlock(header, points)


def class_block(cls: int) -> ObjectBlock:
    """READ header for class ``cls`` (0 = static data, 1–3 = events): g60v(cls+1) q06."""
    return ObjectBlock(ObjectHeader(60, cls + 1, Qualifier.ALL_OBJECTS))
