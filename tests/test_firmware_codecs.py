"""Firmware C codecs vs the Python codecs (hypothesis), both directions, all three protocols."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lce_ctrl.protocols.can_feedback import FeedbackAssembler, decode_frame, encode_joint_state
from lce_ctrl.protocols.modbus_rtu import (crc16_modbus, decode_command, decode_response, encode_command,
                                          encode_response)
from lce_ctrl.protocols.errors import CrcError, EncodeError, FieldError, LengthError
from lce_ctrl.protocols.vision_packet import Obstacle, VisionFrame, VisionParser, encode_vision

SETTINGS = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
f32 = st.floats(width=32, allow_nan=False, allow_infinity=False)
f32_any = st.floats(width=32)


@pytest.fixture(scope="module")
def fw():
    from lce_ctrl.firmware import FirmwareLib

    return FirmwareLib()


def bits(x) -> int:
    return struct.unpack("<I", struct.pack("<f", float(x)))[0]


# -- CAN -----------------------------------------------------------------------------
def test_can_golden_vector(fw):
    assert fw.can_encode(0, 1_500_000, -250, 0x05, 7) == (0x101, bytes.fromhex("60E3160006FF0507"))
    kind, s = fw.can_decode(0x101, bytes.fromhex("60E3160006FF0507"))
    assert kind == "ok" and s["position"] == np.float32(1.5) and s["status"] == 5 and s["counter"] == 7


@SETTINGS
@given(joint=st.integers(0, 7), pos=st.floats(-2147.0, 2147.0), vel=st.floats(-32.7, 32.7),
       status=st.integers(0, 7), counter=st.integers(0, 15))
def test_can_python_encoded_decodes_identically_in_c(fw, joint, pos, vel, status, counter):
    fid, data = encode_joint_state(joint, pos, vel, status, counter)
    py = decode_frame(fid, data)
    kind, c = fw.can_decode(fid, data)
    assert kind == "ok"
    assert (c["joint"], c["position_raw"], c["velocity_raw"], c["status"], c["counter"]) == \
        (py.joint, py.position_raw, py.velocity_raw, int(py.status), py.counter)
    # what the harness feeds the core: float32 of cantools' double scaling
    if abs(py.position_raw) < 2**24:
        assert bits(c["position"]) == bits(np.float32(py.position))
    assert bits(c["velocity"]) == bits(np.float32(py.velocity))


@SETTINGS
@given(joint=st.integers(0, 7), praw=st.integers(-2**31, 2**31 - 1), vraw=st.integers(-2**15, 2**15 - 1),
       status=st.integers(0, 7), counter=st.integers(0, 15))
def test_can_c_encoded_decodes_identically_in_python(fw, joint, praw, vraw, status, counter):
    fid, data = fw.can_encode(joint, praw, vraw, status, counter)
    py = decode_frame(fid, data)
    assert (py.joint, py.position_raw, py.velocity_raw, int(py.status), py.counter) == \
        (joint, praw, vraw, status, counter)


@SETTINGS
@given(joint=st.integers(0, 7), data=st.binary(min_size=8, max_size=8))
def test_can_reserved_bits_are_ignored_like_python(fw, joint, data):
    """Any 8 data octets, the reserved bits too (byte 6 bits 3..7, byte 7 bits 4..7: "sent as 0,
    ignored on receive", joint_feedback.dbc): the fields cantools decodes."""
    py = decode_frame(0x101 + joint, data)
    kind, c = fw.can_decode(0x101 + joint, data)
    assert kind == "ok"
    assert (c["joint"], c["position_raw"], c["velocity_raw"], c["status"], c["counter"]) == \
        (py.joint, py.position_raw, py.velocity_raw, int(py.status), py.counter)


def test_can_positions_below_2_24_are_the_harness_float32(fw):
    """|raw| < 2^24 (|theta| < 16.7 rad, every joint angle), where (float)raw is exact: the position
    is float32 of cantools' raw * 1e-6, as the division (float)raw / 1.0e6f gives it (the
    multiplication by 1.0e-6f differs by one ULP for about 3 % of them, e.g. raw = -16753459;
    the random test above draws |raw| < 2^24 rarely)."""
    raws = list(range(-2**24 + 1, 2**24, 7919)) + [-16753459, -1, 0, 1, 2**24 - 1]
    differ = 0
    for raw in raws:
        data = struct.pack("<ihBB", raw, 0, 1, 0)
        kind, c = fw.can_decode(0x101, data)
        ref = np.float32(decode_frame(0x101, data).position)
        assert kind == "ok" and bits(c["position"]) == bits(ref), raw
        differ += int(np.float32(np.float32(raw) * np.float32(1.0e-6)) != ref)
    assert differ > 100  # the set does tell the two apart

frames = st.lists(st.tuples(st.sampled_from([0x100, 0x101, 0x102, 0x103, 0x107, 0x108, 0x109, 0x200]),
                            st.integers(0, 15), st.sampled_from([8, 8, 8, 8, 7, 0]),
                            st.booleans()), max_size=60)


@SETTINGS
@given(seq=frames)
def test_can_assembler_statistics_match_python(fw, seq):
    fw.asm_reset(3)
    asm = FeedbackAssembler(3)
    for fid, counter, dlc, snap in seq:
        data = bytes([1, 2, 3, 4, 5, 6, 1, counter])[:dlc]
        assert fw.asm_feed(fid, data) == (asm.feed(fid, data) is not None)
        if snap:
            v = asm.snapshot()
            ok, fresh, pos = fw.asm_snapshot(3)
            assert ok == (v is not None)
            if v is not None:
                assert fresh == list(v.fresh)
    assert fw.asm_stats() == asm.stats


# -- Modbus ------------------------------------------------------------------------------
@SETTINGS
@given(n=st.integers(1, 8), data=st.data(), seq=st.integers(0, 0xFFFF), slave=st.integers(0, 247))
def test_modbus_frames_are_byte_identical(fw, n, data, seq, slave):
    th = data.draw(st.lists(f32, min_size=n, max_size=n))
    dth = data.draw(st.lists(f32, min_size=n, max_size=n))
    py = encode_command(th, dth, seq, slave)
    assert fw.mb_encode(th, dth, seq, slave) == py
    kind, c = fw.mb_decode(py)
    cmd = decode_command(py)
    assert kind == "ok" and (c["slave"], c["seq"]) == (cmd.slave, cmd.seq)
    assert [bits(v) for v in c["theta_d"]] == [bits(v) for v in cmd.theta_d]
    assert [bits(v) for v in c["theta_dot_d"]] == [bits(v) for v in cmd.theta_dot_d]


def test_modbus_golden_and_non_finite(fw):
    assert fw.mb_encode([1.0], [-2.0], 0x1234).hex().startswith("0110000000060c123400013f800000c0000000")
    assert fw.mb_encode([float("nan")], [0.0], 0) is None


@SETTINGS
@given(address=st.integers(0, 0xFFFF), count=st.one_of(st.integers(0, 130), st.integers(0, 0xFFFF)),
       slave=st.one_of(st.integers(0, 255), st.integers(0, 0xFFFF)))
def test_modbus_response_encode_is_byte_identical(fw, address, count, slave):
    c = fw.mb_encode_response(address, count, slave)
    try:
        py = encode_response(address, count, slave)
    except EncodeError:
        assert c is None  # slave outside 1..247 or count outside 1..123: refused by both
        return
    assert c == py and len(c) == 8
    r = decode_response(c)
    assert (r.slave, r.address, r.count) == (slave, address, count)
    assert fw.mb_decode_response(c) == ("ok", (slave, address, count, 0))


def test_modbus_response_golden(fw):
    # the echo of a 7-joint command (start 0x0000, 30 registers) and an edge case; CRC low byte first
    assert fw.mb_encode_response(0, 30, 1).hex() == "01100000001e4001" == encode_response(0, 30, 1).hex()
    assert fw.mb_encode_response(0x1234, 123, 247).hex() == "f7101234007bd00a"
    assert fw.mb_encode_response(0, 124, 1) is None and fw.mb_encode_response(0, 1, 0) is None


def _py_kind(frame: bytes) -> str:
    try:
        decode_command(frame)
        return "ok"
    except CrcError:
        return "crc"
    except LengthError:
        return "length"
    except FieldError:
        return "field"


@SETTINGS
@given(n=st.integers(1, 8), seq=st.integers(0, 0xFFFF), data=st.data())
def test_modbus_mutated_frames_get_the_same_verdict(fw, n, seq, data):
    th = data.draw(st.lists(f32_any, min_size=2 * n, max_size=2 * n))
    frame = bytearray(encode_command([0.0] * n, [0.0] * n, seq))
    for k, v in enumerate(th):  # any bit pattern, NaN/inf included, with a correct CRC
        frame[11 + 4 * k: 15 + 4 * k] = struct.pack(">f", v)
    for _ in range(data.draw(st.integers(0, 3))):
        i = data.draw(st.integers(0, len(frame) - 1))
        frame[i] = data.draw(st.integers(0, 255))
    body = bytes(frame[:-2])
    if data.draw(st.booleans()):
        frame = bytearray(_with_crc(body))
    frame = bytes(frame[: data.draw(st.integers(0, len(frame)))]) if data.draw(st.booleans()) else bytes(frame)
    kind, _ = fw.mb_decode(frame)
    assert kind == _py_kind(frame)


def _with_crc(body: bytes) -> bytes:
    """A Modbus RTU frame: ``body`` and its CRC-16/MODBUS, low octet first."""
    return bytes(body) + struct.pack("<H", crc16_modbus(bytes(body)))


@SETTINGS
@given(count=st.integers(0, 40), nbytes=st.one_of(st.none(), st.integers(0, 255)), nj=st.one_of(st.none(), st.integers(0, 12)),
       extra=st.sampled_from([0, 0, 0, -2, -1, 1, 2, 4]), start=st.sampled_from([0, 0, 0, 1, 0x100]),
       func=st.sampled_from([0x10, 0x10, 0x10, 0x03]), data=st.data())
def test_modbus_headers_with_a_valid_crc_get_the_same_verdict(fw, count, nbytes, nj, extra, start, func, data):
    """Frames built field by field, CRC always right: register counts that are not 2 + 4n, NJ = 0
    or NJ != n, byte counts and frame lengths that disagree (also frames longer than the byte
    count says): the verdict and the values of decode_command()."""
    nb = 2 * count if nbytes is None else nbytes
    n = max(0, (count - 2) // 4)
    regs = [data.draw(st.integers(0, 0xFFFF)), n if nj is None else nj]
    body = bytearray(struct.pack(">BBHHB", 1, func, start, count, nb & 0xFF))
    body += struct.pack(">HH", *regs)
    body += b"".join(struct.pack(">f", data.draw(f32)) for _ in range(max(0, (nb - 4) // 4)))
    body = body[: max(7, 7 + nb + extra)] + bytes(max(0, 7 + nb + extra - len(body)))
    frame = _with_crc(body)
    kind, c = fw.mb_decode(frame)
    assert kind == _py_kind(frame)
    if kind == "ok":
        cmd = decode_command(frame)
        assert (c["slave"], c["seq"], [bits(v) for v in c["theta_d"]]) == \
            (cmd.slave, cmd.seq, [bits(v) for v in cmd.theta_d])


# -- vision --------------------------------------------------------------------------------
coord = st.floats(-2000.0, 2000.0, width=32)
obstacle = st.builds(Obstacle, coord, coord, st.floats(0.0010000000474974513, 500.0, width=32))
vframe = st.builds(VisionFrame, st.integers(0, 0xFFFF), st.integers(0, 2**32 - 1), coord, coord,
                   st.floats(-6.2831854820251465, 6.2831854820251465, width=32), st.lists(obstacle, max_size=4).map(tuple))


def _same(c, f: VisionFrame) -> bool:
    return (c.seq, c.timestamp_us, bits(c.x), bits(c.y), bits(c.phi)) == \
        (f.seq, f.timestamp_us, bits(f.x), bits(f.y), bits(f.phi)) and \
        [tuple(bits(v) for v in o) for o in c.obstacles] == \
        [(bits(o.x), bits(o.y), bits(o.radius)) for o in f.obstacles]


@SETTINGS
@given(frame=vframe)
def test_vision_both_directions(fw, frame):
    pkt = encode_vision(frame)
    fw.vis_reset(4)
    got = fw.vis_feed(pkt)
    assert len(got) == 1 and _same(got[0], frame)
    c_pkt = fw.vis_encode(frame.seq, frame.timestamp_us, (frame.x, frame.y, frame.phi),
                          [(o.x, o.y, o.radius) for o in frame.obstacles])
    assert c_pkt == pkt


chunk = st.one_of(
    vframe.map(encode_vision),
    st.tuples(vframe, st.integers(0, 80), st.integers(0, 255)).map(
        lambda t: (lambda p: p[: t[1] % len(p)] + bytes([t[2]]) + p[t[1] % len(p) + 1:])(encode_vision(t[0]))),
    st.tuples(vframe, st.integers(1, 80)).map(lambda t: encode_vision(t[0])[: t[1]]),
    st.binary(max_size=40),
    st.lists(st.sampled_from([0xA5, 0x5A, 0x13, 0x1F, 0x2B, 0x00]), max_size=12).map(bytes),
    st.builds(VisionFrame, st.integers(0, 0xFFFF), st.integers(0, 2**32 - 1), f32_any, f32_any, f32_any,
              st.lists(st.builds(Obstacle, f32_any, f32_any, f32_any), max_size=6).map(tuple))
    .map(lambda f: encode_vision(f, validate=False)),
)


def _vision_like_python(fw, stream: bytes, max_obs: int) -> list:
    """The firmware parser's packets for ``stream``, asserted equal (and its counts) to the Python
    parser's fed byte by byte: the same decisions and counts."""
    fw.vis_reset(max_obs)
    got = fw.vis_feed(stream)
    py = VisionParser(max_obstacles=max_obs)
    ref = [f for b in stream for f in py.feed(bytes([b]))]
    assert len(got) == len(ref) and all(_same(c, f) for c, f in zip(got, ref))
    assert fw.vis_stats() == py.stats
    return got


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(parts=st.lists(chunk, max_size=8), max_obs=st.integers(0, 6))
def test_vision_streams_match_the_python_parser(fw, parts, max_obs):
    stream = b"".join(parts)
    got = _vision_like_python(fw, stream, max_obs)
    # in one chunk: the same packets
    p2 = VisionParser(max_obstacles=max_obs)
    ref2 = p2.feed(stream)
    assert len(got) == len(ref2) and all(_same(c, f) for c, f in zip(got, ref2))


def _f32_of(u: int) -> float:
    return struct.unpack("<f", struct.pack("<I", u))[0]


# values at the edges of the range checks: subnormals (the C28x's FPU32 treats them as zero),
# the limits themselves and the next float beyond them
_EDGES = {
    "radius": [1, 0x007FFFFF, 0x00800000, 0x80000001, 0x80000000, 0, 0x43FA0000, 0x43FA0001],
    "x": [1, 0x80000001, 0x44FA0000, 0x44FA0001, 0xC4FA0000, 0xC4FA0001],
    "phi": [0x80000001, 0x40C90FDB, 0x40C90FDC, 0xC0C90FDB, 0xC0C90FDC],
}


def _edge_packet(field: str, u: int) -> bytes:
    v = _f32_of(u)
    x, phi, r = (v if field == "x" else 100.0), (v if field == "phi" else 0.5), (v if field == "radius" else 30.0)
    return encode_vision(VisionFrame(1, 1000, x, -200.0, phi, (Obstacle(50.0, 60.0, r),)), validate=False)


def _c_verdicts(fw, packets: list[bytes]) -> list[tuple[int, int]]:
    out = []
    for pkt in packets:
        fw.vis_reset(4)
        got = fw.vis_feed(pkt)
        out.append((len(got), fw.vis_stats()["out_of_range"]))
    return out


def test_vision_range_checks_do_not_depend_on_subnormal_flushing(fw):
    """The C28x's FPU32 treats subnormal operands as zero: a float comparison r > 0.0f rejected
    a packet with a subnormal radius (1.4e-45 mm) that Python and IEEE hosts accept.  The checks
    compare bit patterns, so every FPU gives Python's verdict (emulated here with MXCSR DAZ/FTZ)."""
    packets = [_edge_packet(f, u) for f, us in _EDGES.items() for u in us]
    py = []
    for pkt in packets:
        p = VisionParser(max_obstacles=4)
        py.append((len(p.feed(pkt)), p.stats["out_of_range"]))
    assert py.count((1, 0)) == 11 and py.count((0, 1)) == len(packets) - 11  # both verdicts occur
    assert _c_verdicts(fw, packets) == py
    if not fw.flush_denormals(True):
        pytest.skip("this host cannot treat subnormals as zero (x86 SSE MXCSR only)")
    try:
        flushed = _c_verdicts(fw, packets)
    finally:
        fw.flush_denormals(False)
    assert flushed == py


flagged = st.lists(st.tuples(st.sampled_from([0x101, 0x102, 0x103, 0x104, 0x1ABCDEF, 0x7FF]), st.integers(0, 15),
                             st.sampled_from([8, 8, 8, 3]), st.sampled_from([0, 0, 0, 1, 2, 4, 3]), st.booleans()),
                   max_size=40)


@SETTINGS
@given(seq=flagged)
def test_can_assembler_bad_frames_match_python(fw, seq):
    """Extended, remote and error frames (fw_can.h FW_CAN_FLAG_*): the C assembler counts them
    as Python's feed_message does (bad_frame with a JointState id, ignored_id otherwise), and
    they never touch the joint data or the counters."""
    import can

    fw.asm_reset(3)
    asm = FeedbackAssembler(3)
    for fid, counter, dlc, flags, snap in seq:
        ext = bool(flags & 1) or fid > 0x7FF
        data = bytes([7, 0, 0, 0, 0, 0, 1, counter])[:dlc]
        msg = can.Message(arbitration_id=fid, data=b"" if flags & 2 else data, dlc=dlc, is_extended_id=ext,
                          is_remote_frame=bool(flags & 2), is_error_frame=bool(flags & 4))
        assert fw.asm_feed(fid, data, (1 if ext else 0) | (flags & 6)) == (asm.feed_message(msg) is not None)
        if snap:
            v = asm.snapshot()
            ok, fresh, _ = fw.asm_snapshot(3)
            assert ok == (v is not None) and (v is None or fresh == list(v.fresh))
    assert fw.asm_stats() == asm.stats


def _py_response(frame: bytes):
    from lce_ctrl.protocols.errors import ModbusExceptionResponse

    try:
        r = decode_response(frame)
        return "ok", (r.slave, r.address, r.count, 0)
    except ModbusExceptionResponse as exc:
        return "exception", (exc.slave, 0, 0, exc.code)
    except CrcError:
        return "crc", None
    except LengthError:
        return "length", None
    except FieldError:
        return "field", None


@SETTINGS
@given(kind=st.sampled_from(["echo", "exception", "bytes"]), slave=st.integers(1, 247), code=st.integers(1, 255),
       address=st.integers(0, 0xFFFF), count=st.integers(1, 123), junk=st.binary(max_size=10), data=st.data())
def test_modbus_response_decode_matches_python(fw, kind, slave, code, address, count, junk, data):
    """fw_mb_decode_response against decode_response: echo, exception (slave and code), and
    mutated, re-CRC'd or cut frames get the same verdict and fields."""
    from lce_ctrl.protocols.modbus_rtu import encode_exception

    frame = bytearray({"echo": lambda: encode_response(address, count, slave),
                       "exception": lambda: encode_exception(code, slave), "bytes": lambda: junk}[kind]())
    for _ in range(data.draw(st.integers(0, 2))):
        if frame:
            frame[data.draw(st.integers(0, len(frame) - 1))] = data.draw(st.integers(0, 255))
    if len(frame) >= 3 and data.draw(st.booleans()):
        frame[-2:] = struct.pack("<H", crc16_modbus(bytes(frame[:-2])))
    if data.draw(st.integers(0, 4)) == 0:
        frame = frame[: data.draw(st.integers(0, len(frame)))]
    c_kind, words = fw.mb_decode_response(bytes(frame))
    py_kind, fields = _py_response(bytes(frame))
    assert c_kind == py_kind
    if fields is not None:
        assert words == fields


def test_codec_encoders_refuse_what_python_refuses(fw):
    """Values the wire cannot carry: nothing encoded (C returns no frame, Python raises)."""
    inf, nan = float("inf"), float("nan")
    for th, dth, slave in (([0.0], [inf], 1), ([0.0], [nan], 1), ([-inf], [0.0], 1), ([0.0] * 9, [0.0] * 9, 1),
                           ([0.0], [0.0], 248)):
        with pytest.raises(EncodeError):
            encode_command(th, dth, 0, slave)
        assert fw.mb_encode(th, dth, 0, slave) is None
    assert fw.mb_encode([], [], 0) is None  # n = 0
    assert fw.can_encode(8, 0, 0, 1, 0) is None and fw.can_encode(0, 0, 0, 0x08, 0) is None
    with pytest.raises(EncodeError):
        encode_joint_state(8, 0.0, 0.0)
    with pytest.raises(EncodeError):
        encode_joint_state(0, 0.0, 0.0, 0x08)
    # the counter is taken modulo 16 by both
    assert fw.can_encode(0, 0, 0, 1, 23)[1] == encode_joint_state(0, 0.0, 0.0, 1, 23)[1]


vframe_long = st.builds(VisionFrame, st.integers(0, 0xFFFF), st.integers(0, 2**32 - 1), coord, coord,
                        st.floats(-6.2831854820251465, 6.2831854820251465, width=32),
                        st.lists(obstacle, min_size=5, max_size=19).map(tuple))
chunk_long = st.one_of(
    vframe_long.map(encode_vision),
    st.tuples(vframe_long, st.integers(0, 251), st.integers(0, 255)).map(
        lambda t: (lambda p: p[: t[1] % len(p)] + bytes([t[2]]) + p[t[1] % len(p) + 1:])(encode_vision(t[0]))),
    st.tuples(vframe_long, st.integers(1, 251)).map(lambda t: encode_vision(t[0])[: t[1]]),
    vframe.map(encode_vision),
    st.lists(st.sampled_from([0xA5, 0x5A, 0x13, 0xF7, 0xEB, 0x00]), max_size=12).map(bytes),
)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(parts=st.lists(chunk_long, min_size=1, max_size=6), max_obs=st.integers(0, 19))
def test_vision_long_packets_match_the_python_parser(fw, parts, max_obs):
    """Packets of 5..19 obstacles (up to 252 octets, the CRC spans up to 248 octets): the same
    packets and counts as the Python parser, for any max_obstacles (the other stream test stops
    at 6 obstacles: a parser that refused every packet over 96 octets passed it)."""
    _vision_like_python(fw, b"".join(parts), max_obs)


def test_vision_packets_of_every_length_are_accepted(fw):
    """0..19 obstacles, back to back and byte-aligned anywhere in the ring buffer: all accepted."""
    frames = [VisionFrame(k, 1000 * k, 10.0 * k, -5.0, 0.25, tuple(Obstacle(1.0 * j, 2.0, 3.0 + j) for j in range(k)))
              for k in range(20)]
    stream = b"\x00\x01\x02" + b"".join(encode_vision(f) for f in frames) * 2
    fw.vis_reset(19)
    got = fw.vis_feed(stream)
    assert [len(c.obstacles) for c in got] == list(range(20)) * 2
    assert all(_same(c, f) for c, f in zip(got, frames * 2))
    assert fw.vis_stats()["frames_ok"] == 40 and fw.vis_stats()["garbage_bytes"] == 3


def test_decoders_read_only_the_octet_of_each_word(fw, monkeypatch):
    """An octet is a uint16_t word read as word & 0xFF (fw_bytes.h; on the C28x the SCI receive
    buffer SCIRXBUF keeps its error flags in bits 14..15): words with bits above the octet set
    give every decoder the verdicts and values of the plain octets, which are Python's."""
    from lce_ctrl.firmware import binding
    from lce_ctrl.protocols.modbus_rtu import encode_exception

    cmd = encode_command([1.5, -2.25, 3.0e-3], [0.5, -7.0, 1.0e4], 0xBEEF, 17)
    bad_crc = cmd[:-1] + bytes([cmd[-1] ^ 0x40])
    frames = [cmd, bad_crc, encode_command([0.0], [-1.0], 1, 247)]
    responses = [encode_response(0x0102, 30, 9), encode_exception(4, 9), encode_response(0, 1, 1)[:-1] + b"\x00"]
    packets = [VisionFrame(7, 123456, 10.5, -20.25, 0.75, (Obstacle(1.0, 2.0, 30.0),)),
               VisionFrame(8, 143456, 11.5, -21.25, -0.5, ())]
    stream = b"\x13\xa5" + b"".join(encode_vision(f) for f in packets) + b"\xa5\x5a\x13\x00"

    def results():
        fw.vis_reset(4)
        got = fw.vis_feed(stream)
        vis = ([(c.seq, c.timestamp_us, bits(c.x), bits(c.y), bits(c.phi), c.obstacles) for c in got],
               fw.vis_stats())
        mb = []
        for f in frames:
            kind, c = fw.mb_decode(f)
            mb.append((kind, None if c is None else
                       (c["slave"], c["seq"], [bits(v) for v in c["theta_d"]], [bits(v) for v in c["theta_dot_d"]])))
        return vis, mb, [fw.mb_decode_response(r) for r in responses]

    plain = results()
    octets = binding._octets
    monkeypatch.setattr(binding, "_octets", lambda d: octets(d) | ((np.arange(len(d), dtype=np.uint16)
                                                                   * np.uint16(0x2B00) + np.uint16(0xC000)) & 0xFF00))
    assert int(binding._octets(b"\x00\x01")[1]) == 0xEB01  # the words do carry other bits
    assert results() == plain
    # and the plain results are the Python codecs'
    vis, mb, resp = plain
    assert [r[0] for r in vis[0]] == [7, 8] and vis[1] == _py_stats(stream)
    assert [k for k, _ in mb] == [_py_kind(f) for f in frames] == ["ok", "crc", "ok"]
    assert mb[0][1][:2] == (17, 0xBEEF) and mb[0][1][2] == [bits(v) for v in decode_command(cmd).theta_d]
    assert resp == [("ok", (9, 0x0102, 30, 0)), ("exception", (9, 0, 0, 4)), ("crc", (0, 0, 0, 0))]
    assert [_py_response(r)[0] for r in responses] == ["ok", "exception", "crc"]


def _py_stats(stream: bytes) -> dict:
    p = VisionParser(max_obstacles=4)
    p.feed(stream)
    return p.stats


def test_modbus_exception_function_in_frames_of_other_lengths(fw):
    """Function 0x90 with a valid CRC is an exception response only in a 5-octet frame; 4, 6, 7,
    8 and 9 octets are a length error, or a field error at the response's 8 (as decode_response)."""
    got, ref = [], []
    for n in (4, 5, 6, 7, 8, 9):
        body = bytes([3, 0x90] + [4 + k for k in range(n - 4)])
        frame = _with_crc(body)
        got.append(fw.mb_decode_response(frame)[0])
        ref.append(_py_response(frame)[0])
    assert got == ref == ["length", "exception", "length", "length", "field", "length"]


def test_modbus_command_without_joints_is_refused(fw):
    """count = 2 (SEQ and NJ only), NJ = 0, byte count and length consistent, CRC right: no joint,
    a field error for decode_command (1 <= n <= 8)."""
    body = struct.pack(">BBHHBHH", 1, 0x10, 0, 2, 4, 0x1234, 0)
    frame = _with_crc(body)
    assert fw.mb_decode(frame)[0] == _py_kind(frame) == "field"


def test_vision_candidate_ending_where_a_good_packet_starts_is_not_truncated(fw):
    """Behind a long candidate (LEN 247, cut short), a corrupted packet and a bad LEN that end
    right where a good packet starts: those are bad_crc and bad_length, not truncated (the good
    packet is not inside them: Python's _valid_after looks in [1, total) and [1, 3))."""
    good = encode_vision(VisionFrame(5, 1000, 1.0, 2.0, 0.5, ()))
    bad = bytearray(encode_vision(VisionFrame(9, 2000, 3.0, 4.0, 0.25, ())))
    bad[-1] ^= 0xFF
    cut = b"\xa5\x5a\xf7"
    for stream, reason in ((cut + bytes(bad) + good, "bad_crc"), (cut + b"\xa5\x5a\x00" + good, "bad_length")):
        got = _vision_like_python(fw, stream, 4)
        assert len(got) == 1 and got[0].seq == 5
        stats = fw.vis_stats()
        assert (stats["truncated"], stats[reason]) == (1, 1), (reason, stats)


def test_vision_n_obs_that_disagrees_with_len_is_bad_length(fw):
    """A CRC-valid packet whose N_OBS does not match its LEN is consumed whole as bad_length
    (decode_vision's check), not read with N_OBS obstacles."""
    from lce_ctrl.protocols.vision_packet import crc16_ccitt_false

    def with_nobs(frame: VisionFrame, n_obs: int) -> bytes:
        body = bytearray(encode_vision(frame)[2:-2])
        body[19] = n_obs
        return b"\xa5\x5a" + bytes(body) + struct.pack("<H", crc16_ccitt_false(bytes(body)))

    one = VisionFrame(1, 1000, 1.0, 2.0, 0.5, (Obstacle(10.0, 20.0, 30.0),))
    stream = with_nobs(VisionFrame(0, 0, 1.0, 2.0, 0.5, ()), 1) + with_nobs(one, 0) + encode_vision(one)
    got = _vision_like_python(fw, stream, 4)
    assert [c.seq for c in got] == [1] and fw.vis_stats()["bad_length"] == 2
    assert fw.vis_stats()["garbage_bytes"] == 24 + 36


def test_vision_truncation_verdicts_need_a_real_packet_inside(fw):
    """A candidate is truncated only by a complete CRC-valid *packet* inside it (Python's
    _classify: sync pair, LEN, CRC): not by a CRC-valid span without SYNC1 (the CRC does not cover
    the sync pair), but by a packet starting at a bad LEN byte (LEN = 0xA5) and by one ending at
    the last octet of a longer candidate whose CRC is then wrong."""
    good = encode_vision(VisionFrame(5, 1000, 1.0, 2.0, 0.5, ()))
    cut = b"\xa5\x5a\xf7"
    cases = [(cut + good[:1] + b"\x00" + good[2:], 0, 0),   # no SYNC1: the cut candidate waits
             (cut + b"\xa5\x5a" + good, 1, 2),               # A5 5A [A5 5A 13 ...]: both truncated
             (b"\xa5\x5a\x1f" + bytes(9) + good, 1, 1)]      # LEN 31 ends with the good packet
    for stream, n_ok, truncated in cases:
        got = _vision_like_python(fw, stream, 4)
        assert len(got) == n_ok and fw.vis_stats()["truncated"] == truncated
        assert fw.vis_stats()["bad_crc"] == fw.vis_stats()["bad_length"] == 0


def test_vision_rejected_packet_is_consumed_whole(fw):
    """A CRC-valid packet out of range is consumed whole (decode_vision's verdict on a genuine
    packet): the sync pattern A5 5A 13 inside its timestamp is not scanned as a candidate."""
    far = encode_vision(VisionFrame(1, 0x00135AA5, 5000.0, 2.0, 0.5, ()), validate=False)
    assert b"\xa5\x5a\x13" in far[3:]
    got = _vision_like_python(fw, far + encode_vision(VisionFrame(2, 20000, 1.0, 2.0, 0.5, ())), 4)
    assert [c.seq for c in got] == [2]
    assert (fw.vis_stats()["out_of_range"], fw.vis_stats()["bad_crc"], fw.vis_stats()["truncated"]) == (1, 0, 0)


def test_can_dlc_codes_above_8_carry_8_octets(fw):
    """A classic CAN frame's DLC codes 9..15 mean 8 data octets (ISO 11898-1); SocketCAN and
    python-can hand the Python assembler those 8 octets, which it accepts.  The decoder took only
    DLC 8 and refused such a frame from a mailbox (bad_length).  Below 8 is still bad_length."""
    mdl, mdh = 0x0016E360, 0x0705FF06  # the golden vector 101#60E3160006FF0507
    raw, sc, pv = np.zeros(2, np.int32), np.zeros(3, np.uint16), np.zeros(2, np.float32)
    verdicts = {}
    for dlc in range(16):
        r = fw.lib.fw_host_can_decode(0x101, 0, dlc, mdl, mdh, raw.ctypes.data, sc.ctypes.data, pv.ctypes.data)
        verdicts[dlc] = r
        if r == 0:
            assert (int(raw[0]), int(raw[1]), int(sc[0]), int(sc[1])) == (1_500_000, -250, 5, 7)
    assert verdicts == {**{d: 2 for d in range(8)}, **{d: 0 for d in range(8, 16)}}
    # the assembler, as the Python one gets them (8 octets)
    data = np.frombuffer(bytes.fromhex("60E3160006FF0507"), np.uint8).astype(np.uint16)
    fw.asm_reset(1)
    asm = FeedbackAssembler(1)
    assert fw.lib.fw_host_asm_feed(0x101, 0, 15, data.ctypes.data) == 1
    assert asm.feed(0x101, bytes.fromhex("60E3160006FF0507")) is not None
    assert fw.asm_stats() == asm.stats


def _header_constants(name: str) -> dict[str, str]:
    """``#define NAME VALUE`` of a firmware header (the value's text, its comment cut)."""
    import re

    from lce_ctrl.firmware.build import FIRMWARE_DIR

    text = (FIRMWARE_DIR / "src" / name).read_text()
    return {m[1]: m[2].strip() for m in re.finditer(r"^#define (FW_\w+) ([^/\n]+)", text, re.M)}


def test_the_firmware_headers_carry_the_protocols_constants():
    """Limits and bits written twice, in C and in lce_ctrl/protocols: a change to one must reach the other
    (the behavioural stream tests would only catch a drift on a packet near the limit)."""
    from lce_ctrl.protocols import modbus_rtu, vision_packet
    from lce_ctrl.protocols.can_feedback import DriveStatus

    def c_uint(v: str) -> int:
        return int(v.rstrip("uLl"), 0)

    def c_bits(v: str) -> float:
        return struct.unpack("<f", struct.pack("<I", c_uint(v)))[0]

    vis, can, mb = _header_constants("fw_vision.h"), _header_constants("fw_can.h"), _header_constants("fw_modbus.h")
    assert float(vis["FW_VIS_COORD_LIMIT_MM"].rstrip("f")) == c_bits(vis["FW_VIS_COORD_LIMIT_BITS"]) \
        == vision_packet.COORD_LIMIT_MM
    assert float(vis["FW_VIS_RADIUS_MAX_MM"].rstrip("f")) == c_bits(vis["FW_VIS_RADIUS_MAX_BITS"]) \
        == vision_packet.RADIUS_MAX_MM
    assert c_bits(vis["FW_VIS_PHI_LIMIT_BITS"]) == vision_packet.PHI_LIMIT_RAD
    assert {k: c_uint(can[f"FW_CAN_STATUS_{k}"]) for k in ("ENABLED", "FAULT", "LIMIT")} == \
        {"ENABLED": DriveStatus.ENABLED, "FAULT": DriveStatus.FAULT, "LIMIT": DriveStatus.LIMIT}
    assert c_uint(mb["FW_MB_MAX_READ_REGISTERS"]) == modbus_rtu.MAX_REGISTERS
    with pytest.raises(EncodeError, match=r"\.\.247"):  # the Python encoder's top address is the C one
        encode_command([0.0], [0.0], 0, slave=c_uint(mb["FW_MB_MAX_SLAVE"]) + 1)
    assert encode_command([0.0], [0.0], 0, slave=c_uint(mb["FW_MB_MAX_SLAVE"]))[0] == 247
