"""`lce-bench run fig12 --core firmware`: the C codecs in the loop give the `--core c` run."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from lce_ctrl.bench.faults import load_profile
from lce_ctrl.bench.run import BenchOptions, run_bench
from lce_ctrl.protocols.modbus_rtu import ModbusFrameReader, decode_command, encode_command
from lce_ctrl.transports.can_bus import resolve_link


def _run(out, core):
    return run_bench(BenchOptions("fig12", resolve_link("virtual", env={}), "lockstep", load_profile(None),
                                  out=out, core=core))


def _run_recorded(out, profile, duration_s, monkeypatch):
    """A firmware run under a fault profile, checked tick by tick.

    Every tick: the firmware's watchdog flags equal the Python watchdog's (bench.csv; the
    firmware's own fault bits aside), its receive path drained everything that arrived, and
    its core inputs equal the harness's bit for bit, stale-joint prediction included (both
    compute ``pos + (last_cmd - ref)`` in float32, in that order). Returns the metrics."""
    import lce_ctrl.bench.harness as harness
    from lce_ctrl.firmware.binding import FirmwareCore

    f32 = np.float32
    fw_ticks, py_inputs = [], {}
    task, pack = FirmwareCore.control_task, harness.pack_inputs

    def rec_task(self, t):
        r = task(self, t)
        fw_ticks.append((t, r))
        return r

    def rec_pack(*a, **k):
        u = pack(*a, **k)
        py_inputs[len(fw_ticks) - 1] = np.asarray(u, dtype=f32)
        return u

    monkeypatch.setattr(FirmwareCore, "control_task", rec_task)
    monkeypatch.setattr(harness, "pack_inputs", rec_pack)
    m = run_bench(BenchOptions("fig12", resolve_link("virtual", env={}), "lockstep", load_profile(profile),
                               faults_spec=profile, out=out, core="firmware", duration_s=duration_s))
    with open(out / "bench.csv", newline="") as fh:
        py_flags = [int(r["bench_flags"]) for r in csv.DictReader(fh)]
    assert m["aborted"] is None and len(fw_ticks) == len(py_flags) > 0
    assert [r.flags & 0xFF for _, r in fw_ticks] == py_flags
    assert all(r.rx_left == 0 for _, r in fw_ticks)
    assert len(py_inputs) > 0
    for k, u in py_inputs.items():
        c = fw_ticks[k][1].inputs.view(np.uint32)
        assert np.array_equal(c, u.view(np.uint32)), f"tick {k}: the firmware's core inputs differ"
    return m


def test_fig12_firmware_equals_c_core(tmp_path):
    m_fw = _run(tmp_path / "fw", "firmware")
    m_c = _run(tmp_path / "c", "c")
    assert m_fw["aborted"] is None and m_fw["bench"]["core"] == "firmware" and m_fw["steps"] == 1000
    assert (tmp_path / "fw" / "states.csv").read_bytes() == (tmp_path / "c" / "states.csv").read_bytes()
    tx = (tmp_path / "fw" / "rs485_tx.bin").read_bytes()
    assert tx == (tmp_path / "c" / "rs485_tx.bin").read_bytes()
    fw = m_fw["bench"]["parser_stats"]["firmware"]
    assert fw["mismatch"] == {"inputs": 0, "ran": 0}
    assert fw["can_feedback"]["accepted"] == 7000 and fw["vision"]["frames_ok"] == 1000
    # a fault-free bus: every joint is new at every tick, for the firmware's and Python's assembler alike
    assert fw["can_feedback"]["stale"] == 0 == m_c["bench"]["parser_stats"]["can_feedback"]["stale"]
    # every firmware frame is what the Python encoder makes of the decoded command
    frames = ModbusFrameReader(role="request").feed(tx)
    assert len(frames) == 1000 and b"".join(frames) == tx
    for f in frames:
        cmd = decode_command(f)
        assert encode_command(cmd.theta_d, cmd.theta_dot_d, cmd.seq, cmd.slave) == f
    json.dumps(m_fw)  # the run folder's metrics stay JSON


@pytest.mark.parametrize("profile, duration_s", [("can_mixed", 3.0), ("feedback_outage_200ms", 10.5), ("all", None)])
def test_stale_counters_and_mismatches_under_feedback_faults(tmp_path, monkeypatch, profile, duration_s):
    """Dropped, delayed, repeated CAN frames and outages: the same stale counts, the same flags,
    and the same core inputs, stale-joint predictions included (_run_recorded); the firmware's
    own mismatch counter agrees (0)."""
    m = _run_recorded(tmp_path, profile, duration_s, monkeypatch)
    stats = m["bench"]["parser_stats"]
    assert stats["can_feedback"]["stale"] > 0  # the profile drops and delays frames
    assert stats["firmware"]["can_feedback"]["stale"] == stats["can_feedback"]["stale"]
    assert stats["firmware"]["mismatch"] == {"inputs": 0, "ran": 0}


@pytest.mark.parametrize("profile, duration_s", [("vision_outage_200ms", 10.5), ("serial_noise", None)])
def test_vision_faults_give_the_same_core_inputs(tmp_path, monkeypatch, profile, duration_s):
    """Lost and damaged packets give camera steps that do not divide 10^6: the Remark-2 estimate
    is the firmware's float32 arithmetic in both (was: mismatch.inputs = 1 at t = 10.22 s)."""
    m = _run_recorded(tmp_path, profile, duration_s, monkeypatch)
    fw = m["bench"]["parser_stats"]["firmware"]
    assert fw["mismatch"] == {"inputs": 0, "ran": 0}
    # the same packets accepted and the same verdicts: the harness's parser gets a tick's octets at
    # once and the firmware one octet at a time, and both take them octet by octet
    assert fw["vision"]["frames_ok"] == m["bench"]["parser_stats"]["vision"]["frames_ok"] < m["steps"]
    assert fw["vision"] == m["bench"]["parser_stats"]["vision"]


def test_a_stalled_bench_overflows_the_host_queues_without_ending_the_run(law):
    """Data waits in the host HAL's queues until the next task; a bench that stalls for many
    periods fills them. Like a board's receive interrupt, the host port then drops and counts
    (stats()['rx_dropped']) instead of raising, and the next tasks drain what was kept."""
    from lce_ctrl.firmware.binding import FirmwareCore
    from lce_ctrl.protocols.can_feedback import encode_joint_state

    fw = FirmwareCore(law)
    fw.attach(np.full(law.cfg.max_obstacles, 38.0), np.zeros(7), 0.05, 0.2, 0.2, law.cfg.max_obstacles)
    for k in range(10):  # ten periods of feedback and no task: 70 frames for a 64-frame queue
        for j in range(7):
            fid, data = encode_joint_state(j, 0.01 * j, 0.0, 1, counter=k)
            fw.can_rx(0.02 * k, fid, data)
    fw.sci_rx(0.2, bytes(5000))  # more than the 4096-octet SCI queue
    assert fw.stats()["rx_dropped"] == (70 - 64) + (5000 - 4096)
    left = [fw.control_task(0.2 + 0.02 * i).rx_left for i in range(20)]
    assert left[-1] == 0 and left[0] > 0  # bounded work per task: drained over several tasks


def test_the_bench_refuses_a_configuration_the_firmware_refuses(law):
    """FirmwareCore.attach raises with fw_app_init's reasons instead of running a bench whose
    firmware would send no command (slave 0) or hold on every task (a timeout of 0)."""
    from lce_ctrl.firmware.binding import FirmwareCore

    fw = FirmwareCore(law)
    gains = np.full(law.cfg.max_obstacles, 38.0)
    with pytest.raises(ValueError, match="slave outside 1..247"):
        fw.attach(gains, np.zeros(7), 0.01, 0.05, 0.05, law.cfg.max_obstacles, slave=0)
    with pytest.raises(ValueError, match="watchdog limit of 0 us"):
        fw.attach(gains, np.zeros(7), 0.01, 0.0, 0.05, law.cfg.max_obstacles)
    assert not fw.attached
    fw.attach(gains, np.zeros(7), 0.01, 0.05, 0.05, law.cfg.max_obstacles)
    assert fw.attached
