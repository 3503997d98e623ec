"""The fast path's building blocks against the codec: CRCs, frames, IDS verdicts, draws."""

from __future__ import annotations

import numpy as np
import pytest

from gridresponder.cyber.dnp3.crc import (
    block_crc_bytes,
    block_crc_memo,
    crc16_dnp,
    crc_bytes,
    strip_block_crcs,
    with_block_crcs,
)
from gridresponder.cyber.dnp3.errors import Dnp3DecodeError
from gridresponder.cyber.dnp3.fastlink import FrameHeaders, parse_frame
from gridresponder.cyber.dnp3.link import decode_frame, encode_frame
from gridresponder.cyber.ids import Ids
from gridresponder.cyber.master import MasterSession
from gridresponder.cyber.master_fast import FastMasterSession
from gridresponder.cyber.netsim import SimNetwork, _Rand, build_topology
from gridresponder.cyber.outstation import Outstation
from gridresponder.cyber.outstation_fast import FastOutstation
from gridresponder.cyber.points import WSCC9_DEMO_DEVICES, build_point_map


def h(s: str) -> bytes:
    return bytes.fromhex(s.replace("|", " "))


#: Frames of DNP3.md §A.6 (opendnp3 TestLinkFrame.cpp, and our topology: master 1, station 10).
VECTORS = [
    "05 64 05 C0 01 00 00 04 E9 21",
    "05 64 05 49 01 00 00 04 D2 36",
    "05 64 14 F3 01 00 00 04 0A 3B | C0 C3 01 3C 02 06 3C 03 06 3C 04 06 3C 01 06 | 9A 12",
    "05 64 53 73 00 04 01 00 03 FC C1 E3 81 96 00 02 01 28 01 00 00 00 01 02 01 28 05 24 01 00 "
    "01 00 01 02 01 28 01 00 02 00 01 02 01 28 B4 77 01 00 03 00 01 20 02 28 01 00 00 00 01 00 "
    "00 20 A5 25 02 28 01 00 01 00 01 00 00 01 01 01 00 00 03 00 2F AC 00 1E 02 01 00 00 01 00 "
    "01 00 00 01 00 00 16 ED",
    "05 64 0B C4 0A 00 01 00 AC D1  C0 C0 01 3C 01 06  FF 50",
    "05 64 14 C4 0A 00 01 00 8F ED  C0 C0 01 3C 02 06 3C 03 06 3C 04 06 3C 01 06  8A 51",
    "05 64 1A 44 01 00 0A 00 AF 5D  C0 C0 81 00 00 1E 05 00 00 00 01 33 33 BF 42 01  12 23  "
    "02 00 00 00 81  11 29",
    "05 64 1A C4 0A 00 01 00 8A 1C  C1 C1 05 0C 01 28 01 00 00 00 03 01 00 00 00 00  3B 17  "
    "00 00 00 00 00  FF FF",
    "05 64 12 C4 0A 00 01 00 56 86  C2 C0 05 29 02 28 01 00 01 00 64 00 00  A0 DD",
    "05 64 05 C9 0A 00 01 00 FE DA",
    "05 64 05 0B 01 00 0A 00 6D ED",
]


# ---- CRC ------------------------------------------------------------------------------------


def test_memoised_block_crc_is_the_crc_on_random_blocks() -> None:
    rng = np.random.default_rng(0)
    for n in [*range(17), *rng.integers(1, 17, 300)]:
        block = rng.integers(0, 256, int(n), dtype=np.uint8).tobytes()
        want = crc_bytes(block)
        assert block_crc_bytes(block) == want
        assert block_crc_memo(block) == want
        assert block_crc_memo(block) == want  # the memo's hit
        c = crc16_dnp(block)
        assert want == bytes((c & 0xFF, c >> 8))


def test_crc_catalogue_check_value_and_lone_zero() -> None:
    assert block_crc_memo(b"123456789") == bytes((0x82, 0xEA))
    assert block_crc_memo(b"\x00") == b"\xff\xff"


@pytest.mark.parametrize("wire", VECTORS)
def test_bulk_block_crcs_reproduce_the_vectors(wire: str) -> None:
    frame = h(wire)
    ud = decode_frame(frame).user_data
    assert frame[:8] + crc_bytes(frame[:8]) == frame[:10]
    assert with_block_crcs(ud) == frame[10:]
    assert strip_block_crcs(frame, len(ud), 10) == ud
    assert FrameHeaders(frame[3], *_addresses(frame)).frame(ud) == frame
    assert parse_frame(frame) == (frame[3], *_addresses(frame), ud)


def _addresses(frame: bytes) -> tuple[int, int]:
    return frame[4] | (frame[5] << 8), frame[6] | (frame[7] << 8)


def test_bulk_block_crcs_match_encode_frame_on_random_user_data() -> None:
    rng = np.random.default_rng(1)
    heads = FrameHeaders(0xC4, 10, 1)
    for n in [*range(0, 251), *rng.integers(0, 251, 200)]:
        ud = rng.integers(0, 256, int(n), dtype=np.uint8).tobytes()
        frame = encode_frame(0xC4, 10, 1, ud)
        assert with_block_crcs(ud) == frame[10:]
        assert heads.frame(ud) == frame
        assert heads.frame(ud) == frame  # memo hit
        assert strip_block_crcs(frame, n, 10) == ud
        assert parse_frame(frame) == (0xC4, 10, 1, ud)


def test_parse_frame_accepts_exactly_what_decode_frame_accepts() -> None:
    rng = np.random.default_rng(2)
    base = [h(v) for v in VECTORS] + [encode_frame(0x44, 1, 10, bytes(range(40)))]
    for frame in base:
        for _ in range(120):
            b = bytearray(frame)
            kind = rng.integers(0, 4)
            if kind == 0:  # flip one bit
                i = int(rng.integers(0, len(b)))
                b[i] ^= 1 << int(rng.integers(0, 8))
            elif kind == 1:  # truncate
                del b[int(rng.integers(0, len(b))) :]
            elif kind == 2:  # trailing octet
                b.append(int(rng.integers(0, 256)))
            bad = bytes(b)
            try:
                lf = decode_frame(bad)
                want = (lf.control, lf.destination, lf.source, lf.user_data)
            except Dnp3DecodeError:
                want = None
            assert parse_frame(bad) == want


# ---- IDS ------------------------------------------------------------------------------------


def test_ids_verdict_memo_of_heads_raises_the_same_alerts() -> None:
    """Frames a clean frame shares its first 13 octets with pass only if their CRCs check."""
    rng = np.random.default_rng(3)
    frames = []
    for k in range(400):
        fc = int(rng.choice([0x01, 0x05, 0x05, 0x15, 0x82, 0x0D, 0x22, 0x81]))
        src = int(rng.choice([1, 1, 1, 66]))
        body = rng.integers(0, 256, int(rng.integers(0, 40)), dtype=np.uint8).tobytes()
        ud = bytes((0xC0 | (k & 0x3F), 0xC0 | (k & 0x0F), fc)) + body
        frame = bytearray(encode_frame(int(rng.choice([0xC4, 0x44, 0xC3, 0x4E])), 10, src, ud))
        if rng.random() < 0.2:  # a corrupted data block or header
            frame[int(rng.integers(0, len(frame)))] ^= 0x10
        frames.append(bytes(frame))
    frames += frames[::-1]  # repeats: the memo's hits
    plain, fast = Ids(), Ids(clean_heads=set())
    for t, f in enumerate(frames):
        plain.inspect_frame(float(t), "a:1", "b:2", f)
        fast.inspect_frame(float(t), "a:1", "b:2", f)
    assert fast.drain() == plain.drain()
    assert fast.counts == plain.counts and sum(plain.counts.values()) > 50


# ---- the network's draws --------------------------------------------------------------------


class _EagerRand:
    """The draws as the network made them before: whole blocks turned into floats at once."""

    def __init__(self, rng: np.random.Generator, n: int) -> None:
        self.rng, self.n = rng, n
        self.u, self.z = rng.random(n).tolist(), rng.standard_normal(n).tolist()
        self.i = self.j = 0

    def uniform(self) -> float:
        if self.i >= self.n:
            self.u, self.i = self.rng.random(self.n).tolist(), 0
        self.i += 1
        return self.u[self.i - 1]

    def normal(self) -> float:
        if self.j >= self.n:
            self.z, self.j = self.rng.standard_normal(self.n).tolist(), 0
        self.j += 1
        return self.z[self.j - 1]


@pytest.mark.parametrize("n", [4096, 1000, 300])
def test_chunked_draws_are_the_eager_draws(n: int) -> None:
    a, b = _Rand(np.random.default_rng(9), n), _EagerRand(np.random.default_rng(9), n)
    pattern = np.random.default_rng(10).integers(0, 3, 12_000)
    for p in pattern:
        if p == 0:
            assert a.uniform() == b.uniform()
        elif p == 1:
            assert a.normal() == b.normal()
        else:  # the caller's generator is shared: its own draws interleave
            assert a._rng.random() == b.rng.random()


def test_send_simple_is_send_on_over_simple_paths() -> None:
    pmap = build_point_map(WSCC9_DEMO_DEVICES)
    topo = build_topology(pmap)
    nets = [SimNetwork(topo, np.random.default_rng(4)) for _ in range(2)]
    rtus = [topo.rtu_of[om.name] for om in pmap.outstations]
    t = 0.0
    for k in range(3000):
        rtu = rtus[k % len(rtus)]
        size, up = 10 + k % 60, k % 2 == 0
        paths = [n.route(topo.master, rtu) if up else n.route(rtu, topo.master) for n in nets]
        assert paths[0].simple
        t += 0.0005 * (k % 7)
        assert nets[0].send_on(paths[0], size, t) == nets[1].send_simple(paths[1], size, t)
    assert (nets[0].frames_sent, nets[0].octets_sent) == (nets[1].frames_sent, nets[1].octets_sent)


# ---- master and outstation ------------------------------------------------------------------


def test_templated_requests_are_the_codec_requests() -> None:
    """Same SEQs, same octets: polls, start-up requests and DIRECT_OPERATEs of any device set."""
    rng = np.random.default_rng(5)
    for om in build_point_map(WSCC9_DEMO_DEVICES).outstations:
        codec, fast = MasterSession(om), FastMasterSession(om)
        names = [d.name for d in om.devices]
        for k in range(300):
            kind = k % 5
            if kind == 0:
                assert fast.poll_frame()[0] == codec.class0_poll().frames[0]
            elif kind == 1:
                assert fast.fixed_frame("integrity")[0] == codec.integrity_poll().frames[0]
            elif kind == 2:
                assert fast.fixed_frame("clear_restart")[0] == codec.clear_restart().frames[0]
            else:
                pick = list(rng.permutation(names)[: int(rng.integers(1, len(names) + 1))])
                values = [
                    float(rng.choice([0.0, 1.0, 0.49, 0.5, -2.0, rng.normal()])) for _ in pick
                ]
                req = codec.direct_operate_commands(dict(zip(pick, values, strict=True)))
                got = fast.direct_operate_frame(tuple(pick), values)
                assert got == (req.frames[0], req.seq, req.body)


def test_fast_outstation_answers_as_the_codec_or_declines() -> None:
    """Requests, malformed frames and others: same response octets and state, or None."""
    rng = np.random.default_rng(6)
    om = build_point_map(WSCC9_DEMO_DEVICES).outstations[-1]  # C: OLTC, battery, 2 capacitors
    master = MasterSession(om)
    codec, fast = Outstation(om), FastOutstation(om)
    declined = taken = 0
    for k in range(600):
        r = k % 6
        if r == 0:
            frame = master.class0_poll().frames[0]
        elif r == 1:
            frame = master.integrity_poll().frames[0]
        elif r == 2:
            frame = master.clear_restart().frames[0]
        elif r == 3:
            cmds = {"Battery 1": float(rng.normal()), "Capacitor 1": float(k % 2)}
            frame = master.direct_operate_commands(cmds).frames[0]
        elif r == 4:
            frame = master.disable_unsolicited().frames[0]
        else:
            b = bytearray(master.direct_operate_commands({"OLTC 3-6": 2.0}).frames[0])
            b[int(rng.integers(0, len(b)))] ^= 0x04
            frame = bytes(b)
        truth = {"OLTC 3-6": {"tap_pos": float(k % 5), "p_mw": float(rng.normal())}}
        codec.update_many(truth)
        fast.update_many(truth)
        got = fast.respond_fast(frame, float(k))
        if got is None:
            declined += 1
            got = fast.respond(frame, float(k))
        else:
            taken += 1
        assert got == codec.respond(frame, float(k))
        assert fast.stats == codec.stats and fast.commands == codec.commands
        assert fast.values() == codec.values() and fast.restart == codec.restart
    assert taken > 300 and declined > 150
