"""Closed-loop bench runs: fig12 over virtual and udp, determinism, CAN log, faults, aborts."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import can
import pytest

from lce_ctrl.bench.drive_model import DriveParams
from lce_ctrl.bench.faults import load_profile
from lce_ctrl.bench.run import BenchOptions, run_bench
from lce_ctrl.protocols.can_feedback import DBC_PATH
from lce_ctrl.transports.can_bus import resolve_link

SIM_KEYS = {"collisions", "min_clearance_mm", "converged", "t_converge_s", "final_position_error_mm",
            "path_length_mm", "max_joint_speed_rad_s", "steps", "tracked"}


def _run(out: Path, link: str = "virtual", faults: str | None = None, duration: float | None = None,
         **kw) -> dict:
    return run_bench(BenchOptions("fig12", resolve_link(link, env={}), "lockstep", load_profile(faults),
                                  faults_spec=faults, out=out, duration_s=duration, **kw))


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig12")
    return out, _run(out)


def test_fig12_virtual_lockstep(full_run):
    out, m = full_run
    assert m["aborted"] is None and m["collisions"] == 0 and m["steps"] == 1000
    assert SIM_KEYS <= set(m) and m["converged"]
    for f in ("states.csv", "metrics.json", "report.md", "errors.png", "path.png", "joints.png", "can.log",
              "rs485_tx.bin", "rs485_rx.bin", "sci_rx.bin", "bench.csv", "bench.png"):
        assert (out / f).stat().st_size > 0, f
    b = m["bench"]
    assert b["parser_stats"]["can_feedback"]["accepted"] == 7000
    assert b["parser_stats"]["vision"]["frames_ok"] == 1000
    assert b["parser_stats"]["modbus_echo"]["responses"] == 999
    assert "![bench.png](bench.png)" in (out / "report.md").read_text()
    wd = b["watchdog"]  # bench.csv's flag counts cover every tick: the ones before the first feedback too
    assert wd["flag_steps"]["hold"] == wd["hold_steps"] + wd["steps_before_first_feedback"]


def test_can_log_decodes_to_states_within_encoder_resolution(full_run):
    out, _ = full_run
    res = subprocess.run([sys.executable, "-m", "cantools", "decode", DBC_PATH], stdin=open(out / "can.log"),
                         capture_output=True, text=True, check=True)
    # per joint, the position decoded at each log timestamp (cantools' own output)
    decoded: dict[tuple[str, int], float] = {}
    lines = res.stdout.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.startswith("(") and "JointState_" in lines[i + 1]:
            t = line[1:line.index(")")]
            j = int(lines[i + 1].split("JointState_")[1].split("(")[0])
            pos = float(lines[i + 2].split("Position:")[1].split("rad")[0])
            decoded[(t, j)] = pos
            i += 3
        else:
            i += 1
    assert len(decoded) == 7000
    lsb = DriveParams().lsb_rad
    with open(out / "states.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 1000  # 20 s of 20 ms steps: the loop below checks 143 of them
    for r in rows[:: 7]:
        t = f"{float(r['t_s']):.6f}"
        for j in range(1, 8):
            assert abs(decoded[(t, j)] - float(r[f"theta{j}_rad"])) <= lsb
    # python-can reads the same file
    msgs = list(can.LogReader(str(out / "can.log")))
    assert len(msgs) == 7000 and msgs[0].arbitration_id == 0x101 and len(msgs[0].data) == 8


def test_lockstep_is_deterministic_and_udp_equals_virtual(tmp_path):
    a, b, u = tmp_path / "a", tmp_path / "b", tmp_path / "u"
    _run(a, duration=3.0)
    _run(b, duration=3.0)
    mu = _run(u, link="udp", duration=3.0)
    assert mu["aborted"] is None and mu["bench"]["processes"]
    for f in ("can.log", "states.csv", "rs485_tx.bin", "sci_rx.bin"):
        assert (a / f).read_bytes() == (b / f).read_bytes(), f
        assert (a / f).read_bytes() == (u / f).read_bytes(), f


def test_foreign_frames_on_a_udp_run_do_not_stall_the_lockstep(tmp_path):
    """Another node on the group (a frame every 20 ms): counted, logged, and the run goes on unchanged."""
    import threading
    import time

    from lce_ctrl.transports.can_bus import UDP_DEFAULT_GROUP, CanLink, open_bus, private_udp_port

    link = CanLink("udp", UDP_DEFAULT_GROUP, private_udp_port())
    other = open_bus(link)  # hop_limit=0, loopback only
    stop = threading.Event()

    def send() -> None:
        while not stop.is_set():
            other.send(can.Message(arbitration_id=0x101, data=bytes.fromhex("DEADBEEF"), is_extended_id=False))
            time.sleep(0.02)

    th = threading.Thread(target=send)
    th.start()
    try:
        m = run_bench(BenchOptions("fig12", link, "lockstep", load_profile(None), out=tmp_path / "u",
                                   duration_s=2.0, ack_timeout_s=5.0))
    finally:
        stop.set()
        th.join()
        other.shutdown()
    assert m["aborted"] is None and m["steps"] == 100
    foreign = [ln for ln in (tmp_path / "u" / "can.log").read_text().splitlines() if ln.endswith("101#DEADBEEF")]
    assert any(not ln.startswith("(0.000000)") for ln in foreign)  # some arrived during the loop
    assert m["bench"]["bus_stats"]["rx_foreign_frames"] == len(foreign) > 0
    assert m["bench"]["parser_stats"]["can_feedback"]["bad_length"] == len(foreign)
    _run(tmp_path / "v", duration=2.0)
    for f in ("states.csv", "rs485_tx.bin", "sci_rx.bin"):
        assert (tmp_path / "u" / f).read_bytes() == (tmp_path / "v" / f).read_bytes(), f


def test_drop10_corrupt1_still_collision_free(tmp_path):
    m = _run(tmp_path, faults="can_drop10_sci_corrupt1")
    assert m["collisions"] == 0 and m["aborted"] is None
    inj, ps = m["bench"]["injected_faults"], m["bench"]["parser_stats"]
    assert inj["can_dropped"] > 500 and inj["sci_corrupted"] > 0
    assert ps["vision"]["bad_crc"] == inj["sci_corrupted"]
    # the last frames of a joint may be dropped after its final accepted frame
    assert inj["can_dropped"] - 7 <= ps["can_feedback"]["missed_frames"] <= inj["can_dropped"]


def test_feedback_outage_holds_within_one_step_and_resumes(tmp_path):
    m = _run(tmp_path, faults="feedback_outage_200ms", duration=14.0)
    assert m["collisions"] == 0
    rows = list(csv.DictReader(open(tmp_path / "bench.csv")))
    states = list(csv.DictReader(open(tmp_path / "states.csv")))
    held = [float(r["t_s"]) for r in rows if r["hold"] == "1"]
    assert held[0] == pytest.approx(10.02) and held[-1] == pytest.approx(10.20) and len(held) == 10
    cmd = {round(float(s["t_s"]), 2): [float(s[f"theta_cmd{j}_rad"]) for j in range(1, 8)] for s in states}
    for t in held[1:]:
        assert cmd[round(t, 2)] == cmd[round(held[0], 2)]  # the command holds from the first held step
    assert cmd[10.24] != cmd[10.2]  # tracking resumes
    err = [float(s["err_pos_mm"]) for s in states if float(s["t_s"]) > 13.5]
    assert max(err) < 20.0
    # every suppressed feedback sample shows up as missed frames of all 7 joints
    assert m["bench"]["parser_stats"]["can_feedback"]["missed_frames"] == 7 * m["bench"]["emulators"]["plant"]["plant"]["outage_samples"]


def test_every_injected_fault_is_counted(tmp_path):
    prof = tmp_path / "f.toml"
    prof.write_text("seed = 4\n[can]\ndrop = 0.05\nduplicate = 0.05\ncorrupt = 0.03\n"
                    "[rs485]\nnoise = 0.2\n[sci]\nnoise = 0.2\ncorrupt = 0.03\n")
    m = _run(tmp_path / "run", faults=str(prof), duration=4.0)
    inj, ps = m["bench"]["injected_faults"], m["bench"]["parser_stats"]
    plant_reader = m["bench"]["emulators"]["plant"]["plant_modbus_reader"]
    assert ps["can_feedback"]["repeated"] == inj["can_duplicated"] > 0
    assert ps["can_feedback"]["bad_length"] == inj["can_corrupted"] > 0
    lost = inj["can_dropped"] + inj["can_corrupted"]
    assert lost - 7 <= ps["can_feedback"]["missed_frames"] <= lost
    assert ps["vision"]["bad_crc"] == inj["sci_corrupted"] > 0
    assert ps["vision"]["garbage_bytes"] == inj["sci_noise_bytes"] + inj["sci_damaged_bytes"]
    assert plant_reader["garbage_bytes"] == inj["rs485_noise_bytes"] > 0
    prof.write_text("seed = 4\n[can]\ndelay = 0.05\n")
    m = _run(tmp_path / "delay", faults=str(prof), duration=4.0)
    inj, ps = m["bench"]["injected_faults"], m["bench"]["parser_stats"]
    assert inj["can_delayed"] > 0
    # a late frame makes its joint stale at the tick, then is superseded by the next one; two
    # late frames of one joint in a row count once, so the counters are bounded by the injections
    d = inj["can_delayed"]
    assert 0.8 * d <= ps["can_feedback"]["superseded"] <= d
    assert 0.8 * d <= ps["harness"]["stale_joint_ticks"] <= d + 7


def test_crashed_emulator_leaves_a_complete_run_folder(tmp_path):
    m = _run(tmp_path, link="udp", duration=4.0, plant_args=["--die-at-step", "40"], ack_timeout_s=3.0)
    assert m["aborted"] and "plant" in m["aborted"]
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert saved["aborted"] == m["aborted"] and saved["steps"] == 40
    assert len((tmp_path / "can.log").read_text().splitlines()) == 40 * 7
    assert (tmp_path / "states.csv").exists() and (tmp_path / "report.md").exists()


def test_an_aborted_run_goes_beside_an_earlier_runs_results(tmp_path):
    """A Ctrl-C a few seconds into a re-run replaced a complete run of 1000 steps with one of 183: an aborted
    run into a folder that holds a run's results keeps them and goes to aborted-run-* beside them."""
    first = _run(tmp_path, duration=0.4, plots=False)
    assert first["aborted"] is None and first["steps"] == 20
    earlier = {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()}
    m = _run(tmp_path, link="udp", duration=4.0, plant_args=["--die-at-step", "10"], ack_timeout_s=3.0, plots=False)
    assert m["aborted"] and "plant" in m["aborted"]
    aside = Path(m["out"])
    assert aside.parent == tmp_path and aside.name.startswith("aborted-run-")
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir() if p.is_file()} == earlier
    saved = json.loads((aside / "metrics.json").read_text())
    assert saved["aborted"] == m["aborted"] and saved["steps"] == 10 and (aside / "can.log").is_file()
    assert not [p for p in tmp_path.rglob(".*")]  # no staging folder or mark left anywhere


def test_an_earlier_runs_emulator_statistics_are_not_reported(tmp_path):
    # an earlier run in the same folder left its statistics; this run's plant dies before writing its own
    (tmp_path / "plant_stats.json").write_text(json.dumps({"plant": {"frames_sent": 123456}}))
    m = _run(tmp_path, link="udp", duration=1.0, plant_args=["--die-at-step", "10"], ack_timeout_s=3.0)
    assert m["aborted"] and "plant" in m["aborted"]
    assert "plant" not in m["bench"]["emulators"] and not (tmp_path / "plant_stats.json").exists()
    assert m["bench"]["emulators"]["vision"]["vision"]["exposures"] > 0  # the live one's are
    # the dead one's injected counters are unknown, not left out (a run killed under can_mixed showed no CAN row)
    inj = m["bench"]["injected_faults"]
    assert {k: inj[k] for k in ("can_dropped", "can_delayed", "feedback_outage_samples")} == dict.fromkeys(
        ("can_dropped", "can_delayed", "feedback_outage_samples"))
    assert inj["sci_corrupted"] == 0 and inj["vision_outage_frames"] == 0 and inj["rs485_corrupted"] == 0
    assert "| can_dropped | unknown (the plant emulator wrote no statistics) |" in (tmp_path / "report.md").read_text()


def test_a_failed_setup_closes_what_it_opened(tmp_path, monkeypatch):
    import os

    import lce_ctrl.bench.run as bench_run

    def broken(*a, **k):
        raise RuntimeError("harness cannot start")

    monkeypatch.setattr(bench_run, "Harness", broken)
    fds = len(os.listdir("/proc/self/fd"))
    with pytest.raises(RuntimeError, match="harness cannot start"):
        _run(tmp_path, duration=0.1)
    assert len(os.listdir("/proc/self/fd")) == fds  # ptys, captures, can.log and buses closed


def _default_sigint() -> None:
    """In the child: SIGINT at its default and unblocked, whatever the test runner inherited."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def test_ctrl_c_leaves_a_complete_run_folder(tmp_path):
    import signal
    import time

    import os

    # normal scheduling: at SCHED_FIFO the spinning run can starve this test's own polling
    env = dict(os.environ, LCE_NO_REALTIME_PRIORITY="1")
    p = subprocess.Popen([sys.executable, "-m", "lce_ctrl.cli.bench", "run", "fig12", "--clock", "realtime",
                          "--out", str(tmp_path), "--quiet", "--core", "casadi64"], env=env,
                         # a shell running this suite in the background ignores SIGINT, and the
                         # child would inherit that: restore the default so Python raises KeyboardInterrupt
                         preexec_fn=_default_sigint)
    deadline = time.monotonic() + 30

    def logged() -> int:  # the run writes into a staging folder inside --out until it ends
        return max((p.stat().st_size for p in tmp_path.glob(".partial-*/can.log")), default=0)

    while logged() < 2000:
        assert time.monotonic() < deadline and p.poll() is None
        time.sleep(0.1)
    p.send_signal(signal.SIGINT)
    # the run reacts by writing metrics.json first; the rest of the folder (plots) can take longer than
    # a few seconds on a loaded machine, and a SIGTERM sent once it is written would kill the exiting process
    deadline = time.monotonic() + 5
    while p.poll() is None and not (tmp_path / "metrics.json").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    if p.poll() is None and not (tmp_path / "metrics.json").exists():
        p.send_signal(signal.SIGTERM)  # SIGINT blocked by the environment: the same path via SIGTERM
    rc = p.wait(60)
    assert rc == 130  # as an interrupted --link direct run and compare (it was 1, as for a dead emulator)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert "interrupted" in m["aborted"] and m["steps"] > 0
    assert m["bench"]["loop_timing"]["ticks"] > 0


def _default_sighup() -> None:
    """In the child: SIGHUP at its default and unblocked (a suite run under nohup would pass on SIG_IGN)."""
    import signal

    signal.signal(signal.SIGHUP, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGHUP})


@pytest.mark.parametrize("link", ["virtual", "udp"])
def test_a_closed_terminal_leaves_a_complete_run_folder(tmp_path, link):
    """SIGHUP (the terminal closed, an ssh session dropped) killed the run at its default: no result, no line,
    only a hidden staging folder. It stops the run as Ctrl-C does now, emulator processes included."""
    import os
    import signal
    import time

    env = dict(os.environ, LCE_NO_REALTIME_PRIORITY="1")
    p = subprocess.Popen([sys.executable, "-m", "lce_ctrl.cli.bench", "run", "fig12", "--clock", "realtime",
                          "--link", link, "--out", str(tmp_path), "--quiet", "--no-plots", "--core", "casadi64"],
                         env=env, preexec_fn=_default_sighup, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    while max((f.stat().st_size for f in tmp_path.glob(".partial-*/can.log")), default=0) < 2000:
        assert time.monotonic() < deadline and p.poll() is None
        time.sleep(0.1)
    p.send_signal(signal.SIGHUP)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err[-2000:]
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["aborted"].startswith("interrupted") and "SIGHUP" in m["aborted"] and m["steps"] > 0
    assert not list(tmp_path.glob(".partial-*"))


_SIGNAL_DURING_WRITE = """
import json, os, signal, sys, time
from pathlib import Path
import lce_ctrl.bench.report as report
from lce_ctrl.bench.faults import load_profile
from lce_ctrl.bench.run import BenchOptions, run_bench
from lce_ctrl.transports.can_bus import resolve_link

out = Path(sys.argv[1])
plot, seen = report._plot_bench, {}

def plot_with_signals(h, path, title):  # bench.png comes after metrics.json: signal in the middle
    seen["metrics_before_plots"] = "bench" in json.loads((path.parent / "metrics.json").read_text())  # (staged)
    os.kill(os.getpid(), signal.SIGINT)
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(0.05)
    plot(h, path, title)

report._plot_bench = plot_with_signals
m = run_bench(BenchOptions("fig12", resolve_link("virtual", env={}), "lockstep", load_profile(None), out=out,
                           duration_s=0.4, core="casadi64"))
seen["aborted"] = m["aborted"]
seen["restored"] = (signal.getsignal(signal.SIGINT) is signal.default_int_handler
                    and signal.getsignal(signal.SIGTERM) == signal.SIG_DFL)
print(json.dumps(seen))
"""


def test_a_signal_while_the_folder_is_written_does_not_cut_it_short(tmp_path):
    res = subprocess.run([sys.executable, "-c", _SIGNAL_DURING_WRITE, str(tmp_path)], capture_output=True,
                         text=True, timeout=120, preexec_fn=_default_sigint)
    assert res.returncode == 0, res.stderr[-2000:]
    seen = json.loads(res.stdout.strip().splitlines()[-1])
    assert seen == {"metrics_before_plots": True, "aborted": None, "restored": True}
    # the two signals are not acted on, and the user is told so once (they were ignored without a word)
    assert res.stderr.count("lce-bench: writing the run folder first") == 1, res.stderr[-2000:]
    for f in ("metrics.json", "states.csv", "bench.csv", "bench.png", "errors.png", "report.md"):
        assert (tmp_path / f).stat().st_size > 0, f
    assert "## Bench" in (tmp_path / "report.md").read_text()
    assert not list(tmp_path.glob(".*.tmp"))


def test_socketcan_through_vcan_guest_or_skip():
    import shutil

    root = Path(__file__).resolve().parents[1]
    tool = root / "tools" / "vcan-guest"
    if not tool.exists() or subprocess.run([str(tool), "--check"], capture_output=True).returncode != 0:
        pytest.skip("no AF_CAN here and tools/vcan-guest cannot run")
    code = ("from lce_ctrl.transports.can_bus import CanLink, open_bus; import can; "
            "l = CanLink('socketcan', 'vcan0'); a = open_bus(l); b = open_bus(l); "
            "a.send(can.Message(arbitration_id=0x101, data=bytes(8), is_extended_id=False)); "
            "m = b.recv(2.0); print('OK' if m is not None and m.arbitration_id == 0x101 else 'NO')")
    res = subprocess.run([str(tool), sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         cwd=root)
    assert "OK" in res.stdout, res.stdout + res.stderr
    del shutil


def test_a_run_in_a_worker_thread_completes_and_closes_everything(tmp_path):
    """Signal handlers can only be set in the main thread: a run in another one must not fail (and leak)."""
    import os
    import threading

    def fds() -> list[str]:  # what this process has open, but matplotlib's cached font files
        out = []
        for n in os.listdir("/proc/self/fd"):
            try:
                target = os.readlink(f"/proc/self/fd/{n}")
            except OSError:  # the listing's own fd
                continue
            if not target.endswith((".ttf", ".otf")):
                out.append(target)
        return sorted(out)

    before = fds()
    res: dict = {}

    def work() -> None:
        try:
            res["m"] = _run(tmp_path, duration=0.2, core="casadi64")
        except Exception as exc:  # noqa: BLE001 - reported below
            res["error"] = repr(exc)

    th = threading.Thread(target=work)
    th.start()
    th.join(120)
    assert "error" not in res, res["error"]
    assert res["m"]["aborted"] is None and res["m"]["steps"] == 10
    assert fds() == before  # ptys, buses, captures and can.log closed


def _realtime(out: Path, link: str, **kw) -> dict:
    return run_bench(BenchOptions("fig12", resolve_link(link, env={}), "realtime", load_profile(None), out=out,
                                  core="casadi64", **kw))


def _record_epochs(monkeypatch) -> dict:
    """What a realtime run chose, and when (time.monotonic()): every RealtimeClock's epoch (the
    loop's is the last), the EPOCH frames sent (epoch, time sent), and when the emulator processes
    had all said hello."""
    import time

    import lce_ctrl.bench.run as bench_run
    from lce_ctrl.bench import sync

    rec: dict = {"clocks": [], "sent": [], "ready": []}

    class Clock(bench_run.RealtimeClock):
        def __init__(self, epoch: float | None = None) -> None:
            super().__init__(epoch)
            rec["clocks"].append(self.epoch)

    hellos, epoch_message = bench_run._wait_hellos, sync.epoch_message

    def wait_hellos(*args, **kw) -> None:
        hellos(*args, **kw)
        rec["ready"].append(time.monotonic())

    def recorded_epoch_message(epoch: float):
        rec["sent"].append((epoch, time.monotonic()))
        return epoch_message(epoch)

    monkeypatch.setattr(bench_run, "RealtimeClock", Clock)
    monkeypatch.setattr(bench_run, "_wait_hellos", wait_hellos)
    monkeypatch.setattr(sync, "epoch_message", recorded_epoch_message)
    return rec


def test_realtime_starts_on_time_however_long_the_emulator_processes_take_to_start(tmp_path, monkeypatch):
    """The epoch was fixed 2 s after starting the processes: a slower start began the run late, the
    first ticks back to back (about 1 s late here), counted as jitter, deadline misses and holds.

    The epoch's choice is checked on the clock readings the run made (whatever the load); the
    lateness it causes with a wrong choice (>= 1 s: the plant starts 3 s late) against 400 ms. The
    plant's first feedback is planned 0.75-1.5 ms before t = 0 and tick 0 waits 5 ms more for it:
    a plant process descheduled for longer at the start (3 of 8 runs at load 6 on 2 cores) misses
    tick 0, so the drives may report at tick 1 (49 steps); a statistical miss gets one more run."""
    from lce_ctrl.bench.run import EPOCH_MARGIN_PROCESSES_S

    monkeypatch.setenv("LCE_NO_REALTIME_PRIORITY", "1")
    rec = _record_epochs(monkeypatch)
    for attempt in (1, 2):
        for v in rec.values():
            v.clear()
        m = _realtime(tmp_path / f"run{attempt}", "udp", duration_s=1.0, plant_args=["--start-delay", "3"],
                      ack_timeout_s=5.0)
        lt, wd = m["bench"]["loop_timing"], m["bench"]["watchdog"]
        assert m["aborted"] is None and m["bench"]["children_exit"] == {"plant": 0, "vision": 0}
        # every tick ran, and every tick from the drives' first report on was recorded
        assert lt["ticks"] == 50 and m["steps"] == 50 - wd["steps_before_first_feedback"], (lt, wd)
        # t = 0 chosen once both processes had started, and sent to them well before it (their first
        # events are 2-4 ms before t = 0)
        (ready,), ((epoch, t_sent),) = rec["ready"], rec["sent"]
        assert epoch == rec["clocks"][-1] and ready <= t_sent and epoch - t_sent >= 0.1, rec
        assert epoch >= ready + EPOCH_MARGIN_PROCESSES_S
        if lt["jitter_ms_max"] < 400 and wd["steps_before_first_feedback"] <= 1:
            break
    else:
        pytest.fail(f"late in two runs: {lt}, {wd}")


def test_realtime_in_process_epoch_is_chosen_after_the_setup(tmp_path, monkeypatch):
    """A slow setup before the loop (gc, scheduler) must not make the first ticks late."""
    import time

    import lce_ctrl.bench.run as bench_run
    from lce_ctrl.bench.run import EPOCH_MARGIN_S

    ready: list[float] = []

    def slow_priority() -> str:
        time.sleep(1.0)
        ready.append(time.monotonic())
        return "SCHED_OTHER"

    monkeypatch.setattr(bench_run, "try_realtime_priority", slow_priority)
    rec = _record_epochs(monkeypatch)
    m = _realtime(tmp_path, "virtual", duration_s=0.3)
    lt = m["bench"]["loop_timing"]
    # t = 0 chosen after the setup, on the run's own clock readings, whatever the load
    assert len(ready) == 1 and rec["clocks"][-1] >= ready[0] + EPOCH_MARGIN_S and not rec["sent"], rec
    # an epoch chosen before the 1 s setup makes the first tick >= 950 ms late; a loaded host (the
    # process stopped 0.1 s in every 0.4 s) made ticks up to 200 ms late
    assert m["aborted"] is None and lt["ticks"] == 15 and lt["jitter_ms_max"] < 500, lt


def test_a_realtime_run_leaves_the_garbage_collector_as_it_found_it(tmp_path, monkeypatch):
    """The loop runs with gc frozen and disabled; afterwards the caller's objects must be collectable again."""
    import gc

    monkeypatch.setenv("LCE_NO_REALTIME_PRIORITY", "1")
    m = _realtime(tmp_path, "virtual", duration_s=0.1)
    assert m["aborted"] is None and gc.isenabled() and gc.get_freeze_count() == 0
    # no emulator totals under realtime: foreign frames are not counted, and the report says so (not 0)
    assert m["bench"]["bus_stats"]["rx_foreign_frames"] is None and m["bench"]["bus_stats"]["rx_frames"] > 0
    gc.disable()  # a caller that runs with the collector off keeps it off
    try:
        m = _realtime(tmp_path / "again", "virtual", duration_s=0.1)
        assert m["aborted"] is None and not gc.isenabled()
    finally:
        gc.enable()


def test_an_emulator_started_alone_runs_on_the_wall_clock():
    """README's 'emulators alone': lce-bench plant with a real controller on its port sends feedback.
    Its default clock was lockstep, which waits for SYNC frames no controller sends: it sent nothing."""
    import threading

    from lce_ctrl.bench import sync
    from lce_ctrl.cli.bench import main as bench_main
    from lce_ctrl.transports.can_bus import CanLink, open_bus

    bus = open_bus(CanLink("virtual", "test-plant-alone"))
    res: dict = {}
    th = threading.Thread(target=lambda: res.setdefault("rc", bench_main(
        ["plant", "--scenario", "fig12", "--link", "virtual", "--channel", "test-plant-alone", "--rs485", "loop://"])))
    th.start()
    try:
        ids = set()
        msg = bus.recv(20.0)
        while msg is not None and 0x107 not in ids:
            ids.add(msg.arbitration_id)
            msg = bus.recv(1.0)
        assert ids >= set(range(0x101, 0x108)), ids  # JointState frames of all joints, not only the hello
    finally:
        bus.send(sync.sync_message(sync.STOP_STEP, 0))
        th.join(10)
        bus.shutdown()
    assert res.get("rc") == 0


def test_a_signal_inside_a_step_is_taken_after_it(tmp_path, monkeypatch):
    """SIGTERM (or Ctrl-C) while a step is being recorded: the step completes, then the run stops with a
    complete folder. It used to cut the record of the step in half: an IndexError, no report or bench.csv."""
    import os
    import signal

    import lce_ctrl.sim.record as record

    positions, calls = record.joint_positions, [0]

    def positions_with_a_signal(*a):  # the arm's joints at step 50, the first thing the recorder does
        calls[0] += 1
        if calls[0] == 50 + 1:
            os.kill(os.getpid(), signal.SIGTERM)
        return positions(*a)

    monkeypatch.setattr(record, "joint_positions", positions_with_a_signal)
    m = _run(tmp_path, duration=2.0, core="casadi64")
    assert m["aborted"] and "interrupted" in m["aborted"] and m["steps"] == 51
    assert m["bench"]["loop_timing"]["ticks"] == 51
    with open(tmp_path / "states.csv") as fh:
        assert sum(1 for _ in fh) - 1 == 51
    with open(tmp_path / "bench.csv") as fh:
        assert sum(1 for _ in fh) - 1 == 51
    assert "## Bench" in (tmp_path / "report.md").read_text()
    assert len((tmp_path / "rs485_tx.bin").read_bytes()) == 51 * 69  # every command sent is captured


def test_a_pose_at_the_edge_of_the_vision_range_saturates_instead_of_stopping_the_run(tmp_path):
    # an obstacle at x = 2000 mm passes the range check, then the camera noise pushed it to 2000.13 mm
    # and encode_vision stopped the bench with an EncodeError traceback
    from lce_ctrl.cli.bench import main as bench_main

    scene = tmp_path / "edge.toml"
    scene.write_text('[scenario]\nname = "edge"\nduration_s = 1.0\ntheta0_deg = [-10.0, 10.0, 10.0, 10.0, 0.0, 20.0, '
                     '20.0]\n[object]\npose = [203.0, 296.0, 1.535]\n[[obstacles]]\nposition_mm = [2000.0, 0.0]\n'
                     'radius_mm = 20.0\n')
    out = tmp_path / "r"
    assert bench_main(["run", str(scene), "--link", "virtual", "--out", str(out), "--quiet"]) == 0
    m = json.loads((out / "metrics.json").read_text())
    vision = m["bench"]["emulators"]["vision"]["vision"]
    assert m["aborted"] is None and vision["packets_sent"] == 50 and vision["saturated"] > 0


@pytest.mark.parametrize("link", ["virtual", "udp"])
def test_the_last_command_and_its_rs485_noise_reach_the_plant(tmp_path, link):
    """The command of the last tick (and the noise injected before it) is counted by the plant.

    It was written after the plant had been advanced for that tick and was never read: with
    this seed the plant's reader counted 27 garbage bytes of the 31 injected and 9 of the
    10 requests sent, on every link.
    """
    prof = tmp_path / "f.toml"
    prof.write_text("seed = 1\n[rs485]\nnoise = 0.5\n")
    m = _run(tmp_path / "run", link=link, faults=str(prof), duration=0.2, core="casadi64")
    inj = m["bench"]["injected_faults"]
    plant = m["bench"]["emulators"]["plant"]
    reader, counts = plant["plant_modbus_reader"], plant["plant"]
    assert m["aborted"] is None and m["steps"] == 10 and len((tmp_path / "run" / "rs485_tx.bin").read_bytes()) > 690
    assert reader["garbage_bytes"] == inj["rs485_noise_bytes"] == 31
    assert reader["requests"] == reader["frames_ok"] == 10
    assert counts["commands_applied"] + counts["commands_rejected"] + counts["commands_unapplied"] == 10
    assert counts["commands_unapplied"] == 1
    # every serial end's counters are reported (bytes dropped on a full link too), on both links alike
    ends, run = m["bench"]["serial_links"], tmp_path / "run"
    assert ends["rs485"] == {"tx_bytes": len((run / "rs485_tx.bin").read_bytes()),
                             "rx_bytes": len((run / "rs485_rx.bin").read_bytes()), "tx_overflow": 0}
    assert plant["rs485_link"] == {"tx_bytes": ends["rs485"]["rx_bytes"], "rx_bytes": ends["rs485"]["tx_bytes"],
                                   "tx_overflow": 0}
    sci = m["bench"]["emulators"]["vision"]["sci_link"]
    assert sci["tx_bytes"] == ends["sci"]["rx_bytes"] == len((run / "sci_rx.bin").read_bytes()) > 0
    assert sci["tx_overflow"] == ends["sci"]["tx_overflow"] == 0


def _stop_vision_after_start(monkeypatch, delay_s: float = 0.0) -> None:
    """SIGSTOP the vision emulator process once both emulators said hello, or ``delay_s`` after that
    (mid-run, once it has been sending ALIVE frames); it is killed at the end."""
    import os
    import signal
    import threading

    import lce_ctrl.bench.run as bench_run

    hellos = bench_run._wait_hellos

    def wait_hellos(harness, children, timeout) -> None:
        hellos(harness, children, timeout)
        pid = children.procs["vision"].pid
        if delay_s > 0:
            timer = threading.Timer(delay_s, os.kill, (pid, signal.SIGSTOP))
            timer.daemon = True
            timer.start()
        else:
            os.kill(pid, signal.SIGSTOP)

    monkeypatch.setattr(bench_run, "_wait_hellos", wait_hellos)


def test_an_emulator_that_does_not_stop_at_the_end_fails_the_run(tmp_path, monkeypatch):
    """A vision emulator stopped (SIGSTOP) in a realtime run: the run held to its end without vision and
    reported success (aborted null, status 0); its statistics were lost (killed at the end)."""
    monkeypatch.setenv("LCE_NO_REALTIME_PRIORITY", "1")
    _stop_vision_after_start(monkeypatch)
    m = _realtime(tmp_path, "udp", duration_s=1.0, ack_timeout_s=60.0)  # (no stall detected within the run)
    assert m["bench"]["loop_timing"]["ticks"] == 50  # every tick ran
    assert m["aborted"] is not None and m["aborted"].startswith("BenchStalled: the vision emulator did not stop")
    assert "vision.stderr" in m["aborted"] and m["bench"]["children_exit"]["plant"] == 0
    assert m["bench"]["children_exit"]["vision"] != 0 and "vision" not in m["bench"]["emulators"]
    assert json.loads((tmp_path / "metrics.json").read_text())["aborted"] == m["aborted"]


def test_the_emulators_end_fails_a_run_only_when_something_was_lost():
    """Statuses at the end of a complete run: killed after the STOP wait, or a failure, fail it; 130 (a
    terminal Ctrl-C after the last tick, statistics written) does not."""
    from lce_ctrl.bench.run import _Children

    ch = _Children()
    assert ch.end_problem({"plant": 0, "vision": 0}) is None
    assert ch.end_problem({"plant": 130, "vision": 0}) is None
    assert ch.end_problem({"plant": 0, "vision": 1}).startswith("EmulatorDied: vision emulator exited with status 1")
    # a signal's number is named (it read "exited with status -9")
    assert ch.end_problem({"plant": -9, "vision": 0}).startswith("EmulatorDied: plant emulator was killed by SIGKILL")
    ch.forced.append("vision")
    assert ch.end_problem({"plant": 0, "vision": 130}).startswith("BenchStalled: the vision emulator did not stop")


def test_an_emulator_stopped_in_a_realtime_run_ends_it_as_a_missing_ack_does(tmp_path, monkeypatch):
    """The vision emulator SIGSTOPped: the realtime run held without vision for as long as it lasted (a
    10 s run: all 500 ticks); its ALIVE frames stop, and the run ends once they have for ack_timeout_s."""
    monkeypatch.setenv("LCE_NO_REALTIME_PRIORITY", "1")
    _stop_vision_after_start(monkeypatch)
    m = _realtime(tmp_path, "udp", duration_s=10.0, ack_timeout_s=2.0)
    assert m["aborted"] is not None and m["aborted"].startswith(
        "BenchStalled: no sign of life (ALIVE frame) from the vision emulator for 2 s"), m["aborted"]
    assert "vision.stderr" in m["aborted"]
    assert m["bench"]["loop_timing"]["ticks"] <= 250, m["bench"]["loop_timing"]  # 2 s and a bit, not 10 s
    silence = m["bench"]["emulator_silence_s_max"]
    assert silence["vision"] > 2.0 and silence["plant"] < 2.0, silence
    assert json.loads((tmp_path / "metrics.json").read_text())["aborted"] == m["aborted"]


def test_an_emulator_stopped_mid_run_ends_the_realtime_run_after_its_last_alive_frame(tmp_path, monkeypatch):
    """Stopped 2 s after the emulators said hello, once its ALIVE frames had been coming: the run goes
    on for the 2 s timeout after the last one, then ends (not 2 s after the start, not after all 10 s;
    t = 0 comes a moment after the hello, at most about 1 s on a loaded machine)."""
    monkeypatch.setenv("LCE_NO_REALTIME_PRIORITY", "1")
    _stop_vision_after_start(monkeypatch, delay_s=2.0)
    m = _realtime(tmp_path, "udp", duration_s=10.0, ack_timeout_s=2.0)
    assert m["aborted"] is not None and m["aborted"].startswith(
        "BenchStalled: no sign of life (ALIVE frame) from the vision emulator for 2 s"), m["aborted"]
    ticks = m["bench"]["loop_timing"]["ticks"]
    assert 150 <= ticks <= 300, ticks  # about 2 s + 2 s of 20 ms ticks, well short of the 500 of 10 s
    assert m["bench"]["emulator_silence_s_max"]["vision"] > 2.0


def test_outage_windows_are_counted_with_the_injected_faults(tmp_path):
    """--faults feedback_outage_200ms: injected_faults (and the report's "injected fault" table) listed
    only CAN and serial faults, all 0; the 10 suppressed feedback samples were only in the plant's own
    statistics. Windows of 0.1 s: 5 feedback samples and 5 camera frames."""
    prof = tmp_path / "outage.toml"
    prof.write_text("[outage]\nfeedback = [[0.5, 0.6]]\nvision = [[1.0, 1.1]]\n")
    m = _run(tmp_path / "run", faults=str(prof), duration=2.0)
    inj, emu = m["bench"]["injected_faults"], m["bench"]["emulators"]
    assert inj["feedback_outage_samples"] == emu["plant"]["plant"]["outage_samples"] == 5
    assert inj["vision_outage_frames"] == emu["vision"]["vision"]["outage_frames"] == 5
    assert m["bench"]["parser_stats"]["can_feedback"]["missed_frames"] == 7 * 5
    report = (tmp_path / "run" / "report.md").read_text()
    assert "| feedback_outage_samples | 5 |" in report and "| vision_outage_frames | 5 |" in report


def test_an_emulators_statistics_are_named_where_they_will_be():
    """Inside lce-bench run's staging folder, which is gone once the run folder is written, the path named
    a folder that no longer existed."""
    from lce_ctrl.bench.emulator_process import shown_stats_path

    assert shown_stats_path("/x/run/.partial-ab12/plant_stats.json") == "plant_stats.json in the run folder /x/run"
    assert shown_stats_path("/x/stats.json") == "/x/stats.json"
