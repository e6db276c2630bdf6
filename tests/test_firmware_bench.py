"""`lce-bench run fig12 --core firmware`: the C codecs in the loop give the `--core c` run."""

from __future__ import annotations

import json

from lce_ctrl.bench.faults import load_profile
from lce_ctrl.bench.run import BenchOptions, run_bench
from lce_ctrl.protocols.modbus_rtu import ModbusFrameReader, decode_command, encode_command
from lce_ctrl.transports.can_bus import resolve_link


def _run(out, core):
    return run_bench(BenchOptions("fig12", resolve_link("virtual", env={}), "lockstep", load_profile(None),
                                  out=out, core=core))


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
