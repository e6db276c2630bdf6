"""`lce-bench run fig12 --core firmware`: the C codecs in the loop give the `--core c` run."""

from __future__ import annotations

import csv
import json

import pytest

from lce_ctrl.bench.faults import load_profile
from lce_ctrl.bench.run import BenchOptions, run_bench
from lce_ctrl.protocols.modbus_rtu import ModbusFrameReader, decode_command, encode_command
from lce_ctrl.transports.can_bus import resolve_link


def _run(out, core):
    return run_bench(BenchOptions("fig12", resolve_link("virtual", env={}), "lockstep", load_profile(None),
                                  out=out, core=core))


def _run_recorded(out, profile, duration_s, monkeypatch):
    """A firmware run under a fault profile; per tick the firmware's flags, what its receive path
    left for the next task, and the Python watchdog flags of bench.csv."""
    from lce_ctrl.firmware.binding import FirmwareCore

    ticks = []
    task = FirmwareCore.control_task

    def recorded(self, t):
        r = task(self, t)
        ticks.append((t, r.flags, r.rx_left))
        return r

    monkeypatch.setattr(FirmwareCore, "control_task", recorded)
    m = run_bench(BenchOptions("fig12", resolve_link("virtual", env={}), "lockstep", load_profile(profile),
                               faults_spec=profile, out=out, core="firmware", duration_s=duration_s))
    with open(out / "bench.csv", newline="") as fh:
        py_flags = [int(r["bench_flags"]) for r in csv.DictReader(fh)]
    assert m["aborted"] is None and len(ticks) == len(py_flags) == m["steps"]
    # the same watchdog flags for the same data, every tick (the firmware's own fault bits aside);
    # every task drained all that arrived (the bench compares tick by tick)
    assert [f & 0xFF for _, f, _ in ticks] == py_flags
    assert all(left == 0 for _, _, left in ticks)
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


def test_stale_counters_agree_under_faults(tmp_path):
    m = run_bench(BenchOptions("fig12", resolve_link("virtual", env={}), "lockstep", load_profile("can_mixed"),
                               faults_spec="can_mixed", out=tmp_path, core="firmware", duration_s=3.0))
    stats = m["bench"]["parser_stats"]
    assert stats["can_feedback"]["stale"] > 0  # the profile drops and delays frames
    assert stats["firmware"]["can_feedback"]["stale"] == stats["can_feedback"]["stale"]


@pytest.mark.parametrize("profile, duration_s", [("vision_outage_200ms", 10.5), ("serial_noise", None)])
def test_vision_faults_give_the_same_core_inputs(tmp_path, monkeypatch, profile, duration_s):
    """Lost and damaged packets give camera steps that do not divide 10^6: the Remark-2 estimate
    is the firmware's float32 arithmetic in both (was: mismatch.inputs = 1 at t = 10.22 s)."""
    m = _run_recorded(tmp_path, profile, duration_s, monkeypatch)
    fw = m["bench"]["parser_stats"]["firmware"]
    assert fw["mismatch"] == {"inputs": 0, "ran": 0}
    # the same packets accepted (the harness's parser gets a tick's octets at once, so it can
    # call a damaged packet 'truncated' where the octet-by-octet firmware says 'bad_crc')
    assert fw["vision"]["frames_ok"] == m["bench"]["parser_stats"]["vision"]["frames_ok"] < m["steps"]
