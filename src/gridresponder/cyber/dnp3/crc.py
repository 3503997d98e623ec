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
