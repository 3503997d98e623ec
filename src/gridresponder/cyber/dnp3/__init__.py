"""A minimal, strict DNP3 codec: link (crc, link), transport, application (app, objects).

The public names are re-exported here; see each module for the wire details.
"""

from gridresponder.cyber.dnp3.app import (
    IIN1,
    IIN2,
    Apdu,
    AppControl,
    FunctionCode,
    decode_apdu,
    encode_apdu,
)
from gridresponder.cyber.dnp3.crc import crc16_dnp
from gridresponder.cyber.dnp3.errors import (
    BadCrc,
    BadFunction,
    BadLength,
    BadQualifier,
    BadStart,
    BufferOverflow,
    Dnp3DecodeError,
    TransportError,
    Truncated,
    UnknownObject,
)
from gridresponder.cyber.dnp3.link import (
    LinkFrame,
    LinkStreamParser,
    PrimaryFunction,
    SecondaryFunction,
    decode_frame,
    encode_frame,
    frame_size,
)
from gridresponder.cyber.dnp3.objects import (
    AnalogInput,
    AnalogOutput,
    BinaryInput,
    CommandStatus,
    Crob,
    IinBit,
    ObjectBlock,
    ObjectHeader,
    Qualifier,
)
from gridresponder.cyber.dnp3.transport import Reassembler, TransportSegment, segment_apdu

__all__ = [
    "IIN1",
    "IIN2",
    "AnalogInput",
    "AnalogOutput",
    "Apdu",
    "AppControl",
    "BadCrc",
    "BadFunction",
    "BadLength",
    "BadQualifier",
    "BadStart",
    "BinaryInput",
    "BufferOverflow",
    "CommandStatus",
    "Crob",
    "Dnp3DecodeError",
    "FunctionCode",
    "IinBit",
    "LinkFrame",
    "LinkStreamParser",
    "ObjectBlock",
    "ObjectHeader",
    "PrimaryFunction",
    "Qualifier",
    "Reassembler",
    "SecondaryFunction",
    "TransportError",
    "TransportSegment",
    "Truncated",
    "UnknownObject",
    "crc16_dnp",
    "decode_apdu",
    "decode_frame",
    "encode_apdu",
    "encode_frame",
    "frame_size",
    "segment_apdu",
]
