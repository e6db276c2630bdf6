"""RS485 joint commands (controller -> drives): Modbus RTU, function 0x10.

One frame per control period carries the commands of *all* joints to a single slave,
the drive-chain master (address 1 on the bench), so the command vector is applied
atomically and there is one bus turnaround per period.

Frame (request, n joints; ``W = 2 + 4n`` registers, ``B = 2W`` bytes; n = 7 -> 69 bytes,
about 0.76 ms at 1 Mbaud with 11-bit characters):

======  =====  ==========================================================
Offset  Size   Field
======  =====  ==========================================================
0       1      slave address (1..247; 0 = broadcast, no response)
1       1      function 0x10 (write multiple registers)
2       2      start address, big-endian = 0x0000 (:data:`REG_BASE`)
4       2      register count W, big-endian
6       1      byte count B = 2W
7       B      register values, each register big-endian
7+B     2      CRC-16/MODBUS, **low byte first**
======  =====  ==========================================================

Register map (wire addresses, 0-based; Modicon notation 40001 + address):

=================  ==========  ======  ============================================
Address            Name        Type    Meaning
=================  ==========  ======  ============================================
0x0000             SEQ         uint16  command sequence number, +1 mod 65536 per frame
0x0001             NJ          uint16  number of joints n in this frame (1..8)
0x0002 + 4i, +1    THETA_D[i]  f32     desired joint angle [rad], joint i (0-based)
0x0004 + 4i, +1    DTHETA_D[i] f32     desired joint rate [rad/s], joint i
=================  ==========  ======  ============================================

32-bit floats are IEEE-754 binary32 in "ABCD" order: high word first, each word
big-endian, i.e. the four bytes on the wire are the big-endian float.  This is the
only big-endian protocol of the project (CAN and SCI are little-endian) because the
Modbus register format is big-endian.  Values must be finite.

Normal response: the 0x10 echo ``slave, 0x10, start (2), count (2), CRC`` = 8 bytes.
Exception response: ``slave, 0x90, code, CRC`` = 5 bytes.

Framing: RTU frames are delimited by >= 3.5 character times of silence.  The spec
fixes t3.5 = 1.75 ms above 19200 baud (:func:`rtu_gap_seconds`).
:class:`ModbusFrameReader` uses gaps when byte timestamps are given, and otherwise
(or additionally) finds frames by header + length + CRC.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Collection, Sequence
from dataclasses import dataclass

from .errors import CrcError, EncodeError, FieldError, LengthError, ModbusExceptionResponse

__all__ = [
    "FUNC_WRITE_MULTIPLE",
    "DEFAULT_SLAVE",
    "REG_BASE",
    "REG_SEQ",
    "REG_NJ",
    "REG_JOINT_BASE",
    "REGS_PER_JOINT",
    "MAX_JOINTS",
    "MAX_REGISTERS",
    "Command",
    "WriteResponse",
    "crc16_modbus",
    "command_register_count",
    "encode_command",
    "decode_command",
    "encode_response",
    "decode_response",
    "encode_exception",
    "rtu_gap_seconds",
    "ModbusFrameReader",
]

#: Modbus function "write multiple (holding) registers".
FUNC_WRITE_MULTIPLE: int = 0x10
#: Exception responses set bit 7 of the function code.
EXCEPTION_BIT: int = 0x80
#: Address of the drive-chain master on the bench.
DEFAULT_SLAVE: int = 1
#: Wire address of the first register written (SEQ).
REG_BASE: int = 0x0000
REG_SEQ: int = 0x0000
REG_NJ: int = 0x0001
#: THETA_D[i] at REG_JOINT_BASE + 4i, DTHETA_D[i] at REG_JOINT_BASE + 4i + 2.
REG_JOINT_BASE: int = 0x0002
REGS_PER_JOINT: int = 4
#: Same bound as the CAN DBC.
MAX_JOINTS: int = 8
#: Modbus limit for function 0x10.
MAX_REGISTERS: int = 123
REQUEST_OVERHEAD: int = 9  # addr, func, start(2), count(2), byte count, crc(2)
RESPONSE_LENGTH: int = 8
EXCEPTION_LENGTH: int = 5


def crc16_modbus(data: bytes | bytearray | memoryview) -> int:
    """CRC-16/MODBUS (poly 0x8005 reflected = 0xA001, init 0xFFFF, no xorout).

    Check value: ``crc16_modbus(b"123456789") == 0x4B37``.  On the wire the CRC is
    sent low byte first.
    """
    crc = 0xFFFF
    for b in bytes(data):
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
    return crc


def _with_crc(body: bytes) -> bytes:
    """Append the CRC (low byte first)."""
    return body + struct.pack("<H", crc16_modbus(body))


def _check_crc(frame: bytes, what: str) -> None:
    """Raise CrcError if the last two bytes are not the CRC of the rest."""
    received = frame[-2] | (frame[-1] << 8)
    computed = crc16_modbus(frame[:-2])
    if received != computed:
        raise CrcError(
            f"{what}: CRC 0x{received:04X} received, 0x{computed:04X} computed over "
            f"{len(frame) - 2} bytes",
            received=received,
            computed=computed,
        )


def command_register_count(n_joints: int) -> int:
    """Number of registers a command for ``n_joints`` writes (2 + 4n)."""
    return REG_JOINT_BASE + REGS_PER_JOINT * n_joints


@dataclass(frozen=True)
class Command:
    """A decoded joint command.

    Values are the float32 values on the wire, widened to Python floats.
    """

    slave: int
    seq: int
    theta_d: tuple[float, ...]
    theta_dot_d: tuple[float, ...]

    @property
    def n_joints(self) -> int:
        """Number of joints in the command."""
        return len(self.theta_d)


@dataclass(frozen=True)
class WriteResponse:
    """A decoded normal response to function 0x10 (echo of start address and count)."""

    slave: int
    address: int
    count: int


def _check_slave(slave: int, *, allow_broadcast: bool) -> None:
    lo = 0 if allow_broadcast else 1
    if not lo <= slave <= 247:
        raise EncodeError(f"slave address {slave} out of range: expected {lo}..247")


def encode_command(
    theta_d: Sequence[float],
    theta_dot_d: Sequence[float],
    seq: int,
    slave: int = DEFAULT_SLAVE,
) -> bytes:
    """Encode the joint command of one control period as a Modbus RTU 0x10 request.

    ``seq`` is taken modulo 65536.  Values are rounded to float32.

    Raises:
        EncodeError: lengths differ, n outside 1..8, a value non-finite or beyond the
            float32 range, slave outside 0..247.
    """
    _check_slave(slave, allow_broadcast=True)
    n = len(theta_d)
    if len(theta_dot_d) != n:
        raise EncodeError(
            f"theta_d has {n} joints but theta_dot_d has {len(theta_dot_d)}: expected equal"
        )
    if not 1 <= n <= MAX_JOINTS:
        raise EncodeError(f"{n} joints: expected 1..{MAX_JOINTS}")
    count = command_register_count(n)
    values = bytearray(struct.pack(">HH", seq & 0xFFFF, n))
    for i in range(n):
        for name, v in (("theta_d", theta_d[i]), ("theta_dot_d", theta_dot_d[i])):
            v = float(v)
            if not math.isfinite(v):
                raise EncodeError(f"{name}[{i}] is {v!r}: expected a finite number")
            try:
                values += struct.pack(">f", v)
            except OverflowError as exc:
                raise EncodeError(f"{name}[{i}] = {v!r} exceeds the float32 range") from exc
    body = struct.pack(">BBHHB", slave, FUNC_WRITE_MULTIPLE, REG_BASE, count, 2 * count) + values
    return _with_crc(body)


def decode_command(frame: bytes | bytearray, *, slave: int | None = None) -> Command:
    """Decode and fully validate a command request frame.

    Checks, in order: minimum length, CRC, function code, slave (if given), start
    address, register count vs byte count vs frame length, NJ vs register count,
    finite values.

    Raises:
        LengthError, CrcError, FieldError: with what was received and what was expected.
    """
    frame = bytes(frame)
    if len(frame) < REQUEST_OVERHEAD:
        raise LengthError(
            f"command frame has {len(frame)} bytes, expected at least {REQUEST_OVERHEAD}"
        )
    _check_crc(frame, "command frame")
    addr, func, start, count, nbytes = struct.unpack_from(">BBHHB", frame)
    if func != FUNC_WRITE_MULTIPLE:
        raise FieldError(f"function 0x{func:02X}, expected 0x{FUNC_WRITE_MULTIPLE:02X}")
    if slave is not None and addr != slave:
        raise FieldError(f"slave address {addr}, expected {slave}")
    if start != REG_BASE:
        raise FieldError(f"start address 0x{start:04X}, expected 0x{REG_BASE:04X}")
    if nbytes != 2 * count or len(frame) != REQUEST_OVERHEAD + nbytes:
        raise LengthError(
            f"register count {count}, byte count {nbytes}, frame length {len(frame)}: "
            f"expected byte count {2 * count} and frame length {REQUEST_OVERHEAD + 2 * count}"
        )
    if count < REG_JOINT_BASE or (count - REG_JOINT_BASE) % REGS_PER_JOINT:
        raise FieldError(f"register count {count}, expected 2 + 4n")
    seq, nj = struct.unpack_from(">HH", frame, 7)
    n = (count - REG_JOINT_BASE) // REGS_PER_JOINT
    if nj != n or not 1 <= n <= MAX_JOINTS:
        raise FieldError(
            f"NJ register = {nj} with {count} registers (room for {n} joints): expected "
            f"NJ == {n} and 1 <= n <= {MAX_JOINTS}"
        )
    floats = struct.unpack_from(f">{2 * n}f", frame, 11)
    for k, v in enumerate(floats):
        if not math.isfinite(v):
            name = "theta_d" if k % 2 == 0 else "theta_dot_d"
            raise FieldError(f"{name}[{k // 2}] is {v!r}: expected a finite number")
    return Command(slave=addr, seq=seq, theta_d=floats[0::2], theta_dot_d=floats[1::2])


def encode_response(address: int, count: int, slave: int = DEFAULT_SLAVE) -> bytes:
    """Encode the slave's normal response to a 0x10 request (echo of start and count)."""
    _check_slave(slave, allow_broadcast=False)
    if not 0 <= address <= 0xFFFF or not 1 <= count <= MAX_REGISTERS:
        raise EncodeError(
            f"address {address}, count {count}: expected 0..65535 and 1..{MAX_REGISTERS}"
        )
    return _with_crc(struct.pack(">BBHH", slave, FUNC_WRITE_MULTIPLE, address, count))


def encode_exception(code: int, slave: int = DEFAULT_SLAVE) -> bytes:
    """Encode an exception response to a 0x10 request (``slave, 0x90, code, CRC``)."""
    _check_slave(slave, allow_broadcast=False)
    if not 1 <= code <= 0xFF:
        raise EncodeError(f"exception code {code}: expected 1..255")
    return _with_crc(bytes((slave, FUNC_WRITE_MULTIPLE | EXCEPTION_BIT, code)))


def decode_response(frame: bytes | bytearray, *, slave: int | None = None) -> WriteResponse:
    """Decode a slave's answer to a 0x10 request.

    ``slave`` (if given) applies to both kinds of answer: an exception response from
    another slave is a :class:`FieldError`, like a normal response from another slave.

    Raises:
        ModbusExceptionResponse: the slave answered with function 0x90.
        LengthError, CrcError, FieldError: the frame is not a valid answer.
    """
    frame = bytes(frame)
    if len(frame) == EXCEPTION_LENGTH and frame[1:2] == bytes((FUNC_WRITE_MULTIPLE | EXCEPTION_BIT,)):
        _check_crc(frame, "exception response")
        if slave is not None and frame[0] != slave:
            raise FieldError(
                f"exception response from slave {frame[0]} (code {frame[2]}), expected slave {slave}"
            )
        raise ModbusExceptionResponse(
            f"slave {frame[0]} answered function 0x10 with exception code {frame[2]}",
            slave=frame[0],
            function=FUNC_WRITE_MULTIPLE,
            code=frame[2],
        )
    if len(frame) != RESPONSE_LENGTH:
        raise LengthError(
            f"response has {len(frame)} bytes, expected {RESPONSE_LENGTH} "
            f"(or {EXCEPTION_LENGTH} for an exception)"
        )
    _check_crc(frame, "response")
    addr, func, start, count = struct.unpack_from(">BBHH", frame)
    if func != FUNC_WRITE_MULTIPLE:
        raise FieldError(f"response function 0x{func:02X}, expected 0x{FUNC_WRITE_MULTIPLE:02X}")
    if slave is not None and addr != slave:
        raise FieldError(f"response from slave {addr}, expected {slave}")
    return WriteResponse(slave=addr, address=start, count=count)


def rtu_gap_seconds(baudrate: int, bits_per_char: int = 11) -> float:
    """Inter-frame silence t3.5 per the Modbus serial-line spec.

    3.5 character times up to 19200 baud; a fixed 1.75 ms above (spec section 2.5.1.1).

    Raises:
        ValueError: ``baudrate`` or ``bits_per_char`` not positive.
    """
    if baudrate <= 0 or bits_per_char <= 0:
        raise ValueError(f"baudrate {baudrate}, bits_per_char {bits_per_char}: expected both > 0")
    if baudrate <= 19200:
        return 3.5 * bits_per_char / baudrate
    return 1.75e-3


READER_STAT_KEYS: tuple[str, ...] = (
    "frames_ok",  # frames returned
    "requests",  # of which 0x10 requests
    "responses",  # of which 0x10 normal responses
    "exceptions",  # of which 0x90 exception responses
    "bad_crc",  # a complete, plausible header whose CRC failed
    "truncated",  # a plausible header cut off by a gap, by flush(), or by a later valid frame
    "gaps",  # silences >= t3.5 seen (timestamp mode)
    "garbage_bytes",  # bytes discarded (not part of any returned frame)
)


class ModbusFrameReader:
    """Split a received RS485 byte stream into Modbus RTU frames of this protocol.

    Frames are recognised by header + length + CRC, so they are returned as soon as
    their last byte arrives, with or without timestamps.  A frame header is
    *plausible* when the address is allowed and it is one of the three shapes of this
    protocol: a 0x10 request (with ``strict_map``: start 0x0000 and count 2 + 4n,
    n = 1..8; byte count = 2 * count), a 0x10 response (8 bytes), a 0x90 exception
    (5 bytes).  Anything else is discarded one byte at a time, so a good frame after
    garbage is never lost.

    Gap mode: pass per-byte timestamps (or one timestamp for a whole chunk) to
    :meth:`feed`, and call :meth:`poll` when no bytes arrive.  A silence of at least
    ``gap_s`` (t3.5) ends the current segment: an incomplete frame before it is
    discarded as ``truncated`` immediately instead of waiting for more bytes.
    (pyserial's ``inter_byte_timeout`` does nothing on POSIX, hence the reader does it.)

    Without timestamps an incomplete candidate is abandoned when a complete valid
    frame is found later in the buffer, or by :meth:`flush`.

    Role: on a half-duplex bus the master also hears its own requests, so both
    requests and responses are recognised by default (``role='both'``); a 0x10
    candidate is first tried as an 8-byte response, then as a request.
    """

    def __init__(
        self,
        *,
        baudrate: int = 1_000_000,
        gap_s: float | None = None,
        role: str = "both",
        slaves: Collection[int] | None = None,
        strict_map: bool = True,
    ) -> None:
        if role not in ("both", "request", "response"):
            raise ValueError(f"role={role!r}: expected 'both', 'request' or 'response'")
        self.gap_s = rtu_gap_seconds(baudrate) if gap_s is None else float(gap_s)
        self.role = role
        self.slaves = None if slaves is None else frozenset(slaves)
        self.strict_map = strict_map
        self._buf = bytearray()
        self._last_t: float | None = None
        self.stats: dict[str, int] = {k: 0 for k in READER_STAT_KEYS}

    # -- public -----------------------------------------------------------------
    def feed(
        self, data: bytes | bytearray, timestamps: float | Sequence[float] | None = None
    ) -> list[bytes]:
        """Add received bytes; return the complete frames found (in order).

        ``timestamps``: None (no timing), one float (time of the whole chunk) or one
        float per byte, in seconds, monotonic.
        """
        data = bytes(data)
        out: list[bytes] = []
        if timestamps is None:
            self._buf += data
            self._scan(out, final=False)
            return out
        if isinstance(timestamps, (int, float)):
            ts: Sequence[float] = [float(timestamps)] * len(data)
        else:
            ts = timestamps
            if len(ts) != len(data):
                raise ValueError(f"{len(ts)} timestamps for {len(data)} bytes: expected one per byte")
        start = 0
        for k, t in enumerate(ts):
            if self._last_t is not None and t - self._last_t >= self.gap_s:
                self._buf += data[start:k]
                start = k
                self._end_segment(out)
            self._last_t = t
        self._buf += data[start:]
        self._scan(out, final=False)
        return out

    def poll(self, now: float) -> list[bytes]:
        """Tell the reader the time; end the segment if the line has been silent >= t3.5."""
        out: list[bytes] = []
        if self._last_t is not None and now - self._last_t >= self.gap_s:
            self._end_segment(out)
            self._last_t = None  # this silence is accounted for
        return out

    def flush(self) -> list[bytes]:
        """End of stream: resolve everything buffered (incomplete data is discarded)."""
        out: list[bytes] = []
        self._scan(out, final=True)
        return out

    @property
    def pending(self) -> int:
        """Number of bytes buffered, waiting for more data or a gap."""
        return len(self._buf)

    # -- internals --------------------------------------------------------------
    def _end_segment(self, out: list[bytes]) -> None:
        self.stats["gaps"] += 1
        self._scan(out, final=True)

    def _frame_length(self, buf: bytearray, i: int, final: bool = False) -> tuple[str, int]:
        """Classify a candidate at ``buf[i]``.

        Returns ``(kind, length)``; kind is 'no' (not a plausible header),
        'more' (need ``length`` bytes but fewer are buffered; length 0 = too few
        bytes to tell whether the header is plausible), 'bad_crc' (complete, CRC wrong), or a frame kind
        'request' / 'response' / 'exception' with its length.

        With ``role='both'`` an 8-byte echo whose CRC is valid can also be the start of a
        request: for some slave / count pairs (slave 48 with 8 joints, ...) the echo's CRC
        low byte equals the request's byte count, and the request's SEQ high byte is then
        the echo's CRC high byte for 256 of the 65536 SEQ values.  Such a candidate is
        a request if its whole length is there with a valid CRC, an echo once the NJ
        register (``strict_map``) or the request's CRC rules the request out, and waits for
        more bytes otherwise; ``final`` (no more bytes will come for it: a gap, flush, or a
        valid frame found later) makes it the echo.
        """
        avail = len(buf) - i
        if avail < 1:
            return "more", 0
        addr = buf[i]
        if addr > 247 or (self.slaves is not None and addr not in self.slaves):
            return "no", 0
        if avail < 2:
            return "more", 0
        func = buf[i + 1]
        want_resp = self.role in ("both", "response")
        want_req = self.role in ("both", "request")
        if func == FUNC_WRITE_MULTIPLE | EXCEPTION_BIT:
            if not want_resp:
                return "no", 0
            if avail < EXCEPTION_LENGTH:
                return "more", EXCEPTION_LENGTH
            return self._crc_kind(buf, i, EXCEPTION_LENGTH, "exception")
        if func != FUNC_WRITE_MULTIPLE:
            return "no", 0
        if avail < 6:
            return "more", 0
        start, count = struct.unpack_from(">HH", buf, i + 2)
        resp_ok = want_resp and addr != 0 and 1 <= count <= MAX_REGISTERS
        req_ok = want_req and 1 <= count <= MAX_REGISTERS
        if self.strict_map:
            map_ok = (
                start == REG_BASE
                and count >= REG_JOINT_BASE + REGS_PER_JOINT
                and (count - REG_JOINT_BASE) % REGS_PER_JOINT == 0
                and (count - REG_JOINT_BASE) // REGS_PER_JOINT <= MAX_JOINTS
            )
            resp_ok = resp_ok and map_ok
            req_ok = req_ok and map_ok
        if not (resp_ok or req_ok):
            return "no", 0
        resp_valid = False
        if resp_ok:
            if avail < RESPONSE_LENGTH:
                return "more", RESPONSE_LENGTH
            kind, n = self._crc_kind(buf, i, RESPONSE_LENGTH, "response")
            if not req_ok:
                return kind, n
            resp_valid = kind == "response"
        # request interpretation
        if avail < 7:
            return "more", 7
        if buf[i + 6] != 2 * count:
            if resp_valid:
                return "response", RESPONSE_LENGTH
            return ("bad_crc", RESPONSE_LENGTH) if resp_ok else ("no", 0)
        length = REQUEST_OVERHEAD + 2 * count
        if resp_valid:  # an echo, or a request whose byte count and SEQ high byte look like its CRC
            n_joints = (count - REG_JOINT_BASE) // REGS_PER_JOINT
            if self.strict_map and avail >= 11 and struct.unpack_from(">H", buf, i + 9)[0] != n_joints:
                return "response", RESPONSE_LENGTH
            if avail < length:
                return ("response", RESPONSE_LENGTH) if final else ("more", length)
            kind, n = self._crc_kind(buf, i, length, "request")
            return (kind, n) if kind == "request" else ("response", RESPONSE_LENGTH)
        if avail < length:
            return "more", length
        return self._crc_kind(buf, i, length, "request")

    @staticmethod
    def _crc_kind(buf: bytearray, i: int, length: int, kind: str) -> tuple[str, int]:
        body = bytes(buf[i : i + length - 2])
        rx = buf[i + length - 2] | (buf[i + length - 1] << 8)
        return (kind, length) if crc16_modbus(body) == rx else ("bad_crc", length)

    def _later_frame(self, buf: bytearray, i: int) -> bool:
        """True if a complete valid frame starts somewhere after position ``i``."""
        for j in range(i + 1, len(buf)):
            kind, _ = self._frame_length(buf, j)
            if kind in ("request", "response", "exception"):
                return True
        return False

    def _drop(self, n: int) -> None:
        del self._buf[:n]
        self.stats["garbage_bytes"] += n

    def _scan(self, out: list[bytes], *, final: bool) -> None:
        """Extract frames from the buffer; with ``final`` nothing more will be appended."""
        buf = self._buf
        while buf:
            kind, length = self._frame_length(buf, 0)
            if kind == "more" and (final or self._later_frame(buf, 0)):
                # nothing more will come for this candidate: an echo that could also have begun a
                # request is an echo now (_frame_length), anything else was cut off
                kind, length = self._frame_length(buf, 0, final=True)
                if kind == "more":
                    if length > 0:  # a plausible header, cut off
                        self.stats["truncated"] += 1
                    self._drop(1)
                    continue
            if kind in ("request", "response", "exception"):
                out.append(bytes(buf[:length]))
                del buf[:length]
                self.stats["frames_ok"] += 1
                self.stats[kind + "s"] += 1
            elif kind == "no":
                self._drop(1)
            elif kind == "bad_crc":
                self.stats["truncated" if self._later_frame_within(buf, length) else "bad_crc"] += 1
                self._drop(1)
            else:  # "more": wait for the rest
                return

    def _later_frame_within(self, buf: bytearray, length: int) -> bool:
        """True if a valid frame starts inside the first ``length`` bytes (after byte 0).

        A failed candidate that overlaps the start of a valid frame was a truncated
        frame (cut off, then the next frame began), not a corrupted one.
        """
        for j in range(1, min(length, len(buf))):
            kind, _ = self._frame_length(buf, j)
            if kind in ("request", "response", "exception"):
                return True
        return False
