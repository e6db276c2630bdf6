"""The generated core on an emulated Cortex-M4F (QEMU mps2-an386): the same bits as the host.

Runs where arm-none-eabi-gcc and qemu-system-arm are installed (.ci/run installs
both from Debian); elsewhere the tests that need them skip with one line.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from lce_ctrl.firmware import qemu_m4
from lce_ctrl.firmware.qemu_m4 import (FPSCR_FLUSH_TO_ZERO, FPSCR_ROUND_TOWARD_ZERO, M4RunError, M4ToolMissing,
                                       missing_tools, run_many_vectors_on_m4,
                                       run_selftest_on_m4)
from lce_ctrl.reference.cases import edge_cases

ROOT = Path(__file__).resolve().parents[1]
needs_m4 = pytest.mark.skipif(missing_tools() is not None, reason=missing_tools() or "")


@needs_m4
def test_the_shipped_selftest_passes_on_the_m4f():
    r = run_selftest_on_m4()
    assert (r.vectors, r.failed, r.worst_ulp) == (20, 0, 0)


@needs_m4
def test_a_target_that_rounds_toward_zero_fails_it():
    """What a C28x whose start-up code leaves RND32 clear would report."""
    r = run_selftest_on_m4(fpscr_set=FPSCR_ROUND_TOWARD_ZERO)
    assert r.vectors == 20 and r.failed >= 10 and r.worst_ulp > 0


@needs_m4
def test_hundreds_of_random_vectors_and_every_edge_case_give_the_host_bits(law):
    n_edges = len(edge_cases(law)[2])
    r = run_many_vectors_on_m4(law, 300, opt="-Os")
    assert r.vectors == 300 + n_edges and n_edges > 500
    assert (r.failed, r.worst_ulp) == (0, 0), r


@needs_m4
def test_flushing_subnormals_changes_only_edge_cases(law, tmp_path):
    """The C28x FPU flushes subnormals to zero; on plausible inputs that must not change a bit.

    The M4F's FZ mode does the same flushing: plausible random vectors keep the
    host's bits, while the denormal edge cases do not (so the check can fail).
    """
    from lce_ctrl.codegen.generate import generate
    from lce_ctrl.codegen.selftest import emit_selftest

    gen = generate(law)
    for name, kw in (("plain", dict(n_random=300, edge_labels=(), wild_fraction=0.0)),
                     ("edges", dict(n_random=1, edge_labels=None))):
        folder = tmp_path / name
        folder.mkdir()
        for k, v in {**gen.sources, **emit_selftest(law, gen.program, **kw)}.items():
            (folder / k).write_text(v)
        r = run_selftest_on_m4(folder, fpscr_set=FPSCR_FLUSH_TO_ZERO)
        if name == "plain":
            assert (r.vectors, r.failed) == (300, 0), r
        else:
            assert r.failed > 0, r


def test_a_folder_without_the_generated_files_is_one_clear_error(tmp_path):
    with pytest.raises(M4RunError, match="lce-codegen --out"):
        run_selftest_on_m4(tmp_path)


def test_missing_tools_name_their_debian_packages(monkeypatch):
    monkeypatch.setattr(qemu_m4.shutil, "which", lambda tool: None)
    why = missing_tools()
    assert why is not None and "gcc-arm-none-eabi" in why and "qemu-system-arm" in why
    with pytest.raises(M4ToolMissing, match="apt-get install gcc-arm-none-eabi qemu-system-arm"):
        run_selftest_on_m4()


@needs_m4
def test_the_tool_reports_each_level_and_exits_1_on_different_bits():
    tool = [sys.executable, str(ROOT / "tools" / "m4_selftest.py"), "--levels", "O1"]
    ok = subprocess.run([*tool, "--fuzz", "500", "--app", "--app-seconds", "0.5", "--app-faults", "none"],
                        capture_output=True, text=True, timeout=300)
    assert ok.returncode == 0 and "Cortex-M4F -O1: 20 vectors, 0 failed" in ok.stdout, ok.stderr
    assert "parser fuzz, 500 streams (seed 1): the same 13 counters on the M4F and the host" in ok.stdout
    assert ("application, fig12, faults none, 25 ticks, Cortex-M4F -O1: 25 core steps, 0 holds, 1725 RS485 octets"
            in ok.stdout and "the same digest on the M4F and the host" in ok.stdout), ok.stdout
    bad = subprocess.run([*tool, "--round-toward-zero"], capture_output=True, text=True, timeout=300)
    assert bad.returncode == 1 and "DIFFERENT BITS" in bad.stdout, bad.stderr


@needs_m4
def test_make_qemu_selftest_runs_it_without_python(tmp_path):
    """firmware/Makefile's target, for firmware users who do not use the Python package."""
    import shutil

    if shutil.which("make") is None:
        pytest.skip("make not installed")
    r = subprocess.run(["make", "-s", "-C", str(ROOT / "firmware"), "qemu-selftest", f"BUILD={tmp_path}"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "LCE_SELFTEST vectors=20 failed=0 worst_ulp=0" in r.stdout + r.stderr


@needs_m4
def test_the_parsers_take_the_same_octets_the_same_way_on_the_m4f():
    """fw_fuzz's streams, on the emulated M4F and in the host library: all 13 counters equal.

    (They did not before: a call drew two random numbers in its argument list,
    whose order C leaves open, and the two compilers took them in opposite orders.)
    """
    from lce_ctrl.firmware import FirmwareLib
    from lce_ctrl.firmware.qemu_m4 import run_fuzz_on_m4

    m4 = run_fuzz_on_m4(3000, seed=11)
    assert m4 == FirmwareLib().fuzz(3000, seed=11)
    assert m4["modbus_accepted"] > 100 and m4["vision_accepted"] > 1000 and m4["can_accepted"] > 10000
    assert m4["vision_violations"] == m4["modbus_violations"] == m4["can_violations"] == m4["resync_lost"] == 0


@needs_m4
def test_lce_codegen_verify_m4_checks_the_folder_it_wrote(tmp_path, capsys):
    from lce_ctrl.cli.codegen import main as codegen_main

    assert codegen_main(["--out", str(tmp_path / "gen"), "--verify-m4"]) == 0
    out = capsys.readouterr().out
    assert "--verify-m4: the Cortex-M4F computes the host's bits (20 vectors, 0 ULP)" in out
    # the bound is gcc's (27,467 with Debian 12's arm-none-eabi-gcc 12.2 at -O2); another gcc gives another
    assert re.search(r"--verify-m4: a fixed cost: no loop in the step's code, at most [1-9][\d,]+ Cortex-M4F "
                     r"instructions per step at -O2 \([\d,]+ \.\. [\d,]+ measured on the 20 vectors", out), out


@pytest.mark.parametrize("outcome, status, needle", [
    ("loop", 1, "--verify-m4: the M4F code of lce_core_step has no bound for every input: lce_sqrtf has a loop"),
    ("tools", 2, "error: --verify-m4: arm-none-eabi-objdump not installed"),
])
def test_lce_codegen_verify_m4_reports_a_loop_and_missing_tools_after_the_bits(tmp_path, capsys, monkeypatch,
                                                                             outcome, status, needle):
    from lce_ctrl.cli.codegen import verify_on_m4
    from lce_ctrl.firmware import m4_cost

    def fake(folder):
        assert folder == tmp_path
        if outcome == "loop":
            raise m4_cost.NoFixedCost("the M4F code of lce_core_step has no bound for every input: lce_sqrtf has a loop "
                                      "(closing at 0x1234): its cost depends on how often it runs")
        raise M4ToolMissing("arm-none-eabi-objdump not installed (Debian: apt-get install binutils-arm-none-eabi)")

    monkeypatch.setattr(qemu_m4, "run_selftest_on_m4", lambda folder: qemu_m4.M4SelftestResult(20, 0, 0, 0, 0))
    monkeypatch.setattr(m4_cost, "measure_step_cost_on_m4", fake)
    assert verify_on_m4(tmp_path) == status
    assert needle in capsys.readouterr().err


@pytest.mark.parametrize("outcome, status, needle", [
    (qemu_m4.M4SelftestResult(20, 3, 7, 1, 2), 1, "3 of 20 self-test vectors give other bits on the Cortex-M4F"),
    (M4ToolMissing("qemu-system-arm not installed (Debian: apt-get install qemu-system-arm)"), 2,
     "--verify-m4: qemu-system-arm not installed"),
])
def test_lce_codegen_verify_m4_reports_other_bits_and_missing_tools(tmp_path, capsys, monkeypatch, outcome,
                                                                    status, needle):
    from lce_ctrl.cli.codegen import verify_on_m4

    def fake(folder):
        assert folder == tmp_path
        if isinstance(outcome, Exception):
            raise outcome
        return outcome

    monkeypatch.setattr(qemu_m4, "run_selftest_on_m4", fake)
    assert verify_on_m4(tmp_path) == status
    assert needle in capsys.readouterr().err


@pytest.fixture(scope="module")
def app_runs():
    """fig12 for 3 s (150 ticks) with --core firmware, fault-free and under `all` (outages moved
    into the run), plus the fault-free recording with one SCI octet flipped, and played with
    the M4F's FPU flushing subnormals / rounding toward zero, and the faulted one with the 32-bit
    clock wrapping mid-run, and with a feedback timeout other than the vision timeout: each recording's digest from the bench run, from a host replay
    (round to nearest) and from the emulated M4F (one build)."""
    import dataclasses

    from lce_ctrl.firmware.app_replay import record_bench_run, replay_on_host, run_apps_on_m4

    recs = [dataclasses.replace(record_bench_run("fig12", faults, duration_s=3.0), trace=True)
            for faults in (None, "all")]
    recs += [recs[0].with_sci_octet_changed(1000), recs[0].with_fpscr_set(FPSCR_FLUSH_TO_ZERO, "flush to zero"),
             recs[0].with_fpscr_set(FPSCR_ROUND_TOWARD_ZERO, "round toward zero"),
             recs[1].with_clock_offset(2 ** 32 - 55 * 20000 - 7),  # wraps in tick 56, inside the outage
             dataclasses.replace(recs[1], label=recs[1].label + ", timeouts 30 / 90 ms", digest=None,
                                 config=dataclasses.replace(recs[1].config, timeout_us=30000, vision_timeout_us=90000))]
    return recs, [replay_on_host(r) for r in recs], run_apps_on_m4(recs)


@needs_m4
def test_the_application_layer_gives_the_host_bytes_on_the_m4f(app_runs):
    """fw_app.c end to end (receive path, decoders, estimate, watchdogs, core, Modbus) on both platforms."""
    recs, host, m4 = app_runs
    for rec, h, m in zip(recs[:2], host[:2], m4[:2]):
        assert rec.ticks == 150 and rec.digest == h, f"{rec.label}: the recording misses some input"
        assert m == h, f"{rec.label}: the M4F gives other bytes than the host"
        assert m.ran >= 149 and m.tx_octets > 10000 and m.dropped == 0
    fault_free, faulted = m4[0], m4[1]
    assert fault_free.holds == 0 and fault_free.can_stats[1] == 1050 and fault_free.vision_stats[0] == 150
    # the faults reached the decoders and the watchdogs: rejected frames, garbage octets, holds
    assert faulted.holds > 0 and faulted.can_stats[4] + faulted.can_stats[6] > 0 and faulted.vision_stats[5] > 0


@needs_m4
def test_one_changed_input_octet_changes_the_digest(app_runs):
    """So the equality above can fail: the flipped octet costs a vision packet, on both platforms alike."""
    recs, host, m4 = app_runs
    from lce_ctrl.firmware.app_replay import task_differences

    assert m4[2] == host[2] and m4[2].crc32 != m4[0].crc32
    assert task_differences(m4[0], recs[0].digest) == {"first": None, "tx": 0, "inputs": 0, "outputs": 0}
    # octet 1000 is in the 17th 60-octet packet, which task 16 receives: it and the next differ
    assert task_differences(m4[2], host[0])["first"] == 16 and task_differences(m4[2], host[2])["first"] is None
    assert m4[2].vision_stats[2] == 1 and m4[2].vision_stats[0] == 149  # one bad CRC, one packet fewer


@needs_m4
def test_the_application_flushing_subnormals_sends_the_same_bytes_rounding_toward_zero_does_not(app_runs):
    """The C28x FPU flushes subnormals (no byte changes on this run) and rounds toward zero unless
    its start-up code sets RND32 (other commands, the same decoder verdicts)."""
    from lce_ctrl.firmware.app_replay import task_differences

    recs, host, m4 = app_runs
    flushed, truncated = m4[3], m4[4]
    assert flushed == host[0]
    assert truncated.crc32 != host[0].crc32 and truncated.tx_octets == host[0].tx_octets
    assert task_differences(truncated, host[0])["tx"] == 150  # every command frame
    assert (truncated.can_stats, truncated.vision_stats) == (host[0].can_stats, host[0].vision_stats)


def test_the_table_words_follow_m4_app_table_h():
    from lce_ctrl.firmware.app_replay import OP_CAN, OP_SCI, OP_TASK, SCI_CHUNK_MAX, stream_words

    words = stream_words([("can", 0x101, 1, 3, b"\x01\x02\x03"), ("sci", bytes(SCI_CHUNK_MAX + 1)),
                          ("task", 0x12345678)])
    assert words[:13] == [OP_CAN, 0, 0x101, 1, 3, 1, 2, 3, 0, 0, 0, 0, 0]
    assert words[13:15] == [OP_SCI, SCI_CHUNK_MAX] and words[15 + SCI_CHUNK_MAX:17 + SCI_CHUNK_MAX] == [OP_SCI, 1]
    assert words[-3:] == [OP_TASK, 0x1234, 0x5678] and len(words) == 13 + 2 * 2 + SCI_CHUNK_MAX + 1 + 3


@needs_m4
def test_the_clock_wrapping_during_a_feedback_outage_changes_no_byte(app_runs):
    """The firmware uses only differences of its 32-bit microsecond clock: shifted so that it wraps
    inside the feedback outage, the faulted run gives the same digest, on both platforms."""
    recs, host, m4 = app_runs
    times = [e[1] for e in recs[5].events if e[0] == "task"]
    assert times[56] < times[55] and m4[1].holds > 0
    assert m4[5] == host[5] == recs[1].digest


@needs_m4
def test_the_watchdog_times_reach_the_m4f_and_the_host_replay_in_the_same_order(app_runs):
    """The bench's feedback and vision timeouts are equal (50 ms), so their order in the C table and in the
    host replay's fw_host_app_init call could not show: at 30 and 90 ms the faulted run holds otherwise,
    and both platforms still give one digest."""
    recs, host, m4 = app_runs
    assert m4[6] == host[6] and m4[6].crc32 != m4[1].crc32 and m4[6].holds != m4[1].holds


def test_the_app_driver_and_its_generated_table_follow_the_firmware_c_rules():
    """No double, malloc, uint8_t or long long in m4_app_main.c, m4_app_table.h or a generated table
    (in comments neither), so the same scan as for firmware/src holds for them."""
    import re

    from lce_ctrl.firmware.app_replay import AppConfig, AppRecording, app_table_c

    rec = AppRecording("a hand-made recording", AppConfig((0x3F800000,) * 4, (0,) * 7, 10000, 50000, 70000, 1, 4),
                       {}, [("can", 0x101, 0, 8, bytes(range(8))), ("sci", b"\xa5\x5a"), ("task", 20000)])
    texts = {p.name: p.read_text() for p in (qemu_m4.HARNESS_DIR / "m4_app_main.c", qemu_m4.HARNESS_DIR /
                                             "m4_app_table.h")}
    texts["m4_app_table.c"] = app_table_c(rec)
    for name, text in texts.items():
        m = re.search(r"\b(double|malloc|u?int8_t|long\s+long)\b", text)
        assert m is None, f"{name}: {m.group(0)!r}"
    table = texts["m4_app_table.c"]
    # CAN 0x101 (dlc 8, octets 0..7), SCI A5 5A, the task at 20000 us
    words = "2u, 0u, 257u, 0u, 8u, 0u, 1u, 2u, 3u, 4u, 5u, 6u, 7u, 3u, 2u, 165u,\n    90u, 1u, 0u, 20000u,\n};"
    assert "const uint16_t m4_app_stream[20] = {\n    " + words in table
    # outage, feedback timeout, vision timeout (distinct: the bench's two timeouts are equal), slave, obstacles
    assert "m4_app_params[7] = {10000uL, 50000uL, 70000uL, 1uL, 4uL, 0x00000000uL, 0uL};" in table
    assert "m4_app_arm_gains_bits[4] = {\n    0x3F800000uL, 0x3F800000uL, 0x3F800000uL, 0x3F800000uL,\n};" in table
    assert "m4_app_n_joints = 7u;" in table and "m4_app_theta_park_bits[7] = {\n    0x00000000uL," in table


@pytest.mark.parametrize("index, xor", [(-1, 0x01), (0, 0x100), (0, 0), (3, 0x01)])
def test_a_changed_octet_that_would_change_nothing_is_refused(index, xor):
    # index -1 or xor 0x100 returned a copy with the same octets, labelled 'SCI octet -1 ^ 0x01' (index 3:
    # the recording has octets 0 .. 2)
    from lce_ctrl.firmware.app_replay import AppConfig, AppRecording

    rec = AppRecording("hand-made", AppConfig((), (), 0, 0, 0, 1, 4), {}, [("sci", b"abc"), ("task", 5)])
    with pytest.raises(ValueError):
        rec.with_sci_octet_changed(index, xor)
    assert rec.with_sci_octet_changed(2, 0x80).events[0] == ("sci", b"ab\xe3")


@needs_m4
def test_lce_codegen_verify_m4_stopped_by_sigterm_is_one_line_and_leaves_no_build_folder(tmp_path):
    # SIGTERM killed it outright (status 143): the M4F build folder stayed in $TMPDIR
    import os
    import signal

    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = dict(os.environ, TMPDIR=str(tmp), PYTHONUNBUFFERED="1")
    p = subprocess.Popen([sys.executable, "-m", "lce_ctrl.cli.codegen", "--out", str(tmp_path / "gen"), "--verify-m4"],
                         cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert "files written" in p.stdout.readline()  # the Cortex-M4F build starts now (seconds)
        import time

        deadline = time.monotonic() + 30
        while not any(tmp.iterdir()) and time.monotonic() < deadline:
            time.sleep(0.01)
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130 and err.strip() == "lce-codegen: interrupted", err
    assert list(tmp.iterdir()) == []


@pytest.fixture
def no_m4_build(monkeypatch):
    """The M4F drivers with the tools 'installed' and no build or QEMU run: ``build_and_run`` fails the test."""
    monkeypatch.setattr(qemu_m4, "missing_tools", lambda: None)

    def no_build(*args, **kw):
        pytest.fail("the options should have been refused before any build")

    monkeypatch.setattr(qemu_m4, "build_and_run", no_build)


@pytest.mark.parametrize("call", [
    lambda: run_selftest_on_m4(opt="-Ofast"),  # fast-math: other bits than the host's are expected
    lambda: run_selftest_on_m4(fpscr_set=-1),
    lambda: run_selftest_on_m4(fpscr_set=2 ** 32),
    lambda: qemu_m4.run_fuzz_on_m4(-1),
    lambda: qemu_m4.run_fuzz_on_m4(2 ** 32),
    lambda: qemu_m4.run_fuzz_on_m4(10, seed=-1),
    lambda: qemu_m4.run_fuzz_on_m4(10, seed=2 ** 32),  # the C driver's seed is a uint32_t
    lambda: qemu_m4.run_fuzz_on_m4(10, opt="-Ofast"),
], ids=["selftest -Ofast", "fpscr -1", "fpscr 2**32", "streams -1", "streams 2**32", "seed -1", "seed 2**32",
        "fuzz -Ofast"])
def test_the_m4_runs_refuse_options_outside_what_the_c_driver_takes(no_m4_build, call):
    with pytest.raises(ValueError):
        call()


def _selftest_line(failed: int) -> str:
    return f"LCE_SELFTEST vectors=20 failed={failed} worst_ulp={7 if failed else 0} worst_vector=3 worst_word=4\n"


@pytest.mark.parametrize("rc, failed, ok", [(0, 0, True), (1, 3, True), (1, 0, False), (0, 3, False), (2, 3, False)])
def test_a_selftest_whose_exit_status_disagrees_with_its_line_is_an_error(monkeypatch, rc, failed, ok):
    """The program exits 1 exactly when it saw failed vectors: any other pairing (a fault after the line,
    a line from something else) is no verdict."""
    monkeypatch.setattr(qemu_m4, "missing_tools", lambda: None)
    monkeypatch.setattr(qemu_m4, "build_and_run", lambda *a: (rc, "semihosting\n" + _selftest_line(failed)))
    if ok:
        assert run_selftest_on_m4() == qemu_m4.M4SelftestResult(20, failed, 7 if failed else 0, 3, 4)
    else:
        with pytest.raises(M4RunError, match=f"exited with {rc}"):
            run_selftest_on_m4()


@pytest.mark.parametrize("rc, ok", [(0, True), (1, True), (3, False)])
def test_fuzz_counters_from_a_run_that_crashed_are_an_error(monkeypatch, rc, ok):
    from lce_ctrl.firmware.binding import FUZZ_KEYS

    monkeypatch.setattr(qemu_m4, "missing_tools", lambda: None)
    line = "LCE_FUZZ " + " ".join(str(10 + k) for k in range(len(FUZZ_KEYS)))
    monkeypatch.setattr(qemu_m4, "build_and_run", lambda *a: (rc, line + "\n"))
    if ok:
        assert qemu_m4.run_fuzz_on_m4(5) == {k: 10 + i for i, k in enumerate(FUZZ_KEYS)}
    else:
        with pytest.raises(M4RunError, match="exited with 3"):
            qemu_m4.run_fuzz_on_m4(5)


def _fake_tools(monkeypatch, compiler_stderr: str = "", qemu_timeout: bool = False) -> list:
    """qemu_m4.run_tool replaced: the compiler 'succeeds' with ``compiler_stderr``; QEMU times out or
    prints a passing self-test. Returns the list of (program, timeout) calls."""
    calls: list = []

    def fake(cmd, timeout_s=None):
        calls.append((cmd[0], timeout_s))
        if cmd[0] == qemu_m4.ARM_CC:
            return subprocess.CompletedProcess(cmd, 0, "", compiler_stderr)
        if qemu_timeout:
            raise subprocess.TimeoutExpired(cmd, timeout_s)
        return subprocess.CompletedProcess(cmd, 0, "", _selftest_line(0))

    monkeypatch.setattr(qemu_m4, "missing_tools", lambda: None)
    monkeypatch.setattr(qemu_m4, "run_tool", fake)
    return calls


def test_an_m4_build_that_warns_is_an_error(monkeypatch):
    """As the firmware's strict build: a warning (here the linker's, which -Werror does not cover) fails it."""
    calls = _fake_tools(monkeypatch, compiler_stderr="ld: warning: program.elf has a LOAD segment with RWX permissions")
    with pytest.raises(M4RunError, match="RWX permissions"):
        run_selftest_on_m4()
    assert [c[0] for c in calls] == [qemu_m4.ARM_CC]  # QEMU not run


def test_a_qemu_run_past_its_timeout_is_one_clear_error(monkeypatch):
    calls = _fake_tools(monkeypatch, qemu_timeout=True)
    with pytest.raises(M4RunError, match="did not finish the self-test of .* in 7 s"):
        run_selftest_on_m4(timeout_s=7.0)
    assert calls == [(qemu_m4.ARM_CC, None), (qemu_m4.QEMU, 7.0)]


def test_run_tool_stops_a_tool_past_its_timeout():
    """A hung QEMU is stopped at the timeout (``sleep 20``, 0.2 s): not waited for, not left running."""
    import os

    started: list[int] = []
    real = subprocess.Popen.__init__

    def note_pid(self, *a, **kw):
        real(self, *a, **kw)
        started.append(self.pid)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(subprocess.Popen, "__init__", note_pid)
        with pytest.raises(subprocess.TimeoutExpired):
            qemu_m4.run_tool(["sleep", "20"], timeout_s=0.2)
    with pytest.raises(ProcessLookupError):
        os.killpg(started[0], 0)


def test_stopping_a_tool_that_ends_on_sigterm_sends_it_no_sigkill(monkeypatch):
    """Its group is gone once the leader is reaped: _stop_group returns then, without the SIGKILL meant for
    a tool that ignores SIGTERM (an unreaped zombie leader keeps the group there: 2 s, then a SIGKILL)."""
    import os
    import signal

    sent: list[int] = []
    real_killpg = os.killpg

    def killpg(pgid, sig):
        sent.append(sig)
        real_killpg(pgid, sig)

    p = subprocess.Popen(["sleep", "60"], start_new_session=True)
    monkeypatch.setattr(os, "killpg", killpg)
    try:
        qemu_m4._stop_group(p)
    finally:
        monkeypatch.undo()
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == -signal.SIGTERM and signal.SIGKILL not in sent, sent


def test_an_interrupt_while_a_tool_starts_stops_the_tool():
    """A Ctrl-C that lands while ``Popen`` waits for the tool's exec (here: raised there on purpose) was
    raised inside ``Popen``, before run_tool had the process: the tool (gcc under lce-codegen --verify-m4,
    a SIGTERM landing just as its build started) ran on, unattended, with its temporary files."""
    import os
    import signal

    started: list[int] = []
    real = subprocess.Popen._execute_child

    def exec_then_ctrl_c(self, *a, **kw):
        real(self, *a, **kw)
        started.append(self.pid)
        signal.raise_signal(signal.SIGINT)  # its handler runs here, inside Popen(...)

    try:
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(subprocess.Popen, "_execute_child", exec_then_ctrl_c)
            with pytest.raises(KeyboardInterrupt):
                qemu_m4.run_tool(["sleep", "60"])
        assert started
        with pytest.raises(ProcessLookupError):  # stopped, and reaped
            os.killpg(started[0], 0)
    finally:
        for pid in started:
            try:
                os.killpg(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
            except (ProcessLookupError, ChildProcessError):
                pass


def test_run_tool_of_a_program_that_cannot_start_leaves_ctrl_c_working(tmp_path):
    """Popen's own error (no such program) comes through, and the deferred Ctrl-C handler is put back."""
    import signal

    with pytest.raises(FileNotFoundError):
        qemu_m4.run_tool([str(tmp_path / "no-such-tool")])
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_folder_without_the_generated_headers_is_one_clear_error(tmp_path):
    for name in qemu_m4.CORE_FILES:
        (tmp_path / name).write_text("/* a .c file without its header */\n")
    with pytest.raises(M4RunError, match=r"no lce_core\.h, lce_math\.h, lce_core_selftest\.h .*lce-codegen --out"):
        run_selftest_on_m4(tmp_path)


def _input_words(selftest_c: str, label_prefix: str) -> list[float]:
    """The inputs and states of the vectors whose label starts with ``label_prefix``, as floats."""
    import re

    import numpy as np

    values: list[float] = []
    for table in ("lce_selftest_in", "lce_selftest_state"):
        body = selftest_c[selftest_c.index(f"{table}["):]
        body = body[:body.index("};")]
        for label, words in re.findall(r"/\* ([^*]*) \*/\s*((?:0x[0-9A-F]{8}UL,\s*)+)", body):
            if label.startswith(label_prefix):
                bits = np.array([int(w, 16) for w in re.findall(r"0x([0-9A-F]{8})UL", words)], np.uint32)
                values += bits.view(np.float32).astype(float).tolist()
    return values


def test_many_vectors_include_wild_magnitudes_unless_told_not_to(law):
    """The emulated M4F's random vectors have, by default, a tenth with magnitudes up to 1e30 (a plausible
    state stays under 1e4): the shipped self-test's plausible rows alone would leave the extremes untested."""
    from lce_ctrl.firmware.qemu_m4 import many_vector_sources

    wild = _input_words(many_vector_sources(law, 40)["lce_core_selftest.c"], "random ")
    tame = _input_words(many_vector_sources(law, 40, wild_fraction=0.0)["lce_core_selftest.c"], "random ")
    assert len(wild) == len(tame) > 40
    assert max(abs(v) for v in wild if v == v) > 1e20
    assert max(abs(v) for v in tame if v == v) < 1e6


def test_run_many_vectors_on_m4_runs_its_folder_with_the_options_given(law, monkeypatch):
    """The folder holds the n random vectors and every edge case; opt, FPSCR bits and timeout go through."""
    seen: dict = {}

    def fake(folder, **kw):
        header = (Path(folder) / "lce_core_selftest.h").read_text()
        seen.update(kw, n=int(header.split("#define LCE_CORE_SELFTEST_N_VECTORS ")[1].split()[0]))
        return qemu_m4.M4SelftestResult(seen["n"], 0, 0, 0, 0)

    monkeypatch.setattr(qemu_m4, "missing_tools", lambda: None)
    monkeypatch.setattr(qemu_m4, "run_selftest_on_m4", fake)
    r = run_many_vectors_on_m4(law, 5, opt="-O1", fpscr_set=FPSCR_ROUND_TOWARD_ZERO, timeout_s=9.0)
    assert seen == {"opt": "-O1", "fpscr_set": FPSCR_ROUND_TOWARD_ZERO, "timeout_s": 9.0,
                    "n": 5 + len(edge_cases(law)[2])}
    assert r.vectors == seen["n"]


def _hand_recording(events: list[tuple], core_sources: dict[str, str] | None = None):
    from lce_ctrl.firmware.app_replay import AppConfig, AppRecording

    return AppRecording("hand-made", AppConfig((), (), 0, 0, 0, 1, 4), core_sources or {}, events)


def test_the_changed_octet_is_counted_over_the_whole_run():
    rec = _hand_recording([("sci", b"abc"), ("task", 5), ("sci", b"de")])
    changed = rec.with_sci_octet_changed(3)  # the first octet of the second chunk: d ^ 0x01 = e
    assert changed.events == [("sci", b"abc"), ("task", 5), ("sci", b"ee")] and changed.digest is None
    assert changed.label == "hand-made, SCI octet 3 ^ 0x01"
    with pytest.raises(ValueError, match="5 SCI octets, no index 5"):
        rec.with_sci_octet_changed(5)


@pytest.mark.parametrize("bits", [-1, 2 ** 32])
def test_an_fpscr_mask_wider_than_32_bits_is_refused(bits):
    with pytest.raises(ValueError, match="32-bit mask"):
        _hand_recording([]).with_fpscr_set(bits, "too wide")
    rec = _hand_recording([]).with_fpscr_set(2 ** 32 - 1, "every bit")
    assert (rec.fpscr_set, rec.label, rec.digest) == (2 ** 32 - 1, "hand-made, FPU every bit", None)


def test_the_fault_profile_all_is_moved_into_a_short_run():
    """The outages of `all` start at 10 s and 12 s: a 3 s run would meet none of them."""
    from lce_ctrl.bench.faults import load_profile
    from lce_ctrl.firmware.app_replay import fault_profile

    short = fault_profile("all", 3.0)
    assert (short.feedback_outages, short.vision_outages) == (((1.0, 1.2),), ((2.0, 2.1),))
    assert fault_profile("all", 13.0) == load_profile("all") and fault_profile(None, 3.0) == load_profile(None)
    assert fault_profile("feedback_outage_200ms", 3.0) == load_profile("feedback_outage_200ms")  # only `all`


def test_the_recorder_keeps_what_the_firmware_was_given(monkeypatch):
    """FirmwareCore's entry points (stubbed here: no library) are recorded as the binding passes them on:
    the flags as binding.FLAG_*, the full length as the DLC with at most 8 octets, seconds rounded to us,
    and each task's CRC-32 over flags (2 octets, little-endian), RS485 octets and, if the core ran, its
    inputs and outputs."""
    import struct
    import types
    import zlib

    import numpy as np

    from lce_ctrl.firmware.app_replay import AppConfig, _recording
    from lce_ctrl.firmware.binding import FLAG_ERR, FLAG_EXT, FLAG_RTR, FirmwareCore

    f32 = lambda v: np.array([v], np.float32)  # noqa: E731
    tasks = iter([types.SimpleNamespace(flags=0x0003, tx=b"", ran=False, inputs=f32(5.0), outputs=f32(6.0)),
                  types.SimpleNamespace(flags=0x0102, tx=b"\x01\x02", ran=True, inputs=f32(1.0), outputs=f32(2.0))])
    for name in ("attach", "can_rx", "sci_rx"):
        monkeypatch.setattr(FirmwareCore, name, lambda self, *a, **kw: None)
    monkeypatch.setattr(FirmwareCore, "control_task", lambda self, t: next(tasks))
    core = object.__new__(FirmwareCore)
    box: list = []
    with _recording(box):
        core.attach([1.0] * 4, [0.0] * 7, 0.0157, 0.05, 0.1, 4)  # 0.0157 s * 1e6 = 15699.999999999998
        core.can_rx(0.0, 0x101, bytes(range(9)), remote=True)
        core.can_rx(0.0, 0x102, b"", error=True)
        core.can_rx(0.0, 0x1ABCDEF, b"\x07", extended=True)
        core.sci_rx(0.0, b"")
        core.sci_rx(0.0, b"\xa5")
        core.control_task(0.0200004)
        core.control_task(0.04)
    st = box[0]
    assert st["config"] == AppConfig((0x3F800000,) * 4, (0,) * 7, 15700, 50000, 100000, 1, 4)
    assert st["events"] == [("can", 0x101, FLAG_RTR, 9, bytes(range(8))), ("can", 0x102, FLAG_ERR, 0, b""),
                            ("can", 0x1ABCDEF, FLAG_EXT, 1, b"\x07"), ("sci", b"\xa5"), ("task", 20000),
                            ("task", 40000)]
    first, ins, outs = b"\x03\x00", struct.pack("<f", 1.0), struct.pack("<f", 2.0)
    second = b"\x02\x01" + b"\x01\x02"
    assert st["crc"].crc == zlib.crc32(first + second + ins + outs)
    assert st["crc"].tasks == [(zlib.crc32(first), 0, 0), (zlib.crc32(second), zlib.crc32(ins), zlib.crc32(outs))]
    assert (st["tasks"], st["ran"], st["tx"], st["core"]) == (2, 1, 2, core)


def test_record_bench_run_refuses_a_run_that_did_not_complete(monkeypatch):
    from lce_ctrl.bench import run as bench_run
    from lce_ctrl.firmware.app_replay import record_bench_run
    from lce_ctrl.firmware.binding import FirmwareCore

    monkeypatch.setattr(FirmwareCore, "attach", lambda self, *a, **kw: None)

    def aborted(opts):
        FirmwareCore.attach(object.__new__(FirmwareCore), [1.0] * 4, [0.0] * 7, 0.01, 0.05, 0.05, 4)
        return {"aborted": "the plant stopped answering"}

    monkeypatch.setattr(bench_run, "run_bench", aborted)
    with pytest.raises(M4RunError, match=r"fig12 \(none\) did not complete: the plant stopped answering"):
        record_bench_run("fig12", None, 0.5)


def _app_lines(trace: str = "") -> str:
    return ("boot\nLCE_APP tasks=3 ran=2 holds=1 tx_octets=140 can_frames=21 sci_octets=120 dropped=0 crc32=12345\n"
            + trace + "LCE_APP_CAN " + " ".join(str(k) for k in range(13)) + "\n"
            "LCE_APP_VISION 7 6 5 4 3 2 1\n")


def test_the_m4_drivers_digest_lines_are_parsed_field_by_field():
    from lce_ctrl.firmware.app_replay import AppDigest, parse_app_output

    d = parse_app_output(_app_lines("LCE_APP_T 1 2 3\nLCE_APP_T 4 0 0\n"))
    assert d == AppDigest(3, 2, 1, 140, 21, 120, 0, 12345, tuple(range(13)), (7, 6, 5, 4, 3, 2, 1))
    assert d.task_crcs == ((1, 2, 3), (4, 0, 0))
    assert parse_app_output(_app_lines()).task_crcs == ()
    assert parse_app_output(_app_lines().replace("LCE_APP_VISION", "LCE_APP_VISON")) is None  # one line missing


def test_task_differences_finds_the_first_task_and_counts_each_part():
    from lce_ctrl.firmware.app_replay import AppDigest, task_differences

    def digest(*tasks):
        return AppDigest(len(tasks), 0, 0, 0, 0, 0, 0, 0, (), (), tuple(tasks))

    a = digest((1, 1, 1), (2, 2, 2), (3, 3, 3), (4, 4, 4))
    b = digest((1, 1, 1), (2, 9, 2), (3, 9, 9), (9, 4, 4))  # task 1: inputs; 2: inputs, outputs; 3: tx
    assert task_differences(a, b) == {"first": 1, "tx": 1, "inputs": 2, "outputs": 1}
    assert task_differences(a, a) == {"first": None, "tx": 0, "inputs": 0, "outputs": 0}
    for other in (digest((1, 1, 1)), digest()):
        with pytest.raises(ValueError, match="two traces of the same length"):
            task_differences(other, digest() if other.task_crcs else other)


def test_run_apps_on_m4_refuses_recordings_of_two_cores_and_an_unknown_level(monkeypatch):
    from lce_ctrl.firmware import app_replay

    monkeypatch.setattr(app_replay, "missing_tools", lambda: None)
    monkeypatch.setattr(app_replay, "run_tool", lambda *a, **kw: pytest.fail("nothing should be built"))
    one, other = _hand_recording([], {"lce_core.c": "/* one */"}), _hand_recording([], {"lce_core.c": "/* other */"})
    with pytest.raises(ValueError, match="different cores"):
        app_replay.run_apps_on_m4([one, other])
    with pytest.raises(ValueError, match="opt must be one of"):
        app_replay.run_apps_on_m4([one], opt="-Ofast")


@pytest.mark.parametrize("compiler_stderr, qemu_rc, needle", [
    ("m4_app_main.c:1: warning: something -Werror does not cover", 0, "build of m4_start.c failed"),
    ("", 1, "exited with 1 without the application's digest"),  # the lines came, the status says otherwise
])
def test_run_apps_on_m4_refuses_a_warning_build_and_a_failed_run(monkeypatch, compiler_stderr, qemu_rc, needle):
    from lce_ctrl.firmware import app_replay

    def fake(cmd, timeout_s=None):
        if cmd[0] == app_replay.ARM_CC:
            return subprocess.CompletedProcess(cmd, 0, "", compiler_stderr)
        return subprocess.CompletedProcess(cmd, qemu_rc, "", _app_lines())

    monkeypatch.setattr(app_replay, "missing_tools", lambda: None)
    monkeypatch.setattr(app_replay, "run_tool", fake)
    rec = _hand_recording([("task", 20000)], {"lce_core.c": "", "lce_math.c": ""})
    with pytest.raises(M4RunError, match=needle):
        app_replay.run_app_on_m4(rec)
    monkeypatch.setattr(app_replay, "run_tool", lambda cmd, timeout_s=None: subprocess.CompletedProcess(
        cmd, 0, "", "" if cmd[0] == app_replay.ARM_CC else _app_lines()))
    assert app_replay.run_app_on_m4(rec).crc32 == 12345  # the same, clean and with status 0
