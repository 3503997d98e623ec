"""DNP3 application layer: control octet, function codes, IIN bits, request/response APDUs."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum, IntFlag

from gridresponder.cyber.dnp3.errors import Truncated
from gridresponder.cyber.dnp3.objects import ObjectBlock, decode_blocks, encode_block

AC_FIR, AC_FIN, AC_CON, AC_UNS, AC_SEQ = 0x80, 0x40, 0x20, 0x10, 0x0F


class FunctionCode(IntEnum):
    """Application function codes (opendnp3 ``FunctionCode``)."""

    CONFIRM = 0x00
    READ = 0x01
    WRITE = 0x02
    SELECT = 0x03
    OPERATE = 0x04
    DIRECT_OPERATE = 0x05
    DIRECT_OPERATE_NR = 0x06
    IMMED_FREEZE = 0x07
    COLD_RESTART = 0x0D
    WARM_RESTART = 0x0E
    ENABLE_UNSOLICITED = 0x14
    DISABLE_UNSOLICITED = 0x15
    DELAY_MEASURE = 0x17
    RESPONSE = 0x81
    UNSOLICITED_RESPONSE = 0x82
    AUTH_RESPONSE = 0x83


RESPONSE_CODES = frozenset({0x81, 0x82, 0x83})
# Request functions whose objects this codec decodes (others keep their raw object octets).
_PARSED_REQUESTS = frozenset({0x00, 0x01, 0x02, 0x03, 0x04, 0x05, 0x06, 0x14, 0x15})
_HEADER_ONLY = frozenset({0x01, 0x14, 0x15})


class IIN1(IntFlag):
    """First internal-indications octet."""

    BROADCAST = 0x01
    CLASS1_EVENTS = 0x02
    CLASS2_EVENTS = 0x04
    CLASS3_EVENTS = 0x08
    NEED_TIME = 0x10
    LOCAL_CONTROL = 0x20
    DEVICE_TROUBLE = 0x40
    DEVICE_RESTART = 0x80


class IIN2(IntFlag):
    """Second internal-indications octet."""

    NO_FUNC_CODE_SUPPORT = 0x01
    OBJECT_UNKNOWN = 0x02
    PARAMETER_ERROR = 0x04
    EVENT_BUFFER_OVERFLOW = 0x08
    ALREADY_EXECUTING = 0x10
    CONFIG_CORRUPT = 0x20


@dataclass(frozen=True, slots=True)
class AppControl:
    """Application control octet.

    Attributes:
        fir: first fragment.
        fin: final fragment.
        con: confirmation requested.
        uns: unsolicited.
        seq: sequence number, 0–15.
    """

    fir: bool = True
    fin: bool = True
    con: bool = False
    uns: bool = False
    seq: int = 0

    def to_byte(self) -> int:
        """The control octet."""
        return (
            (AC_FIR if self.fir else 0)
            | (AC_FIN if self.fin else 0)
            | (AC_CON if self.con else 0)
            | (AC_UNS if self.uns else 0)
            | (self.seq & AC_SEQ)
        )

    @classmethod
    def from_byte(cls, b: int) -> AppControl:
        """Decode a control octet."""
        return cls(bool(b & AC_FIR), bool(b & AC_FIN), bool(b & AC_CON), bool(b & AC_UNS), b & 15)


@dataclass(frozen=True, slots=True)
class Apdu:
    """One application fragment (request or response).

    Attributes:
        control: the application control field.
        function: function code (an int: unknown codes are kept so they can be refused).
        objects: decoded object blocks.
        iin1: first IIN octet (responses only).
        iin2: second IIN octet (responses only).
        raw_objects: object octets left undecoded (functions this codec does not parse).
    """

    control: AppControl
    function: int
    objects: tuple[ObjectBlock, ...] = ()
    iin1: int = 0
    iin2: int = 0
    raw_objects: bytes = b""

    @property
    def is_response(self) -> bool:
        """True for RESPONSE, UNSOLICITED_RESPONSE and AUTH_RESPONSE."""
        return self.function in RESPONSE_CODES

    def encode(self) -> bytes:
        """The fragment's octets."""
        return encode_apdu(self)


def encode_apdu(apdu: Apdu) -> bytes:
    """Encode a request (AC, FC) or response (AC, FC, IIN1, IIN2) with its objects."""
    head = bytes((apdu.control.to_byte(), apdu.function))
    if apdu.function in RESPONSE_CODES:
        head += bytes((apdu.iin1, apdu.iin2))
    return head + b"".join(encode_block(b) for b in apdu.objects) + apdu.raw_objects


def decode_apdu(data: bytes) -> Apdu:
    """Decode an application fragment.

    Args:
        data: the reassembled fragment.

    Returns:
        The :class:`Apdu`; a request with a function code this codec does not parse keeps its
        object octets in ``raw_objects``.

    Raises:
        Truncated: shorter than the header.
        BadQualifier, UnknownObject: malformed or unsupported objects.
    """
    if len(data) < 2:
        msg = f"application fragment of {len(data)} octets; need at least 2"
        raise Truncated(msg)
    control = AppControl.from_byte(data[0])
    fc = data[1]
    if fc in RESPONSE_CODES:
        if len(data) < 4:
            msg = "response fragment shorter than its 4-octet header"
            raise Truncated(msg)
        objs = decode_blocks(data[4:], header_only=False)
        return Apdu(control, fc, objs, data[2], data[3])
    if fc not in _PARSED_REQUESTS:
        return Apdu(control, fc, raw_objects=bytes(data[2:]))
    return Apdu(control, fc, decode_blocks(data[2:], header_only=fc in _HEADER_ONLY))
