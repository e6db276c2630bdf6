"""Bench building blocks: drive model, watchdog, Remark-2 estimator, fault injectors vs parser counters."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from lce_ctrl.bench.drive_model import DriveModel, DriveParams
from lce_ctrl.bench.estimator import VisionEstimate
from lce_ctrl.bench.faults import BUILTIN, CanFaultInjector, FaultProfile, SerialFaultInjector, load_profile
from lce_ctrl.bench.watchdog import WatchdogParams, judge
from lce_ctrl.config import ConfigError
from lce_ctrl.protocols.can_feedback import FeedbackAssembler, encode_joint_state
from lce_ctrl.protocols.modbus_rtu import ModbusFrameReader, encode_command
from lce_ctrl.protocols.vision_packet import Obstacle, VisionFrame, VisionParser, encode_vision


def test_drive_model_rate_limit_lag_encoder():
    p = DriveParams()
    m = DriveModel(np.zeros(2), p)
    m.command(np.array([1.0, 0.01]), np.zeros(2))
    m.advance(0.02)
    assert m.r[0] == pytest.approx(p.rate_limit_rad_s * 0.02)  # rate limited
    assert m.limited[0] and not m.limited[1]
    assert 0.0097 < m.q[1] < 0.01  # first-order lag: ~98 % of a small step in one period
    pos, _ = m.measured()
    lsb = 2 * math.pi / p.encoder_counts
    assert np.allclose(pos / lsb, np.round(pos / lsb)) and np.all(np.abs(pos - m.q) <= lsb / 2 + 1e-15)


def test_watchdog_outage_holds_at_once_and_drops_do_not():
    p = WatchdogParams()
    t = 1.0
    ok = judge(p, t, [t] * 7, [True] * 7, t, True)
    assert not ok.hold
    one_drop = judge(p, t, [t - 0.02] + [t] * 6, [False] + [True] * 6, t, True)
    assert not one_drop.hold and one_drop.flags & 1
    outage = judge(p, t, [t - 0.02] * 7, [False] * 7, t, True)  # first step without any frame
    assert outage.hold
    assert judge(p, t, [t - 0.06] + [t] * 6, [False] + [True] * 6, t, True).hold  # joint timeout
    assert judge(p, t, [t] * 7, [True] * 7, t - 0.06, False).hold  # vision timeout


def test_remark2_velocity_from_timestamps():
    e = VisionEstimate()
    f0 = VisionFrame(0, 0xFFFFFFFF - 9_999, 100.0, 200.0, 3.1, (Obstacle(0.0, 0.0, 20.0),))
    e.update(f0, 0.0)
    assert np.all(e.object_velocity == 0)
    f1 = VisionFrame(1, 30_000, 102.0, 199.0, -3.1, (Obstacle(4.0, -2.0, 20.0),))  # 40 ms later, wrapped
    e.update(f1, 0.04)
    assert e.object_velocity[:2] == pytest.approx([50.0, -25.0])
    # the estimate is float32 (the firmware's arithmetic): the attitudes are float32(+-3.1)
    assert e.object_velocity[2] == pytest.approx((2 * math.pi - 2 * float(np.float32(3.1))) / 0.04, rel=1e-6)
    assert e.obstacles[0].vel == pytest.approx([100.0, -50.0])


def test_profiles():
    assert load_profile(None) == BUILTIN["none"]
    p = load_profile("can_drop10_sci_corrupt1")
    assert p.can_drop == 0.10 and p.sci_corrupt == 0.01


def test_profile_toml(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("seed = 3\n[can]\ndrop = 0.2\n[outage]\nfeedback = [[1.0, 1.2]]\n")
    p = load_profile(str(f))
    assert p.seed == 3 and p.can_drop == 0.2 and p.feedback_outages == ((1.0, 1.2),)
    f.write_text("[can]\ndorp = 0.2\n")
    with pytest.raises(ConfigError, match="can.dorp"):
        load_profile(str(f))


@pytest.mark.parametrize("text,keys", [
    ("[sci]\ncorrupt = 0.7\ntruncate = 0.5\n", "sci.corrupt + sci.truncate"),
    ("[can]\ndrop = 0.6\ndelay = 0.6\n", "can.drop + can.duplicate + can.corrupt + can.delay"),
])
def test_profile_probabilities_of_one_draw_sum_to_at_most_one(tmp_path, text, keys):
    f = tmp_path / "p.toml"
    f.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_profile(str(f))
    msg = str(e.value)
    assert len(msg.splitlines()) == 1 and str(f) in msg and keys in msg and "sum 1.2" in msg and "at most 1" in msg
    f.write_text("[sci]\ncorrupt = 0.5\ntruncate = 0.5\n")
    assert load_profile(str(f)).sci_truncate == 0.5


def test_an_outage_time_beyond_the_float_range_is_one_error(tmp_path):
    """An integer of 400 digits in a window raised OverflowError (a traceback, exit 1)."""
    f = tmp_path / "p.toml"
    f.write_text(f"[outage]\nfeedback = [[0, {'9' * 400}]]\n")
    with pytest.raises(ConfigError) as e:
        load_profile(str(f))
    msg = str(e.value)
    assert "outage.feedback[0]" in msg and "finite" in msg and len(msg) < 300, msg


@pytest.mark.parametrize("text,key", [
    ("[can]\ndrop = true\n", "can.drop"),        # was a drop probability of 1: every frame lost, a run of nothing
    ("[sci]\ncorrupt = false\n", "sci.corrupt"),
    ("[can]\ndelay = 0.1\ndelay_s = true\n", "can.delay_s"),
    ("seed = true\n", "seed"),
    ("[outage]\nfeedback = [[false, true]]\n", "outage.feedback[0]"),  # was the window [0, 1) s
])
def test_a_boolean_is_not_a_fault_number(tmp_path, text, key):
    f = tmp_path / "p.toml"
    f.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_profile(str(f))
    assert e.value.key == key and str(f) in str(e.value)


def test_a_fault_seed_is_0_or_more_as_every_other_seed(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("seed = -3\n[can]\ndrop = 0.1\n")
    with pytest.raises(ConfigError, match=r"key 'seed'.*0 or more"):
        load_profile(str(f))
    f.write_text("seed = 0\n[can]\ndrop = 0.1\n")
    assert load_profile(str(f)).seed == 0


@pytest.mark.parametrize("section", ["sci", "rs485"])
def test_a_noise_burst_longer_than_a_period_carries_is_refused(tmp_path, section):
    # noise_bytes = 10**12 drew bursts of up to a terabyte before each packet: the bench run hung
    f = tmp_path / "p.toml"
    f.write_text(f"[{section}]\nnoise = 0.5\nnoise_bytes = 1000000000000\n")
    with pytest.raises(ConfigError, match=rf"key '{section}.noise_bytes'.*an integer 1..1024"):
        load_profile(str(f))
    f.write_text(f"[{section}]\nnoise = 0.5\nnoise_bytes = 1024\n")
    assert load_profile(str(f)).__dict__[f"{section}_noise_bytes"] == 1024


def test_can_faults_are_each_counted_by_the_assembler():
    prof = FaultProfile("t", seed=5, can_drop=0.1, can_duplicate=0.05, can_corrupt=0.05)
    inj = CanFaultInjector(prof)
    asm = FeedbackAssembler(7)
    for k in range(401):
        for j in range(7):
            fid, data = encode_joint_state(j, 0.01 * k, 0.0, counter=k)
            # the first and the last round are clean: a loss is counted when the next frame arrives
            for _, d in inj.apply(0.0, data) if 0 < k < 400 else [(0.0, data)]:
                asm.feed(fid, d)
    i, s = inj.injected, asm.stats
    assert i["can_dropped"] > 0 and i["can_duplicated"] > 0 and i["can_corrupted"] > 0
    # a corrupted frame is lost data too: its counter value is missing afterwards
    assert s["missed_frames"] == i["can_dropped"] + i["can_corrupted"]
    assert s["repeated"] == i["can_duplicated"]
    assert s["bad_length"] == i["can_corrupted"]


def test_serial_faults_are_each_counted_by_the_parsers():
    prof = FaultProfile("t", seed=9, sci_corrupt=0.05, sci_truncate=0.05, sci_noise=0.2, rs485_noise=0.3)
    sci = SerialFaultInjector(prof, "sci")
    parser = VisionParser()
    sent = 0
    for k in range(500):
        # (payload without an accidental A5 5A pair, so that each rejection has one reason)
        pkt = encode_vision(VisionFrame(k, 256 * k, 100.0, 200.0, 0.5, (Obstacle(1.0, 2.0, 30.0),)))
        parser.feed(sci.apply(pkt))
        sent += 1
    parser.feed(encode_vision(VisionFrame(501, 0, 1.0, 1.0, 0.0)))  # resolves a trailing truncated packet
    i, s = sci.injected, parser.stats
    # every damaged packet is one rejection; a truncated packet directly followed by a damaged
    # one is complete-but-wrong (bad_crc) in the parser's rules, so only the sum is exact
    assert i["sci_corrupted"] > 0 and i["sci_truncated"] > 0
    assert s["bad_crc"] + s["truncated"] == i["sci_corrupted"] + i["sci_truncated"]
    assert s["bad_crc"] >= i["sci_corrupted"]
    assert s["garbage_bytes"] == i["sci_noise_bytes"] + i["sci_damaged_bytes"]
    assert s["frames_ok"] == sent + 1 - i["sci_corrupted"] - i["sci_truncated"]
    rs = SerialFaultInjector(prof, "rs485")
    reader = ModbusFrameReader(role="request", slaves={1})
    n = 0
    for k in range(300):
        n += len(reader.feed(rs.apply(encode_command([0.1] * 7, [0.0] * 7, k))))
    assert n == 300 and reader.stats["garbage_bytes"] == rs.injected["rs485_noise_bytes"] > 0


class _BenchTime:
    """A bench clock that moves only when the bus waits: the wait's arithmetic, not the scheduler's."""

    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


class _ScheduledBus:
    """A CAN bus on a :class:`_BenchTime`: each frame arrives at its bench time; ``recv(timeout)``
    returns a frame due within the timeout at its arrival, else advances the clock by the timeout."""

    def __init__(self, clock: _BenchTime) -> None:
        self.clock = clock
        self.due: list[tuple[float, object]] = []

    def arrive(self, t: float, msg: object) -> None:
        self.due.append((t, msg))
        self.due.sort(key=lambda d: d[0])

    def recv(self, timeout: float | None = None) -> object | None:
        timeout = 0.0 if timeout is None else timeout
        if self.due and self.due[0][0] <= self.clock.t + timeout:
            t, msg = self.due.pop(0)
            self.clock.t = max(self.clock.t, t)
            return msg
        self.clock.t += timeout
        return None

    def shutdown(self) -> None:
        pass


def _late_feedback_harness(law, tmp_path, bus):
    from lce_ctrl.bench.canlog import CanLog
    from lce_ctrl.bench.harness import Captures, Harness
    from lce_ctrl.config import load_scenario
    from lce_ctrl.core import make_core
    from lce_ctrl.transports.serial_link import open_pty_pair

    links = [*open_pty_pair("rs485")[:2], *open_pty_pair("sci")[:2]]
    caps = Captures(*(open(tmp_path / n, "wb") for n in ("a", "b", "c")))
    sc = load_scenario("fig12")
    h = Harness(law, make_core("casadi64", law), sc, bus, links[0], links[2], CanLog(tmp_path / "can.log", "vcan0"),
                caps, FaultProfile())

    def close() -> None:
        for link_end in links:
            link_end.close()
        caps.close()
        h.canlog.close()

    return h, sc, close


def _joint_frames(h, sc, counter: int) -> list:
    import can

    return [can.Message(arbitration_id=fid, data=data, is_extended_id=False)
            for fid, data in (encode_joint_state(j, sc.theta0_rad[j], 0.0, counter=counter) for j in range(h.n))]


def test_late_feedback_is_waited_for_and_an_outage_still_holds(law, tmp_path):
    """Realtime over processes: frames 3 ms after the tick are not an outage; none at all still are.

    On bench time that moves only while the harness waits on the bus (it was the wall clock, and a
    loaded machine woke the late sender after the 10 ms limit, or the harness after the 9 ms bound)."""
    from lce_ctrl.bench.watchdog import FLAG_BITS

    clock = _BenchTime()
    bus = _ScheduledBus(clock)
    h, sc, close = _late_feedback_harness(law, tmp_path, bus)
    outage = 1 << FLAG_BITS["feedback_outage"]
    try:
        for msg in _joint_frames(h, sc, 0):  # tick 0: on time
            bus.arrive(0.0, msg)
        h.drain_can(clock())
        assert h.wait_late_feedback(clock, 0.005) == 0.0 and clock() == 0.0
        h.tick(0.0)
        assert h.rows[-1][3] == h.n
        clock.t = 0.02  # tick 1: the batch 3 ms late, its frames 0.1 ms apart
        for j, msg in enumerate(_joint_frames(h, sc, 1)):
            bus.arrive(0.023 + 1e-4 * j, msg)
        h.drain_can(clock())
        waited = h.wait_late_feedback(clock, 0.02 + 0.010)
        h.tick(0.02)
        # waited for the whole batch (its last frame), not for the first frame nor for the limit
        assert waited == pytest.approx(0.003 + 6e-4, abs=1e-9) and not bus.due
        assert h.rows[-1][3] == h.n and not h.rows[-1][2] & outage
        clock.t = 0.04  # tick 2: nothing comes (an outage): waits the grace, then holds
        h.drain_can(clock())
        waited = h.wait_late_feedback(clock, 0.04 + 0.005)
        h.tick(0.04)
        assert waited == pytest.approx(0.005, abs=1e-9)
        assert h.rows[-1][3] == 0 and h.rows[-1][2] & outage and h.rows[-1][1] == 1
        assert h.late_feedback["waits"] == 2 and h.late_feedback["recovered"] == 1
        assert h.late_feedback["wait_ms_max"] == pytest.approx(5.0, abs=1e-6)
    finally:
        close()


def test_late_feedback_sent_by_another_thread_is_taken_as_it_arrives(law, tmp_path):
    """The same wait on the wall clock and a real bus (python-can virtual): another thread sends the
    batch 3 ms after the harness began to wait. The limit is far (1 s): a loaded machine can delay
    either thread by tens of ms, but a wait that did not wait, or returned only at its limit, fails."""
    import threading
    import time

    from lce_ctrl.transports.can_bus import CanLink, open_bus

    link = CanLink("virtual", "test-late-feedback")
    rx, tx = open_bus(link), open_bus(link)
    waiting = threading.Event()

    class _Watched:  # the harness's bus: says when the harness blocks on it (a wait, not a drain)
        def recv(self, timeout: float | None = None):
            if timeout:
                waiting.set()
            return rx.recv(timeout)

    h, sc, close = _late_feedback_harness(law, tmp_path, _Watched())
    epoch = time.monotonic()
    limit = 1.0

    def now() -> float:
        return time.monotonic() - epoch

    def send(counter: int) -> None:
        for msg in _joint_frames(h, sc, counter):
            tx.send(msg)

    def send_late() -> None:
        if waiting.wait(10):
            time.sleep(0.003)
            send(1)

    late = threading.Thread(target=send_late)
    try:
        send(0)
        h.drain_can(now())
        h.tick(0.0)
        assert not waiting.is_set()
        late.start()
        h.drain_can(now())
        t_wait = now()
        # a batch window wider than the shipped 1 ms: the sender is a Python thread here, and on a loaded
        # host it lost the GIL for over 1 ms between two of its 7 frames (6 of 7 taken, a failed run)
        waited = h.wait_late_feedback(now, t_wait + limit, batch_s=0.1)
        done = now()
        late.join(10)
        h.tick(0.02)
        assert h.rows[-1][3] == h.n and h.late_feedback["waits"] == 1 and h.late_feedback["recovered"] == 1
        # sent 3 ms after the wait began, so it waited at least that; and it returned with the batch
        assert waited >= 0.003 and done < t_wait + 0.5 * limit
    finally:
        waiting.set()
        if late.ident is not None:
            late.join(10)
        rx.shutdown()
        tx.shutdown()
        close()


def test_the_plant_closes_its_rs485_input_at_the_end_of_the_run():
    """finish(): a command cut off by the end of the run is counted (truncated, its bytes garbage);
    whole commands received but not yet due are counted as unapplied, not lost from the totals."""
    from lce_ctrl.bench.plant import PlantEmulator

    class _NoBus:
        def send(self, msg) -> None:  # the drives' feedback: not looked at here
            pass

    class _NoLink:
        def write(self, data: bytes) -> None:
            pass

    plant = PlantEmulator(np.zeros(7), _NoBus(), _NoLink())
    a, b = encode_command([0.1] * 7, [0.0] * 7, 1), encode_command([0.2] * 7, [0.0] * 7, 2)
    plant.receive(a, 0.0)
    plant.advance(0.02)  # a is applied
    plant.finish(b + b[:40], 0.02)  # b arrives whole at the end, then a frame cut after 40 bytes
    r, s = plant.reader.stats, plant.stats
    assert (r["requests"], r["truncated"], r["garbage_bytes"], plant.reader.pending) == (2, 1, 40, 0)
    assert (s["commands_applied"], s["commands_rejected"], s["commands_unapplied"]) == (1, 0, 1)


def test_the_can_log_keeps_the_type_of_a_foreign_frame(law, tmp_path):
    """can.log replays the frames the bus carried: an extended frame 0x00000101 and a remote frame
    0x101 (rejected by the controller as bad_frame) were logged as JointState_1 data frames
    (``101#DEADBEEF...`` and ``101#``), which python-can and cantools then read as joint 1."""
    import can

    from lce_ctrl.bench.canlog import CanLog
    from lce_ctrl.bench.harness import Captures, Harness
    from lce_ctrl.config import load_scenario
    from lce_ctrl.core import make_core
    from lce_ctrl.transports.can_bus import CanLink, open_bus
    from lce_ctrl.transports.serial_link import open_pty_pair

    rx = open_bus(CanLink("virtual", "test-canlog-types"))
    rs_m, rs_s, _ = open_pty_pair("rs485")
    sci_m, sci_s, _ = open_pty_pair("sci")
    caps = Captures(*(open(tmp_path / n, "wb") for n in ("a", "b", "c")))
    log = CanLog(tmp_path / "can.log", "vcan0")
    try:
        h = Harness(law, make_core("casadi64", law), load_scenario("fig12"), rx, rs_m, sci_m, log, caps,
                    FaultProfile())
        fid, data = encode_joint_state(0, 0.5, 0.0)
        sent = [can.Message(arbitration_id=fid, data=data, is_extended_id=False),
                can.Message(arbitration_id=fid, data=data, is_extended_id=True),
                can.Message(arbitration_id=fid, is_remote_frame=True, dlc=8, is_extended_id=False)]
        for msg in sent:
            h._on_frame(0.0, msg)
        log.close()
        assert h.asm.stats["accepted"] == 1 and h.asm.stats["bad_frame"] == 2
        back = list(can.CanutilsLogReader(str(tmp_path / "can.log")))
        assert [(m.arbitration_id, m.is_extended_id, m.is_remote_frame) for m in back] == [
            (fid, False, False), (fid, True, False), (fid, False, True)]
        assert bytes(back[0].data) == bytes(back[1].data) == data
        assert back[2].dlc == 8  # the remote frame's requested length (``101#R8``)
    finally:
        rx.shutdown()
        caps.close()
        for end in (rs_m, rs_s, sci_m, sci_s):
            end.close()


def test_watchdog_limits_are_more_than_and_a_missing_joint_holds():
    """'silent for more than' (fw_app.c: age > limit): an age equal to a limit is not a fault.
    Limits and times are binary fractions, so the ages are exact."""
    from lce_ctrl.bench.watchdog import FLAG_BITS

    bit = {k: 1 << v for k, v in FLAG_BITS.items()}
    p = WatchdogParams(feedback_outage_s=0.25, feedback_timeout_s=0.5, vision_timeout_s=0.5)
    t = 2.0
    at = judge(p, t, [1.75] * 7, [False] * 7, 1.5, False)  # every age exactly at its limit
    assert not at.hold and at.flags == bit["feedback_stale"] | bit["vision_stale"]
    past = judge(p, t, [1.75 - 2**-20] * 7, [False] * 7, 1.5, True)
    assert past.hold and past.flags == bit["feedback_stale"] | bit["feedback_outage"] | bit["hold"]
    one = judge(p, t, [1.5] + [t] * 6, [True] * 7, t, True)
    assert not one.hold and one.flags == 0
    one = judge(p, t, [1.5 - 2**-20] + [t] * 6, [True] * 7, t, True)
    assert one.flags == bit["feedback_timeout"] | bit["hold"]
    vis = judge(p, t, [t] * 7, [True] * 7, 1.5 - 2**-20, True)
    assert vis.flags == bit["vision_timeout"] | bit["hold"]
    # one joint that never reported: no feedback yet, hold (the others' ages do not matter)
    some = judge(p, t, [None] + [t] * 6, [True] * 7, t, True)
    assert some.hold and some.flags == bit["no_feedback_yet"] | bit["hold"]
    none = judge(p, t, [t] * 7, [True] * 7, None, False)
    assert none.hold and none.flags == bit["no_vision_yet"] | bit["hold"]
    # data received at bench time 0 is data (not "none yet")
    assert judge(p, 0.0, [0.0] * 7, [True] * 7, 0.0, True) == judge(p, t, [t] * 7, [True] * 7, t, True)
    assert not judge(p, 0.0, [0.0] * 7, [True] * 7, 0.0, True).hold


def test_a_standalone_emulator_stopped_by_sigterm_writes_its_statistics(tmp_path):
    """``lce-bench plant / vision --stats FILE`` under ``timeout`` or a service manager: SIGTERM's default
    action killed the process before FILE was written. It now ends as Ctrl-C does (130, statistics written, one line).
    The emulator body sends the signal itself, so it arrives while the emulator runs."""
    import subprocess
    import sys

    stats = tmp_path / "stats.json"
    code = f"""
import os, signal, sys, time
from lce_ctrl.bench.emulator_process import serve_emulator
from lce_ctrl.transports.can_bus import resolve_link

class Port:
    def close(self):
        pass

def body(bus):
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(30)
    return 0

sys.exit(serve_emulator("plant", resolve_link("virtual", "sigterm-test"), Port(), {str(stats)!r}, body,
                        lambda: {{"frames_sent": 3}}))
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 130, (r.returncode, r.stderr)
    assert stats.exists() and '"frames_sent": 3' in stats.read_text()
    # one line says so (status 130 alone could be a kill)
    assert r.stderr.strip() == f"lce-bench plant: interrupted; statistics written to {stats}", r.stderr


def test_a_stalled_lockstep_names_the_emulator_that_stopped_answering():
    # "no ACK for step 3 from node(s) [1]": the node numbers of the SYNC/ACK frames meant nothing to a user
    from types import SimpleNamespace

    from lce_ctrl.bench import sync
    from lce_ctrl.bench.harness import BenchStalled, Harness

    class SilentBus:
        def recv(self, timeout: float = 0.0) -> None:
            return None

    fake = SimpleNamespace(acks=[sync.Ack(sync.NODE_VISION, sync.KIND_ACK, 3, 0, 0)], bus=SilentBus(), dt=0.02)
    with pytest.raises(BenchStalled) as err:
        Harness.wait_acks(fake, 3, {sync.NODE_PLANT, sync.NODE_VISION}, timeout=0.01)  # type: ignore[arg-type]
    msg = str(err.value)
    assert "step 3 from the plant emulator within 0.01 s" in msg and "plant.stderr" in msg, msg
    assert "vision" not in msg and "[1]" not in msg, msg


def test_fault_injectors_on_hand_cases():
    """Each injector at probability 1, and the outage windows' ends: [t0, t1)."""
    from lce_ctrl.bench.faults import in_windows

    fid, data = encode_joint_state(2, 0.5, 0.0, counter=3)
    late = CanFaultInjector(FaultProfile("t", can_delay=1.0, can_delay_s=0.007))
    assert late.apply(1.0, data) == [(1.0 + 0.007, data)] and late.injected["can_delayed"] == 1
    cut = CanFaultInjector(FaultProfile("t", can_corrupt=1.0))
    for _ in range(50):
        [(t, d)] = cut.apply(2.0, data)
        assert t == 2.0 and len(d) < len(data) and data.startswith(d)
    assert CanFaultInjector(FaultProfile("t", can_duplicate=1.0)).apply(0.5, data) == [(0.5, data)] * 2
    assert CanFaultInjector(FaultProfile("t", can_drop=1.0)).apply(0.5, data) == []
    pkt = encode_vision(VisionFrame(1, 2, 100.0, 200.0, 0.5, (Obstacle(1.0, 2.0, 30.0),)))
    flip = SerialFaultInjector(FaultProfile("t", sci_corrupt=1.0), "sci")
    trunc = SerialFaultInjector(FaultProfile("t", sci_truncate=1.0), "sci")
    for _ in range(200):
        out = flip.apply(pkt)
        diff = [k for k in range(len(pkt)) if out[k] != pkt[k]]
        assert len(out) == len(pkt) and len(diff) == 1 and diff[0] >= 3   # sync pair and LEN kept
        out = trunc.apply(pkt)
        assert 3 <= len(out) <= len(pkt) - 3 and pkt.startswith(out)      # cut after 3 .. n-3 bytes
    w = ((10.0, 10.2),)
    assert in_windows(10.0, w) and in_windows(10.1999, w)
    assert not in_windows(10.2, w) and not in_windows(9.9999, w)
    assert not FaultProfile("mine", seed=7).active and FaultProfile("mine", seed=7, rs485_noise=0.1).active


def test_lockstep_totals_unwrap_across_the_16_bit_boundary():
    """The ACK carries totals mod 65536: unwrap16 gives the smallest total >= the current one with
    those low bits (a run writes more than 64 KiB within minutes), and SYNC / ACK round-trip."""
    from lce_ctrl.bench import sync

    assert sync.unwrap16(0, 0) == 0 and sync.unwrap16(100, 100) == 100 and sync.unwrap16(100, 172) == 172
    assert sync.unwrap16(65530, 4) == 65540                      # wrapped: the next 65536 block
    assert sync.unwrap16(65536 + 10, 9) == 2 * 65536 + 9         # never below the current total
    assert sync.unwrap16(3 * 65536 + 65535, 0) == 4 * 65536
    assert sync.parse_sync(sync.sync_message(2**32 + 5, 2**32 + 7)) == (5, 7)
    ack = sync.parse_ack(sync.ack_message(sync.NODE_VISION, sync.KIND_ACK, 70000, 65536 + 3, 2 * 65536 + 1))
    assert ack == sync.Ack(sync.NODE_VISION, sync.KIND_ACK, 70000 - 65536, 3, 1)
    assert sync.parse_sync(sync.ack_message(1, 0, 0, 0, 0)) is None and sync.parse_ack(sync.sync_message(0, 0)) is None


def test_emulator_silence_is_rounded_up_to_the_millisecond():
    """A silence 0.3 ms past the 2 s timeout read 2.0 in metrics.json (round to 3 decimals), the
    timeout itself; it reads 2.001 now. Values already on a millisecond stay as they are."""
    from lce_ctrl.bench.run import _AliveWatch

    w = _AliveWatch({1}, 2.0, 0.0)
    (name,) = w.silence_max(0.0)
    assert w.silence_max(2.0003)[name] == 2.001
    assert w.silence_max(1.2)[name] == 1.2 and w.silence_max(0.0)[name] == 0.0


def test_watchdog_flag_bits_and_limits_are_the_firmwares():
    """bench.csv's flags and the firmware's task flags are one set of bits (fw_app.h: "watchdog flag
    bits (lce_ctrl.bench.watchdog.FLAG_BITS)"), and the default limits are fw_app.c's defaults
    (10 ms outage, 50 ms timeouts: half a period and 2.5 periods of the bench's 20 ms).
    A ``--core firmware`` run compares the two sides flag by flag, so a bit moved on one side only
    would be reported as a watchdog difference that is not there."""
    import re
    from pathlib import Path

    from lce_ctrl.bench.clock import BENCH_DT_S
    from lce_ctrl.bench.watchdog import FLAG_BITS

    src = Path(__file__).resolve().parents[1] / "firmware" / "src"
    header = (src / "fw_app.h").read_text()
    fw_bits = {m[1].lower(): int(m[2], 16) for m in re.finditer(r"#define FW_FLAG_(\w+) (0x[0-9A-Fa-f]+)u", header)}
    assert {name: fw_bits[name] for name in FLAG_BITS} == {name: 1 << bit for name, bit in FLAG_BITS.items()}
    app = (src / "fw_app.c").read_text()
    fw_us = {m[1]: int(m[2]) for m in re.finditer(r"cfg->(\w+_(?:outage|timeout))_us = (\d+)uL;", app)}
    p = WatchdogParams()
    assert fw_us == {"feedback_outage": 10_000, "feedback_timeout": 50_000, "vision_timeout": 50_000}
    assert (p.feedback_outage_s, p.feedback_timeout_s, p.vision_timeout_s) == (0.010, 0.050, 0.050)
    assert p.feedback_outage_s == pytest.approx(0.5 * BENCH_DT_S) and p.feedback_timeout_s == pytest.approx(2.5 * BENCH_DT_S)


def _frame(ts: int, x: float, obstacles: tuple[tuple[float, float], ...] = ()) -> VisionFrame:
    return VisionFrame(0, ts, x, 0.0, 0.0, tuple(Obstacle(ox, oy, 25.0) for ox, oy in obstacles))


def test_remark2_estimate_over_lost_packets_and_restarts():
    """Velocities over a camera time difference dus (mm/s, exact in float32: 1e6 / dus is a power
    of two or 50 here): a half-second gap (lost packets) still gives a velocity; a difference of
    0 or of 1 s or more gives zero (as fw_app.c: 0 < dus < 1e6), and the zero is +0.0 as the
    firmware writes it, not (p - p_prev) * 0; a changed obstacle count restarts the obstacles."""
    e = VisionEstimate()
    e.update(_frame(0, 0.0, ((0.0, 0.0),)), 0.0)
    e.update(_frame(500_000, 10.0, ((5.0, -5.0),)), 0.5)        # dus 0.5 s: q = 2
    assert list(e.object_velocity) == [20.0, 0.0, 0.0] and list(e.obstacles[0].vel) == [10.0, -10.0]
    assert e.obstacles[0].radius == 25.0
    e.update(_frame(1_500_000, 20.0, ((-5.0, 5.0),)), 1.5)      # dus exactly 1 s: no velocity
    assert list(e.object_velocity) == [0.0, 0.0, 0.0] and list(e.obstacles[0].vel) == [0.0, 0.0]
    assert not np.signbit(e.obstacles[0].vel).any() and not np.signbit(e.object_velocity).any()
    e.update(_frame(1_500_000, 30.0, ((-6.0, 5.0),)), 1.6)      # the same camera time again: dus 0
    assert list(e.object_velocity) == [0.0, 0.0, 0.0] and list(e.obstacles[0].vel) == [0.0, 0.0]
    e.update(_frame(1_520_000, 31.0, ((0.0, 0.0), (1.0, 1.0))), 1.62)  # 20 ms; a second obstacle
    assert list(e.object_velocity) == [50.0, 0.0, 0.0]          # from the pose of the dus-0 packet
    assert [list(o.vel) for o in e.obstacles] == [[0.0, 0.0], [0.0, 0.0]]
    e.update(_frame(1_540_000, 31.0, ((0.5, 0.0), (1.0, 0.25))), 1.64)
    assert [list(o.vel) for o in e.obstacles] == [[25.0, 0.0], [0.0, -37.5]]
    assert e.updates == 6 and e.t_rx == 1.64 and e.frame is not None and e.frame.timestamp_us == 1_540_000


def test_drive_model_rate_limit_and_lag_on_hand_cases():
    """One substep (h = 0.25 s, rate 2 rad/s: dr = 0.5 rad; lag 0.25 s: a = 1 - e^-1): the reference
    moves by at most dr either way ("limited" only past dr), the position follows the reference
    (not the target) by a, the velocity is that move over h. The command and the returned velocity
    are the model's own copies."""
    p = DriveParams(rate_limit_rad_s=2.0, lag_s=0.25, substep_s=0.25)
    m = DriveModel(np.zeros(3), p)
    target = np.array([0.5, 0.5 + 2**-10, -1.0])
    m.command(target, np.zeros(3))
    target[:] = 9.0  # the caller reuses its buffer
    m.advance(0.25)
    a = 1.0 - math.exp(-1.0)
    assert list(m.r) == [0.5, 0.5, -0.5] and list(m.limited) == [False, True, True]
    assert m.q == pytest.approx([0.5 * a, 0.5 * a, -0.5 * a], rel=1e-12)
    _, vel = m.measured()
    assert vel == pytest.approx([2 * a, 2 * a, -2 * a], rel=1e-12)
    vel[:] = 0.0
    assert m.measured()[1] == pytest.approx([2 * a, 2 * a, -2 * a], rel=1e-12)
    m2 = DriveModel(np.zeros(1), p)
    m2.command(np.array([2.0]), np.zeros(1))
    m2.advance(0.5)  # two substeps of dr = 0.5 each, not one step of the whole duration's limit
    assert list(m2.r) == [1.0] and m2.limited[0]


def test_drive_model_substeps_on_hand_cases():
    """Substeps of at most ``substep_s`` that divide the duration: 20 ms is 20 substeps of 1 ms
    (not 21: the ratio's rounding), 2.5 ms is 3 of 5/6 ms; with a reference that reaches its target at
    once, q = target (1 - exp(-duration / lag)) whatever the count, and the velocity is the last
    substep's: target exp(-(n-1) h / lag) (1 - exp(-h / lag)) / h. A duration of 0 changes nothing;
    one far below a substep (the plant's event times differ by rounding) is one substep."""
    p = DriveParams(rate_limit_rad_s=1000.0, lag_s=0.005, substep_s=0.001)
    m = DriveModel(np.zeros(1), p)
    m.command(np.array([0.01]), np.zeros(1))
    m.advance(0.02)
    h = 0.001
    assert m.q[0] == pytest.approx(0.01 * (1 - math.exp(-4.0)), rel=1e-12)
    assert m.v[0] == pytest.approx(0.01 * math.exp(-19 * h / 0.005) * (1 - math.exp(-h / 0.005)) / h, rel=1e-12)
    q, v = m.q.copy(), m.v.copy()
    m.advance(0.0)
    assert m.q == q and m.v == v
    m = DriveModel(np.zeros(1), p)
    m.command(np.array([0.01]), np.zeros(1))
    m.advance(0.0025)
    assert m.q[0] == pytest.approx(0.01 * (1 - math.exp(-0.5)), rel=1e-12)
    m = DriveModel(np.zeros(1), p)
    m.command(np.array([0.01]), np.zeros(1))
    m.advance(1e-13)
    assert m.q[0] == pytest.approx(0.01 * (1 - math.exp(-1e-13 / 0.005)), rel=1e-6)


def test_drive_defaults_and_encoder_rounding():
    """The documented drive (drive_model.py): 5 rad/s, 5 ms lag, 17-bit encoder (2 pi / 2**17 rad a
    count), 1 ms substeps, feedback once a bench period; the encoder rounds to the nearest count
    (2.6 counts read 3, -2.6 read -3, 2.4 read 2)."""
    from lce_ctrl.bench.clock import BENCH_DT_S

    p = DriveParams()
    assert (p.rate_limit_rad_s, p.lag_s, p.encoder_counts, p.substep_s) == (5.0, 0.005, 2**17, 0.001)
    assert p.feedback_period_s == BENCH_DT_S
    lsb = 2 * math.pi / 2**17
    assert p.lsb_rad == pytest.approx(lsb, rel=1e-15)
    pos, _ = DriveModel(np.array([2.6 * lsb, -2.6 * lsb, 2.4 * lsb]), p).measured()
    assert pos == pytest.approx([3 * lsb, -3 * lsb, 2 * lsb], rel=1e-12)


class _QueueBus:
    """A CAN bus that hands out queued frames in order (None when empty) and records what is sent."""

    def __init__(self, frames: list) -> None:
        self.frames, self.sent = list(frames), []

    def recv(self, timeout: float | None = None):
        return self.frames.pop(0) if self.frames else None

    def send(self, msg) -> None:
        self.sent.append(msg)


def test_bench_frames_are_told_from_look_alikes_and_nodes_named():
    """SYNC / ACK / EPOCH are standard 8-byte frames: an extended frame with the same number, a
    shorter frame or a 12-byte CAN FD frame (a foreign node on a shared bus) is none of them, and
    does not raise. node_names names the emulators in node order, and an unknown node by number."""
    import can

    from lce_ctrl.bench import sync

    for make, parse in ((lambda: sync.sync_message(3, 4), sync.parse_sync),
                        (lambda: sync.ack_message(1, 0, 3, 4, 5), sync.parse_ack),
                        (lambda: sync.epoch_message(2.5), sync.parse_epoch)):
        msg = make()
        assert parse(msg) is not None
        ext = can.Message(arbitration_id=msg.arbitration_id, data=msg.data, is_extended_id=True)
        short = can.Message(arbitration_id=msg.arbitration_id, data=msg.data[:7], is_extended_id=False)
        fd = can.Message(arbitration_id=msg.arbitration_id, data=bytes(msg.data) + b"\0" * 4, is_extended_id=False,
                         is_fd=True)
        assert parse(ext) is None and parse(short) is None and parse(fd) is None
    assert sync.parse_epoch(sync.epoch_message(2.5)) == 2.5
    assert sync.parse_sync(sync.sync_message(7, 2**32 + 9)) == (7, 9)
    assert sync.node_names({sync.NODE_VISION, sync.NODE_PLANT}) == "the plant and vision emulators"
    assert sync.node_names({sync.NODE_VISION}) == "the vision emulator"
    assert sync.node_names({5}) == "the node 5 emulator"


def test_emulator_waits_for_epoch_and_sync():
    """wait_epoch skips frames that are not EPOCH (an ordinary SYNC too) and ends at a STOP (None, 0)
    or once the parent is gone (None, 3); wait_sync hands out every SYNC, the STOP one too."""
    import os

    from lce_ctrl.bench import sync

    me, gone = os.getppid(), -1  # a parent pid that is not this process's parent: "the parent died"
    noise = [sync.ack_message(1, 0, 0, 0, 0), sync.sync_message(5, 0)]
    assert sync.wait_epoch(_QueueBus([*noise, sync.epoch_message(12.5)]), me) == (12.5, 0)
    assert sync.wait_epoch(_QueueBus([*noise, sync.sync_message(sync.STOP_STEP, 9)]), me) == (None, 0)
    assert sync.wait_epoch(_QueueBus(noise), gone) == (None, 3)
    assert sync.wait_sync(_QueueBus([sync.epoch_message(1.0), sync.sync_message(3, 70)]), me) == (3, 70)
    assert sync.wait_sync(_QueueBus([sync.sync_message(sync.STOP_STEP, 5)]), gone) == (sync.STOP_STEP, 5)
    assert sync.wait_sync(_QueueBus(noise[:1]), gone) is None


def test_serve_realtime_on_a_simulated_wall_clock(monkeypatch):
    """The realtime emulator loop on a clock that moves only when it sleeps: it wakes at the
    emulator's events (not up to max_wait later), says ALIVE at t = 0, 0.1, 0.2 s with steps 0, 1, 2,
    and at the STOP (t = 0.25 s) hands on its RS485 total and returns 0; with the parent gone it returns 3."""
    import os
    from types import SimpleNamespace

    from lce_ctrl.bench import sync

    clock = {"now": 1000.0}
    epoch = 1000.0

    def sleep(s: float) -> None:
        assert s > 0
        clock["now"] += s + 1e-7  # a wake-up is a little late (and the clock has moved past the event)

    monkeypatch.setattr(sync, "time", SimpleNamespace(monotonic=lambda: clock["now"], sleep=sleep))
    stop = sync.sync_message(sync.STOP_STEP, 4321)

    class Bus(_QueueBus):
        def recv(self, timeout: float | None = None):
            return stop if clock["now"] - epoch >= 0.25 else None

    events = [0.0205 + 0.02 * k for k in range(20)]
    advanced: list[float] = []
    totals: list[int] = []

    def next_event() -> float:
        return next(e for e in events if e > advanced[-1])

    bus = Bus([])
    code = sync.serve_realtime(bus, epoch, os.getppid(), advanced.append, next_event, 0.005,
                               on_stop=totals.append, alive_node=sync.NODE_PLANT)
    assert code == 0 and totals == [4321]
    for e in events[:12]:  # every event up to the stop was reached on time
        assert min(t - e for t in advanced if t >= e) < 1e-6
    alive = [sync.parse_ack(m) for m in bus.sent]
    assert [(a.node, a.kind, a.step) for a in alive] == [(sync.NODE_PLANT, sync.KIND_ALIVE, k) for k in range(3)]
    assert sync.serve_realtime(_QueueBus([]), epoch, -1, advanced.append, next_event, 0.005) == 3


def test_loop_timing_summary_on_hand_ticks():
    """Four ticks of 20 ms (deadline, start, end in ms): (0, 1, 5), (20, 20.5, 40), (40, 43, 60.1),
    (60, 60.1, 62). Lateness 1, 0.5, 3, 0.1; compute 4, 19.5, 17.1, 1.9; periods 19.5, 22.5, 17.1
    (mean 19.7, deviations 0.5, 2.5, 2.9). Percentiles interpolate linearly between the sorted values
    (p99 of four: 0.97 of the way from the third to the fourth). One miss: the third tick ended after
    the next deadline; the second ended at it, which is not late."""
    from lce_ctrl.bench.clock import LoopTiming

    lt = LoopTiming(0.02)
    for deadline, start, end in ((0.0, 0.001, 0.005), (0.02, 0.0205, 0.04), (0.04, 0.043, 0.0601), (0.06, 0.0601, 0.062)):
        lt.add(deadline, start, end)
    s = lt.summary(wall_s=3.5)
    expected = {"ticks": 4, "period_ms_nominal": 20.0, "period_ms_mean": 19.7, "period_dev_ms_p50": 2.5,
                "period_dev_ms_p99": 2.5 + 0.98 * 0.4, "jitter_ms_p50": 0.75, "jitter_ms_p99": 1.0 + 0.97 * 2.0,
                "jitter_ms_max": 3.0, "compute_ms_p50": (4.0 + 17.1) / 2, "compute_ms_p99": 17.1 + 0.97 * 2.4,
                "compute_ms_max": 19.5, "deadline_misses": 1, "wall_s": 3.5}
    assert s.keys() == expected.keys()
    for k, v in expected.items():
        assert s[k] == pytest.approx(v, rel=1e-9, abs=1e-12), k
    two = LoopTiming(0.02)
    two.add(0.0, 0.0, 0.001)
    two.add(0.02, 0.021, 0.022)
    assert two.summary()["period_ms_mean"] == pytest.approx(21.0) and "wall_s" not in two.summary()
    one = LoopTiming(0.02)
    one.add(0.0, 0.0, 0.001)  # one tick: the period is the nominal one, no deviation
    assert (one.summary()["period_ms_mean"], one.summary()["period_dev_ms_p99"]) == (20.0, 0.0)
    assert LoopTiming(0.02).summary() == {"ticks": 0}


def test_clocks_wait_as_documented(monkeypatch):
    """Lockstep: waiting sets the bench time. Realtime (on a simulated monotonic clock that moves
    1 us a reading): sleep until SPIN_S (1.5 ms) before the deadline, spin the rest; a deadline less
    than SPIN_S away is only spun to; the time returned is not before the deadline."""
    from types import SimpleNamespace

    from lce_ctrl.bench import clock as clk

    lock = clk.LockstepClock()
    assert lock.wait_until(0.5) == 0.5 and lock.now() == 0.5
    now = {"t": 100.0}
    sleeps: list[float] = []

    def monotonic() -> float:
        now["t"] += 1e-6
        return now["t"]

    def sleep(s: float) -> None:
        sleeps.append(s)
        now["t"] += s

    monkeypatch.setattr(clk, "time", SimpleNamespace(monotonic=monotonic, sleep=sleep))
    rt = clk.RealtimeClock(epoch=100.0)
    assert clk.SPIN_S == 0.0015
    t = rt.wait_until(0.010)
    assert sleeps == [pytest.approx(0.010 - 0.0015, abs=1e-5)] and 0.010 <= t < 0.010 + 1e-5
    sleeps.clear()
    t = rt.wait_until(t + 0.001)
    assert sleeps == [] and t >= 0.011


def test_realtime_priority_can_be_turned_off(monkeypatch):
    """LCE_NO_REALTIME_PRIORITY set (not "0") keeps SCHED_OTHER without asking for SCHED_FIFO; otherwise
    SCHED_FIFO is asked for, and a refusal (no privileges) leaves SCHED_OTHER."""
    import os

    from lce_ctrl.bench.clock import try_realtime_priority

    asked: list[int] = []

    def grant(pid: int, policy: int, param: object) -> None:
        asked.append(policy)

    def refuse(pid: int, policy: int, param: object) -> None:
        raise PermissionError("not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", grant)
    monkeypatch.setenv("LCE_NO_REALTIME_PRIORITY", "1")
    assert try_realtime_priority() == "SCHED_OTHER" and asked == []
    monkeypatch.setenv("LCE_NO_REALTIME_PRIORITY", "0")
    assert try_realtime_priority() == "SCHED_FIFO" and asked == [os.SCHED_FIFO]
    monkeypatch.delenv("LCE_NO_REALTIME_PRIORITY")
    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    assert try_realtime_priority() == "SCHED_OTHER"


class _TimedBus:
    """The plant's CAN bus: each frame with the plant's bench time when it was sent."""

    def __init__(self) -> None:
        self.plant = None
        self.sent: list[tuple[float, object]] = []

    def send(self, msg) -> None:
        self.sent.append((self.plant.t, msg))


class _TimedLink:
    """The plant's RS485 end: each write with the plant's bench time."""

    def __init__(self) -> None:
        self.plant = None
        self.written: list[tuple[float, bytes]] = []
        self.tx_bytes = self.rx_bytes = self.tx_overflow = 0

    def write(self, data: bytes) -> None:
        self.written.append((self.plant.t, bytes(data)))


def _timed_plant(**kw):
    from lce_ctrl.bench.plant import PlantEmulator

    bus, link = _TimedBus(), _TimedLink()
    plant = PlantEmulator(np.zeros(7), bus, link, **kw)
    bus.plant = link.plant = plant
    return plant, bus, link


def test_plant_feedback_schedule_on_hand_times():
    """Feedback (plant.py): sampled 2 ms before each 20 ms tick, frame j on the bus 0.5 ms + j 125 us
    later; the counter counts samples mod 16, and a sample an outage suppressed still counts. A
    plant started exactly on a sample time (0.138 s = 7 periods - 2 ms; (0.138 + 0.002) / 0.02 rounds
    to just above 7) takes that sample, not the next."""
    from lce_ctrl.bench.faults import FaultProfile
    from lce_ctrl.protocols.can_feedback import decode_frame

    plant, bus, _ = _timed_plant(faults=FaultProfile("t", feedback_outages=((0.05, 0.07),)))
    plant.advance(0.40)
    times = [t for t, _ in bus.sent]
    samples = [0.018 + 0.02 * k for k in range(20) if not 0.05 <= 0.018 + 0.02 * k < 0.07]  # 0.058 is out
    assert times == pytest.approx([s + 0.0005 + j * 125e-6 for s in samples for j in range(7)], abs=1e-12)
    states = [decode_frame(m.arbitration_id, m.data) for _, m in bus.sent]
    assert [s.joint for s in states[:7]] == list(range(7))
    counters = [states[7 * i].counter for i in range(len(samples))]
    assert counters == [k % 16 for k in range(20) if k != 2]
    st = plant.all_stats()
    assert (st["plant"]["samples"], st["plant"]["outage_samples"], st["plant"]["frames_sent"]) == (20, 1, 19 * 7)
    assert st["injected"]["feedback_outage_samples"] == 1
    late, bus2, _ = _timed_plant(t_start=0.138)
    late.advance(0.14)
    assert [t for t, _ in bus2.sent] == pytest.approx([0.1385 + j * 125e-6 for j in range(7)], abs=1e-12)


def test_plant_command_timing_and_echo_on_hand_times():
    """A command written at t is applied 69 bytes x 10 bits at 1 Mbaud (0.69 ms) + 0.5 ms later
    (t + 1.19 ms), joint by joint in order, and answered then with the 0x10 echo of the request's
    start address and register count; one with a NaN is rejected. The drives' velocity
    on the wire is clipped to +-32 rad/s (the signal's range), and "limit" is set while rate limited."""
    from lce_ctrl.bench.drive_model import DriveParams
    from lce_ctrl.protocols.can_feedback import DriveStatus, decode_frame
    import struct

    from lce_ctrl.protocols.modbus_rtu import DEFAULT_SLAVE, crc16_modbus, encode_response

    plant, bus, link = _timed_plant()
    theta = [0.01 * (j + 1) for j in range(7)]
    cmd = encode_command(theta, [0.0] * 7, 1)
    assert len(cmd) == 69
    plant.receive(cmd, 0.0)
    plant.advance(0.00118)
    assert link.written == [] and list(plant.model.target) == [0.0] * 7
    plant.advance(0.0012)
    count = int.from_bytes(cmd[4:6], "big")  # the request's register count: 2 + 4 per joint
    assert count == 30 and link.written == [(pytest.approx(0.00119, abs=1e-12), encode_response(0, count, slave=DEFAULT_SLAVE))]
    assert list(plant.model.target) == pytest.approx(theta)
    # a whole frame (the reader takes it) whose theta_d[0] is NaN: rejected, not applied nor answered
    body = cmd[:11] + struct.pack(">f", math.nan) + cmd[15:-2]
    plant.receive(body + struct.pack("<H", crc16_modbus(body)), 0.002)
    plant.advance(0.02)
    st = plant.all_stats()["plant"]
    assert (st["commands_applied"], st["commands_rejected"], st["responses_sent"]) == (1, 1, 1)
    assert all(decode_frame(m.arbitration_id, m.data).status == DriveStatus.ENABLED for _, m in bus.sent)
    fast, bus, _ = _timed_plant(params=DriveParams(rate_limit_rad_s=1000.0, lag_s=0.02))
    fast.receive(encode_command([3.0] * 7, [0.0] * 7, 1), 0.0)
    fast.advance(0.02)  # the sample at 18 ms: 3 rad / 20 ms e^(-16.8 / 20), about 65 rad/s
    assert fast.model.v[0] > 32.0
    assert [decode_frame(m.arbitration_id, m.data).velocity for _, m in bus.sent] == pytest.approx([32.0] * 7, abs=1e-3)
    slow, bus, _ = _timed_plant()
    slow.receive(encode_command([1.0] * 7, [0.0] * 7, 1), 0.0)
    slow.advance(0.02)  # 5 rad/s: 1 rad takes 0.2 s, the sample at 18 ms is rate limited
    assert all(decode_frame(m.arbitration_id, m.data).status == DriveStatus.ENABLED | DriveStatus.LIMIT for _, m in bus.sent)



def test_plant_end_of_run_keeps_what_came_before_a_link_timeout():
    """finish_input: when the harness's last bytes do not all come within the second, the bytes that
    did (LinkTimeout.data) and any read after it are still given to the plant; a closed link gives none."""
    from lce_ctrl.bench.plant import PlantEmulator, finish_input
    from lce_ctrl.transports.serial_link import LinkClosed, LinkTimeout

    cmd = encode_command([0.1] * 7, [0.0] * 7, 1)

    class _Link:
        tx_bytes = rx_bytes = tx_overflow = 0

        def __init__(self, exc: Exception, rest: bytes) -> None:
            self.exc, self.rest = exc, rest

        def read_until_total(self, total: int, timeout: float) -> bytes:
            raise self.exc

        def read(self, timeout: float) -> bytes:
            rest, self.rest = self.rest, b""
            return rest

        def write(self, data: bytes) -> None:
            pass

    class _NoBus:
        def send(self, msg) -> None:
            pass

    for exc, rest, requests in ((LinkTimeout("late", cmd[:50]), cmd[50:], 1), (LinkClosed("gone"), cmd, 0)):
        link = _Link(exc, rest)
        plant = PlantEmulator(np.zeros(7), _NoBus(), link)
        finish_input(plant, link, 2 * len(cmd), 0.0)
        assert plant.reader.stats["requests"] == requests and plant.stats["commands_unapplied"] == requests


class _SciLink:
    """The camera's SCI end: the packets written, in order."""

    tx_bytes = rx_bytes = tx_overflow = 0

    def __init__(self) -> None:
        self.writes: list[bytes] = []

    def write(self, data: bytes) -> None:
        self.writes.append(bytes(data))


def test_vision_schedule_timestamps_and_sequence_on_hand_times():
    """The camera (vision.py): exposure 4 ms before each 20 ms tick, the packet written 2 ms after it
    (16 ms -> 18 ms, the emulator's next event); the camera time is bench time + 1 s in microseconds (rounded, not truncated);
    SEQ counts every exposure, also one an outage window suppressed, and wraps at 16 bits. Without
    noise the packet carries the scenario's pose at the exposure time."""
    from lce_ctrl.bench.clock import BENCH_DT_S
    from lce_ctrl.bench.vision import VisionEmulator, VisionParams
    from lce_ctrl.config import load_scenario

    d = VisionParams()
    assert (d.rate_hz, d.lead_s, d.latency_s, d.noise_mm, d.dropout) == (1 / BENCH_DT_S, 0.004, 0.002, 0.1, 0.0)
    sc = load_scenario("fig12")
    link = _SciLink()
    cam = VisionEmulator(sc, link, VisionParams(noise_mm=0.0, noise_rad=0.0), FaultProfile("t", vision_outages=((0.05, 0.07),)))
    cam.seq = 0xFFFE
    cam.advance(0.0179)
    assert link.writes == []
    cam.advance(0.018)
    assert len(link.writes) == 1 and cam.t == 0.018
    cam.advance(0.1)  # exposures 36, 56 (outage), 76 and 96 ms
    frames = VisionParser().feed(b"".join(link.writes))
    exposures = [0.016, 0.036, 0.076, 0.096]
    assert [f.seq for f in frames] == [0xFFFE, 0xFFFF, 1, 2]
    assert [f.timestamp_us for f in frames] == [1_016_000, 1_036_000, 1_076_000, 1_096_000]
    for f, te in zip(frames, exposures):
        obj = sc.object.at(te)
        assert (f.x, f.y, f.phi) == pytest.approx((obj[0], obj[1], obj[2]), abs=1e-3)
        assert [c for o in f.obstacles for c in (o.x, o.y)] == pytest.approx(
            [float(c) for s in sc.obstacles for c in s.trajectory.at(te)[:2]], abs=1e-3)
    assert cam.frame_at(0.356).timestamp_us == 1_356_000  # (0.356 + 1) * 1e6 is 1355999.99...98 in floats
    st = cam.all_stats()
    assert (st["vision"]["exposures"], st["vision"]["packets_sent"], st["vision"]["outage_frames"]) == (5, 4, 1)
    # started on an exposure time (2 periods - 4 ms, just above 0.036 in floats): that exposure is taken
    on_time = VisionEmulator(sc, _SciLink(), t_start=2 * 0.02 - 0.004)
    assert on_time.next_event() == pytest.approx(0.038, abs=1e-12)
    assert st["vision"]["bytes_sent"] == sum(map(len, link.writes)) and st["injected"]["vision_outage_frames"] == 1


def test_vision_noise_dropout_and_saturation():
    """Attitude noise is noise_rad (positions exact with noise_mm = 0); a dropout of 1 loses every
    packet; a value at the packet's range passes, one past it saturates to the range on its side."""
    from lce_ctrl.bench.vision import VisionEmulator, VisionParams
    from lce_ctrl.config import load_scenario
    from lce_ctrl.protocols.vision_packet import COORD_LIMIT_MM

    sc = load_scenario("fig12")
    link = _SciLink()
    cam = VisionEmulator(sc, link, VisionParams(noise_mm=0.0, noise_rad=0.01))
    cam.advance(0.1)
    frames = VisionParser().feed(b"".join(link.writes))
    errs = [f.phi - sc.object.at(0.016 + 0.02 * k)[2] for k, f in enumerate(frames)]
    assert len(frames) == 5 and all(1e-6 < abs(e) < 0.05 for e in errs)
    assert [f.x for f in frames] == pytest.approx([sc.object.at(0.016 + 0.02 * k)[0] for k in range(5)], abs=1e-3)
    lost = VisionEmulator(sc, _SciLink(), VisionParams(dropout=1.0))
    lost.advance(0.1)
    assert (lost.stats["packets_sent"], lost.stats["dropouts"]) == (0, 5)
    L = COORD_LIMIT_MM
    assert (cam._saturate(L, L), cam._saturate(-L, L), cam.stats["saturated"]) == (L, -L, 0)
    assert (cam._saturate(2 * L, L), cam._saturate(-2 * L, L), cam.stats["saturated"]) == (L, -L, 2)


def test_vision_samples_moving_poses_at_the_exposure_and_saturates_the_attitude_at_its_own_range(tmp_path):
    """With a moving object and obstacle, each packet carries the poses at its exposure (4 ms before the
    tick), not at its sending 2 ms later; an attitude past the packet's +-2 pi saturates to 2 pi, not to
    the coordinate range (the two gaps the bench mutation audit left: fig12's object stands still)."""
    import math

    from lce_ctrl.bench.vision import VisionEmulator, VisionParams
    from lce_ctrl.config import load_scenario

    path = tmp_path / "moving.toml"
    path.write_text('[scenario]\nname = "moving"\nduration_s = 1.0\n'
                    'theta0_deg = [-10.0, 10.0, 10.0, 10.0, 0.0, 20.0, 20.0]\n'
                    '[object]\nmotion = "linear"\npose = [203.0, 296.0, 6.2]\nvelocity = [300.0, -200.0, 1.0]\n'
                    '[[obstacles]]\nmotion = "linear"\nposition_mm = [300.0, 100.0]\nvelocity = [-400.0, 200.0]\n')
    sc = load_scenario(str(path))
    link = _SciLink()
    VisionEmulator(sc, link, VisionParams(noise_mm=0.0, noise_rad=0.0)).advance(0.2)
    frames = VisionParser().feed(b"".join(link.writes))
    te = [0.016 + 0.02 * k for k in range(len(frames))]
    assert len(frames) == 10
    assert [f.x for f in frames] == pytest.approx([203.0 + 300.0 * t for t in te], abs=1e-3)   # 0.3 mm per ms
    assert [f.obstacles[0].y for f in frames] == pytest.approx([100.0 + 200.0 * t for t in te], abs=1e-3)
    phi = [min(6.2 + t, 2 * math.pi) for t in te]   # 2 pi passed at t = 0.083 s
    assert [f.phi for f in frames] == pytest.approx(phi, abs=1e-5) and frames[-1].phi == pytest.approx(2 * math.pi)


def test_can_log_lines_are_candump_and_on_disk_at_once(tmp_path):
    """can.log (canlog.py): one candump ``-l`` line per frame, each on disk as soon as it is written
    (a run that is killed keeps its log up to the last frame), with its type: a data frame
    ``101#0102``, an extended one with 8 digits, a remote one ``#R`` and its DLC, an error frame
    python-can's ``20000080#``; ``lines`` counts them and closing twice is harmless."""
    from lce_ctrl.bench.canlog import CanLog

    path = tmp_path / "can.log"
    log = CanLog(path, "vcan0")
    log.write(0.5, 0x101, b"\x01\x02")
    assert path.read_text() == "(0.500000) vcan0 101#0102\n"
    log.write(1.0, 0x101, b"\xaa", extended=True)
    log.write(1.25, 0x102, b"", remote=True, dlc=8)
    log.write(2.0, 0x080, b"\x04", error=True)
    assert path.read_text().splitlines()[1:] == ["(1.000000) vcan0 00000101#AA", "(1.250000) vcan0 102#R8",
                                                 "(2.000000) vcan0 20000080#04"]
    assert log.lines == 4
    log.close()
    log.close()
    assert path.read_bytes().count(b"\n") == 4 and b"\r" not in path.read_bytes()


@pytest.mark.parametrize("windows,key,needle", [
    ("[[10.0, inf]]", "outage.feedback[0]", "any t1 past its duration"),   # metrics.json held Infinity
    ("[[-inf, 1.0]]", "outage.feedback[0]", "finite"),
    ("[[nan, 1.0]]", "outage.feedback[0]", "0 <= t0 < t1"),
    ("[[1.0, 1.2], [2.0, 1.5]]", "outage.feedback[1]", "0 <= t0 < t1"),
    ("[[-1.0, 1.0]]", "outage.feedback[0]", "0 <= t0 < t1"),
    ("[[1.0]]", "outage.feedback[0]", "[t0, t1] windows"),
    ("1.0", "outage.feedback", "a list of [t0, t1]"),
    ("[[3.0, 4.0], [1.0, 3.5]]", "outage.feedback", "one window [1, 4] for both"),  # overlap, found in time order
])
def test_a_bad_outage_window_is_named_with_its_index(tmp_path, windows, key, needle):
    f = tmp_path / "p.toml"
    f.write_text(f"[outage]\nfeedback = {windows}\n")
    with pytest.raises(ConfigError) as e:
        load_profile(str(f))
    msg = str(e.value)
    assert e.value.key == key and needle in msg and str(f) in msg and len(msg.splitlines()) == 1, msg


def test_outage_windows_that_touch_are_kept_in_time_order(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("[outage]\nvision = [[2.0, 2.5], [1.0, 2.0]]\nfeedback = [[0, 1e6]]\n")
    p = load_profile(str(f))
    assert p.vision_outages == ((1.0, 2.0), (2.0, 2.5)) and p.feedback_outages == ((0.0, 1e6),)
    assert json.loads(json.dumps(p.as_dict(), allow_nan=False))["vision_outages"] == [[1.0, 2.0], [2.0, 2.5]]


@pytest.mark.parametrize("value,asks", [("1", False), ("yes", False), ("0", True), ("false", True), ("Off", True),
                                        ("", True)])
def test_no_realtime_priority_reads_false_as_unset(monkeypatch, value, asks):
    import os

    from lce_ctrl.bench import clock

    calls = []
    monkeypatch.setattr(os, "sched_setscheduler", lambda *a: calls.append(a))
    monkeypatch.setenv("LCE_NO_REALTIME_PRIORITY", value)
    policy = clock.try_realtime_priority()
    assert bool(calls) == asks and (policy == "SCHED_FIFO") == asks, (value, policy)


def test_an_outage_window_after_the_run_is_named_before_it_runs():
    """--faults all on a 10 s scenario: its outages (10 s and 12 s) injected nothing, and nothing said so."""
    from lce_ctrl.bench.faults import load_profile

    prof = load_profile("all")
    assert prof.windows_after(20.0) == []
    (vision,) = prof.windows_after(11.0)  # the vision outage at 12 s only
    assert vision.startswith("fault profile 'all': its vision outage [12, 12.1) s starts at or after the run's end")
    lines = prof.windows_after(10.0)  # a window from the run's end on is outside it too
    assert [ln.split(" outage")[0].rsplit(" ", 1)[1] for ln in lines] == ["feedback", "vision"]
    assert load_profile("can_drop10_sci_corrupt1").windows_after(1.0) == []
