"""DNP3 link layer (FT3 frames) and a resynchronising, bounded stream parser.

Frame layout: ``05 64 LENGTH CONTROL DEST(le16) SRC(le16) CRC(le16)`` then user data in blocks
of up to 16 octets, each followed by its own CRC. LENGTH = 5 + number of user-data octets.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum

from gridresponder.cyber.dnp3.crc import (
    _CRC_OCTETS,
    _TABLE16,
    _W8,
    block_crc_bytes,
    crc16_dnp_fast,
    crc_bytes,
)
from gridresponder.cyber.dnp3.errors import (
    BadCrc,
    BadLength,
    BadStart,
    BufferOverflow,
    Dnp3DecodeError,
    Truncated,
)

START = b"\x05\x64"
HEADER_SIZE = 10
MIN_LENGTH = 5
MAX_LENGTH = 255
MAX_USER_DATA = 250
MAX_FRAME_SIZE = 292
BLOCK = 16

DIR = 0x80
PRM = 0x40
FCB = 0x20
FCV = 0x10  # also DFC on secondary frames
FUNC_MASK = 0x0F

BROADCAST_ADDRESSES = frozenset({0xFFFD, 0xFFFE, 0xFFFF})


class PrimaryFunction(IntEnum):
    """Link function codes on primary (PRM=1) frames."""

    RESET_LINK_STATES = 0
    TEST_LINK_STATES = 2
    CONFIRMED_USER_DATA = 3
    UNCONFIRMED_USER_DATA = 4
    REQUEST_LINK_STATUS = 9


class SecondaryFunction(IntEnum):
    """Link function codes on secondary (PRM=0) frames."""

    ACK = 0
    NACK = 1
    LINK_STATUS = 11
    NOT_SUPPORTED = 15


_HDR = struct.Struct("<2sBBHH")


def frame_size(n_user: int) -> int:
    """Octets on the wire for a frame carrying ``n_user`` user-data octets (CRCs included)."""
    return HEADER_SIZE + n_user + 2 * ((n_user + BLOCK - 1) // BLOCK)


@dataclass(frozen=True, slots=True)
class LinkFrame:
    """One decoded link-layer frame.

    Attributes:
        control: the raw CONTROL octet (DIR/PRM/FCB/FCV bits and the function in bits 3–0).
        destination: destination address (0–65535).
        source: source address (0–65535).
        user_data: the user data with CRCs removed (0–250 octets).
    """

    control: int
    destination: int
    source: int
    user_data: bytes = b""

    @property
    def dir(self) -> bool:
        """True on frames sent by the master."""
        return bool(self.control & DIR)

    @property
    def prm(self) -> bool:
        """True on primary (initiating) frames."""
        return bool(self.control & PRM)

    @property
    def fcb(self) -> bool:
        """Frame count bit."""
        return bool(self.control & FCB)

    @property
    def fcv(self) -> bool:
        """Frame count valid (primary) / data flow control (secondary)."""
        return bool(self.control & FCV)

    @property
    def function(self) -> int:
        """Link function code (bits 3–0)."""
        return self.control & FUNC_MASK

    def encode(self) -> bytes:
        """The wire octets of this frame."""
        return encode_frame(self.control, self.destination, self.source, self.user_data)


def control_byte(
    function: int, *, dir_: bool, prm: bool, fcb: bool = False, fcv: bool = False
) -> int:
    """Assemble a CONTROL octet from its bits and a 4-bit function code."""
    return (
        (DIR if dir_ else 0)
        | (PRM if prm else 0)
        | (FCB if fcb else 0)
        | (FCV if fcv else 0)
        | (function & FUNC_MASK)
    )


def encode_frame(control: int, destination: int, source: int, user_data: bytes = b"") -> bytes:
    """Encode one link frame with header and block CRCs.

    Args:
        control: CONTROL octet.
        destination: destination address, 0–65535.
        source: source address, 0–65535.
        user_data: 0–250 octets.

    Returns:
        The frame, ``frame_size(len(user_data))`` octets.
    """
    n = len(user_data)
    if n > MAX_USER_DATA:
        msg = f"link user data is {n} octets; the maximum is {MAX_USER_DATA}"
        raise BadLength(msg)
    key = (n, control, destination, source)
    head = _HEADERS.get(key)
    if head is None:
        raw = _HDR.pack(START, n + 5, control, destination, source)
        head = raw + crc_bytes(raw)
        if len(_HEADERS) >= _CACHE_MAX:
            _HEADERS.clear()
        _HEADERS[key] = head
    if n < BLOCK:
        return head + user_data + block_crc_bytes(user_data) if n else head
    parts = [head]
    t = _TABLE16
    unpack = _W8.unpack_from
    octets = _CRC_OCTETS
    end = n - BLOCK
    i = 0
    while i <= end:  # full blocks: eight two-octet table steps, unrolled
        w0, w1, w2, w3, w4, w5, w6, w7 = unpack(user_data, i)
        c = t[t[t[t[t[t[t[t[w0] ^ w1] ^ w2] ^ w3] ^ w4] ^ w5] ^ w6] ^ w7]
        parts.append(user_data[i : i + BLOCK])
        parts.append(octets[c ^ 0xFFFF])
        i += BLOCK
    if i < n:
        block = user_data[i:]
        parts.append(block)
        parts.append(block_crc_bytes(block))
    return b"".join(parts)


_HEADERS: dict[tuple[int, int, int, int], bytes] = {}


def _check_header(buf: bytes | bytearray | memoryview) -> int:
    """Validate the 10-octet header at ``buf[0:10]``; returns LENGTH."""
    if buf[0] != 0x05 or buf[1] != 0x64:
        msg = f"bad start octets {bytes(buf[0:2]).hex(' ')}; expected 05 64"
        raise BadStart(msg)
    crc = crc16_dnp_fast(buf[0:8])
    got = buf[8] | (buf[9] << 8)
    if crc != got:
        msg = f"bad link header CRC {got:#06x}; computed {crc:#06x}"
        raise BadCrc(msg)
    length = buf[2]
    if length < MIN_LENGTH:
        msg = f"link LENGTH {length} < {MIN_LENGTH}"
        raise BadLength(msg)
    return length


def _decode_body(buf: bytes | bytearray | memoryview, n_user: int) -> bytes:
    """User data from the CRC-protected blocks starting at ``buf[10]``."""
    parts = []
    pos = HEADER_SIZE
    remaining = n_user
    while remaining > 0:
        size = BLOCK if remaining > BLOCK else remaining
        block = bytes(buf[pos : pos + size])
        if buf[pos + size : pos + size + 2] != block_crc_bytes(block):
            crc = crc16_dnp_fast(block)
            got = buf[pos + size] | (buf[pos + size + 1] << 8)
            msg = f"bad link data-block CRC {got:#06x} at offset {pos}; computed {crc:#06x}"
            raise BadCrc(msg)
        parts.append(block)
        pos += size + 2
        remaining -= size
    return parts[0] if len(parts) == 1 else b"".join(parts)


def decode_frame(data: bytes | bytearray | memoryview) -> LinkFrame:
    """Decode exactly one link frame.

    Args:
        data: the frame's octets, nothing more and nothing less.

    Returns:
        The decoded :class:`LinkFrame`.

    Raises:
        Truncated: fewer octets than the header or LENGTH implies.
        BadStart, BadCrc, BadLength: malformed frame (also when trailing octets follow).
    """
    if len(data) < HEADER_SIZE:
        msg = f"link frame of {len(data)} octets is shorter than the 10-octet header"
        raise Truncated(msg)
    length = _check_header(data)
    n_user = length - 5
    size = frame_size(n_user)
    if len(data) < size:
        msg = f"link frame is {len(data)} octets; LENGTH {length} implies {size}"
        raise Truncated(msg)
    if len(data) > size:
        msg = f"link frame is {len(data)} octets; LENGTH {length} implies {size}"
        raise BadLength(msg)
    body = _decode_body(data, n_user)
    return LinkFrame(data[3], data[4] | (data[5] << 8), data[6] | (data[7] << 8), body)


class LinkStreamParser:
    """Incremental parser for a byte stream of back-to-back link frames (DNP3 over TCP).

    Resynchronises on ``05 64`` after garbage or a bad frame; the buffer never exceeds
    ``max_buffer`` octets (excess octets are dropped and reported as :class:`BufferOverflow`).

    Args:
        max_buffer: bound on buffered octets (≥ 292, one maximal frame).
    """

    def __init__(self, max_buffer: int = 4 * MAX_FRAME_SIZE) -> None:
        if max_buffer < MAX_FRAME_SIZE:
            msg = f"max_buffer {max_buffer} < one maximal frame ({MAX_FRAME_SIZE})"
            raise ValueError(msg)
        self.max_buffer = max_buffer
        self._buf = bytearray()
        self.frames_ok = 0
        self.errors = 0
        self.bytes_discarded = 0

    @property
    def buffered(self) -> int:
        """Octets currently held (waiting for the rest of a frame)."""
        return len(self._buf)

    def feed(self, data: bytes | bytearray | memoryview) -> list[LinkFrame | Dnp3DecodeError]:
        """Add octets; returns the frames completed and the errors met, in stream order."""
        out: list[LinkFrame | Dnp3DecodeError] = []
        buf = self._buf
        buf += data
        while True:
            start = buf.find(START)
            if start < 0:
                keep = 1 if buf and buf[-1] == 0x05 else 0
                dropped = len(buf) - keep
                if dropped:
                    self._discard(dropped, out, "no 05 64 start octets")
                break
            if start > 0:
                self._discard(start, out, "octets before 05 64")
            if len(buf) < HEADER_SIZE:
                break
            try:
                length = _check_header(buf)
            except Dnp3DecodeError as exc:
                self.errors += 1
                out.append(exc)
                del buf[0:2]
                self.bytes_discarded += 2
                continue
            size = frame_size(length - 5)
            if len(buf) < size:
                break
            try:
                body = _decode_body(buf, length - 5)
            except Dnp3DecodeError as exc:
                self.errors += 1
                out.append(exc)
                del buf[0:size]
                self.bytes_discarded += size
                continue
            out.append(LinkFrame(buf[3], buf[4] | (buf[5] << 8), buf[6] | (buf[7] << 8), body))
            self.frames_ok += 1
            del buf[0:size]
        if len(buf) > self.max_buffer:
            excess = len(buf) - self.max_buffer
            del buf[0:excess]
            self.bytes_discarded += excess
            self.errors += 1
            out.append(BufferOverflow(f"stream buffer full; dropped {excess} octets"))
        return out

    def _discard(self, n: int, out: list[LinkFrame | Dnp3DecodeError], why: str) -> None:
        del self._buf[0:n]
        self.bytes_discarded += n
        self.errors += 1
        out.append(BadStart(f"discarded {n} octets: {why}"))


_DECODED: dict[bytes, LinkFrame] = {}
_ENCODED: dict[tuple[int, int, int, bytes], bytes] = {}
_CACHE_MAX = 4096


def decode_frame_cached(data: bytes) -> LinkFrame:
    """:func:`decode_frame` memoised on the exact octets (pure function; bounded cache)."""
    f = _DECODED.get(data)
    if f is None:
        f = decode_frame(data)
        if len(_DECODED) >= _CACHE_MAX:
            _DECODED.clear()
        _DECODED[data] = f
    return f


def encode_frame_cached(control: int, destination: int, source: int, user_data: bytes) -> bytes:
    """:func:`encode_frame` memoised on its arguments (bounded cache)."""
    key = (control, destination, source, user_data)
    f = _ENCODED.get(key)
    if f is None:
        f = encode_frame(control, destination, source, user_data)
        if len(_ENCODED) >= _CACHE_MAX:
            _ENCODED.clear()
        _ENCODED[key] = f
    return f
