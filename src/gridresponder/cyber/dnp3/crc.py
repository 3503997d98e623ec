"""CRC-16/DNP (poly 0x3D65, reflected 0xA6BC, init 0, refin/refout, xorout 0xFFFF).

Table-driven, as in opendnp3 ``CRC::CalcCrc``. Check value for ``b"123456789"`` is 0xEA82.
The CRC is appended to the data low byte first.
"""

from __future__ import annotations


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
