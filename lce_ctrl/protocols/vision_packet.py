"""SCI vision packets (camera PC -> controller, 1 Mbaud, 8N1).

Designed to be mirrored in C on the C28x (CHAR_BIT = 16): every field is a whole
number of bytes, little-endian, no bit fields, no padding; floats are IEEE-754
binary32 assembled from 4 bytes into a ``uint32_t`` (then type-punned via a union),
never memcpy'd.

Packet with ``n`` obstacles (``LEN = 19 + 12n``, total ``24 + 12n`` bytes; n = 4 ->
72 bytes, 0.72 ms at 1 Mbaud):

===========  ====  =======  ====================================================
Offset       Size  Type     Field
===========  ====  =======  ====================================================
0            1     u8       SYNC0 = 0xA5
1            1     u8       SYNC1 = 0x5A
2            1     u8       LEN = bytes from SEQ to the end of the obstacle list
3            2     u16 LE   SEQ, +1 mod 65536 per camera frame
5            4     u32 LE   T_US, camera timestamp [us], wraps every 2**32 us
9            4     f32 LE   object x [mm]
13           4     f32 LE   object y [mm]
17           4     f32 LE   object phi [rad]
21           1     u8       N_OBS = n
22 + 12k     4     f32 LE   obstacle k x [mm]
26 + 12k     4     f32 LE   obstacle k y [mm]
30 + 12k     4     f32 LE   obstacle k radius [mm]
22 + 12n     2     u16 LE   CRC-16/CCITT-FALSE over offsets 2 .. 21 + 12n (LEN..last obstacle byte)
===========  ====  =======  ====================================================

Positions only: obstacle and object velocities are estimated by the controller.
CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, not reflected, xorout 0; check value
``crc16_ccitt_false(b"123456789") == 0x29B1``.  The LEN byte limits a packet to
:data:`WIRE_MAX_OBSTACLES` = 19 obstacles; the accepted maximum is a parser parameter.

Acceptance (:class:`VisionParser`), in order: sync pair, LEN = 19 + 12k with
k <= 19 (else ``bad_length`` at once), the whole packet buffered, CRC (else
``bad_crc``), then for a CRC-valid packet (consumed whole): N_OBS consistent with
LEN (else ``bad_length``), values (else ``out_of_range``): all finite, |x|, |y| <= 2000 mm, |phi| <= float32(2*pi), 0 < radius <= 500 mm,
N_OBS <= max_obstacles.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from .errors import CrcError, EncodeError, FieldError, LengthError

__all__ = [
    "SYNC",
    "HEADER_LENGTH",
    "FIXED_PAYLOAD",
    "OBSTACLE_SIZE",
    "CRC_LENGTH",
    "WIRE_MAX_OBSTACLES",
    "DEFAULT_MAX_OBSTACLES",
    "COORD_LIMIT_MM",
    "PHI_LIMIT_RAD",
    "RADIUS_MAX_MM",
    "Obstacle",
    "VisionFrame",
    "crc16_ccitt_false",
    "packet_length",
    "encode_vision",
    "decode_vision",
    "VisionParser",
]

#: The two sync bytes.
SYNC: bytes = b"\xa5\x5a"
#: SYNC0, SYNC1, LEN.
HEADER_LENGTH: int = 3
#: SEQ (2) + T_US (4) + pose (12) + N_OBS (1).
FIXED_PAYLOAD: int = 19
#: x, y, radius as f32.
OBSTACLE_SIZE: int = 12
CRC_LENGTH: int = 2
#: Largest n for which LEN = 19 + 12n fits in one byte.
WIRE_MAX_OBSTACLES: int = (255 - FIXED_PAYLOAD) // OBSTACLE_SIZE
DEFAULT_MAX_OBSTACLES: int = 4
#: Workspace bound for |x|, |y| of object and obstacles.
COORD_LIMIT_MM: float = 2000.0
#: Bound for |phi|: the float32 nearest 2*pi (bits 0x40C90FDB, 6.2831854820251465), so
#: that the float32 comparison in C and this double comparison agree exactly.  Every
#: limit here is exactly representable in float32 for the same reason.
PHI_LIMIT_RAD: float = struct.unpack("<f", bytes.fromhex("db0fc940"))[0]
#: Obstacle radius must be in (0, RADIUS_MAX_MM].
RADIUS_MAX_MM: float = 500.0

_N_OBS_OFFSET: int = HEADER_LENGTH + FIXED_PAYLOAD - 1  # 21


def crc16_ccitt_false(data: bytes | bytearray | memoryview) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, MSB first, no xorout); check 0x29B1."""
    crc = 0xFFFF
    for b in bytes(data):
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def packet_length(n_obstacles: int) -> int:
    """Total bytes of a packet with ``n_obstacles`` (24 + 12n)."""
    return HEADER_LENGTH + FIXED_PAYLOAD + OBSTACLE_SIZE * n_obstacles + CRC_LENGTH


@dataclass(frozen=True)
class Obstacle:
    """One obstacle: centre (x, y) and radius, all in mm."""

    x: float
    y: float
    radius: float


@dataclass(frozen=True)
class VisionFrame:
    """One camera measurement.

    Attributes:
        seq: packet sequence number 0..65535.
        timestamp_us: camera timestamp in microseconds, 0..2**32-1 (wraps).
        x, y: object position [mm]; phi: object orientation [rad].
        obstacles: obstacle list (positions and radii only).
    """

    seq: int
    timestamp_us: int
    x: float
    y: float
    phi: float
    obstacles: tuple[Obstacle, ...] = ()


def _range_problem(
    frame: VisionFrame, max_obstacles: int, coord_limit: float, phi_limit: float, radius_max: float
) -> str | None:
    """Return why ``frame`` is out of range, or None if it is acceptable."""
    if len(frame.obstacles) > max_obstacles:
        return f"{len(frame.obstacles)} obstacles, expected at most {max_obstacles}"
    vals = [("x", frame.x), ("y", frame.y), ("phi", frame.phi)]
    for k, ob in enumerate(frame.obstacles):
        vals += [(f"obstacle[{k}].x", ob.x), (f"obstacle[{k}].y", ob.y), (f"obstacle[{k}].radius", ob.radius)]
    for name, v in vals:
        if not math.isfinite(v):
            return f"{name} is {v!r}, expected a finite number"
    for name, v in vals:
        if name == "phi":
            if abs(v) > phi_limit:
                return f"phi = {v!r} rad, expected |phi| <= {phi_limit}"
        elif name.endswith("radius"):
            if not 0.0 < v <= radius_max:
                return f"{name} = {v!r} mm, expected 0 < radius <= {radius_max}"
        elif abs(v) > coord_limit:
            return f"{name} = {v!r} mm, expected |value| <= {coord_limit}"
    return None


def encode_vision(
    frame: VisionFrame,
    *,
    validate: bool = True,
    max_obstacles: int = WIRE_MAX_OBSTACLES,
) -> bytes:
    """Encode one packet.  Floats are rounded to float32.

    ``validate=False`` skips the range checks (to inject faults on the bench); the
    values must still fit the wire (float32, n <= 19, seq and timestamp in range).

    Raises:
        EncodeError: what is wrong and the expected range.
    """
    n = len(frame.obstacles)
    if n > WIRE_MAX_OBSTACLES:
        raise EncodeError(f"{n} obstacles, the LEN byte allows at most {WIRE_MAX_OBSTACLES}")
    if not 0 <= frame.seq <= 0xFFFF:
        raise EncodeError(f"seq {frame.seq}, expected 0..65535")
    if not 0 <= frame.timestamp_us <= 0xFFFFFFFF:
        raise EncodeError(f"timestamp_us {frame.timestamp_us}, expected 0..2**32-1")
    if validate:
        problem = _range_problem(frame, max_obstacles, COORD_LIMIT_MM, PHI_LIMIT_RAD, RADIUS_MAX_MM)
        if problem:
            raise EncodeError(f"vision frame seq {frame.seq}: {problem}")
    floats = [frame.x, frame.y, frame.phi]
    for ob in frame.obstacles:
        floats += [ob.x, ob.y, ob.radius]
    length = FIXED_PAYLOAD + OBSTACLE_SIZE * n
    try:
        body = (
            struct.pack("<BHI3f", length, frame.seq, frame.timestamp_us, *floats[:3])
            + struct.pack("<B", n)
            + struct.pack(f"<{3 * n}f", *floats[3:])
        )
    except (OverflowError, struct.error) as exc:
        raise EncodeError(f"vision frame seq {frame.seq}: value does not fit float32: {exc}") from exc
    return SYNC + body + struct.pack("<H", crc16_ccitt_false(body))


def decode_vision(
    packet: bytes | bytearray,
    *,
    max_obstacles: int = DEFAULT_MAX_OBSTACLES,
    coord_limit_mm: float = COORD_LIMIT_MM,
    phi_limit_rad: float = PHI_LIMIT_RAD,
    radius_max_mm: float = RADIUS_MAX_MM,
) -> VisionFrame:
    """Decode exactly one complete packet (sync included) and validate it.

    Raises:
        LengthError: sync/LEN/N_OBS/total length inconsistent.
        CrcError: CRC mismatch.
        FieldError: a value out of range (message says which and the allowed range).
    """
    packet = bytes(packet)
    if len(packet) < packet_length(0) or packet[:2] != SYNC:
        raise LengthError(
            f"packet of {len(packet)} bytes starting {packet[:2].hex()}: expected >= "
            f"{packet_length(0)} bytes starting {SYNC.hex()}"
        )
    length = packet[2]
    if (length - FIXED_PAYLOAD) % OBSTACLE_SIZE or not FIXED_PAYLOAD <= length <= FIXED_PAYLOAD + OBSTACLE_SIZE * WIRE_MAX_OBSTACLES:
        raise LengthError(f"LEN = {length}, expected 19 + 12n with n = 0..{WIRE_MAX_OBSTACLES}")
    total = HEADER_LENGTH + length + CRC_LENGTH
    if len(packet) != total:
        raise LengthError(f"packet has {len(packet)} bytes, LEN = {length} implies {total}")
    received = packet[-2] | (packet[-1] << 8)
    computed = crc16_ccitt_false(packet[2:-2])
    if received != computed:
        raise CrcError(
            f"vision CRC 0x{received:04X} received, 0x{computed:04X} computed",
            received=received,
            computed=computed,
        )
    n = packet[_N_OBS_OFFSET]
    if length != FIXED_PAYLOAD + OBSTACLE_SIZE * n:
        raise LengthError(f"N_OBS = {n} but LEN = {length}: expected LEN = {FIXED_PAYLOAD + OBSTACLE_SIZE * n}")
    seq, t_us, x, y, phi = struct.unpack_from("<HI3f", packet, HEADER_LENGTH)
    obs_vals = struct.unpack_from(f"<{3 * n}f", packet, _N_OBS_OFFSET + 1)
    frame = VisionFrame(
        seq=seq,
        timestamp_us=t_us,
        x=x,
        y=y,
        phi=phi,
        obstacles=tuple(Obstacle(*obs_vals[3 * k : 3 * k + 3]) for k in range(n)),
    )
    problem = _range_problem(frame, max_obstacles, coord_limit_mm, phi_limit_rad, radius_max_mm)
    if problem:
        raise FieldError(f"vision packet seq {seq}: {problem}")
    return frame


PARSER_STAT_KEYS: tuple[str, ...] = (
    "frames_ok",  # packets returned
    "bad_length",  # LEN not 19 + 12k (k <= 19), or N_OBS inconsistent with LEN
    "bad_crc",  # complete candidate whose CRC failed
    "out_of_range",  # CRC fine but a value (or N_OBS > max_obstacles) rejected
    "truncated",  # candidate cut short: a CRC-valid packet starts inside it (this
    # takes precedence over bad_length/bad_crc, and abandons an incomplete candidate)
    "garbage_bytes",  # bytes discarded (not part of a returned packet)
    "seq_gaps",  # informational: accepted packet whose SEQ is not previous + 1
)


class VisionParser:
    """Streaming parser: bytes in, validated :class:`VisionFrame` objects out.

    Resynchronisation: after any rejected candidate only its first byte is dropped
    and scanning resumes at the next byte, so a good packet that begins inside
    garbage, a truncated packet or a corrupted packet is still found.  A candidate
    that is incomplete is abandoned as soon as a complete CRC-valid packet is found
    later in the buffer (a truncated packet does not delay the next good one).

    Accounting: every byte fed ends up in exactly one of: a returned packet, the
    ``garbage_bytes`` count, or the buffer (:attr:`pending`).  Each rejected
    candidate is counted once, by reason, in :attr:`stats` (:data:`PARSER_STAT_KEYS`).
    """

    def __init__(
        self,
        *,
        max_obstacles: int = DEFAULT_MAX_OBSTACLES,
        coord_limit_mm: float = COORD_LIMIT_MM,
        phi_limit_rad: float = PHI_LIMIT_RAD,
        radius_max_mm: float = RADIUS_MAX_MM,
    ) -> None:
        if not 0 <= max_obstacles <= WIRE_MAX_OBSTACLES:
            raise ValueError(f"max_obstacles={max_obstacles}: expected 0..{WIRE_MAX_OBSTACLES}")
        self.max_obstacles = max_obstacles
        self.coord_limit_mm = coord_limit_mm
        self.phi_limit_rad = phi_limit_rad
        self.radius_max_mm = radius_max_mm
        self._buf = bytearray()
        self._last_seq: int | None = None
        self.stats: dict[str, int] = {k: 0 for k in PARSER_STAT_KEYS}

    @property
    def pending(self) -> int:
        """Bytes buffered, waiting for the rest of a candidate packet."""
        return len(self._buf)

    def reset(self) -> None:
        """Drop buffered bytes (not counted) and zero the statistics."""
        self._buf.clear()
        self._last_seq = None
        self.stats = {k: 0 for k in PARSER_STAT_KEYS}

    def _classify(self, i: int) -> tuple[str, int]:
        """Classify the candidate at ``self._buf[i]``: ('no'|'more'|'bad_length'|'bad_crc'|'ok', total length)."""
        buf = self._buf
        avail = len(buf) - i
        if buf[i] != SYNC[0]:
            return "no", 0
        if avail < 2:
            return "more", 0
        if buf[i + 1] != SYNC[1]:
            return "no", 0
        if avail < 3:
            return "more", 0
        length = buf[i + 2]
        if (length - FIXED_PAYLOAD) % OBSTACLE_SIZE or not FIXED_PAYLOAD <= length <= FIXED_PAYLOAD + OBSTACLE_SIZE * WIRE_MAX_OBSTACLES:
            return "bad_length", 0
        total = HEADER_LENGTH + length + CRC_LENGTH
        if avail < total:
            return "more", total
        rx = buf[i + total - 2] | (buf[i + total - 1] << 8)
        if crc16_ccitt_false(buf[i + 2 : i + total - 2]) != rx:
            return "bad_crc", total
        return "ok", total

    def _valid_after(self, start: int, stop: int) -> bool:
        """True if a complete CRC-valid candidate starts at some index in [start, stop)."""
        buf = self._buf
        j = buf.find(SYNC[0], start, stop)
        while j >= 0:
            if self._classify(j)[0] == "ok":
                return True
            j = buf.find(SYNC[0], j + 1, stop)
        return False

    def feed(self, data: bytes | bytearray) -> list[VisionFrame]:
        """Add received bytes; return the packets completed by them, in order.

        The bytes are taken one at a time, as the firmware's parser (``fw_vision.c``) takes them, so
        the verdicts and statistics do not depend on how the stream was cut into reads: a damaged
        packet followed by a good one is 'bad_crc' whether both came in one read or octet by octet.
        """
        out: list[VisionFrame] = []
        for octet in bytes(data):
            self._buf.append(octet)
            self._scan(out)
        return out

    def _scan(self, out: list[VisionFrame]) -> None:
        """Classify what the buffer holds now; append completed packets to ``out``."""
        buf = self._buf
        while buf:
            kind, total = self._classify(0)
            if kind == "no":
                j = buf.find(SYNC[0], 1)
                n = len(buf) if j < 0 else j
                del buf[:n]
                self.stats["garbage_bytes"] += n
                continue
            if kind == "more":
                if total and self._valid_after(1, len(buf)):
                    self._reject("truncated")
                    continue
                break
            if kind == "bad_length":
                # the "LEN" byte may be the first byte of the next packet (cut after 2 bytes)
                self._reject("truncated" if self._valid_after(1, HEADER_LENGTH) else "bad_length")
                continue
            if kind == "bad_crc":
                self._reject("truncated" if self._valid_after(1, total) else "bad_crc")
                continue
            packet = bytes(buf[:total])
            try:
                frame = decode_vision(
                    packet,
                    max_obstacles=self.max_obstacles,
                    coord_limit_mm=self.coord_limit_mm,
                    phi_limit_rad=self.phi_limit_rad,
                    radius_max_mm=self.radius_max_mm,
                )
            except (FieldError, LengthError) as exc:
                # CRC-valid, hence a genuine packet with unacceptable content: the
                # whole packet is consumed (nothing to resynchronise inside it).
                del buf[:total]
                self.stats["garbage_bytes"] += total
                self.stats["out_of_range" if isinstance(exc, FieldError) else "bad_length"] += 1
                continue
            del buf[:total]
            self.stats["frames_ok"] += 1
            if self._last_seq is not None and frame.seq != (self._last_seq + 1) & 0xFFFF:
                self.stats["seq_gaps"] += 1
            self._last_seq = frame.seq
            out.append(frame)

    def _reject(self, reason: str) -> None:
        """Count a rejected candidate and drop its first byte only (resync from the next)."""
        self.stats[reason] += 1
        del self._buf[:1]
        self.stats["garbage_bytes"] += 1
