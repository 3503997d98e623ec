"""Helpers of :mod:`gridresponder.cyber.outstation`: counters, command log, echo encoding."""

from __future__ import annotations

import struct
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from typing import NamedTuple

from gridresponder.cyber.dnp3.objects import (
    AnalogOutput,
    CommandStatus,
    Crob,
    ObjectBlock,
    Point,
    encode_block,
)


@dataclass
class OutstationStats:
    """Counters of an outstation (mutable; read them, do not rely on identity)."""

    frames_in: int = 0
    frames_ignored: int = 0
    requests: int = 0
    responses: int = 0
    commands_applied: int = 0
    decode_errors: Counter[str] = field(default_factory=Counter)

    @property
    def total_decode_errors(self) -> int:
        """All decode errors together."""
        return sum(self.decode_errors.values())


class CommandEvent(NamedTuple):
    """A command the outstation executed (for logs, the IDS and tests).

    A named tuple rather than a frozen dataclass: an outstation logs one per operated point,
    and a tuple of plain values is built several times faster, and the garbage collector stops
    tracking it at its first pass (a long log of tracked objects keeps promoting them to the
    oldest generation, which triggers full collections).
    """

    time_s: float
    source: int
    function: int
    device: str
    point: str
    value: float
    status: int


def _range_head(group: int, variation: int, n: int) -> bytes:
    if n == 0:
        return b""
    if n <= 256:
        return bytes((group, variation, 0x00, 0, n - 1))
    return bytes((group, variation, 0x01)) + struct.pack("<HH", 0, n - 1)


def _echo(objects: tuple[ObjectBlock, ...], statuses: Iterator[CommandStatus]) -> bytes:
    """Re-encode command objects with the status octet filled in (one status per point)."""
    out = b""
    for blk in objects:
        pts: list[Point] = []
        for p in blk.points:
            st = int(next(statuses))
            pts.append(replace(p, status=st) if isinstance(p, Crob | AnalogOutput) else p)
        out += encode_block(ObjectBlock(blk.header, tuple(pts)))
    return out
