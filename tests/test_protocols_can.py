"""CAN joint-state feedback: DBC codec round trips, golden vectors, standard tools, assembler."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import can
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from lce_ctrl.protocols import can_feedback as cf
from lce_ctrl.protocols.can_feedback import DriveStatus, FeedbackAssembler
from lce_ctrl.protocols.errors import EncodeError, LengthError


@given(
    joint=st.integers(0, cf.MAX_JOINTS - 1),
    position=st.floats(-2147.0, 2147.0),
    velocity=st.floats(-32.768, 32.767),
    status=st.integers(0, 7),
    counter=st.integers(0, 10_000),
)
def test_round_trip(joint: int, position: float, velocity: float, status: int, counter: int) -> None:
    """Every encodable state decodes to itself within half an LSB."""
    fid, data = cf.encode_joint_state(joint, position, velocity, DriveStatus(status), counter)
    assert fid == 0x101 + joint and len(data) == 8
    st_ = cf.decode_frame(fid, data)
    assert st_ is not None
    assert st_.joint == joint
    assert abs(st_.position - position) <= 0.5e-6 + 1e-12
    assert abs(st_.velocity - velocity) <= 0.5e-3 + 1e-12
    assert st_.status == DriveStatus(status)
    assert st_.counter == counter % 16
    assert data[6] == status and data[7] == counter % 16  # status byte = flags, counter low nibble


def test_golden_vector() -> None:
    """Fixed vector for the C codec's unit test (little-endian int32/int16, status, counter)."""
    fid, data = cf.encode_joint_state(0, 1.5, -0.25, DriveStatus.ENABLED | DriveStatus.LIMIT, 7)
    assert fid == 0x101
    assert data == bytes.fromhex("60E3160006FF0507")
    fid, data = cf.encode_joint_state(6, -6.283185, 12.345, DriveStatus.FAULT, 15)
    assert fid == 0x107
    assert data == (-6283185).to_bytes(4, "little", signed=True) + (12345).to_bytes(2, "little", signed=True) + b"\x02\x0f"


def test_float32_conversion_matches_c() -> None:
    """position_f32 equals float32(raw) / 1e6f computed in float32 (the firmware's decoder)."""
    for raw in (0, 1, -1, 1234567, -6283185, 6283185, 16777215):
        data = raw.to_bytes(4, "little", signed=True) + b"\x00\x00\x01\x00"
        s = cf.decode_frame(0x101, data)
        assert s is not None
        expect = np.float32(raw) / np.float32(1e6)
        assert np.float32(s.position_f32) == expect
        assert np.float32(s.position_f32) == np.float32(raw * 1e-6)  # what the harness feeds the core


def test_decode_rejects_and_ignores() -> None:
    """Unknown ids give None; a JointState id with the wrong DLC raises with a clear message."""
    assert cf.decode_frame(0x200, bytes(8)) is None
    assert cf.decode_frame(0x100, bytes(8)) is None
    with pytest.raises(LengthError, match="expected 8"):
        cf.decode_frame(0x101, bytes(7))


@pytest.mark.parametrize(
    "args, reason",
    [
        ((8, 0.0, 0.0), "joint index 8 out of range"),
        ((0, float("nan"), 0.0), "position is nan"),
        ((0, 0.0, float("inf")), "velocity is inf"),
        ((0, 3000.0, 0.0), "position 3000.0 outside the wire range"),
        ((0, 0.0, 40.0), "velocity 40.0 outside the wire range"),
        ((0, 0.0, -32.769), "velocity -32.769 outside the wire range"),
        ((0, 0.0, 32.768), "velocity 32.768 outside the wire range"),
        ((0, -2147.483649, 0.0), "position -2147.483649 outside the wire range"),
        ((0, 2147.483648, 0.0), "position 2147.483648 outside the wire range"),
    ],
)
def test_encode_errors(args: tuple[int, float, float], reason: str) -> None:
    """Out-of-range inputs raise EncodeError instead of wrapping silently, refused by the encoder's
    own range check (not left to cantools)."""
    with pytest.raises(EncodeError, match=reason):
        cf.encode_joint_state(*args)
    with pytest.raises(EncodeError, match="bits other than"):
        cf.encode_joint_state(0, 0.0, 0.0, 0x08)


def test_the_whole_raw_range_encodes_as_the_dbc_says() -> None:
    """int32 / int16 raw limits: -2147.483648..2147.483647 rad and -32.768..32.767 rad/s."""
    for pos, vel in ((-2147.483648, -32.768), (2147.483647, 32.767)):
        fid, data = cf.encode_joint_state(0, pos, vel)
        st_ = cf.decode_frame(fid, data)
        assert st_.position == pytest.approx(pos, abs=1e-6) and st_.velocity == pytest.approx(vel, abs=1e-3)


def _log(tmp_path: Path, n: int = 7) -> tuple[Path, list[tuple[int, bytes]]]:
    frames = [cf.encode_joint_state(j, 0.1 * (j + 1), -0.01 * j, DriveStatus.ENABLED, 3) for j in range(n)]
    path = tmp_path / "feedback.log"
    path.write_text(
        "".join(cf.candump_line(0.001 * k, "vcan0", fid, data) + "\n" for k, (fid, data) in enumerate(frames))
    )
    return path, frames


def test_cantools_cli_decodes_candump_log(tmp_path: Path) -> None:
    """`python -m cantools decode <dbc> < log` decodes the candump lines we write."""
    path, _ = _log(tmp_path)
    first = path.read_text().splitlines()[0]
    assert first.startswith("(0.000000) vcan0 101#")
    res = subprocess.run(
        [sys.executable, "-m", "cantools", "decode", "--single-line", cf.DBC_PATH],
        stdin=path.open(),
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    )
    lines = res.stdout.splitlines()
    assert len(lines) == 7
    for j, line in enumerate(lines):
        m = re.search(
            rf"JointState_{j + 1}\(Position: (\S+) rad, Velocity: (\S+) rad/s, "
            r"Enabled: 1, Fault: 0, Limit: 0, Counter: 3\)",
            line,
        )
        assert m, line
        assert float(m.group(1)) == pytest.approx(0.1 * (j + 1), abs=1e-9)
        assert float(m.group(2)) == pytest.approx(-0.01 * j, abs=1e-9)


def test_python_can_log_reader_into_assembler(tmp_path: Path) -> None:
    """python-can reads our log; the assembler turns it into one complete vector."""
    path, _ = _log(tmp_path)
    asm = FeedbackAssembler()
    vectors = [v for msg in can.CanutilsLogReader(str(path)) if (v := asm.feed_message(msg)) is not None]
    assert len(vectors) == 1
    assert vectors[0].complete
    assert vectors[0].position == pytest.approx([0.1 * (j + 1) for j in range(7)], abs=1e-9)


def _period(asm: FeedbackAssembler, counter: int, joints: range | list[int] | None = None) -> list[cf.JointVector]:
    out = []
    for j in joints if joints is not None else range(asm.n_joints):
        v = asm.feed(*cf.encode_joint_state(j, 0.01 * j + 0.001 * counter, 0.0, DriveStatus.ENABLED, counter))
        if v is not None:
            out.append(v)
    return out


def test_assembler_counters_and_stats() -> None:
    """Repeated, skipped, superseded, stale and foreign frames are counted by reason."""
    asm = FeedbackAssembler(n_joints=7)
    assert _period(asm, 0)[0].counter == (0,) * 7
    assert len(_period(asm, 1)) == 1
    # joint 2 repeats its counter: ignored, the period stays incomplete
    assert _period(asm, 2, [0, 1]) == []
    asm.feed(*cf.encode_joint_state(2, 9.9, 0.0, DriveStatus.ENABLED, 1))
    assert asm.stats["repeated"] == 1
    # joint 3 jumps 1 -> 5: a skip of 3 frames, data accepted
    assert _period(asm, 2, [2]) == []
    asm.feed(*cf.encode_joint_state(3, 0.5, 0.0, DriveStatus.ENABLED, 5))
    assert asm.stats["skipped"] == 1 and asm.stats["missed_frames"] == 3
    # joint 0 sends again before the period completed: superseded
    assert _period(asm, 3, [0]) == []
    assert asm.stats["superseded"] == 1
    v = _period(asm, 2, [4, 5, 6])
    assert len(v) == 1 and v[0].complete and v[0].counter == (3, 2, 2, 5, 2, 2, 2)
    # a tick after that complete vector: nothing is stale (every joint came in the vector)
    assert asm.snapshot() is not None and asm.stats["stale"] == 0
    # tick-driven: only joints 0 and 1 refreshed -> 5 stale
    _period(asm, 4, [0, 1])
    snap = asm.snapshot()
    assert snap is not None and snap.fresh == (True, True, False, False, False, False, False)
    assert asm.stats["stale"] == 5
    # other traffic
    asm.feed(0x7FF, b"\x00")
    asm.feed(*cf.encode_joint_state(7, 0.0, 0.0))  # JointState_8 with n_joints=7
    asm.feed(0x102, bytes(4))
    asm.feed_message(can.Message(arbitration_id=0x101, data=bytes(8), is_extended_id=True))
    assert asm.stats["ignored_id"] == 1
    assert asm.stats["joint_out_of_range"] == 1
    assert asm.stats["bad_length"] == 1
    assert asm.stats["bad_frame"] == 1
    assert asm.stats["vectors"] == 3 and asm.stats["snapshots"] == 2


def test_snapshot_before_all_joints_seen() -> None:
    """No vector is produced until every joint has reported once."""
    asm = FeedbackAssembler(n_joints=3)
    _period(asm, 0, [0, 1])
    assert asm.snapshot() is None
    with pytest.raises(ValueError):
        FeedbackAssembler(n_joints=9)


def test_candump_lines_keep_the_frame_type(tmp_path: Path) -> None:
    """Extended, remote and error frames are written the way candump / python-can write them."""
    import can

    lines = [cf.candump_line(0.0, "vcan0", 0x101, b"\x01\x02"),
             cf.candump_line(0.1, "vcan0", 0x101, b"\x01\x02", extended=True),
             cf.candump_line(0.2, "vcan0", 0x101, b"", remote=True),
             cf.candump_line(0.3, "vcan0", 0x101, bytes(8), error=True),
             cf.candump_line(0.4, "vcan0", 0x12345, b""),
             cf.candump_line(0.5, "vcan0", 0x102, b"", remote=True, dlc=8)]
    assert [ln.split()[2] for ln in lines] == ["101#0102", "00000101#0102", "101#R", "20000080#" + "00" * 8,
                                               "00012345#", "102#R8"]
    path = tmp_path / "x.log"
    path.write_text("\n".join(lines) + "\n")
    back = list(can.CanutilsLogReader(str(path)))
    assert [(m.is_extended_id, m.is_remote_frame, m.is_error_frame) for m in back] == [
        (False, False, False), (True, False, False), (False, True, False), (True, False, True), (True, False, False),
        (False, True, False)]
    assert back[-1].dlc == 8 and back[2].dlc == 0  # a remote frame's requested length survives the log


# -- review-proto: edges the tests above left open (mutation review) ----------------------------------


def test_decode_a_hand_built_frame_ignores_the_reserved_bits() -> None:
    """Raw -1 / -1, status byte 0xFF and counter byte 0xF3: bits 51..55 and 60..63 are reserved, ignored."""
    s = cf.decode_frame(0x108, bytes.fromhex("FFFFFFFF FFFF FF F3"))
    assert s is not None
    assert (s.joint, s.position_raw, s.velocity_raw, s.counter) == (7, -1, -1, 3)
    assert s.status == DriveStatus.ENABLED | DriveStatus.FAULT | DriveStatus.LIMIT
    assert s.position == pytest.approx(-1e-6, abs=1e-15) and s.velocity == pytest.approx(-1e-3, abs=1e-15)
    s = cf.decode_frame(0x101, bytes.fromhex("40420F00 E803 02 00"))  # 1000000 urad, 1000 mrad/s, fault only
    assert s is not None and (s.position, s.velocity, s.status) == (pytest.approx(1.0), pytest.approx(1.0),
                                                                     DriveStatus.FAULT)


def test_only_the_eight_jointstate_ids_are_decoded() -> None:
    """0x101..0x108 are JointState_1..8; 0x100 and 0x109 are other traffic (None), whatever their length."""
    assert [cf.joint_index(i) for i in (0x100, 0x101, 0x108, 0x109)] == [None, 0, 7, None]
    assert cf.decode_frame(0x109, bytes(8)) is None
    assert cf.decode_frame(0x109, bytes(3)) is None
    assert cf.arbitration_id(7) == 0x108
    with pytest.raises(EncodeError, match="expected 0..7"):
        cf.arbitration_id(-1)


@pytest.mark.parametrize("n", [0, 1, 7, 9])
def test_decode_rejects_every_length_but_8(n: int) -> None:
    """A JointState id with more data bytes than 8 is as wrong as one with fewer."""
    with pytest.raises(LengthError, match=f"has {n} data bytes, expected 8"):
        cf.decode_frame(0x101, bytes(n))


def test_assembler_a_single_lost_frame_is_a_skip() -> None:
    """d = 2 (one frame lost) is a skip of 1; the counter wraps 15 -> 0 without a skip."""
    asm = FeedbackAssembler(n_joints=1)
    for counter in (14, 15, 0):  # normal, across the wrap
        assert asm.feed(*cf.encode_joint_state(0, 0.0, 0.0, DriveStatus.ENABLED, counter)) is not None
    assert asm.stats["skipped"] == 0
    v = asm.feed(*cf.encode_joint_state(0, 0.25, 0.0, DriveStatus.ENABLED, 2))  # 1 never came
    assert v is not None and v.position == (pytest.approx(0.25),)  # the data is accepted
    assert (asm.stats["skipped"], asm.stats["missed_frames"]) == (1, 1)
    assert asm.feed(*cf.encode_joint_state(0, 0.0, 0.0, DriveStatus.ENABLED, 1)) is not None  # d = 15
    assert (asm.stats["skipped"], asm.stats["missed_frames"]) == (2, 15)


def test_assembler_remote_and_error_frames_are_bad_frames() -> None:
    """A remote or error frame on a JointState id is a bad frame, never data (nor a bad length)."""
    asm = FeedbackAssembler(n_joints=1)
    asm.feed_message(can.Message(arbitration_id=0x101, is_extended_id=False, is_remote_frame=True, dlc=8))
    err = can.Message(arbitration_id=0x101, is_extended_id=False, is_error_frame=True,
                      data=cf.encode_joint_state(0, 1.0, 0.0)[1])
    assert asm.feed_message(err) is None
    assert asm.feed_message(can.Message(arbitration_id=0x7FF, is_extended_id=False, is_remote_frame=True)) is None
    assert (asm.stats["bad_frame"], asm.stats["ignored_id"], asm.stats["bad_length"]) == (2, 1, 0)
    assert asm.stats["accepted"] == 0 and asm.snapshot() is None


@pytest.mark.parametrize("n", [0, -1, 9])
def test_assembler_joint_count_is_the_dbcs(n: int) -> None:
    with pytest.raises(ValueError, match="expected 1..8"):
        FeedbackAssembler(n_joints=n)
    assert FeedbackAssembler(n_joints=8).n_joints == 8


def test_candump_id_width_at_the_11_bit_limit() -> None:
    """0x7FF is the largest standard identifier (3 digits); 0x800 needs an extended one (8 digits)."""
    assert cf.candump_line(1.5, "vcan0", 0x7FF, b"\xab").split()[1:] == ["vcan0", "7FF#AB"]
    assert cf.candump_line(1.5, "vcan0", 0x800, b"").split()[2] == "00000800#"
    assert cf.candump_line(1.5, "can1", 0x101, b"", extended=False).startswith("(1.500000) can1 101#")


@pytest.mark.parametrize("position, velocity, name", [(float("inf"), 0.0, "position"), (0.0, float("-inf"), "velocity")])
def test_encode_names_an_infinity_as_not_finite(position: float, velocity: float, name: str) -> None:
    with pytest.raises(EncodeError, match=f"joint 2: {name} is -?inf, expected a finite number"):
        cf.encode_joint_state(2, position, velocity)


def test_float32_conversion_matches_c_beyond_2_to_the_24() -> None:
    """Multi-turn positions: |raw| > 2**24 (|theta| > 16.78 rad) is not exact in float32, and the C
    decoder rounds ``(float)raw`` before dividing: raw 16777217 is 16777216.0f, / 1e6f = 16.777216 in
    float32, where the double 16.777217 rounds to the next float32 up. position_f32 is the C result.
    (There, unlike below 2**24, it differs from float32(raw * 1e-6), what the harness feeds the core.)"""
    for raw in (16777217, -16777221, 123456789, -(2**31), 2**31 - 1):
        data = raw.to_bytes(4, "little", signed=True) + b"\x00\x00\x01\x00"
        s = cf.decode_frame(0x101, data)
        assert np.float32(s.position_f32) == np.float32(raw) / np.float32(1e6), raw
    assert np.float32(cf.decode_frame(0x101, (16777217).to_bytes(4, "little") + bytes(4)).position_f32) \
        != np.float32(16777217 * 1e-6)


def test_velocity_float32_uses_the_velocity_scale() -> None:
    """velocity_f32 is (float)raw / 1000.0f: raw 12345 -> 12.345 (float32), raw -32768 -> -32.768."""
    for raw in (12345, -32768, 1):
        data = bytes(4) + raw.to_bytes(2, "little", signed=True) + b"\x01\x00"
        s = cf.decode_frame(0x103, data)
        assert s.velocity_raw == raw
        assert np.float32(s.velocity_f32) == np.float32(raw) / np.float32(1000.0)
        assert s.velocity_f32 == pytest.approx(raw * 1e-3, rel=1e-6)


def test_a_snapshot_with_stale_joints_is_not_complete() -> None:
    """complete means every joint is fresh: a snapshot with one joint of three refreshed is not."""
    asm = FeedbackAssembler(n_joints=3)
    assert _period(asm, 0)[0].complete
    _period(asm, 1, [1])
    snap = asm.snapshot()
    assert snap.fresh == (False, True, False) and not snap.complete
