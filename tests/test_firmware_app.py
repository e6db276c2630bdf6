"""The firmware control task on the host HAL: time base, watchdogs, fault flags, receive path."""

from __future__ import annotations

import pytest

from lce_ctrl.protocols.can_feedback import encode_joint_state
from lce_ctrl.protocols.vision_packet import Obstacle, VisionFrame, encode_vision

N = 7
PERIOD_US = 20000
FEEDBACK_STALE, FEEDBACK_OUTAGE, FEEDBACK_TIMEOUT = 0x0001, 0x0002, 0x0004
VISION_STALE, VISION_TIMEOUT, HOLD = 0x0008, 0x0010, 0x0020
NO_FEEDBACK_YET, NO_VISION_YET = 0x0040, 0x0080
ENCODE_FAILED, TX_OVERFLOW, DRIVE_FAULT, CORE_NONFINITE = 0x0100, 0x0200, 0x0400, 0x0800


@pytest.fixture(scope="module")
def fw():
    from lce_ctrl.firmware import FirmwareLib

    return FirmwareLib()


def feed_joints(fw, k: int, skip: tuple[int, ...] = (), status: int = 1) -> None:
    """JointState frames of period k (rolling counter k) for every joint not in skip."""
    for j in range(N):
        if j not in skip:
            fid, data = encode_joint_state(j, 0.01 * (j + 1), 0.0, status, counter=k)
            fw.can_push(fid, data)


def feed_vision(fw, k: int, ts_us: int, pose=(100.0, 200.0, 0.5), obstacles=()) -> None:
    fw.sci_push(encode_vision(VisionFrame(k & 0xFFFF, ts_us & 0xFFFFFFFF, *pose, tuple(obstacles))))


def task_at(fw, t_us: int) -> dict[str, int]:
    fw.set_time_us(t_us)
    return fw.task()


def start_clean(fw, periods: int) -> None:
    """Initialise the application and run ``periods`` fault-free periods (k = 0 ..), their frames taken."""
    fw.app_init()
    for k in range(periods):
        feed_joints(fw, k)
        feed_vision(fw, k, k * PERIOD_US)
        assert task_at(fw, k * PERIOD_US)["flags"] == 0
        fw.rs485_take()


# -- defect: data stamped later than the task's now ------------------------------------------
def test_data_read_by_a_task_is_as_old_as_the_task_with_a_running_clock(fw):
    """A real clock advances while the task runs: the receive path must use the task's now.

    With a second clock reading in the receive path, the vision packet looked 1 us younger
    than ``now``; ``now - rx`` wrapped to ~4.29e9 us and every task held (flags 0x0030)."""
    fw.app_init()
    fw.set_time_step_us(1)  # every hal_time_us() read advances the clock by 1 us
    t0 = 123_456_789
    for k in range(6):
        fw.set_time_us(t0 + k * PERIOD_US)
        feed_joints(fw, k)
        feed_vision(fw, k, k * PERIOD_US)
        st = fw.task()
        assert st["ran_core"] == 1 and st["flags"] == 0, f"task {k}: flags 0x{st['flags']:04X}"
    assert fw.app_status()["holds"] == 0


# -- defect: the receive path entered twice at once ---------------------------------------------
def test_a_task_nested_in_the_receive_path_is_refused(fw):
    """The receive path belongs to the control task; a nested task (Timer0 interrupt inside
    the task, after an overrun with nesting enabled) must not run a second snapshot, core step
    and command in the middle of the first one."""
    start_clean(fw, 3)
    feed_joints(fw, 3)
    feed_vision(fw, 3, 3 * PERIOD_US)
    fw.nest_task_at_can_read(2)  # interrupt after the first frame of the period was read
    st = task_at(fw, 3 * PERIOD_US)
    assert st["reentries"] == 1 and st["tasks"] == 4
    # exactly one command, and the period's data all went to the one task that ran
    assert st["ran_core"] == 1 and st["flags"] == 0 and st["seq"] == 4, st
    assert len(fw.rs485_take()) == st["tx_len"] == 69


# -- defect: the 32-bit microsecond clock wraps after 71.6 min ----------------------------------
def _python_flags(t_s: float, joint_rx: list[float], fresh: list[bool], vision_rx: float, vision_fresh: bool) -> int:
    from lce_ctrl.bench.watchdog import WatchdogParams, judge

    return judge(WatchdogParams(), t_s, joint_rx, fresh, vision_rx, vision_fresh).flags


def test_vision_silent_past_the_clock_wrap_keeps_hold(fw):
    fw.app_init()
    t0 = 3_000_000_000  # the wrap falls inside the silence
    for k in range(3):
        feed_joints(fw, k)
        feed_vision(fw, k, k * PERIOD_US)
        assert task_at(fw, t0 + k * PERIOD_US)["flags"] == 0
    last_rx = t0 + 2 * PERIOD_US
    # the camera stops; the drives go on.  Tasks just after the wrap of now - last_rx:
    k = 3
    for t in (last_rx + 60_000, last_rx + 2**31, last_rx + 2**32 - 20_000, last_rx + 2**32,
              last_rx + 2**32 + 20_000, last_rx + 2**32 + 40_000, last_rx + 2**33 + 20_000):
        feed_joints(fw, k)
        st = task_at(fw, t)
        py = _python_flags((t - t0) * 1e-6, [(t - t0) * 1e-6] * N, [True] * N, (last_rx - t0) * 1e-6, False)
        assert st["flags"] == py == VISION_STALE | VISION_TIMEOUT | HOLD, (t - last_rx, hex(st["flags"]))
        k += 1
    # a new packet clears it at once (the estimate restarts from the old pose: no velocity jump
    # because the camera time difference is not in (0, 1 s))
    feed_joints(fw, k)
    feed_vision(fw, k, 5_000_000)
    assert task_at(fw, t + PERIOD_US)["flags"] == 0


def test_a_joint_silent_past_the_clock_wrap_keeps_hold(fw):
    fw.app_init()
    for k in range(3):
        feed_joints(fw, k)
        feed_vision(fw, k, k * PERIOD_US)
        assert task_at(fw, k * PERIOD_US)["flags"] == 0
    last_rx = 2 * PERIOD_US
    k = 3
    for t in (last_rx + 60_000, last_rx + 2**31, last_rx + 2**32 + 20_000, last_rx + 2**32 + 40_000):
        feed_joints(fw, k, skip=(4,))  # joint 5 went silent
        feed_vision(fw, k, k * PERIOD_US)
        st = task_at(fw, t)
        fresh = [j != 4 for j in range(N)]
        py = _python_flags(t * 1e-6, [t * 1e-6 if j != 4 else last_rx * 1e-6 for j in range(N)], fresh,
                           t * 1e-6, True)
        assert st["flags"] == py == FEEDBACK_STALE | FEEDBACK_TIMEOUT | HOLD, (t - last_rx, hex(st["flags"]))
        k += 1
    feed_joints(fw, k)
    feed_vision(fw, k, k * PERIOD_US)
    assert task_at(fw, t + PERIOD_US)["flags"] == 0


# -- defect: receive work per task depended on the data ----------------------------------------
MAX_OCTETS = 512  # FW_SERVICE_MAX_CHUNKS x FW_SERVICE_SCI_CHUNK
MAX_CHECKS = 2 * (MAX_OCTETS + 251) // 3 + 2  # 510
MAX_STEPS = 22 * MAX_OCTETS + 251  # 11515


def _sync_every_3(n: int) -> bytes:
    """sync + LEN 247 every 3 octets: every position is a complete 252-octet candidate once."""
    return (b"\xA5\x5A\xF7" * (n // 3 + 1))[:n]


def _nested_candidates(n: int) -> bytes:
    """The review's stream: a LEN-247 candidate holding sync + LEN patterns 12 octets apart,
    LENs chosen so that they all end at its last octet (20 look-ahead candidates at once)."""
    out = bytearray()
    while len(out) < n:
        c = bytearray(252)
        c[0:3] = b"\xA5\x5A\xF7"
        for m in range(1, 20):
            c[12 * m: 12 * m + 3] = bytes([0xA5, 0x5A, 252 - 12 * m - 5])
        out += c
    return bytes(out[:n])


@pytest.mark.parametrize("garbage", [_sync_every_3, _nested_candidates])
def test_receive_work_per_task_is_bounded_for_crafted_streams(fw, garbage):
    fw.app_init()
    fw.sci_push(garbage(3000))
    feed_vision(fw, 0, 0)  # a clean 24-octet packet after the garbage: found once the garbage is worked off
    work = []
    for k in range(10):
        feed_joints(fw, k)
        c0 = fw.crc_updates()
        st = task_at(fw, k * PERIOD_US)
        assert st["rx_frames"] == N and st["ran_core"] == 1
        # one CRC register update per octet read, whatever the octets (before: up to 248 per
        # candidate check, ~85,000 per 512 octets of the first stream)
        assert fw.crc_updates() - c0 == st["rx_octets"]
        work.append((st["rx_octets"], st["crc_checks"], st["parse_steps"]))
    assert all(o <= MAX_OCTETS and c <= MAX_CHECKS and s <= MAX_STEPS for o, c, s in work), work
    assert [o for o, _, _ in work[:7]] == [MAX_OCTETS] * 5 + [3024 - 5 * MAX_OCTETS, 0]  # carried over
    assert fw.rx_pending() == 0 and fw.app_status()["vision_frames"] == 1
    if garbage is _sync_every_3:
        # the stream does offer close to the bound: two checks per 3 octets
        assert max(c for _, c, _ in work) >= 2 * MAX_OCTETS // 3 - 2


def test_receive_work_of_a_fault_free_period(fw):
    fw.app_init()
    obstacles = tuple(Obstacle(100.0 * j, 50.0, 20.0) for j in range(4))
    for k in range(5):
        feed_joints(fw, k)
        feed_vision(fw, k, k * PERIOD_US, obstacles=obstacles)
        c0 = fw.crc_updates()
        st = task_at(fw, k * PERIOD_US)
        # a 72-octet packet: one look-ahead and one head check
        assert (st["rx_frames"], st["rx_octets"], st["crc_checks"]) == (N, 72, 2)
        assert fw.crc_updates() - c0 == 72
        assert st["parse_steps"] < 72 * 22 // 4


# -- fault flags -----------------------------------------------------------------------------------
def test_vision_timeout_flag_follows_the_python_watchdog(fw):
    fw.app_init()
    for k in range(3):
        feed_joints(fw, k)
        feed_vision(fw, k, k * PERIOD_US)
        assert task_at(fw, k * PERIOD_US)["flags"] == 0
    got = []
    for k in range(3, 8):  # the camera stops after t = 40 ms
        feed_joints(fw, k)
        st = task_at(fw, k * PERIOD_US)
        t = k * 0.02
        assert st["flags"] == _python_flags(t, [t] * N, [True] * N, 0.04, False)
        got.append(st["flags"])
    # 20 and 40 ms without a packet: stale only; 60 ms > 50 ms: timeout and hold
    assert got == [VISION_STALE] * 2 + [VISION_STALE | VISION_TIMEOUT | HOLD] * 3
    assert fw.app_status()["holds"] == 3


def test_drive_fault_flag(fw):
    fw.app_init()
    flags = []
    for k in range(6):
        for j in range(N):  # joint 3 reports Enabled | Fault in periods 2 and 3
            fid, data = encode_joint_state(j, 0.01, 0.0, 0x03 if j == 2 and k in (2, 3) else 0x01, counter=k)
            fw.can_push(fid, data)
        feed_vision(fw, k, k * PERIOD_US)
        st = task_at(fw, k * PERIOD_US)
        assert st["ran_core"] == 1  # informational: no hold
        flags.append(st["flags"])
    assert flags == [0, 0, DRIVE_FAULT, DRIVE_FAULT, 0, 0]
    # counted too: a flag of the last task alone is gone by the time telemetry reads the status
    assert fw.app_status()["drive_fault_tasks"] == 2


def test_a_corrupted_core_state_is_flagged_and_restarts_the_law(fw):
    """A state word that is not finite (corrupted RAM): one task holds on the measured joints (the bad
    word is the last command) with FW_FLAG_CORE_NONFINITE and the core's bit in core_faults, the core
    zeroes its state, and the next task runs the law again; nothing latches."""
    import numpy as np

    from lce_ctrl.law.context import FAULT_BITS
    from lce_ctrl.protocols.modbus_rtu import decode_command

    start_clean(fw, 3)
    fw.poke_state(1, float("nan"))  # last_command[0] (LCE_CORE_STATE_LAST_COMMAND_OFFSET)
    got = []
    for k in range(3, 6):
        feed_joints(fw, k)
        feed_vision(fw, k, k * PERIOD_US)
        st = task_at(fw, k * PERIOD_US)
        got.append((st["flags"], st["core_faults"] & 3, st["tx_len"] > 0))
        if k == 3:
            sent = np.float32(decode_command(fw.rs485_take()).theta_d)
            assert np.array_equal(sent, fw.app_inputs()[:N])  # the measured joints (theta_meas, offset 0)
            assert not np.any(fw.app_state())  # zeroed: the next step initialises from its inputs
        fw.rs485_take()
    assert got == [(CORE_NONFINITE, 1 << FAULT_BITS["nonfinite_input"], True), (0, 0, True), (0, 0, True)]
    assert fw.app_status()["core_nonfinite_tasks"] == 1
    assert np.all(np.isfinite(fw.app_state())) and fw.app_state()[0] == 1.0


def test_tx_overflow_flag(fw):
    """Nobody drains the RS485 transmitter (host queue: 1024 octets, 69 per command).  A frame that
    does not fit is not sent at all (fw_hal.h: all or none): before, the 15th went out cut to its
    first 58 octets, no Modbus frame, with the next frame right behind it (no t3.5 silence)."""
    from lce_ctrl.protocols.modbus_rtu import decode_command

    fw.app_init()
    flags, tx_len = [], []
    for k in range(16):
        feed_joints(fw, k)
        feed_vision(fw, k, k * PERIOD_US)
        st = task_at(fw, k * PERIOD_US)
        flags.append(st["flags"])
        tx_len.append(st["tx_len"])
    assert flags == [0] * 14 + [TX_OVERFLOW] * 2  # 14 * 69 = 966 fit, the 15th frame does not
    assert tx_len == [69] * 14 + [0] * 2
    wire = fw.rs485_take()
    assert len(wire) == 14 * 69  # whole frames only
    assert [decode_command(wire[69 * i: 69 * (i + 1)]).seq for i in range(14)] == list(range(14))
    feed_joints(fw, 16)
    feed_vision(fw, 16, 16 * PERIOD_US)
    st = task_at(fw, 16 * PERIOD_US)
    assert st["flags"] == 0 and st["tx_overflows"] == 2  # the flags are clear again, the count stays
    assert decode_command(fw.rs485_take()).seq == 14  # SEQ counts the frames sent


STUB_CORE = r"""
#include "lce_core.h"
/* test stub: theta_cmd = theta_meas, theta_dot_cmd = 0; an overflow to inf once theta_meas[0] > 1 */
const char *lce_core_config_digest(void) { return LCE_CORE_CONFIG_DIGEST; }
uint16_t lce_core_n_inputs(void) { return (uint16_t)LCE_CORE_N_INPUTS; }
uint16_t lce_core_n_state(void) { return (uint16_t)LCE_CORE_N_STATE; }
uint16_t lce_core_n_outputs(void) { return (uint16_t)LCE_CORE_N_OUTPUTS; }
uint16_t lce_core_n_work(void) { return (uint16_t)LCE_CORE_N_WORK; }
void lce_core_init(float *state)
{
    uint16_t i;
    for (i = 0u; i < (uint16_t)LCE_CORE_N_STATE; ++i) {
        state[i] = 0.0f;
    }
}
void lce_core_step(const float *in, const float *state, float *out, float *state_next)
{
    uint16_t i;
    for (i = 0u; i < (uint16_t)LCE_CORE_N_OUTPUTS; ++i) {
        out[i] = 0.0f;
    }
    for (i = 0u; i < (uint16_t)LCE_CORE_OUT_THETA_CMD_SIZE; ++i) {
        out[LCE_CORE_OUT_THETA_CMD_OFFSET + i] = in[LCE_CORE_IN_THETA_MEAS_OFFSET + i];
    }
    if (in[LCE_CORE_IN_THETA_MEAS_OFFSET] > 1.0f) {
        out[LCE_CORE_OUT_THETA_CMD_OFFSET] = in[LCE_CORE_IN_THETA_MEAS_OFFSET] * 3.0e38f;
    }
    for (i = 0u; i < (uint16_t)LCE_CORE_N_STATE; ++i) {
        state_next[i] = state[i];
    }
}
"""


def _stub_firmware():
    """The firmware with STUB_CORE in place of the generated core."""
    from lce_ctrl.firmware import FIRMWARE_DIR, FirmwareLib

    gen = FIRMWARE_DIR / "generated"
    sources = {p.name: p.read_text() for p in gen.iterdir() if p.suffix in (".c", ".h")}
    sources["lce_core.c"] = STUB_CORE
    return FirmwareLib(sources)


def test_encode_failed_flag_with_a_non_finite_command():
    """A core output that is not finite: no frame goes out, SEQ does not advance, the flag is set."""
    stub = _stub_firmware()
    stub.app_init()
    got = []
    for k, pos0 in enumerate((0.5, 0.5, 1.5, 1.5, 0.5)):
        for j in range(N):
            fid, data = encode_joint_state(j, pos0 if j == 0 else 0.0, 0.0, 1, counter=k)
            stub.can_push(fid, data)
        feed_vision(stub, k, k * PERIOD_US)
        st = task_at(stub, k * PERIOD_US)
        got.append((st["ran_core"], st["flags"], st["tx_len"], st["seq"], len(stub.rs485_take())))
    assert got == [(1, 0, 69, 1, 69), (1, 0, 69, 2, 69), (1, ENCODE_FAILED, 0, 2, 0), (1, ENCODE_FAILED, 0, 2, 0),
                   (1, 0, 69, 3, 69)]
    st = stub.app_status()  # the two periods without a command are counted, not only flagged
    assert (st["encode_failures"], st["tx_overflows"], st["drive_fault_tasks"]) == (2, 0, 0)


def test_a_command_that_was_not_sent_is_not_the_prediction_of_a_stale_joint():
    """After an encode failure the drives keep the last command they got: a joint that then misses
    a frame is predicted from that one (pos + (last_cmd - ref_cmd)), not from the refused value.
    Before, last_cmd took the refused (infinite) command and the stale joint's core input was inf."""
    import numpy as np

    stub = _stub_firmware()
    stub.app_init()
    inputs = []
    for k, pos0 in enumerate((0.5, 0.5, 1.5, None, 0.5)):
        for j in range(N):
            if j == 0 and pos0 is None:
                continue  # joint 1 misses its frame in task 3
            fid, data = encode_joint_state(j, pos0 if j == 0 else 0.0, 0.0, 1, counter=k)
            stub.can_push(fid, data)
        feed_vision(stub, k, k * PERIOD_US)
        st = task_at(stub, k * PERIOD_US)
        inputs.append(float(stub.app_inputs()[0]))
        assert st["ran_core"] == 1 and len(stub.rs485_take()) == st["tx_len"]
    assert stub.app_status()["encode_failures"] == 2  # tasks 2 (1.5 measured) and 3 (1.5 predicted)
    # task 3: measured 1.5 in task 2, when the last command sent was 0.5; none sent since
    assert inputs == [0.5, 0.5, 1.5, 1.5, 0.5] and np.isfinite(inputs[3])


def test_config_slave_and_max_obstacles(fw):
    """fw_config_t.slave addresses every command; max_obstacles above the core's slots is
    clamped to them (FW_N_SLOTS = 4), so a 5-obstacle packet is refused, not cut to 4."""
    from lce_ctrl.protocols.modbus_rtu import decode_command

    assert fw.app_init(slave=17, max_obstacles=9) == 0x0002  # FW_CFG_TOO_MANY_OBSTACLES: clamped, and said
    obstacles = tuple(Obstacle(100.0 * j, 50.0, 20.0) for j in range(5))
    for k in range(3):
        feed_joints(fw, k)
        feed_vision(fw, k, k * PERIOD_US, obstacles=obstacles[: 4 if k != 1 else 5])
        st = task_at(fw, k * PERIOD_US)
        assert st["ran_core"] == 1 and st["vision_frames"] == (1 if k < 2 else 2)
        cmd = decode_command(fw.rs485_take())
        assert cmd.slave == 17 and cmd.seq == k
    est = fw.app_vision_estimate()
    assert len(est["obstacle_pos"]) == 4


def _flags_after_silence(fw, silence_us: int) -> int:
    """Three fault-free periods, then one task silence_us after the last frame and packet."""
    fw.app_init()
    for k in range(3):
        feed_joints(fw, k)
        feed_vision(fw, k, k * PERIOD_US)
        assert task_at(fw, k * PERIOD_US)["flags"] == 0
    return task_at(fw, 2 * PERIOD_US + silence_us)["flags"]


@pytest.mark.parametrize("silence_us", [9_999, 10_000, 10_001, 49_999, 50_000, 50_001])
def test_watchdog_limits_are_strict_at_the_microsecond(fw, silence_us):
    """An age equal to a limit is not past it (``age > limit``, watchdog.judge): 10 ms without a
    frame is no outage yet, 10.001 ms is; 50 ms is no timeout yet, 50.001 ms is.  The reference is
    the Python watchdog on exact (rational) times, so no float rounding decides at the limit."""
    from fractions import Fraction

    from lce_ctrl.bench.watchdog import WatchdogParams, judge

    us = lambda v: Fraction(v, 1_000_000)  # noqa: E731
    params = WatchdogParams(us(10_000), us(50_000), us(50_000))
    t, last = us(2 * PERIOD_US + silence_us), us(2 * PERIOD_US)
    py = judge(params, t, [last] * N, [False] * N, last, False).flags
    assert _flags_after_silence(fw, silence_us) == py
    expected = FEEDBACK_STALE | VISION_STALE
    if silence_us > 10_000:
        expected |= FEEDBACK_OUTAGE | HOLD
    if silence_us > 50_000:
        expected |= FEEDBACK_TIMEOUT | VISION_TIMEOUT
    assert py == expected


def test_no_vision_yet_holds(fw):
    """Every drive reports but no camera packet ever came: the core runs with hold (no_vision_yet
    is not one of the two informational stale flags), as the Python watchdog says."""
    fw.app_init()
    flags = []
    for k in range(3):
        feed_joints(fw, k)
        st = task_at(fw, k * PERIOD_US)
        assert st["ran_core"] == 1
        flags.append(st["flags"])
    t = 2 * PERIOD_US * 1e-6
    py = _python_flags(t, [t] * N, [True] * N, None, False)
    assert flags == [py] * 3 == [NO_VISION_YET | HOLD] * 3
    assert fw.app_status()["holds"] == 3


def test_a_stale_joint_is_predicted_from_the_commands_since_its_measurement(fw):
    """Joint 5 misses one frame: its core input is its last angle plus the motion commanded since
    it was measured, pos + (last_cmd - ref_cmd) in float32 (Harness.tick), the commands read back
    from the RS485 frames; the tasks before all drives reported count as no_feedback_tasks."""
    import numpy as np

    from lce_ctrl.protocols.modbus_rtu import decode_command

    fw.app_init(theta_park=[0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 0.7])
    feed_joints(fw, 0, skip=(6,))
    st = task_at(fw, 0)
    assert st["ran_core"] == 0 and st["flags"] & NO_FEEDBACK_YET and st["no_feedback_tasks"] == 1
    cmds = []
    for k in range(1, 4):
        feed_joints(fw, k)
        feed_vision(fw, k, k * PERIOD_US)
        assert task_at(fw, k * PERIOD_US)["ran_core"] == 1
        cmds.append(np.float32(decode_command(fw.rs485_take()).theta_d[4]))
    feed_joints(fw, 4, skip=(4,))
    feed_vision(fw, 4, 4 * PERIOD_US)
    st = task_at(fw, 4 * PERIOD_US)
    assert st["flags"] == FEEDBACK_STALE and st["no_feedback_tasks"] == 1
    pos = np.float32(0.05)  # joint 5's frames: 0.01 * 5 rad, raw 50000
    # measured in task 3, when the last command was task 2's; commanded since: task 3's
    predicted = np.float32(pos + np.float32(cmds[2] - cmds[1]))
    assert cmds[2] != cmds[1]  # the prediction does move the joint
    assert fw.app_inputs()[4].view(np.uint32) == predicted.view(np.uint32)
    assert fw.app_inputs()[3] == np.float32(0.04)  # a fresh joint: its angle


def test_obstacle_slots_of_the_core_inputs(fw):
    """Each obstacle of the last packet fills a slot (x, y, vx, vy, radius, valid = 1); the slots
    of obstacles the last packet no longer has are zero again (pack_inputs: unused slots zero)."""
    import numpy as np

    base = 13  # LCE_CORE_IN_OBSTACLES_OFFSET, 6 words per slot
    fw.app_init()
    two = (Obstacle(100.0, 50.0, 20.0), Obstacle(-300.0, 250.0, 40.0))
    slots = []
    for k, obstacles in enumerate((two, two, two[:1])):
        feed_joints(fw, k)
        feed_vision(fw, k, k * PERIOD_US, obstacles=obstacles)
        assert task_at(fw, k * PERIOD_US)["ran_core"] == 1
        slots.append(fw.app_inputs()[base: base + 24].reshape(4, 6).tolist())
    zero = [0.0] * 6
    assert slots[0] == [[100.0, 50.0, 0.0, 0.0, 20.0, 1.0], [-300.0, 250.0, 0.0, 0.0, 40.0, 1.0], zero, zero]
    assert slots[1] == slots[0]  # the obstacles stood still
    assert slots[2] == [[100.0, 50.0, 0.0, 0.0, 20.0, 1.0], zero, zero, zero]
    assert np.all(fw.app_inputs()[base + 6:base + 24] == 0.0)


def test_max_obstacles_one_above_the_slots_is_clamped(fw):
    """max_obstacles = FW_N_SLOTS + 1 = 5 is clamped to the 4 slots like any larger value:
    a 5-obstacle packet is refused (out_of_range), a 4-obstacle one accepted."""
    assert fw.app_init(max_obstacles=5) == 0x0002
    obstacles = tuple(Obstacle(100.0 * j, 50.0, 20.0) for j in range(5))
    for k, n in enumerate((5, 4)):
        feed_joints(fw, k)
        feed_vision(fw, k, k * PERIOD_US, obstacles=obstacles[:n])
        task_at(fw, k * PERIOD_US)
    assert fw.app_status()["vision_frames"] == 1
    assert len(fw.app_vision_estimate()["obstacle_pos"]) == 4


def test_the_first_tasks_before_any_input_send_nothing(fw):
    """Nothing received yet: no core step, no octet on RS485, the Python watchdog's flags."""
    fw.app_init()
    for k in range(3):
        st = task_at(fw, k * PERIOD_US)
        assert st["ran_core"] == 0 and st["tx_len"] == 0 and fw.rs485_take() == b""
        assert st["flags"] == _python_flags(k * 0.02, [None] * N, [False] * N, None, False) \
            == NO_FEEDBACK_YET | NO_VISION_YET | HOLD
    assert fw.app_status()["no_feedback_tasks"] == 3 and fw.app_status()["holds"] == 0


def test_can_frames_beyond_the_per_task_budget_wait_for_the_next_task(fw):
    """FW_SERVICE_MAX_FRAMES = 32 CAN frames per task; the rest stays queued, in order, for the next."""
    import numpy as np

    from lce_ctrl.protocols.can_feedback import encode_joint_state as enc

    fw.app_init()
    for k in range(5):  # 35 JointState frames and 5 frames of other nodes
        feed_joints(fw, k)
        fw.can_push(0x200 + k, bytes(8))
    assert fw.rx_pending() == 40
    feed_vision(fw, 0, 0)
    st = task_at(fw, 0)
    assert st["rx_frames"] == 32 and fw.rx_pending() == 8
    fid, data = enc(0, 0.5, 0.0, 1, counter=5)  # joint 1's next frame, queued behind the 8
    fw.can_push(fid, data)
    feed_vision(fw, 1, PERIOD_US)
    st = task_at(fw, PERIOD_US)
    assert st["rx_frames"] == 9 and fw.rx_pending() == 0
    assert st["ran_core"] == 1 and st["flags"] == 0 and fw.app_inputs()[0] == np.float32(0.5)


@pytest.mark.parametrize("kwargs, problems", [
    ({}, []),
    ({"slave": 247, "max_obstacles": 0}, []),                                 # the edges that are fine
    ({"slave": 0}, ["slave outside 1..247"]),
    ({"slave": 248}, ["slave outside 1..247"]),
    ({"max_obstacles": 5}, ["max_obstacles above"]),
    ({"timeout_us": 0}, ["watchdog limit of 0 us"]),
    ({"vision_timeout_us": 0, "outage_us": 0}, ["watchdog limit of 0 us"]),
    ({"arm_gains": [38.0, -1.0, 38.0, 38.0]}, ["arm gain"]),
    ({"arm_gains": [38.0, 74.0, float("inf"), 38.0]}, ["arm gain"]),
    ({"theta_park": [0.0] * 6 + [float("nan")]}, ["park angle"]),
    ({"slave": 300, "theta_park": [float("-inf")] + [0.0] * 6}, ["slave outside", "park angle"]),
])
def test_init_names_what_is_wrong_with_its_configuration(fw, kwargs, problems):
    """fw_app_init returns the FW_CFG_* problems of its configuration: a board port checks it before it
    enables the interrupts (a slave of 300 used to be taken silently, and every command then failed)."""
    from lce_ctrl.firmware.binding import config_problems

    found = config_problems(fw.app_init(**kwargs))
    assert len(found) == len(problems) and all(p in f for p, f in zip(problems, found)), found


@pytest.mark.parametrize("kwargs", [{"slave": 65537}, {"slave": -1}, {"timeout_us": 1 << 32},
                                    {"outage_us": -5}, {"max_obstacles": 65536 + 4}])
def test_init_refuses_a_value_its_c_type_cannot_hold(fw, kwargs):
    """ctypes wraps an int beyond uint16_t / uint32_t: a slave of 65537 reached fw_app_init as 1 and passed."""
    with pytest.raises(ValueError, match=f"{next(iter(kwargs))} = .* does not fit"):
        fw.app_init(**kwargs)


def test_the_default_config_starts_from_the_exported_arm_gains(fw):
    """fw_app_default_config took arm gains of 0 (arm avoidance off on a board port that kept the
    defaults); it now takes the controller file's [arm_avoid] gains, which lce_core.h carries."""
    from lce_ctrl.config import load_controller

    assert fw.default_arm_gains().tolist() == list(load_controller().arm_gains) == [38.0, 74.0, 38.0, 38.0]


@pytest.mark.parametrize("kwargs, needle", [({"arm_gains": [38.0, 74.0]}, "arm_gains has 2 values; the exported core takes 4"),
                                            ({"theta_park": [0.0] * 6}, "theta_park has 6 values; the exported core takes 7")])
def test_init_refuses_vectors_of_the_wrong_length(fw, kwargs, needle):
    """A short array was read past its end by fw_host_app_init."""
    with pytest.raises(ValueError, match=needle):
        fw.app_init(**kwargs)
