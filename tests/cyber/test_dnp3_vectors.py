"""Every test vector of DNP3.md §A.5/§A.6 (opendnp3 unit tests, dnp3py cross-check)."""

from __future__ import annotations

import pytest

from gridresponder.cyber.dnp3 import (
    AnalogInput,
    AnalogOutput,
    Apdu,
    AppControl,
    BinaryInput,
    Crob,
    FunctionCode,
    IinBit,
    crc16_dnp,
    decode_apdu,
    decode_frame,
    encode_frame,
    frame_size,
)
from gridresponder.cyber.dnp3.crc import crc_bytes
from gridresponder.cyber.dnp3.objects import class_block, prefixed_block, ranged_block
from gridresponder.cyber.dnp3.transport import segment_apdu


def h(s: str) -> bytes:
    return bytes.fromhex(s.replace("|", " "))


# ---- CRC ------------------------------------------------------------------------------------


def test_crc_check_value() -> None:
    assert crc16_dnp(b"123456789") == 0xEA82


def test_crc_lone_zero_byte_is_ffff() -> None:
    assert crc_bytes(b"\x00") == b"\xff\xff"


def test_crc_reset_link_states_header() -> None:
    assert crc16_dnp(h("05 64 05 C0 01 00 00 04")) == 0x21E9


# ---- link frames from opendnp3 TestLinkFrame.cpp (master 1, outstation 1024) -------------------

OPENDNP3_HEADERS = [
    ("05 64 05 C0 01 00 00 04 E9 21", 0xC0, 1, 1024),  # ResetLinkStates (master)
    ("05 64 05 49 01 00 00 04 D2 36", 0x49, 1, 1024),  # RequestLinkStatus
    ("05 64 05 00 00 04 01 00 19 A6", 0x00, 1024, 1),  # ACK (outstation)
    ("05 64 05 10 00 04 01 00 8B 0C", 0x10, 1024, 1),  # ACK (outstation, DFC)
    ("05 64 05 80 01 00 00 04 53 11", 0x80, 1, 1024),  # ACK (master)
    ("05 64 05 90 01 00 00 04 C1 BB", 0x90, 1, 1024),  # ACK (master, DFC)
    ("05 64 05 40 00 04 01 00 A3 96", 0x40, 1024, 1),  # ResetLinkStates (outstation)
]


@pytest.mark.parametrize(("wire", "control", "dest", "src"), OPENDNP3_HEADERS)
def test_opendnp3_header_only_frames(wire: str, control: int, dest: int, src: int) -> None:
    assert encode_frame(control, dest, src) == h(wire)
    f = decode_frame(h(wire))
    assert (f.control, f.destination, f.source, f.user_data) == (control, dest, src, b"")


def test_control_bits_of_reset_link_states() -> None:
    f = decode_frame(h("05 64 05 C0 01 00 00 04 E9 21"))
    assert f.dir and f.prm and not f.fcb and not f.fcv and f.function == 0


def test_confirmed_user_data_integrity_poll() -> None:
    wire = h("05 64 14 F3 01 00 00 04 0A 3B | C0 C3 01 3C 02 06 3C 03 06 3C 04 06 3C 01 06 | 9A 12")
    user = h("C0 C3 01 3C 02 06 3C 03 06 3C 04 06 3C 01 06")
    assert encode_frame(0xF3, 1, 1024, user) == wire
    f = decode_frame(wire)
    assert f.fcb and f.fcv and f.function == 3 and f.user_data == user
    apdu = decode_apdu(f.user_data[1:])
    assert apdu.control.seq == 3 and apdu.function == FunctionCode.READ
    assert [(b.header.group, b.header.variation) for b in apdu.objects] == [
        (60, 2),
        (60, 3),
        (60, 4),
        (60, 1),
    ]


BIG = h(
    "05 64 53 73 00 04 01 00 03 FC C1 E3 81 96 00 02 01 28 01 00 00 00 01 02 01 28 05 24 01 00 01"
    " 00 01 02 01 28 01 00 02 00 01 02 01 28 B4 77 01 00 03 00 01 20 02 28 01 00 00 00 01 00 00 20"
    " A5 25 02 28 01 00 01 00 01 00 00 01 01 01 00 00 03 00 2F AC 00 1E 02 01 00 00 01 00 01 00 00"
    " 01 00 00 16 ED"
)


def test_confirmed_user_data_outstation_83_octets() -> None:
    f = decode_frame(BIG)
    assert len(f.user_data) == 83 - 5 and f.destination == 1024 and f.source == 1
    assert frame_size(len(f.user_data)) == len(BIG)
    assert encode_frame(f.control, f.destination, f.source, f.user_data) == BIG
    # block CRCs as listed in DNP3.md
    for i, crc in enumerate(["05 24", "B4 77", "A5 25", "2F AC"]):
        assert crc_bytes(f.user_data[16 * i : 16 * i + 16]) == h(crc)
    assert crc_bytes(f.user_data[64:]) == h("16 ED")


# ---- frames for our topology (master 1, outstation 10) ---------------------------------------


def _user_frame(apdu: bytes, tseq: int, dest: int = 10, src: int = 1, ctrl: int = 0xC4) -> bytes:
    (chunk,) = segment_apdu(apdu, tseq)
    return encode_frame(ctrl, dest, src, chunk)


def test_class0_poll_frame() -> None:
    apdu = Apdu(AppControl(seq=0), FunctionCode.READ, (class_block(0),)).encode()
    assert apdu == h("C0 01 3C 01 06")
    assert _user_frame(apdu, 0) == h("05 64 0B C4 0A 00 01 00 AC D1  C0 C0 01 3C 01 06  FF 50")


def test_integrity_poll_frame() -> None:
    objs = tuple(class_block(c) for c in (1, 2, 3, 0))
    apdu = Apdu(AppControl(seq=0), FunctionCode.READ, objs).encode()
    assert apdu == h("C0 01 3C 02 06 3C 03 06 3C 04 06 3C 01 06")
    wire = h("05 64 14 C4 0A 00 01 00 8F ED  C0 C0 01 3C 02 06 3C 03 06 3C 04 06 3C 01 06  8A 51")
    assert _user_frame(apdu, 0) == wire


def test_response_g30v5_and_g1v2_frame() -> None:
    apdu = Apdu(
        AppControl(seq=0),
        FunctionCode.RESPONSE,
        (
            ranged_block(30, 5, (AnalogInput(0, 95.6, 0x01),)),
            ranged_block(1, 2, (BinaryInput(0, True, 0x01),)),
        ),
    ).encode()
    wire = h(
        "05 64 1A 44 01 00 0A 00 AF 5D  C0 C0 81 00 00 1E 05 00 00 00 01 33 33 BF 42 01  12 23"
        "  02 00 00 00 81  11 29"
    )
    assert _user_frame(apdu, 0, dest=1, src=10, ctrl=0x44) == wire
    resp = decode_apdu(decode_frame(wire).user_data[1:])
    assert resp.is_response and resp.iin1 == 0 and resp.iin2 == 0
    ai = resp.objects[0].points[0]
    bi = resp.objects[1].points[0]
    assert isinstance(ai, AnalogInput) and ai.value == pytest.approx(95.6, abs=1e-5)
    assert ai.flags == 1 and isinstance(bi, BinaryInput) and bi.value and bi.flags == 1


def test_direct_operate_crob_latch_on_frame() -> None:
    apdu = Apdu(
        AppControl(seq=1), FunctionCode.DIRECT_OPERATE, (prefixed_block(12, 1, (Crob(0, 3),)),)
    ).encode()
    wire = h(
        "05 64 1A C4 0A 00 01 00 8A 1C  C1 C1 05 0C 01 28 01 00 00 00 03 01 00 00 00 00  3B 17"
        "  00 00 00 00 00  FF FF"
    )
    assert _user_frame(apdu, 1) == wire
    req = decode_apdu(decode_frame(wire).user_data[1:])
    (crob,) = req.objects[0].points
    assert crob == Crob(0, 3, 1, 0, 0, 0) and crob.closes


def test_direct_operate_g41v2_frame() -> None:
    apdu = Apdu(
        AppControl(seq=0),
        FunctionCode.DIRECT_OPERATE,
        (prefixed_block(41, 2, (AnalogOutput(1, 100.0),)),),
    ).encode()
    assert apdu == h("C0 05 29 02 28 01 00 01 00 64 00 00")
    wire = h("05 64 12 C4 0A 00 01 00 56 86  C2 C0 05 29 02 28 01 00 01 00 64 00 00  A0 DD")
    assert _user_frame(apdu, 2) == wire
    (ao,) = decode_apdu(decode_frame(wire).user_data[1:]).objects[0].points
    assert ao == AnalogOutput(1, 100.0, 0)


def test_keep_alive_frames() -> None:
    assert encode_frame(0xC9, 10, 1) == h("05 64 05 C9 0A 00 01 00 FE DA")
    assert encode_frame(0x0B, 1, 10) == h("05 64 05 0B 01 00 0A 00 6D ED")


# ---- application-layer vectors from opendnp3 tests (§A.5) --------------------------------------


def test_blank_class0_reply() -> None:
    a = decode_apdu(h("C0 81 80 00"))
    assert a.function == 0x81 and a.iin1 == 0x80 and a.objects == ()
    assert a.encode() == h("C0 81 80 00")


def test_class0_g30v1_and_g30v2() -> None:
    wire = h("C0 81 80 00 1E 01 00 00 00 02 00 00 00 00 1E 02 00 01 01 02 00 00")
    a = decode_apdu(wire)
    assert a.objects[0].points == (AnalogInput(0, 0.0, 0x02),)
    assert a.objects[1].points == (AnalogInput(1, 0.0, 0x02),)
    assert (a.objects[0].header.variation, a.objects[1].header.variation) == (1, 2)
    assert a.encode() == wire


def test_g30v5_95_6() -> None:
    wire = h("C0 81 80 00 1E 05 00 00 00 01 33 33 BF 42")
    (p,) = decode_apdu(wire).objects[0].points
    assert isinstance(p, AnalogInput) and p.value == pytest.approx(95.6, abs=1e-5)
    built = Apdu(
        AppControl(), 0x81, (ranged_block(30, 5, (AnalogInput(0, 95.6),)),), iin1=0x80
    ).encode()
    assert built == wire


CROB_OBJS = "0C 01 28 01 00 01 00 01 01 64 00 00 00 64 00 00 00 00"


def test_select_operate_crob_pulse_on() -> None:
    crob = Crob(1, 0x01, 1, 0x64, 0x64, 0)
    sel = Apdu(AppControl(seq=0), FunctionCode.SELECT, (prefixed_block(12, 1, (crob,)),))
    op = Apdu(AppControl(seq=1), FunctionCode.OPERATE, (prefixed_block(12, 1, (crob,)),))
    assert sel.encode() == h("C0 03 " + CROB_OBJS)
    assert op.encode() == h("C1 04 " + CROB_OBJS)
    echo = decode_apdu(h("C0 81 00 00 " + CROB_OBJS))
    assert echo.objects[0].points == (crob,)
    echo2 = decode_apdu(h("C1 81 00 00 " + CROB_OBJS))
    assert echo2.control.seq == 1


def test_write_g80v1_clear_restart() -> None:
    from gridresponder.cyber.dnp3.objects import ObjectBlock, ObjectHeader

    blk = ObjectBlock(ObjectHeader(80, 1, 0x00, start=7, stop=7), (IinBit(7, False),))
    assert Apdu(AppControl(seq=0), FunctionCode.WRITE, (blk,)).encode() == h(
        "C0 02 50 01 00 07 07 00"
    )
    a = decode_apdu(h("C0 02 50 01 00 07 07 00"))
    assert a.function == FunctionCode.WRITE and a.objects[0].points == (IinBit(7, False),)


def test_unsolicited_null_response_and_confirm() -> None:
    a = decode_apdu(h("F0 82 80 00"))
    assert a.control == AppControl(True, True, True, True, 0)
    confirm = Apdu(AppControl(True, True, False, True, a.control.seq), FunctionCode.CONFIRM)
    assert confirm.encode() == h("D0 00")
