"""Hypothesis robustness: bad frames → typed decode errors and counters, bounded buffers."""

from __future__ import annotations

import asyncio

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gridresponder.cyber.dnp3 import (
    Dnp3DecodeError,
    LinkFrame,
    LinkStreamParser,
    decode_apdu,
    decode_frame,
    encode_frame,
)
from gridresponder.cyber.dnp3.link import MAX_FRAME_SIZE
from gridresponder.cyber.dnp3.transport import Reassembler
from gridresponder.cyber.live import LiveMaster, OutstationServer
from gridresponder.cyber.master import MasterSession
from gridresponder.cyber.outstation import Outstation
from gridresponder.cyber.points import WSCC9_DEMO_DEVICES, build_point_map

C = build_point_map(WSCC9_DEMO_DEVICES).outstations[2]
POLL = MasterSession(C).class0_poll().frames[0]
FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@FAST
@given(st.binary(max_size=400))
def test_random_bytes_decode_or_typed_error(data: bytes) -> None:
    for fn in (decode_frame, decode_apdu):
        try:
            fn(data)
        except Dnp3DecodeError:
            pass


@FAST
@given(st.integers(0, len(POLL) - 1), st.integers(1, 255))
def test_corrupted_poll_is_bad_crc_or_start(pos: int, flip: int) -> None:
    bad = bytearray(POLL)
    bad[pos] ^= flip
    try:
        decode_frame(bytes(bad))
    except Dnp3DecodeError:
        return
    raise AssertionError("a corrupted frame decoded")


@FAST
@given(st.integers(0, len(POLL) - 1))
def test_truncated_frames(n: int) -> None:
    try:
        decode_frame(POLL[:n])
    except Dnp3DecodeError:
        return
    raise AssertionError("truncated frame decoded")


@FAST
@given(st.lists(st.binary(max_size=600), max_size=20))
def test_stream_parser_bounded_and_resyncs(chunks: list[bytes]) -> None:
    p = LinkStreamParser()
    for c in chunks:
        p.feed(c)
        assert p.buffered <= p.max_buffer
    out = p.feed(POLL)
    assert any(isinstance(x, LinkFrame) for x in out) or p.buffered > 0


@FAST
@given(st.lists(st.binary(min_size=1, max_size=260), max_size=10))
def test_reassembler_bounded(segments: list[bytes]) -> None:
    r = Reassembler(max_apdu=600)
    for s in segments:
        try:
            out = r.push(s)
        except Dnp3DecodeError:
            continue
        assert out is None or len(out) <= 600


@FAST
@given(st.lists(st.binary(max_size=300), min_size=1, max_size=8))
def test_outstation_survives_garbage_and_serves_other_master(junk: list[bytes]) -> None:
    o = Outstation(C)
    errors_before = o.stats.total_decode_errors
    for j in junk:
        o.handle_bytes(j, 0.0, peer="evil")
        o.handle_bytes(b"\x05\x64" + j, 0.0, peer="evil")
        # user data with a valid link layer but random transport/application content
        o.handle_bytes(encode_frame(0xC4, C.address, 7, j[:250]), 0.0, peer="evil")
    assert o.stats.total_decode_errors >= errors_before
    good = o.handle_bytes(POLL, 0.0, peer="master")
    m = MasterSession(C)
    resp = [m.feed_frame(decode_frame(f)) for f in good]
    assert any(a is not None and a.is_response for a in resp)


def test_oversized_and_bad_length_frames_counted() -> None:
    o = Outstation(C)
    huge = b"\x05\x64\xff\xc4" + bytes(2000)
    o.handle_bytes(huge, 0.0, peer="x")
    short = encode_frame(0xC4, C.address, 1)[:9]
    o.handle_bytes(short, 0.0, peer="y")
    assert o.stats.total_decode_errors >= 1
    p = LinkStreamParser()
    p.feed(bytes(10 * MAX_FRAME_SIZE))
    assert p.buffered <= 1


def test_live_outstation_survives_random_frames_from_another_client() -> None:
    import random

    rnd = random.Random(1)

    async def main() -> None:
        o = Outstation(C)
        server = OutstationServer([o], port=0)
        await server.start()
        try:
            _, evil = await asyncio.open_connection("127.0.0.1", server.port)
            for _ in range(200):
                evil.write(rnd.randbytes(rnd.randint(1, 300)))
                evil.write(b"\x05\x64" + rnd.randbytes(rnd.randint(0, 40)))
            await evil.drain()
            m = LiveMaster(C, server.port)
            await m.connect(reset_link=True)
            for _ in range(5):
                _, res = await m.poll()
                assert not res.timed_out
            await m.close()
            evil.close()
            await asyncio.sleep(0.05)
            assert o.stats.total_decode_errors > 0
            assert any(a.gid == 145 for a in server.ids.drain())
        finally:
            await server.stop()

    asyncio.run(asyncio.wait_for(main(), 20))
