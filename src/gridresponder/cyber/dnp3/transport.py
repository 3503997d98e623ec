"""DNP3 transport function: one header octet FIN|FIR|SEQ, payloads of up to 249 octets."""

from __future__ import annotations

from dataclasses import dataclass

from gridresponder.cyber.dnp3.errors import TransportError, Truncated

FIN = 0x80
FIR = 0x40
SEQ_MASK = 0x3F
MAX_PAYLOAD = 249
DEFAULT_MAX_APDU = 2048


@dataclass(frozen=True, slots=True)
class TransportSegment:
    """One transport segment.

    Attributes:
        fir: first segment of a fragment.
        fin: final segment of a fragment.
        seq: segment sequence number, 0–63.
        payload: 0–249 octets of the application fragment.
    """

    fir: bool
    fin: bool
    seq: int
    payload: bytes

    @property
    def header(self) -> int:
        """The transport header octet."""
        return (FIN if self.fin else 0) | (FIR if self.fir else 0) | (self.seq & SEQ_MASK)

    def encode(self) -> bytes:
        """Transport header followed by the payload (the link user data)."""
        return bytes((self.header,)) + self.payload


def decode_segment(user_data: bytes) -> TransportSegment:
    """Split link user data into transport header and payload.

    Raises:
        Truncated: empty user data.
    """
    if not user_data:
        msg = "empty link user data: no transport header"
        raise Truncated(msg)
    h = user_data[0]
    return TransportSegment(bool(h & FIR), bool(h & FIN), h & SEQ_MASK, bytes(user_data[1:]))


def segment_apdu(apdu: bytes, seq: int) -> list[bytes]:
    """Cut an APDU into transport segments (link user data), SEQ starting at ``seq``.

    Args:
        apdu: the application fragment.
        seq: sequence number of the first segment (0–63); each next one increments mod 64.

    Returns:
        One user-data chunk (header + ≤249 octets) per segment; at least one.
    """
    chunks = [apdu[i : i + MAX_PAYLOAD] for i in range(0, len(apdu), MAX_PAYLOAD)] or [b""]
    last = len(chunks) - 1
    out = []
    for i, chunk in enumerate(chunks):
        h = (FIN if i == last else 0) | (FIR if i == 0 else 0) | ((seq + i) & SEQ_MASK)
        out.append(bytes((h,)) + chunk)
    return out


class Reassembler:
    """Rebuild application fragments from transport segments (one per link peer).

    A FIR segment always starts a new fragment (discarding a partial one). A non-FIR segment
    must carry the next SEQ. The fragment size is bounded by ``max_apdu`` octets.

    Args:
        max_apdu: largest fragment accepted, octets.
    """

    def __init__(self, max_apdu: int = DEFAULT_MAX_APDU) -> None:
        self.max_apdu = max_apdu
        self._parts: list[bytes] = []
        self._size = 0
        self._next_seq = -1

    @property
    def pending(self) -> bool:
        """True while a multi-segment fragment is partially received."""
        return bool(self._parts)

    def push(self, user_data: bytes) -> bytes | None:
        """Add one segment's user data; returns the completed fragment or None.

        Raises:
            Truncated: empty user data.
            TransportError: a non-FIR segment without a fragment in progress, a sequence gap,
                or a fragment larger than ``max_apdu``. The partial fragment is discarded.
        """
        if user_data and user_data[0] & 0xC0 == 0xC0 and not self._parts:
            if len(user_data) - 1 > self.max_apdu:
                raise TransportError("transport fragment exceeds max APDU size")
            return user_data[1:]  # single-segment fragment (the common case)
        seg = decode_segment(user_data)
        if seg.fir:
            if seg.fin:
                self._reset()
                if len(seg.payload) > self.max_apdu:
                    raise TransportError("transport fragment exceeds max APDU size")
                return seg.payload
            self._parts = [seg.payload]
            self._size = len(seg.payload)
            self._next_seq = (seg.seq + 1) & SEQ_MASK
            return None
        if not self._parts:
            msg = f"transport segment SEQ {seg.seq} without a FIR segment"
            raise TransportError(msg)
        if seg.seq != self._next_seq:
            expected = self._next_seq
            self._reset()
            msg = f"transport SEQ {seg.seq} out of order; expected {expected}"
            raise TransportError(msg)
        self._size += len(seg.payload)
        if self._size > self.max_apdu:
            self._reset()
            msg = f"transport fragment exceeds {self.max_apdu} octets"
            raise TransportError(msg)
        self._parts.append(seg.payload)
        self._next_seq = (seg.seq + 1) & SEQ_MASK
        if seg.fin:
            apdu = b"".join(self._parts)
            self._reset()
            return apdu
        return None

    def _reset(self) -> None:
        self._parts = []
        self._size = 0
        self._next_seq = -1
