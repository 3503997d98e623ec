"""Typed decode errors of the DNP3 codec.

Every malformed frame, segment or fragment raises a subclass of :class:`Dnp3DecodeError`, which
is itself an :class:`~gridresponder.errors.InputError` (a corrupt DNP3 frame is bad input).
"""

from __future__ import annotations

from gridresponder.errors import InputError


class Dnp3DecodeError(InputError):
    """Base class of every DNP3 decode error."""


class BadStart(Dnp3DecodeError):
    """The frame does not begin with the start octets ``05 64``."""


class BadLength(Dnp3DecodeError):
    """LENGTH is out of range (< 5 or > 255) or disagrees with the bytes present."""


class BadCrc(Dnp3DecodeError):
    """A header or data-block CRC-16/DNP does not match."""


class Truncated(Dnp3DecodeError):
    """Fewer bytes than the structure needs."""


class UnknownObject(Dnp3DecodeError):
    """An object group/variation this codec does not decode."""


class BadQualifier(Dnp3DecodeError):
    """An object qualifier or range this codec does not support (or an invalid range)."""


class BadFunction(Dnp3DecodeError):
    """A function code that is not valid in this position (e.g. a reserved link function)."""


class TransportError(Dnp3DecodeError):
    """Transport reassembly failure: out-of-sequence segment, missing FIR, or overflow."""


class BufferOverflow(Dnp3DecodeError):
    """The stream parser discarded bytes because its bounded buffer was full."""
