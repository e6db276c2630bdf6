"""Modbus RTU joint commands: CRC, codec, interoperability with pymodbus, stream framing."""

from __future__ import annotations

import random
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymodbus.framer import FramerRTU
from pymodbus.pdu import DecodePDU
from pymodbus.pdu.register_message import WriteMultipleRegistersRequest

from lce_ctrl.protocols import modbus_rtu as mb
from lce_ctrl.protocols.errors import CrcError, EncodeError, FieldError, LengthError, ModbusExceptionResponse

f32 = st.floats(width=32, allow_nan=False, allow_infinity=False)


def _cmd(n: int = 7, seq: int = 5, slave: int = 1) -> bytes:
    return mb.encode_command([0.25 * i - 0.5 for i in range(n)], [0.125 * i for i in range(n)], seq, slave=slave)


def test_crc_known_vectors() -> None:
    """CRC-16/MODBUS check value and the classic read-holding-registers example."""
    assert mb.crc16_modbus(b"123456789") == 0x4B37
    frame = bytes.fromhex("010300000001")
    assert mb._with_crc(frame) == frame + bytes.fromhex("840A")  # CRC low byte first


@given(st.binary(max_size=64))
def test_crc_matches_pymodbus(data: bytes) -> None:
    """Our CRC equals pymodbus' (which returns it byte-swapped, i.e. as sent on the wire)."""
    crc = mb.crc16_modbus(data)
    assert FramerRTU.compute_CRC(data) == ((crc & 0xFF) << 8) | (crc >> 8)


@given(
    st.integers(1, mb.MAX_JOINTS).flatmap(lambda n: st.tuples(st.lists(f32, min_size=n, max_size=n), st.lists(f32, min_size=n, max_size=n))),
    st.integers(0, 1_000_000),
    st.integers(0, 247),
)
def test_round_trip(values: tuple[list[float], list[float]], seq: int, slave: int) -> None:
    """decode(encode(x)) == x for every float32 vector, sequence and slave."""
    th, dth = values
    frame = mb.encode_command(th, dth, seq, slave=slave)
    assert len(frame) == 9 + 2 * (2 + 4 * len(th))
    cmd = mb.decode_command(frame)
    assert cmd == mb.Command(slave=slave, seq=seq & 0xFFFF, theta_d=tuple(th), theta_dot_d=tuple(dth))


def test_golden_frame() -> None:
    """Byte layout for the C codec: header, SEQ, NJ, ABCD floats, CRC low byte first."""
    frame = mb.encode_command([1.0], [-2.0], 0x1234)
    body = bytes.fromhex("01 10 0000 0006 0C 1234 0001 3F800000 C0000000")
    assert frame[:-2] == body
    assert frame[-2:] == struct.pack("<H", mb.crc16_modbus(body))


@given(
    st.integers(1, mb.MAX_JOINTS).flatmap(lambda n: st.tuples(st.lists(f32, min_size=n, max_size=n), st.lists(f32, min_size=n, max_size=n))),
    st.integers(0, 0xFFFF),
)
@settings(max_examples=50)
def test_pymodbus_decodes_our_request(values: tuple[list[float], list[float]], seq: int) -> None:
    """pymodbus' own RTU framer + server decoder accepts our frame and sees our register map."""
    th, dth = values
    frame = mb.encode_command(th, dth, seq, slave=1)
    used, pdu = FramerRTU(DecodePDU(is_server=True)).handleFrame(frame, 0, 0)
    assert used == len(frame)
    assert isinstance(pdu, WriteMultipleRegistersRequest)
    assert (pdu.dev_id, pdu.address, pdu.count) == (1, 0, 2 + 4 * len(th))
    regs = pdu.registers
    assert regs[0] == seq and regs[1] == len(th)
    for i in range(len(th)):
        a = mb.REG_JOINT_BASE + 4 * i
        assert struct.unpack(">f", struct.pack(">HH", regs[a], regs[a + 1]))[0] == th[i]
        assert struct.unpack(">f", struct.pack(">HH", regs[a + 2], regs[a + 3]))[0] == dth[i]


def test_pymodbus_builds_what_we_build() -> None:
    """A request built by pymodbus from our register values is byte-identical to ours."""
    frame = _cmd()
    regs = [int.from_bytes(frame[7 + 2 * k : 9 + 2 * k], "big") for k in range(30)]
    req = WriteMultipleRegistersRequest(address=0, registers=regs, dev_id=1)
    assert FramerRTU(DecodePDU(is_server=False)).buildFrame(req) == frame


def test_responses_with_pymodbus() -> None:
    """Our 0x10 echo and exception responses are decoded by pymodbus' client decoder."""
    framer = FramerRTU(DecodePDU(is_server=False))
    resp = mb.encode_response(0, 30, slave=1)
    used, pdu = framer.handleFrame(resp, 0, 0)
    assert used == 8 and (pdu.dev_id, pdu.address, pdu.count) == (1, 0, 30)
    assert mb.decode_response(resp) == mb.WriteResponse(slave=1, address=0, count=30)
    exc = mb.encode_exception(2, slave=1)
    used, pdu = framer.handleFrame(exc, 0, 0)
    assert used == 5 and pdu.exception_code == 2
    with pytest.raises(ModbusExceptionResponse, match="exception code 2") as info:
        mb.decode_response(exc)
    assert info.value.code == 2


def _recrc(body: bytes) -> bytes:
    return mb._with_crc(body)


def test_decode_errors() -> None:
    """Each malformed frame raises the right exception with what was expected."""
    good = _cmd()
    with pytest.raises(CrcError, match="CRC"):
        mb.decode_command(good[:-1] + bytes([good[-1] ^ 1]))
    with pytest.raises(LengthError, match="at least 9"):
        mb.decode_command(good[:5])
    with pytest.raises(FieldError, match="function 0x03"):
        mb.decode_command(_recrc(good[:1] + b"\x03" + good[2:-2]))
    with pytest.raises(FieldError, match="slave address 1, expected 2"):
        mb.decode_command(good, slave=2)
    with pytest.raises(FieldError, match="start address"):
        mb.decode_command(_recrc(good[:2] + b"\x00\x10" + good[4:-2]))
    with pytest.raises(LengthError, match="byte count"):
        mb.decode_command(_recrc(good[:6] + b"\x3e" + good[7:-2]))
    with pytest.raises(FieldError, match="NJ register = 6"):
        mb.decode_command(_recrc(good[:9] + b"\x00\x06" + good[11:-2]))
    nan = _recrc(good[:11] + b"\x7f\xc0\x00\x00" + good[15:-2])
    with pytest.raises(FieldError, match="theta_d\\[0\\]"):
        mb.decode_command(nan)
    with pytest.raises(LengthError, match="expected 8"):
        mb.decode_response(good)


@pytest.mark.parametrize(
    "th, dth, msg",
    [([0.0] * 2, [0.0], "equal"), ([], [], "1..8"), ([0.0] * 9, [0.0] * 9, "1..8"), ([float("nan")], [0.0], "finite"), ([1e39], [0.0], "float32")],
)
def test_encode_errors(th: list[float], dth: list[float], msg: str) -> None:
    """Invalid commands are refused before anything reaches the bus."""
    with pytest.raises(EncodeError, match=msg):
        mb.encode_command(th, dth, 0)


def test_gap_constants() -> None:
    """t3.5 = 3.5 chars below 19200 baud, 1.75 ms above."""
    assert mb.rtu_gap_seconds(9600) == pytest.approx(3.5 * 11 / 9600)
    assert mb.rtu_gap_seconds(1_000_000) == 1.75e-3


# -- stream framing -------------------------------------------------------------

no_func = st.binary(max_size=40).map(lambda b: bytes(x for x in b if x not in (0x10, 0x90)))


@given(st.lists(st.tuples(no_func, st.integers(0, 2)), max_size=6), st.integers(1, 50))
def test_reader_resync_after_garbage(parts: list[tuple[bytes, int]], chunk: int) -> None:
    """Garbage between frames is counted byte-exactly and never costs a frame, in any chunking."""
    frames = [_cmd(7, 1), mb.encode_response(0, 30), mb.encode_exception(4)]
    stream = b""
    expect: list[bytes] = []
    for garbage, k in parts:
        stream += garbage + frames[k]
        expect.append(frames[k])
    reader = mb.ModbusFrameReader()
    got: list[bytes] = []
    for i in range(0, len(stream), chunk):
        got += reader.feed(stream[i : i + chunk])
    assert got == expect
    assert reader.stats["garbage_bytes"] == sum(len(g) for g, _ in parts)
    assert reader.stats["frames_ok"] == len(expect)
    assert reader.stats["bad_crc"] == reader.stats["truncated"] == 0
    assert reader.pending == 0


@pytest.mark.parametrize("cut", [1, 5, 6, 7, 8, 20, 68])
def test_reader_truncated_then_good_without_timestamps(cut: int) -> None:
    """A frame cut after `cut` bytes, followed by a good frame: the good frame is found at once."""
    bad, good = _cmd(7, 1), _cmd(7, 2)
    reader = mb.ModbusFrameReader()
    assert reader.feed(bad[:cut] + good) == [good]
    assert reader.stats["garbage_bytes"] == cut
    assert reader.stats["truncated"] == (1 if cut >= 6 else 0)  # header plausible from 6 bytes on
    assert reader.stats["bad_crc"] == 0 and reader.pending == 0


def test_reader_corrupted_frame() -> None:
    """A bit error inside a frame counts one bad_crc; the next frame is intact."""
    a, b = _cmd(7, 1), _cmd(7, 2)
    corrupted = a[:20] + bytes([a[20] ^ 0x04]) + a[21:]
    reader = mb.ModbusFrameReader()
    assert reader.feed(corrupted + b) == [b]
    assert reader.stats["bad_crc"] == 1 and reader.stats["garbage_bytes"] == len(a)


def _timed(data: bytes, t0: float, byte_time: float = 11e-6) -> list[float]:
    return [t0 + k * byte_time for k in range(len(data))]


def test_gap_framing() -> None:
    """With timestamps, a 3.5-char silence ends a segment: a truncated frame is dropped at once."""
    a, b = _cmd(7, 1), _cmd(7, 2)
    reader = mb.ModbusFrameReader(baudrate=1_000_000)
    # a frame whose tail never arrives; the line then stays silent
    assert reader.feed(a[:40], _timed(a[:40], 0.0)) == []
    assert reader.pending == 40
    assert reader.poll(0.0 + 40 * 11e-6 + 1.0e-3) == []  # silence < 1.75 ms: keep waiting
    assert reader.pending == 40
    assert reader.poll(0.0 + 40 * 11e-6 + 1.8e-3) == []  # silence >= t3.5: segment closed
    assert reader.pending == 0
    assert reader.stats["truncated"] == 1 and reader.stats["garbage_bytes"] == 40
    # two frames back to back (no gap) in one chunk, then one after a gap
    t = 0.02
    assert reader.feed(a + b, _timed(a + b, t)) == [a, b]
    t += 1.0
    assert reader.feed(a, t) == [a]  # one timestamp for the whole chunk
    # a frame interrupted by a silence: both halves are discarded, not glued together
    assert reader.feed(b[:30], _timed(b[:30], 2.0)) == []
    assert reader.feed(b[30:], _timed(b[30:], 2.01)) == []
    assert reader.poll(2.1) == []
    assert reader.stats["frames_ok"] == 3
    assert reader.stats["truncated"] == 2
    assert reader.stats["garbage_bytes"] == 40 + len(b)
    # silences: the poll that closed a[:40] (not counted again by the next feed), before the
    # second a, before b[:30], before b[30:], the final poll
    assert reader.stats["gaps"] == 5
    with pytest.raises(ValueError, match="one per byte"):
        reader.feed(b"\x00\x01", [0.0])


def test_random_garbage_accounting() -> None:
    """Arbitrary random garbage (seeded): every good frame recovered, every byte accounted for."""
    rng = random.Random(20240611)
    frames = [_cmd(rng.randint(1, 8), k) for k in range(200)]
    stream = bytearray()
    for f in frames:
        stream += bytes(rng.randrange(256) for _ in range(rng.randint(0, 30)))
        stream += f
    reader = mb.ModbusFrameReader(role="request")
    got: list[bytes] = []
    pos = 0
    while pos < len(stream):
        n = rng.randint(1, 100)
        got += reader.feed(bytes(stream[pos : pos + n]))
        pos += n
    got += reader.flush()
    assert got == frames
    assert reader.stats["garbage_bytes"] == len(stream) - sum(map(len, frames))


#: slaves whose 8-joint echo has a CRC low byte equal to the request's byte count (68 = 0x44)
_ECHO_LIKE_SLAVES = [s for s in range(1, 248) if mb.encode_response(0, 34, slave=s)[6] == 68]


def test_reader_both_a_request_that_begins_like_a_valid_echo():
    """role='both': a request whose first 8 bytes are a CRC-valid echo is still the request.

    Slave 48, 8 joints: the echo ``30 10 0000 0022`` has CRC 0x3144 (low byte 0x44 = the
    request's byte count), so for SEQ 0x3100..0x31FF (1 in 256) the request's first 8
    bytes were returned as an echo and its other 69 bytes counted as garbage.
    """
    assert _ECHO_LIKE_SLAVES == [48, 51, 53, 54, 57, 58, 60, 63]
    for slave in _ECHO_LIKE_SLAVES:
        hi = mb.encode_response(0, 34, slave=slave)[7]
        for seq in range(hi << 8, (hi << 8) + 256, 17):
            req = mb.encode_command([0.5] * 8, [-0.25] * 8, seq, slave=slave)
            for chunk in (len(req), 1, 10):
                reader = mb.ModbusFrameReader(slaves={slave})
                got = [f for i in range(0, len(req), chunk) for f in reader.feed(req[i : i + chunk])]
                assert got == [req], (slave, seq, chunk)
                assert reader.stats["requests"] == 1 and reader.stats["garbage_bytes"] == 0


@pytest.mark.parametrize("strict_map", [True, False])
def test_reader_both_an_echo_that_could_begin_a_request_is_resolved(strict_map: bool):
    """The genuine echo of such a slave is returned: by flush, by a silence, or by the next frame."""
    echo = mb.encode_response(0, 34, slave=48)
    req = mb.encode_command([0.5] * 8, [-0.25] * 8, 0x3107, slave=48)  # the ambiguous SEQ range
    reader = mb.ModbusFrameReader(slaves={48}, strict_map=strict_map)
    assert reader.feed(echo) == [] and reader.flush() == [echo]
    reader = mb.ModbusFrameReader(slaves={48}, strict_map=strict_map)
    assert reader.feed(echo, 0.0) == [] and reader.poll(0.002) == [echo]  # t3.5 = 1.75 ms
    rng = random.Random(5)
    stream = (echo + req) * 20 + echo
    reader = mb.ModbusFrameReader(slaves={48}, strict_map=strict_map)
    got: list[bytes] = []
    pos = 0
    while pos < len(stream):
        n = rng.randint(1, 90)
        got += reader.feed(stream[pos : pos + n])
        pos += n
    got += reader.flush()
    assert got == [echo, req] * 20 + [echo]
    assert reader.stats["garbage_bytes"] == reader.stats["truncated"] == reader.stats["bad_crc"] == 0


# -- review-proto: edges the tests above left open (mutation review) ----------------------------------


def _framed(hex_body: str) -> bytes:
    """A frame from its hex body plus the CRC as pymodbus computes it (an independent CRC, as sent)."""
    body = bytes.fromhex(hex_body)
    return body + FramerRTU.compute_CRC(body).to_bytes(2, "big")


def test_framed_helper_agrees_with_the_spec_example() -> None:
    """The helper's CRC is the one of the classic example (read holding registers: CRC 84 0A on the wire)."""
    assert _framed("010300000001")[-2:] == bytes.fromhex("840A")


def test_decode_command_rejects_inconsistent_lengths_and_counts() -> None:
    """A valid CRC does not make a frame valid: length, 2 + 4n registers and 1..8 joints are all checked."""
    good = _cmd()  # 7 joints: 30 registers, 60 data bytes, 69 bytes in all
    longer = good[:-2] + b"\x00\x00"
    longer += FramerRTU.compute_CRC(longer).to_bytes(2, "big")
    with pytest.raises(LengthError, match="frame length 71: expected byte count 60 and frame length 69"):
        mb.decode_command(longer)
    with pytest.raises(FieldError, match=r"register count 7, expected 2 \+ 4n"):
        mb.decode_command(_framed("01 10 0000 0007 0E 0001 0001" + "00" * 10))
    with pytest.raises(FieldError, match=r"NJ register = 9 with 38 registers \(room for 9 joints\)"):
        mb.decode_command(_framed("01 10 0000 0026 4C 0000 0009" + "00" * 72))
    with pytest.raises(FieldError, match=r"room for 0 joints"):
        mb.decode_command(_framed("01 10 0000 0002 04 0000 0000"))
    one = mb.decode_command(_framed("01 10 0000 0006 0C 0007 0001 3F800000 C0000000"))
    assert one == mb.Command(slave=1, seq=7, theta_d=(1.0,), theta_dot_d=(-2.0,))


def test_decode_response_checks_crc_function_and_slave() -> None:
    """Exception CRC, response function code and answering slave are each checked."""
    assert mb.decode_response(_framed("01 10 0000 001E"), slave=1) == mb.WriteResponse(slave=1, address=0, count=30)
    exc = _framed("01 90 02")
    with pytest.raises(CrcError, match="exception response"):
        mb.decode_response(exc[:-1] + bytes([exc[-1] ^ 0x01]))
    with pytest.raises(FieldError, match="response function 0x03, expected 0x10"):
        mb.decode_response(_framed("01 03 0000 001E"))
    with pytest.raises(FieldError, match="response from slave 1, expected 2"):
        mb.decode_response(_framed("01 10 0000 001E"), slave=2)


def test_an_exception_from_another_slave_is_not_this_slaves_exception() -> None:
    """decode_response(slave=1) refused a normal response from slave 5 but passed slave 5's exception
    response on as ModbusExceptionResponse, as if slave 1 had answered with it."""
    with pytest.raises(ModbusExceptionResponse) as info:
        mb.decode_response(_framed("01 90 04"), slave=1)
    assert (info.value.slave, info.value.code) == (1, 4)
    with pytest.raises(FieldError, match="exception response from slave 5 .*expected slave 1") as field:
        mb.decode_response(_framed("05 90 04"), slave=1)
    assert not isinstance(field.value, ModbusExceptionResponse)
    with pytest.raises(ModbusExceptionResponse):  # without slave= any slave's exception is reported
        mb.decode_response(_framed("05 90 04"))


def test_encode_response_and_exception_ranges() -> None:
    """Responses: slave 1..247 (a broadcast gets none), count 1..123, exception code 1..255."""
    assert mb.encode_response(0, 123) == _framed("01 10 0000 007B")
    assert mb.encode_exception(1, slave=247) == _framed("F7 90 01")
    assert mb.encode_exception(255) == _framed("01 90 FF")
    for args in ((0, 0), (0, 124), (-1, 30), (0x10000, 30)):
        with pytest.raises(EncodeError, match="expected 0..65535 and 1..123"):
            mb.encode_response(*args)
    for slave in (0, 248):
        with pytest.raises(EncodeError, match=f"slave address {slave} out of range: expected 1..247"):
            mb.encode_response(0, 30, slave=slave)
        with pytest.raises(EncodeError, match="expected 1..247"):
            mb.encode_exception(2, slave=slave)
    for code in (0, 256):
        with pytest.raises(EncodeError, match="expected 1..255"):
            mb.encode_exception(code)


def test_encode_command_slave_range() -> None:
    """A request may go to 0 (broadcast) .. 247; 248..255 are reserved."""
    assert mb.encode_command([1.0], [-2.0], 0x1234, slave=0)[:1] == b"\x00"
    assert mb.encode_command([1.0], [-2.0], 0x1234, slave=247) == _framed(
        "F7 10 0000 0006 0C 1234 0001 3F800000 C0000000")
    for slave in (-1, 248, 255):
        with pytest.raises(EncodeError, match="expected 0..247"):
            mb.encode_command([1.0], [-2.0], 0, slave=slave)


def test_gap_at_19200_baud_is_still_three_and_a_half_characters() -> None:
    """The spec's fixed 1.75 ms applies *above* 19200 baud; at 19200 t3.5 = 38.5 bits = 2.005 ms."""
    assert mb.rtu_gap_seconds(19200) == pytest.approx(38.5 / 19200)
    assert mb.rtu_gap_seconds(19201) == 1.75e-3


def test_reader_refuses_answers_from_addresses_that_cannot_answer() -> None:
    """A CRC-valid echo from 0 (broadcasts get no answer) or 248 (reserved) is garbage, the next is kept."""
    good = _framed("01 10 0000 001E")
    reader = mb.ModbusFrameReader(role="response")
    got = reader.feed(_framed("00 10 0000 001E") + _framed("F8 10 0000 001E") + good) + reader.flush()
    assert got == [good]
    assert reader.stats["garbage_bytes"] == 16 and reader.stats["responses"] == 1


def test_reader_role_response_keeps_answers_and_drops_requests() -> None:
    """role='response' (the harness's echo reader): echoes and exceptions are frames, a request is not."""
    req, echo, exc = _cmd(), _framed("01 10 0000 001E"), _framed("01 90 04")
    reader = mb.ModbusFrameReader(role="response", slaves={1})
    got = reader.feed(req + echo + exc) + reader.flush()
    assert got == [echo, exc]
    assert (reader.stats["requests"], reader.stats["responses"], reader.stats["exceptions"]) == (0, 1, 1)
    assert reader.stats["garbage_bytes"] == len(req)


def test_reader_request_register_count_limit_without_strict_map() -> None:
    """Function 0x10 writes at most 123 registers: a CRC-valid 124-register request is no frame."""
    ok = _framed("01 10 0000 007B F6" + "00" * 246)
    too_many = _framed("01 10 0000 007C F8" + "00" * 248)
    reader = mb.ModbusFrameReader(role="request", strict_map=False)
    assert reader.feed(too_many) + reader.flush() == []
    assert reader.stats["frames_ok"] == 0 and reader.stats["garbage_bytes"] == len(too_many)
    assert reader.feed(ok) == [ok]


def test_reader_a_silence_of_exactly_t35_ends_the_segment() -> None:
    """'At least' t3.5: a silence equal to the gap separates two halves (they are not glued into a frame)."""
    a = _cmd()
    reader = mb.ModbusFrameReader(gap_s=0.5)
    assert reader.feed(a[:40], 0.0) == []
    assert reader.feed(a[40:], 0.5) + reader.flush() == []
    assert reader.stats["frames_ok"] == 0 and reader.stats["gaps"] == 1 and reader.stats["truncated"] == 1
    reader = mb.ModbusFrameReader(gap_s=0.5)
    assert reader.feed(a[:40], 0.0) == []
    assert reader.poll(0.5) == [] and reader.pending == 0 and reader.stats["gaps"] == 1


@pytest.mark.parametrize("baudrate, bits", [(0, 11), (-9600, 11), (9600, 0)])
def test_a_baud_rate_that_is_not_positive_is_a_clear_error(baudrate: int, bits: int) -> None:
    """rtu_gap_seconds(0) was a ZeroDivisionError, and a negative rate a negative gap that made every
    byte end a segment (every frame lost, silently); ModbusFrameReader(baudrate=0) likewise."""
    with pytest.raises(ValueError, match="expected both > 0"):
        mb.rtu_gap_seconds(baudrate, bits)
    if bits == 11:
        with pytest.raises(ValueError, match="expected both > 0"):
            mb.ModbusFrameReader(baudrate=baudrate)


def test_decode_command_refuses_infinities_too() -> None:
    """Not only NaN: +-inf in any value is refused, and the message names which value."""
    good = _cmd(2)  # values at offsets 11, 15 (joint 0), 19, 23 (joint 1)
    for offset, name, word in ((23, r"theta_dot_d\[1\]", "7F800000"), (19, r"theta_d\[1\]", "FF800000")):
        body = good[:offset] + bytes.fromhex(word) + good[offset + 4 : -2]
        with pytest.raises(FieldError, match=f"{name} is -?inf: expected a finite number"):
            mb.decode_command(body + FramerRTU.compute_CRC(body).to_bytes(2, "big"))


def test_encode_command_refuses_infinities() -> None:
    for th, dth in (([float("inf")], [0.0]), ([0.0, 0.0], [0.0, float("-inf")])):
        with pytest.raises(EncodeError, match="expected a finite number"):
            mb.encode_command(th, dth, 0)


def test_reader_request_role_counts_a_header_cut_after_six_bytes() -> None:
    """role='request': 6 bytes of a plausible request header at the end of the stream are a truncated frame."""
    reader = mb.ModbusFrameReader(role="request")
    assert reader.feed(_cmd(7, 1)[:6]) == [] and reader.pending == 6
    assert reader.flush() == []
    assert (reader.stats["truncated"], reader.stats["garbage_bytes"], reader.pending) == (1, 6, 0)


def test_reader_an_ambiguous_echo_is_returned_as_soon_as_nj_rules_the_request_out() -> None:
    """Slave 48's 8-joint echo could begin a request; 3 bytes of the next frame (its NJ position) settle
    it: the echo comes at once, not after the 77 bytes a request would have."""
    echo = mb.encode_response(0, 34, slave=48)
    nxt = mb.encode_command([0.5] * 8, [-0.25] * 8, 9, slave=48)
    reader = mb.ModbusFrameReader(slaves={48})
    assert reader.feed(echo) == []  # could still be a request
    assert reader.feed(nxt[:3]) == [echo]
    assert reader.feed(nxt[3:]) == [nxt]


def test_reader_keeps_frames_of_slave_247_the_highest_address() -> None:
    """Addresses 1..247 answer (248..255 are reserved): slave 247's request and echo are frames."""
    req = mb.encode_command([1.0], [-2.0], 3, slave=247)
    echo = _framed("F7 10 0000 0006")
    reader = mb.ModbusFrameReader()
    assert reader.feed(req + echo) + reader.flush() == [req, echo]
    assert reader.stats["garbage_bytes"] == 0


def test_reader_strict_map_refuses_a_request_to_other_registers() -> None:
    """strict_map: this protocol writes from register 0x0000; a CRC-valid 0x10 request starting at 0x0010
    (same count 6, 1 joint) is no frame of it (garbage). Without strict_map it is a frame."""
    other = _framed("01 10 0010 0006 0C 1234 0001 3F800000 C0000000")
    reader = mb.ModbusFrameReader(role="request")
    assert reader.feed(other) + reader.flush() == []
    assert reader.stats["garbage_bytes"] == len(other) and reader.stats["frames_ok"] == 0
    reader = mb.ModbusFrameReader(role="request", strict_map=False)
    assert reader.feed(other) == [other]


def test_reader_fewer_than_six_header_bytes_at_the_end_are_garbage_not_truncated() -> None:
    """A 0x10 header is plausible from 6 bytes on (start and count known): 5 bytes of a request left at
    flush are garbage, not a truncated frame."""
    reader = mb.ModbusFrameReader(role="request")
    assert reader.feed(_cmd(7, 1)[:5]) == [] and reader.pending == 5
    assert reader.flush() == []
    assert (reader.stats["truncated"], reader.stats["garbage_bytes"], reader.pending) == (0, 5, 0)


def test_reader_a_frame_starting_one_byte_into_a_failed_candidate_makes_it_truncated() -> None:
    """Slave 1's exception cut after its address byte, then slave 144's (0x90) exception: bytes 01 90 90 04 ..
    are a 5-byte exception candidate with a wrong CRC, but a valid frame begins at its second byte: the
    candidate was cut off (truncated), not corrupted (bad_crc)."""
    exc = mb.encode_exception(4, slave=0x90)
    reader = mb.ModbusFrameReader()
    assert reader.feed(b"\x01" + exc) == [exc]
    assert (reader.stats["truncated"], reader.stats["bad_crc"], reader.stats["garbage_bytes"]) == (1, 0, 1)


def test_decode_response_a_0x90_frame_of_the_wrong_length_is_a_length_error() -> None:
    """Only a 5-byte 0x90 frame is an exception response: a CRC-valid 6-byte ``01 90 02 00`` is a
    malformed frame (LengthError), not slave 1 reporting exception code 2."""
    with pytest.raises(LengthError, match="response has 6 bytes, expected 8 \\(or 5 for an exception\\)"):
        mb.decode_response(_framed("01 90 02 00"))
