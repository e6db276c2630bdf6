"""SCI vision packets: CRC, codec round trips, streaming parser resync and exact statistics."""

from __future__ import annotations

import binascii
import random
import struct

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from lce_ctrl.protocols import vision_packet as vp
from lce_ctrl.protocols.errors import CrcError, EncodeError, FieldError, LengthError
from lce_ctrl.protocols.vision_packet import Obstacle, VisionFrame, VisionParser

coord = st.floats(-2000.0, 2000.0, width=32)
obstacle = st.builds(Obstacle, coord, coord, st.floats(0.0, 500.0, width=32, exclude_min=True))
frames = st.builds(
    VisionFrame,
    st.integers(0, 0xFFFF),
    st.integers(0, 0xFFFFFFFF),
    coord,
    coord,
    st.floats(-vp.PHI_LIMIT_RAD, vp.PHI_LIMIT_RAD, width=32),
    st.lists(obstacle, max_size=4).map(tuple),
)


def _frame(seq: int = 0, n: int = 2) -> VisionFrame:
    return VisionFrame(seq, 1000 * seq, 100.0 + seq, -50.0, 0.25, tuple(Obstacle(10.0 * k, 20.0, 30.0) for k in range(n)))


def _no_inner_sync(packet: bytes) -> bool:
    """True if the sync pair occurs only at offset 0 (keeps the exact-count tests exact)."""
    return packet.find(vp.SYNC, 1) < 0


def test_crc_known_vector() -> None:
    """CRC-16/CCITT-FALSE check value."""
    assert vp.crc16_ccitt_false(b"123456789") == 0x29B1


def test_golden_packet() -> None:
    """Byte layout for the C codec: sync, LEN, SEQ, T_US, pose, N_OBS, obstacles, CRC (all LE)."""
    pkt = vp.encode_vision(VisionFrame(0x0102, 0x03040506, 1.0, -2.0, 0.5, (Obstacle(3.0, 4.0, 5.0),)))
    body = (
        bytes([31]) + bytes.fromhex("0201 06050403") + struct.pack("<3f", 1.0, -2.0, 0.5) + b"\x01" + struct.pack("<3f", 3.0, 4.0, 5.0)
    )
    assert pkt == b"\xa5\x5a" + body + struct.pack("<H", vp.crc16_ccitt_false(body))
    assert len(pkt) == vp.packet_length(1) == 36


@given(frames)
def test_round_trip(frame: VisionFrame) -> None:
    """decode(encode(f)) == f for float32-representable in-range frames."""
    pkt = vp.encode_vision(frame)
    assert len(pkt) == vp.packet_length(len(frame.obstacles))
    assert vp.decode_vision(pkt) == frame
    parser = VisionParser()
    assert parser.feed(pkt) == [frame]


def test_decode_errors() -> None:
    """Each malformed packet raises the right exception, saying what was expected."""
    pkt = vp.encode_vision(_frame())
    with pytest.raises(CrcError):
        vp.decode_vision(pkt[:10] + bytes([pkt[10] ^ 1]) + pkt[11:])
    with pytest.raises(LengthError, match="LEN = 20"):
        vp.decode_vision(pkt[:2] + b"\x14" + pkt[3:])
    with pytest.raises(LengthError, match="implies"):
        vp.decode_vision(pkt[:-1])
    with pytest.raises(FieldError, match="at most 1"):
        vp.decode_vision(pkt, max_obstacles=1)


@pytest.mark.parametrize(
    "frame, msg",
    [
        (VisionFrame(0, 0, 2500.0, 0.0, 0.0), "x = 2500"),
        (VisionFrame(0, 0, 0.0, float("nan"), 0.0), "finite"),
        (VisionFrame(0, 0, 0.0, 0.0, 7.0), "phi"),
        (VisionFrame(0, 0, 0.0, 0.0, 0.0, (Obstacle(0.0, 0.0, 0.0),)), "radius"),
        (VisionFrame(0, 0, 0.0, 0.0, 0.0, (Obstacle(0.0, 0.0, 600.0),)), "radius"),
        (VisionFrame(70000, 0, 0.0, 0.0, 0.0), "seq"),
        (VisionFrame(0, 0, 0.0, 0.0, 0.0, (Obstacle(0.0, 0.0, 1.0),) * 20), "at most 19"),
    ],
)
def test_encode_errors(frame: VisionFrame, msg: str) -> None:
    """encode_vision refuses what the parser would reject."""
    with pytest.raises(EncodeError, match=msg):
        vp.encode_vision(frame)


@pytest.mark.parametrize(
    "frame",
    [
        VisionFrame(0, 0, 2500.0, 0.0, 0.0),
        VisionFrame(0, 0, 0.0, float("inf"), 0.0),
        VisionFrame(0, 0, 0.0, 0.0, float("nan")),
        VisionFrame(0, 0, 0.0, 0.0, 0.0, (Obstacle(0.0, 0.0, -1.0),)),
        VisionFrame(0, 0, 0.0, 0.0, 0.0, (Obstacle(0.0, 0.0, 1.0),) * 5),
    ],
)
def test_parser_out_of_range(frame: VisionFrame) -> None:
    """A CRC-valid packet with bad values is consumed whole and counted; the next one is kept."""
    bad = vp.encode_vision(frame, validate=False)
    good = vp.encode_vision(_frame(1))
    parser = VisionParser(max_obstacles=4)
    assert parser.feed(bad + good) == [vp.decode_vision(good)]
    assert parser.stats["out_of_range"] == 1
    assert parser.stats["garbage_bytes"] == len(bad)


def test_parser_nobs_inconsistent_with_len() -> None:
    """LEN says one obstacle, N_OBS says none, CRC valid: bad_length."""
    body = bytes([31]) + struct.pack("<HI3f", 0, 0, 0.0, 0.0, 0.0) + b"\x00" + struct.pack("<3f", 0.0, 0.0, 1.0)
    pkt = vp.SYNC + body + struct.pack("<H", vp.crc16_ccitt_false(body))
    parser = VisionParser()
    assert parser.feed(pkt) == []
    assert parser.stats["bad_length"] == 1 and parser.stats["garbage_bytes"] == len(pkt)


no_sync0 = st.binary(max_size=50).map(lambda b: bytes(x for x in b if x != 0xA5))


@given(st.lists(st.tuples(no_sync0, frames), max_size=5), st.integers(1, 80))
def test_parser_garbage_exact(parts: list[tuple[bytes, VisionFrame]], chunk: int) -> None:
    """Garbage between packets: all packets kept, garbage counted byte-exactly, any chunking."""
    stream = b"".join(g + vp.encode_vision(f) for g, f in parts)
    parser = VisionParser()
    got = []
    for i in range(0, len(stream), chunk):
        got += parser.feed(stream[i : i + chunk])
    assert got == [f for _, f in parts]
    assert parser.stats["garbage_bytes"] == sum(len(g) for g, _ in parts)
    assert parser.stats["frames_ok"] == len(parts)
    assert sum(parser.stats[k] for k in ("bad_length", "bad_crc", "out_of_range", "truncated")) == 0
    assert parser.pending == 0


@given(frames, frames, st.data())
def test_parser_truncated_then_good(first: VisionFrame, second: VisionFrame, data: st.DataObject) -> None:
    """A packet cut after k bytes is counted once (k >= 2) and never hides the next packet.

    Its verdict is what the bytes show when each arrives (the firmware's octet-by-octet view): mostly
    'bad_crc' (the next packet's bytes fill the cut one up to its length before the next is complete),
    'truncated' where the next packet is complete first, 'bad_length' where the next packet's sync
    octet is read as the cut one's LEN.

    Unless the next packet's first bytes are the cut-off tail: a packet whose CRC high byte is 0xA5
    (seq 605, t 252, pose (1085.6458740234375, -638.2640991210938, float32(-1.9)), no obstacles: CRC
    0xA545), cut after 23 bytes, is completed by the 0xA5 that begins the next packet: the stream
    holds the first packet whole (and the next one without its first byte), and the parser rightly
    returns the first (hypothesis found it: the test, not the parser, was wrong)."""
    a, b = vp.encode_vision(first), vp.encode_vision(second)
    assume(_no_inner_sync(a) and _no_inner_sync(b))
    k = data.draw(st.integers(1, len(a) - 1))
    assume(a[k:] != b[: len(a) - k])
    parser = VisionParser()
    assert parser.feed(a[:k] + b) == [second]
    assert parser.stats["garbage_bytes"] == k
    assert sum(parser.stats[r] for r in ("truncated", "bad_crc", "bad_length")) == (1 if k >= 2 else 0)


@given(st.lists(st.tuples(st.binary(max_size=12), frames), min_size=1, max_size=4),
       st.lists(st.integers(0, 255), max_size=8), st.data())
@settings(max_examples=150)
def test_parser_verdicts_do_not_depend_on_how_the_stream_is_cut(parts, flips, data: st.DataObject) -> None:
    """Packets, garbage and flipped bytes, fed whole, octet by octet, or in random reads: the same
    packets and the same statistics (the bench's monitor and the firmware read different chunks)."""
    stream = bytearray(b"".join(g + vp.encode_vision(f) for g, f in parts))
    for f in flips:
        pos = data.draw(st.integers(0, len(stream) - 1))
        stream[pos] ^= f
    stream = bytes(stream)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=10)))
    reads = [stream[i:j] for i, j in zip([0, *cuts], [*cuts, len(stream)])]
    whole, octets, chunked = VisionParser(), VisionParser(), VisionParser()
    got_whole = whole.feed(stream)
    got_octets = [f for i in range(len(stream)) for f in octets.feed(stream[i:i + 1])]
    got_chunked = [f for r in reads for f in chunked.feed(r)]
    assert got_whole == got_octets == got_chunked
    assert whole.stats == octets.stats == chunked.stats
    assert whole.pending == octets.pending == chunked.pending


@given(frames, frames, st.data())
@settings(max_examples=200)
def test_parser_corruption(first: VisionFrame, second: VisionFrame, data: st.DataObject) -> None:
    """A corrupted byte after the LEN field costs exactly that packet, counted as bad_crc."""
    a, b = vp.encode_vision(first), vp.encode_vision(second)
    pos = data.draw(st.integers(3, len(a) - 1))
    flip = data.draw(st.integers(1, 255))
    bad = a[:pos] + bytes([a[pos] ^ flip]) + a[pos + 1 :]
    assume(_no_inner_sync(bad) and _no_inner_sync(b))
    parser = VisionParser()
    assert parser.feed(bad + b) == [second]
    assert parser.stats["bad_crc"] == 1
    assert parser.stats["garbage_bytes"] == len(a)


def test_false_sync_does_not_delay_next_packet() -> None:
    """Garbage that looks like a header announcing the longest packet does not stall the parser."""
    good = vp.encode_vision(_frame(3))
    parser = VisionParser()
    false_header = b"\xa5\x5a" + bytes([19 + 12 * 19]) + b"\x00" * 5
    assert parser.feed(false_header + good) == [vp.decode_vision(good)]
    assert parser.stats["truncated"] == 1
    assert parser.stats["garbage_bytes"] == len(false_header)
    assert parser.pending == 0


def test_bad_len_and_byte_by_byte() -> None:
    """An impossible LEN is rejected at once; feeding one byte at a time gives the same result."""
    pkts = [vp.encode_vision(_frame(k, k % 5)) for k in range(6)]
    stream = b"\xa5\x5a\x14" + pkts[0] + b"\xa5" + pkts[1] + b"".join(pkts[2:])
    parser = VisionParser()
    got = []
    for byte in stream:
        got += parser.feed(bytes([byte]))
    assert [f.seq for f in got] == list(range(6))
    assert parser.stats["bad_length"] == 1
    assert parser.stats["garbage_bytes"] == 4
    assert parser.stats["seq_gaps"] == 0


def test_random_garbage_accounting() -> None:
    """Seeded arbitrary garbage (including sync pairs): no packet lost, every byte accounted for."""
    rng = random.Random(7)
    pkts = [vp.encode_vision(_frame(k, rng.randint(0, 4))) for k in range(300)]
    stream = bytearray()
    for p in pkts:
        g = bytearray(rng.randrange(256) for _ in range(rng.randint(0, 40)))
        if g and rng.random() < 0.3:
            g[rng.randrange(len(g))] = 0xA5
            g += b"\xa5\x5a" + bytes([rng.choice([19, 31, 43, 55, 67, 247])])
        if rng.random() < 0.2:
            g += p[: rng.randint(1, len(p) - 1)]  # a truncated copy
        stream += g + p
    parser = VisionParser()
    got = []
    pos = 0
    while pos < len(stream):
        n = rng.randint(1, 120)
        got += parser.feed(bytes(stream[pos : pos + n]))
        pos += n
    assert [f.seq for f in got] == list(range(300))
    assert parser.stats["frames_ok"] == 300
    assert parser.stats["garbage_bytes"] + sum(map(len, pkts)) + parser.pending == len(stream)
    assert parser.pending == 0


# -- review-proto: edges the tests above left open (mutation review) ----------------------------------


def _packet(body: bytes) -> bytes:
    """Sync + body + CRC-16/CCITT-FALSE from the standard library (binascii.crc_hqx, init 0xFFFF)."""
    return vp.SYNC + body + binascii.crc_hqx(body, 0xFFFF).to_bytes(2, "little")


#: a hand-built packet: SEQ 0xFFFF, T_US 0xFFFFFFFF, pose (-2000, 2000, -2*pi as float32), no obstacles
_EDGE = _packet(bytes([19]) + bytes.fromhex("FFFF FFFFFFFF 00 00 FA C4 00 00 FA 44 DB 0F C9 C0 00"))


def test_hand_built_packet_at_the_limits_decodes() -> None:
    """|x|, |y| = 2000 and |phi| = float32(2*pi) are inside the limits ('<='), at both signs."""
    assert binascii.crc_hqx(b"123456789", 0xFFFF) == 0x29B1  # the oracle is CCITT-FALSE
    assert vp.decode_vision(_EDGE) == VisionFrame(0xFFFF, 0xFFFFFFFF, -2000.0, 2000.0, -vp.PHI_LIMIT_RAD)
    assert vp.encode_vision(VisionFrame(0xFFFF, 0xFFFFFFFF, -2000.0, 2000.0, -vp.PHI_LIMIT_RAD)) == _EDGE


@pytest.mark.parametrize("packet", [b"", b"\xa5", b"\xa5\x5a", b"\xa5\x5a\x13", _EDGE[:-1][:23]])
def test_decode_a_packet_shorter_than_the_shortest_is_a_length_error(packet: bytes) -> None:
    with pytest.raises(LengthError, match=f"packet of {len(packet)} bytes .*expected >= 24 bytes starting a55a"):
        vp.decode_vision(packet)


@pytest.mark.parametrize("sync", [b"\x5a\xa5", b"\xa5\x00", b"\x00\x5a"])
def test_decode_a_packet_without_the_sync_pair_is_a_length_error(sync: bytes) -> None:
    """The CRC does not cover the sync bytes: a packet with a wrong pair must still be refused."""
    with pytest.raises(LengthError, match="starting a55a"):
        vp.decode_vision(sync + _EDGE[2:])


def test_decode_a_len_that_is_no_19_plus_12n_says_so() -> None:
    pkt = vp.encode_vision(_frame())  # LEN 43
    with pytest.raises(LengthError, match=r"LEN = 20, expected 19 \+ 12n with n = 0..19"):
        vp.decode_vision(pkt[:2] + b"\x14" + pkt[3:])
    with pytest.raises(LengthError, match=r"LEN = 7, expected 19 \+ 12n"):
        vp.decode_vision(pkt[:2] + b"\x07" + pkt[3:])


@pytest.mark.parametrize(
    "frame, msg",
    [
        (VisionFrame(0, 0, -2000.5, 0.0, 0.0), "x = -2000.5"),
        (VisionFrame(0, 0, 0.0, -2500.0, 0.0), "y = -2500"),
        (VisionFrame(0, 0, 0.0, 0.0, -6.3), "phi = -6.3"),
        (VisionFrame(0, 0, 0.0, 0.0, 0.0, (Obstacle(-2001.0, 0.0, 1.0),)), r"obstacle\[0\].x = -2001"),
        (VisionFrame(0, 0, 0.0, 0.0, 0.0, (Obstacle(0.0, 1.0, 1.0), Obstacle(0.0, -2001.0, 1.0))), r"obstacle\[1\].y"),
    ],
)
def test_negative_values_beyond_the_limits_are_refused(frame: VisionFrame, msg: str) -> None:
    """The limits are on |value|: encode refuses, and decode of the same packet sent anyway refuses."""
    with pytest.raises(EncodeError, match=msg):
        vp.encode_vision(frame)
    with pytest.raises(FieldError, match=msg):
        vp.decode_vision(vp.encode_vision(frame, validate=False))


@pytest.mark.parametrize(
    "frame, msg",
    [
        (VisionFrame(70000, 0, 0.0, 0.0, 0.0), "seq 70000, expected 0..65535"),
        (VisionFrame(-1, 0, 0.0, 0.0, 0.0), "seq -1, expected 0..65535"),
        (VisionFrame(0, 1 << 32, 0.0, 0.0, 0.0), r"timestamp_us 4294967296, expected 0..2\*\*32-1"),
        (VisionFrame(0, -1, 0.0, 0.0, 0.0), r"timestamp_us -1, expected 0..2\*\*32-1"),
        (VisionFrame(0, 0, 0.0, 0.0, 0.0, (Obstacle(0.0, 0.0, 1.0),) * 20), "the LEN byte allows at most 19"),
    ],
)
def test_wire_limits_hold_without_validation(frame: VisionFrame, msg: str) -> None:
    """validate=False skips only the range checks: what the wire cannot carry is named as such."""
    with pytest.raises(EncodeError, match=msg):
        vp.encode_vision(frame, validate=False)


def test_parser_seq_wraps_without_a_gap() -> None:
    """SEQ 65535 -> 0 is the next packet; 0 -> 2 is one gap."""
    parser = VisionParser()
    got = parser.feed(b"".join(vp.encode_vision(VisionFrame(s, 0, 0.0, 0.0, 0.0)) for s in (65534, 65535, 0, 2)))
    assert [f.seq for f in got] == [65534, 65535, 0, 2]
    assert parser.stats["seq_gaps"] == 1


def test_parser_a_packet_cut_after_its_sync_pair_costs_one_candidate() -> None:
    """Cut after 2 bytes, the 'LEN' byte is the next packet's 0xA5: when it arrives nothing shows the
    cut (the next packet is not there yet), so it is one bad_length candidate, as in the firmware,
    and the next packet is found."""
    good = vp.encode_vision(_frame(1))
    parser = VisionParser()
    assert parser.feed(vp.SYNC + good) == [vp.decode_vision(good)]
    assert (parser.stats["truncated"], parser.stats["bad_length"], parser.stats["garbage_bytes"]) == (0, 1, 2)


@pytest.mark.parametrize("n", [-1, 20])
def test_parser_max_obstacles_is_within_what_the_wire_carries(n: int) -> None:
    with pytest.raises(ValueError, match="expected 0..19"):
        VisionParser(max_obstacles=n)
    assert VisionParser(max_obstacles=19).max_obstacles == 19


@pytest.mark.parametrize("frame, msg", [(VisionFrame(0, 0, 0.0, float("-inf"), 0.0), "y is -inf"),
                                        (VisionFrame(0, 0, 0.0, 0.0, 0.0, (Obstacle(0.0, 0.0, float("inf")),)),
                                         r"obstacle\[0\].radius is inf")])
def test_infinities_are_named_as_not_finite(frame: VisionFrame, msg: str) -> None:
    with pytest.raises(EncodeError, match=f"{msg}, expected a finite number"):
        vp.encode_vision(frame)
    with pytest.raises(FieldError, match=f"{msg}, expected a finite number"):
        vp.decode_vision(vp.encode_vision(frame, validate=False))


def test_parser_a_cut_packet_completed_by_the_next_packets_first_byte_is_whole() -> None:
    """A packet whose last byte (its CRC high byte) is 0xA5, cut before it and followed by a packet
    (which starts with 0xA5), is whole again: it is returned; the next packet, its sync byte taken,
    is the one cut off (its other bytes are garbage, no candidate: they start 0x5A)."""
    first = VisionFrame(605, 252, 1085.6458740234375, -638.2640991210938, struct.unpack("<f", struct.pack("<f", -1.9))[0])
    a, b = vp.encode_vision(first), vp.encode_vision(_frame(1))
    assert a[-1] == 0xA5 and b[0] == 0xA5
    parser = VisionParser()
    assert parser.feed(a[:-1] + b) == [first]
    assert parser.stats["garbage_bytes"] == len(b) - 1 and parser.stats["truncated"] == 0


def test_parser_applies_its_own_limits_not_the_defaults() -> None:
    """The harness builds VisionParser(max_obstacles=cfg.max_obstacles): a parser's limits are its own.
    6 obstacles pass a parser for 6 (the default 4 would refuse them); x = 1500 mm, radius 200 mm and
    phi = 2 rad (each within the defaults) are out of range for a parser with limits 1000 mm, 100 mm
    and 1 rad; each such packet is consumed whole and counted, the good one after it is kept."""
    six = VisionFrame(1, 0, 0.0, 0.0, 0.0, tuple(Obstacle(10.0 * k, 0.0, 5.0) for k in range(6)))
    parser = VisionParser(max_obstacles=6)
    assert parser.feed(vp.encode_vision(six)) == [six]
    good = vp.encode_vision(VisionFrame(9, 0, 999.0, -999.0, 0.5, (Obstacle(0.0, 0.0, 100.0),)))
    for bad in (VisionFrame(0, 0, 1500.0, 0.0, 0.0), VisionFrame(0, 0, 0.0, 0.0, 0.0, (Obstacle(0.0, 0.0, 200.0),)),
                VisionFrame(0, 0, 0.0, 0.0, 2.0)):
        pkt = vp.encode_vision(bad)
        parser = VisionParser(coord_limit_mm=1000.0, radius_max_mm=100.0, phi_limit_rad=1.0)
        assert parser.feed(pkt + good) == [vp.decode_vision(good)]
        assert parser.stats["out_of_range"] == 1 and parser.stats["garbage_bytes"] == len(pkt)


def test_parser_reset_forgets_the_last_seq() -> None:
    """After reset() a new stream starts afresh: seq 9 after seq 5 and a reset is no seq gap."""
    parser = VisionParser()
    assert len(parser.feed(vp.encode_vision(VisionFrame(5, 0, 0.0, 0.0, 0.0)))) == 1
    parser.reset()
    assert len(parser.feed(vp.encode_vision(VisionFrame(9, 0, 0.0, 0.0, 0.0)))) == 1
    assert parser.stats["seq_gaps"] == 0 and parser.stats["frames_ok"] == 1
