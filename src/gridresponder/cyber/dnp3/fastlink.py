"""Link frames for the simulator's fast path: the same octets as :mod:`.link`, fewer steps.

:class:`FrameHeaders` holds the 10-octet headers (CRC included) of one (control, destination,
source) by user-data length, so encoding a frame is one list lookup plus the block CRCs
(:func:`~gridresponder.cyber.dnp3.crc.with_block_crcs`, memoised per block).
:func:`parse_frame` checks a whole frame as :func:`~gridresponder.cyber.dnp3.link.decode_frame`
does (start octets, header CRC, LENGTH, size, every block CRC) and returns its fields, or None
for anything malformed: the caller then hands the frame to the codec, which reports the error.
"""

from __future__ import annotations

from gridresponder.cyber.dnp3.crc import (
    crc16_dnp_fast,
    crc_bytes,
    strip_block_crcs,
    with_block_crcs,
)
from gridresponder.cyber.dnp3.link import _HDR, MAX_USER_DATA, MIN_LENGTH, START, frame_size

#: A parsed frame: (control, destination, source, user data).
ParsedFrame = tuple[int, int, int, bytes]

_HEADER_MEMO: dict[bytes, tuple[int, int, int, int] | None] = {}
_HEADER_MEMO_MAX = 1 << 14


class FrameHeaders:
    """Frames of one (control, destination, source): headers by user-data length, and a memo.

    The memo (user data → frame, bounded) serves the frames a training run sends again and
    again: a poll's response or a command differs from an earlier one only in its sequence
    numbers and a few discrete values, which repeat from episode to episode.

    Args:
        control: CONTROL octet.
        destination: destination address, 0–65535.
        source: source address, 0–65535.
        memo_size: frames kept in the memo (it is cleared when full).
    """

    __slots__ = ("_frames", "_heads", "control", "destination", "memo_size", "source")

    def __init__(self, control: int, destination: int, source: int, memo_size: int = 2048) -> None:
        self.control, self.destination, self.source = control, destination, source
        self.memo_size = memo_size
        self._heads: list[bytes | None] = [None] * (MAX_USER_DATA + 1)
        self._frames: dict[bytes, bytes] = {}

    def header(self, n_user: int) -> bytes:
        """The 10 header octets of a frame with ``n_user`` (0–250) user-data octets."""
        h = self._heads[n_user]
        if h is None:
            raw = _HDR.pack(START, n_user + 5, self.control, self.destination, self.source)
            h = self._heads[n_user] = raw + crc_bytes(raw)
        return h

    def frame(self, user_data: bytes) -> bytes:
        """The frame carrying ``user_data`` (≤ 250 octets): what ``encode_frame`` gives."""
        frames = self._frames
        f = frames.get(user_data)
        if f is None:
            h = self._heads[len(user_data)]
            if h is None:
                h = self.header(len(user_data))
            f = h + with_block_crcs(user_data)
            if len(frames) >= self.memo_size:
                frames.clear()
            frames[user_data] = f
        return f


def _parse_header(head: bytes) -> tuple[int, int, int, int] | None:
    """(LENGTH, control, destination, source) of a valid 10-octet header, else None."""
    if len(head) < 10 or head[0] != 0x05 or head[1] != 0x64:
        return None
    if crc16_dnp_fast(head[:8]) != head[8] | (head[9] << 8) or head[2] < MIN_LENGTH:
        return None
    return head[2], head[3], head[4] | (head[5] << 8), head[6] | (head[7] << 8)


def parse_frame(frame: bytes) -> ParsedFrame | None:
    """``(control, destination, source, user_data)`` of a well-formed frame, else None.

    Accepts exactly what :func:`~gridresponder.cyber.dnp3.link.decode_frame` accepts (the
    frame's octets, nothing more or less, every CRC correct).
    """
    head = frame[:10]
    got = _HEADER_MEMO.get(head, False)
    if got is False:
        got = _parse_header(head)
        if len(_HEADER_MEMO) >= _HEADER_MEMO_MAX:
            _HEADER_MEMO.clear()
        _HEADER_MEMO[head] = got
    if got is None:
        return None
    length, control, dest, src = got  # type: ignore[misc]
    n_user = length - 5
    if len(frame) != frame_size(n_user):
        return None
    ud = strip_block_crcs(frame, n_user, 10)
    if ud is None:
        return None
    return control, dest, src, ud
