"""CAN joint-state feedback (drives -> controller), specified by ``joint_feedback.dbc``.

The DBC file next to this module is the single source of truth for the bit layout;
this module never packs bits itself, it calls cantools' encoder/decoder on the
database.  The constants below only *name* what the DBC says (and are checked against
it at import time, so the two cannot drift apart).

Bus: classic CAN, 1 Mbit/s, standard 11-bit identifiers, DLC 8, one frame per joint
per feedback period (nominal 20 ms, the control period).

=========  ======  =====  ======  ===========================================
Bytes      Bits    Type   Scale   Signal
=========  ======  =====  ======  ===========================================
0..3       0..31   int32  1e-6    ``Position`` [rad], little-endian
4..5       32..47  int16  1e-3    ``Velocity`` [rad/s], little-endian
6          48      bit    -       ``Enabled`` (1 = drive enabled)
6          49      bit    -       ``Fault``   (1 = drive fault)
6          50      bit    -       ``Limit``   (1 = at a position/rate limit)
6          51..55  -      -       reserved, sent as 0, ignored on receive
7          56..59  uint4  -       ``Counter``: rolling, +1 mod 16 per period
7          60..63  -      -       reserved, sent as 0, ignored on receive
=========  ======  =====  ======  ===========================================

Identifiers: ``JointState_k`` = 0x100 + k for k = 1..8, i.e. the Python API's
0-based joint index ``j`` uses identifier ``0x101 + j``.  0x100 is reserved for a
future drive-chain heartbeat.

Why these scales: int32 * 1e-6 rad gives 1 urad resolution (far below any encoder a
plant emulates, so the wire never limits accuracy) over +-2147 rad (multi-turn);
for |theta| <= 2*pi the raw value is below 2**24, so the C side's ``(float)raw`` is
exact.  int16 * 1e-3 rad/s covers -32.768..32.767 rad/s at 1 mrad/s.

Status byte 6 equals :class:`DriveStatus` as an integer (bit 0 enabled, bit 1 fault,
bit 2 limit), which makes the C decoder a mask.
"""

from __future__ import annotations

import enum
import math
import struct
from dataclasses import dataclass, field
from importlib import resources
from typing import Any

import cantools
import cantools.database

from .errors import DecodeError, EncodeError, LengthError

__all__ = [
    "DBC_PATH",
    "BASE_ID",
    "MAX_JOINTS",
    "DEFAULT_JOINTS",
    "DLC",
    "POSITION_SCALE",
    "VELOCITY_SCALE",
    "COUNTER_MODULO",
    "DriveStatus",
    "JointState",
    "JointVector",
    "FeedbackAssembler",
    "load_database",
    "arbitration_id",
    "joint_index",
    "encode_joint_state",
    "decode_frame",
    "candump_line",
    "raw_to_float32",
]

#: Path of the DBC file (inside the installed package).
DBC_PATH: str = str(resources.files(__package__).joinpath("joint_feedback.dbc"))
#: Identifier of joint index 0 is BASE_ID + 1 (JointState_1); joint j uses BASE_ID + 1 + j.
BASE_ID: int = 0x100
#: The DBC defines JointState_1..JointState_8.
MAX_JOINTS: int = 8
#: The robot of the paper has 7 joints.
DEFAULT_JOINTS: int = 7
#: Every JointState frame carries exactly 8 data bytes.
DLC: int = 8
#: Position LSB in rad (int32 raw).
POSITION_SCALE: float = 1e-6
#: Velocity LSB in rad/s (int16 raw).
VELOCITY_SCALE: float = 1e-3
#: The rolling counter is 4 bits wide.
COUNTER_MODULO: int = 16


class DriveStatus(enum.IntFlag):
    """Drive status bits; the integer value is data byte 6 of the frame."""

    NONE = 0
    ENABLED = 0x01
    FAULT = 0x02
    LIMIT = 0x04


_STATUS_SIGNALS: tuple[tuple[str, DriveStatus], ...] = (
    ("Enabled", DriveStatus.ENABLED),
    ("Fault", DriveStatus.FAULT),
    ("Limit", DriveStatus.LIMIT),
)

_DB_CACHE: list[cantools.database.can.Database] = []


def load_database() -> cantools.database.can.Database:
    """Load (once) and return the joint-feedback DBC as a cantools database."""
    if not _DB_CACHE:
        db = cantools.database.load_file(DBC_PATH, strict=True)
        assert isinstance(db, cantools.database.can.Database)
        _check_database(db)
        _DB_CACHE.append(db)
    return _DB_CACHE[0]


def _check_database(db: cantools.database.can.Database) -> None:
    """Fail loudly if the DBC and this module's constants disagree."""
    for j in range(MAX_JOINTS):
        msg = db.get_message_by_name(f"JointState_{j + 1}")
        sig = {s.name: s for s in msg.signals}
        ok = (
            msg.frame_id == BASE_ID + 1 + j
            and not msg.is_extended_frame
            and msg.length == DLC
            and math.isclose(sig["Position"].scale, POSITION_SCALE)
            and math.isclose(sig["Velocity"].scale, VELOCITY_SCALE)
            and sig["Counter"].length == 4
        )
        if not ok:
            raise RuntimeError(
                f"{DBC_PATH}: JointState_{j + 1} does not match the layout documented in "
                f"{__name__} (expected id 0x{BASE_ID + 1 + j:03X}, DLC {DLC}, scales "
                f"{POSITION_SCALE}/{VELOCITY_SCALE}, 4-bit counter)"
            )


def arbitration_id(joint: int) -> int:
    """CAN identifier of the frame of 0-based ``joint`` (0 -> 0x101)."""
    if not 0 <= joint < MAX_JOINTS:
        raise EncodeError(f"joint index {joint} out of range: expected 0..{MAX_JOINTS - 1}")
    return BASE_ID + 1 + joint


def joint_index(arbitration_id: int) -> int | None:
    """0-based joint index of a JointState identifier, or None for any other identifier."""
    j = arbitration_id - BASE_ID - 1
    return j if 0 <= j < MAX_JOINTS else None


def raw_to_float32(raw: int, scale: float) -> float:
    """Convert a raw integer to physical units exactly as the float-only C firmware does.

    C: ``(float)raw / DIVf`` with DIV = 1 / scale (1e6 for positions, 1000 for
    velocities, both exact in float32). A float32 division computed in double and
    rounded once to float32 is the correctly rounded float32 quotient, so this
    reproduces the C result bit for bit. For |raw| <= 2^24 (positions within
    16.78 rad, far beyond any joint limit) it also equals float32 of cantools'
    double ``raw * scale`` that the harness feeds the core; beyond, ``(float)raw``
    itself rounds and the two can differ by 1 ULP (``tests/test_protocols_can.py``).
    """
    f = struct.unpack("<f", struct.pack("<f", float(raw)))[0]
    div = struct.unpack("<f", struct.pack("<f", float(round(1.0 / scale))))[0]
    return float(struct.unpack("<f", struct.pack("<f", f / div))[0])


@dataclass(frozen=True)
class JointState:
    """One decoded JointState frame.

    Attributes:
        joint: 0-based joint index (frame JointState_{joint+1}).
        position: rad, ``position_raw * 1e-6`` in double (cantools scaling).
        velocity: rad/s, ``velocity_raw * 1e-3`` in double.
        status: drive status bits.
        counter: rolling counter 0..15.
        position_raw: the int32 on the wire.
        velocity_raw: the int16 on the wire.
    """

    joint: int
    position: float
    velocity: float
    status: DriveStatus
    counter: int
    position_raw: int
    velocity_raw: int

    @property
    def position_f32(self) -> float:
        """Position as the float32 C decoder computes it (``(float)raw / 1.0e6f``)."""
        return raw_to_float32(self.position_raw, POSITION_SCALE)

    @property
    def velocity_f32(self) -> float:
        """Velocity as the float32 C decoder computes it (``(float)raw / 1000.0f``)."""
        return raw_to_float32(self.velocity_raw, VELOCITY_SCALE)


def encode_joint_state(
    joint: int,
    position: float,
    velocity: float,
    status: DriveStatus | int = DriveStatus.ENABLED,
    counter: int = 0,
) -> tuple[int, bytes]:
    """Encode one JointState frame with cantools; return ``(arbitration_id, data)``.

    ``position``/``velocity`` are rounded to the nearest LSB (1e-6 rad, 1e-3 rad/s).
    ``counter`` is taken modulo 16 so callers may pass a free-running period count.

    Raises:
        EncodeError: joint index outside 0..7, non-finite value, value outside the
            signal range (-2147.483648..2147.483647 rad, -32.768..32.767 rad/s: the
            int32 / int16 raw ranges), or unknown status bits.
    """
    frame_id = arbitration_id(joint)
    for name, value, lo, hi in (
        ("position", position, -2147.483648, 2147.483647),
        ("velocity", velocity, -32.768, 32.767),
    ):
        if not math.isfinite(value):
            raise EncodeError(f"joint {joint}: {name} is {value!r}, expected a finite number")
        if not lo <= value <= hi:
            raise EncodeError(
                f"joint {joint}: {name} {value!r} outside the wire range {lo}..{hi}"
            )
    status_i = int(status)
    if status_i & ~int(DriveStatus.ENABLED | DriveStatus.FAULT | DriveStatus.LIMIT):
        raise EncodeError(f"joint {joint}: status 0x{status_i:X} has bits other than 0x07")
    flags = DriveStatus(status_i)
    signals: dict[str, Any] = {
        "Position": float(position),
        "Velocity": float(velocity),
        "Counter": int(counter) % COUNTER_MODULO,
    }
    for name, bit in _STATUS_SIGNALS:
        signals[name] = 1 if flags & bit else 0
    msg = load_database().get_message_by_frame_id(frame_id)
    try:
        data = msg.encode(signals, strict=True)
    except Exception as exc:  # cantools raises EncodeError/ValueError subclasses
        raise EncodeError(f"joint {joint}: cantools could not encode {signals}: {exc}") from exc
    return frame_id, bytes(data)


def decode_frame(arbitration_id: int, data: bytes | bytearray) -> JointState | None:
    """Decode a received frame; return None if the identifier is not a JointState frame.

    Raises:
        LengthError: a JointState identifier with other than 8 data bytes.
        DecodeError: cantools failed to decode the payload.
    """
    joint = joint_index(arbitration_id)
    if joint is None:
        return None
    if len(data) != DLC:
        raise LengthError(
            f"frame 0x{arbitration_id:03X} (JointState_{joint + 1}) has {len(data)} data "
            f"bytes, expected {DLC}"
        )
    msg = load_database().get_message_by_frame_id(arbitration_id)
    try:
        raw = msg.decode(bytes(data), decode_choices=False, scaling=False)
    except Exception as exc:
        raise DecodeError(f"frame 0x{arbitration_id:03X}: cantools decode failed: {exc}") from exc
    phys = msg.decode(bytes(data), decode_choices=False, scaling=True)
    status = DriveStatus.NONE
    for name, bit in _STATUS_SIGNALS:
        if int(raw[name]):
            status |= bit
    return JointState(
        joint=joint,
        position=float(phys["Position"]),
        velocity=float(phys["Velocity"]),
        status=status,
        counter=int(raw["Counter"]),
        position_raw=int(raw["Position"]),
        velocity_raw=int(raw["Velocity"]),
    )


#: candump's error-frame flag and class (``linux/can/error.h``), as python-can writes error frames
CAN_ERR_FLAG: int = 0x20000000
CAN_ERR_BUSERROR: int = 0x00000080


def candump_line(
    timestamp: float,
    channel: str,
    arbitration_id: int,
    data: bytes | bytearray,
    *,
    extended: bool | None = None,
    remote: bool = False,
    error: bool = False,
    dlc: int = 0,
) -> str:
    """Format one frame as a candump ``-l`` log line, e.g. ``(0.000000) vcan0 101#0011...``.

    This is the format ``python -m cantools decode`` and can-utils read.  The frame type is
    in the identifier's width and the data field, as candump writes it: an extended frame
    has 8 hex digits whatever its value (``00000101#...``: not JointState_1), a remote frame
    ``#R`` followed by its requested length ``dlc`` when that is 1-8 (``#R8``, as can-utils
    writes it; a remote frame carries no data), an error frame python-can's ``20000080#``.
    ``extended=None``: extended if the identifier does not fit 11 bits.
    """
    if error:
        return f"({timestamp:.6f}) {channel} {CAN_ERR_FLAG | CAN_ERR_BUSERROR:08X}#{bytes(data).hex().upper()}"
    if extended is None:
        extended = arbitration_id > 0x7FF
    width = 8 if extended else 3
    payload = ("R" + (f"{dlc:X}" if 0 < dlc <= 8 else "")) if remote else bytes(data).hex().upper()
    return f"({timestamp:.6f}) {channel} {arbitration_id:0{width}X}#{payload}"


@dataclass(frozen=True)
class JointVector:
    """The joint state of all joints at one instant, as the controller consumes it.

    Attributes:
        position, velocity: per joint, physical units (double scaling).
        status: per-joint drive status.
        counter: per-joint last accepted rolling counter.
        fresh: per joint, True if a new frame (advanced counter) arrived since the
            previous vector was taken; False means the value is stale (held).
        states: the underlying decoded frames.
    """

    position: tuple[float, ...]
    velocity: tuple[float, ...]
    status: tuple[DriveStatus, ...]
    counter: tuple[int, ...]
    fresh: tuple[bool, ...]
    states: tuple[JointState, ...] = field(repr=False)

    @property
    def complete(self) -> bool:
        """True if every joint is fresh."""
        return all(self.fresh)


STAT_KEYS: tuple[str, ...] = (
    "frames",  # every frame offered to feed()
    "accepted",  # JointState frames whose data was taken
    "ignored_id",  # identifier is not JointState_1..8 (other traffic on the bus)
    "joint_out_of_range",  # JointState_k with k > n_joints
    "bad_length",  # JointState identifier with DLC != 8
    "bad_frame",  # extended id, remote or error frame where a JointState id was expected
    "repeated",  # counter equal to the previous one: stale duplicate, data ignored
    "skipped",  # counter advanced by more than 1 (events)
    "missed_frames",  # sum over skip events of the counter values that never arrived
    "superseded",  # a fresh sample replaced by a newer one before it was consumed
    "vectors",  # complete vectors returned by feed()
    "snapshots",  # vectors returned by snapshot()
    "stale",  # joints with no new frame since the previous snapshot() (none in a complete vector either)
)


class FeedbackAssembler:
    """Collect JointState frames into full joint vectors and police the rolling counters.

    Two ways to consume (use one, or both):

    * event driven: :meth:`feed` returns a :class:`JointVector` as soon as every
      joint has delivered a fresh frame since the previous vector;
    * tick driven (the fixed-step controller): :meth:`snapshot` returns the latest
      value of every joint at the tick, with per-joint ``fresh`` flags (new since
      the previous vector), and counts as ``stale`` every joint that got no new
      frame since the previous snapshot (a complete vector from :meth:`feed` in
      between counts as new: a fault-free bus has 0 stale joints).

    Counter rule, per joint, with ``d = (counter - previous) mod 16``: ``d == 0`` is a
    repeated (stale) frame and its data is ignored; ``d == 1`` is normal; ``d >= 2``
    is a skip of ``d - 1`` frames (the data is accepted).  16 lost frames in a row
    look like a repeat; that ambiguity is inherent to a 4-bit counter.

    ``stats`` counts every outcome by reason (keys in :data:`STAT_KEYS`).
    """

    def __init__(self, n_joints: int = DEFAULT_JOINTS) -> None:
        if not 1 <= n_joints <= MAX_JOINTS:
            raise ValueError(f"n_joints={n_joints}: expected 1..{MAX_JOINTS} (the DBC's range)")
        self.n_joints = n_joints
        self.stats: dict[str, int] = {}
        self._latest: list[JointState | None] = []
        self._fresh: list[bool] = []
        self._in_vector: list[bool] = []  # delivered in a complete vector since the last snapshot
        self.reset()

    def reset(self) -> None:
        """Forget all joint data and zero the statistics."""
        self.stats = {k: 0 for k in STAT_KEYS}
        self._latest = [None] * self.n_joints
        self._fresh = [False] * self.n_joints
        self._in_vector = [False] * self.n_joints

    def feed_message(self, msg: Any) -> JointVector | None:
        """Feed a python-can ``can.Message`` (checks it is a standard data frame)."""
        if getattr(msg, "is_error_frame", False) or getattr(msg, "is_remote_frame", False) or getattr(
            msg, "is_extended_id", False
        ):
            self.stats["frames"] += 1
            if joint_index(int(msg.arbitration_id)) is not None:
                self.stats["bad_frame"] += 1
            else:
                self.stats["ignored_id"] += 1
            return None
        return self.feed(int(msg.arbitration_id), bytes(msg.data))

    def feed(self, arbitration_id: int, data: bytes | bytearray) -> JointVector | None:
        """Process one received frame; return a complete vector when one is ready."""
        self.stats["frames"] += 1
        try:
            state = decode_frame(arbitration_id, data)
        except LengthError:
            self.stats["bad_length"] += 1
            return None
        if state is None:
            self.stats["ignored_id"] += 1
            return None
        if state.joint >= self.n_joints:
            self.stats["joint_out_of_range"] += 1
            return None
        prev = self._latest[state.joint]
        if prev is not None:
            d = (state.counter - prev.counter) % COUNTER_MODULO
            if d == 0:
                self.stats["repeated"] += 1
                return None
            if d > 1:
                self.stats["skipped"] += 1
                self.stats["missed_frames"] += d - 1
        if self._fresh[state.joint]:
            self.stats["superseded"] += 1
        self._latest[state.joint] = state
        self._fresh[state.joint] = True
        self.stats["accepted"] += 1
        if all(self._fresh):
            self.stats["vectors"] += 1
            self._in_vector = [True] * self.n_joints
            return self._take()
        return None

    @property
    def pending_fresh(self) -> tuple[bool, ...]:
        """Per joint: a new frame arrived since the last vector (what the next snapshot flags fresh)."""
        return tuple(self._fresh)

    def snapshot(self) -> JointVector | None:
        """Return the latest state of all joints now (None until every joint was seen once).

        Joints without a new frame since the previous vector are flagged not fresh;
        those without one since the previous snapshot either (not fresh and not in
        a complete vector from :meth:`feed` since) are counted in ``stats['stale']``.
        """
        stale = sum(1 for f, v in zip(self._fresh, self._in_vector) if not (f or v))
        self.stats["stale"] += stale
        self._in_vector = [False] * self.n_joints
        if any(s is None for s in self._latest):
            return None
        self.stats["snapshots"] += 1
        return self._take()

    def _take(self) -> JointVector:
        """Build a vector from the latest states and clear the fresh flags."""
        states = tuple(s for s in self._latest if s is not None)
        vec = JointVector(
            position=tuple(s.position for s in states),
            velocity=tuple(s.velocity for s in states),
            status=tuple(s.status for s in states),
            counter=tuple(s.counter for s in states),
            fresh=tuple(self._fresh),
            states=states,
        )
        self._fresh = [False] * self.n_joints
        return vec


load_database()  # validate the DBC against the constants at import time
