"""CRC-16/DNP (poly 0x3D65, reflected 0xA6BC, init 0, refin/refout, xorout 0xFFFF).

Table-driven, as in opendnp3 ``CRC::CalcCrc``. Check value for ``b"123456789"`` is 0xEA82.
The CRC is appended to the data low byte first.
"""

from __future__ import annotations

import struct

import numpy as np


def _make_table() -> tuple[int, ...]:
    table = []
    for i in range(256):
        crc = i
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA6BC if crc & 1 else crc >> 1
        table.append(crc)
    return tuple(table)


_TABLE = _make_table()


def crc16_dnp(data: bytes | bytearray | memoryview) -> int:
    """CRC-16/DNP of ``data``.

    Args:
        data: the octets to protect.

    Returns:
        The 16-bit CRC (already complemented), to be written little-endian.
    """
    crc = 0
    table = _TABLE
    for b in data:
        crc = table[(crc ^ b) & 0xFF] ^ (crc >> 8)
    return ~crc & 0xFFFF


def crc_bytes(data: bytes | bytearray | memoryview) -> bytes:
    """The two CRC octets of ``data`` in wire order (low byte first)."""
    crc = crc16_dnp(data)
    return bytes((crc & 0xFF, crc >> 8))


def _make_table16() -> list[int]:
    """Table for two octets at a time: T16[x] = 16 zero-bit shifts of register x."""
    t8 = np.array(_TABLE, dtype=np.uint32)
    x = np.arange(65536, dtype=np.uint32)
    y = t8[x & 0xFF] ^ (x >> 8)
    return (t8[y & 0xFF] ^ (y >> 8)).tolist()


_TABLE16 = _make_table16()
_WORDS = [struct.Struct(f"<{n}H") for n in range(9)]


def crc16_dnp_fast(data: bytes | bytearray | memoryview) -> int:
    """Same as :func:`crc16_dnp`, two octets per table lookup (for blocks of ≤ 16 octets)."""
    n = len(data)
    crc = 0
    t16 = _TABLE16
    for w in _WORDS[n >> 1].unpack_from(data):
        crc = t16[crc ^ w]
    if n & 1:
        crc = _TABLE[(crc ^ data[n - 1]) & 0xFF] ^ (crc >> 8)
    return ~crc & 0xFFFF


_W8 = struct.Struct("<8H")


def block_crc_bytes(block: bytes | bytearray | memoryview) -> bytes:
    """Wire CRC octets (low byte first) of one link data block of ≤ 16 octets.

    Eight two-octets-per-lookup steps, unrolled. A shorter block is left-padded with zero
    octets: with the register initialised to 0 a leading zero octet leaves it at 0, so the
    CRC is unchanged.
    """
    n = len(block)
    if n != 16:
        if n > 16:
            msg = f"a link data block has at most 16 octets, got {n}"
            raise ValueError(msg)
        block = _ZEROS[n] + bytes(block)
    t = _TABLE16
    w0, w1, w2, w3, w4, w5, w6, w7 = _W8.unpack(block)
    return _CRC_OCTETS[t[t[t[t[t[t[t[t[w0] ^ w1] ^ w2] ^ w3] ^ w4] ^ w5] ^ w6] ^ w7] ^ 0xFFFF]


_ZEROS = [bytes(16 - n) for n in range(17)]
_CRC_OCTETS = [bytes((c & 0xFF, c >> 8)) for c in range(65536)]


#: Memo of :func:`block_crc_bytes`: block octets → CRC octets (bounded; cleared when full).
_BLOCK_MEMO: dict[bytes, bytes] = {}
_BLOCK_MEMO_MAX = 1 << 16


def block_crc_memo(block: bytes) -> bytes:
    """:func:`block_crc_bytes` memoised on the block's octets (≤ 16 octets).

    The link frames of a training run repeat their blocks (a poll's or a command's octets
    differ only in sequence numbers and a few discrete values), so most lookups hit.
    """
    c = _BLOCK_MEMO.get(block)
    if c is None:
        c = block_crc_bytes(block)
        if len(_BLOCK_MEMO) >= _BLOCK_MEMO_MAX:
            _BLOCK_MEMO.clear()
        _BLOCK_MEMO[bytes(block)] = c
    return c


def with_block_crcs(user_data: bytes) -> bytes:
    """``user_data`` cut into 16-octet blocks, each followed by its CRC (the frame body).

    Args:
        user_data: 0–250 octets of link user data.

    Returns:
        ``len(user_data) + 2·⌈len/16⌉`` octets, as :func:`~gridresponder.cyber.dnp3.link.
        encode_frame` lays them out after the header.
    """
    n = len(user_data)
    memo = _BLOCK_MEMO
    if n <= 16:
        if not n:
            return b""
        c = memo.get(user_data)
        return user_data + (c if c is not None else block_crc_memo(user_data))
    if n <= 32:
        b0, b1 = user_data[:16], user_data[16:]
        c0, c1 = memo.get(b0), memo.get(b1)
        if c0 is None:
            c0 = block_crc_memo(b0)
        if c1 is None:
            c1 = block_crc_memo(b1)
        return b"".join((b0, c0, b1, c1))
    parts: list[bytes] = []
    for i in range(0, n, 16):
        b = user_data[i : i + 16]
        c = memo.get(b)
        parts.append(b)
        parts.append(c if c is not None else block_crc_memo(b))
    return b"".join(parts)


def strip_block_crcs(body: bytes, n_user: int, offset: int = 0) -> bytes | None:
    """The user data of a frame body whose block CRCs all check, else None.

    Args:
        body: octets holding the blocks (and their CRCs) from ``offset`` on.
        n_user: user-data octets they carry (LENGTH − 5).
        offset: where the first block starts in ``body`` (10 in a whole frame).

    Returns:
        The ``n_user`` user-data octets, or None when a CRC does not match or ``body`` is
        too short.
    """
    memo = _BLOCK_MEMO
    if n_user <= 16:
        if n_user <= 0:
            return b"" if n_user == 0 else None
        end = offset + n_user
        b = body[offset:end]
        c = memo.get(b)
        if c is None:
            if len(b) != n_user:
                return None
            c = block_crc_memo(b)
        return b if body[end : end + 2] == c else None
    parts: list[bytes] = []
    pos, left = offset, n_user
    while left > 0:
        size = 16 if left > 16 else left
        end = pos + size
        b = body[pos:end]
        c = memo.get(b)
        if c is None:
            if len(b) != size:
                return None
            c = block_crc_memo(b)
        if body[end : end + 2] != c:
            return None
        parts.append(b)
        pos, left = end + 2, left - size
    return b"".join(parts)
