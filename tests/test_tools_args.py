"""The tools/ scripts refuse arguments that would crash or run for ever, with argparse's one-line error."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from toolkit import load_tool

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("args, needle", [
    (["bench_cores.py", "--rounds", "0"], "--rounds"),
    (["bench_cores.py", "--seconds", "0"], "--seconds"),
    (["fmath_accuracy.py", "-n", "0"], "-n"),
    (["fmath_accuracy.py", "-n", "1", "--seed", "-1"], "--seed"),         # numpy's ValueError traceback
    (["fmath_accuracy.py", "-n", "99999999999999"], "-n must be 1 .."),   # a MemoryError traceback
    (["accuracy_report.py", "-n", "-3"], "-n"),
    (["size_report.py", "--levels", "Oz3"], "--levels"),
    (["size_report.py", "--dir", "no/such/folder"], "--dir"),
    (["fuzz_firmware.py", "--streams", "-5"], "--streams"),
    (["fuzz_firmware.py", "--streams", "1", "--seeds", "4294967296"], "seeds 0 .. 2**32 - 1"),  # a failed run, 1
    (["bench_late_feedback.py", "--pairs", "0"], "--pairs"),
    (["size_report.py", "--dir", "tools"], "lce_core.c"),
    (["size_report.py", "--dir", ""], "--dir ''"),  # reported a core generated now instead
    (["m4_selftest.py", "--dir", "tools"], "lce_core.c"),
    (["bench_lockstep.py", "--link", "direct"], "--link"),
    (["bench_lockstep.py", "--scenario", "no_such_scene"], "no_such_scene"),
    (["m4_selftest.py", "--levels", "O9"], "--levels"),
    (["m4_step_cost.py", "--levels", "O9"], "--levels"),
    (["m4_step_cost.py", "--dir", "tools"], "lce_core.c"),
    (["m4_step_cost.py", "--dir", ""], "--dir ''"),
    (["m4_step_cost.py", "--random", "-1"], "--random must be 0 .. 1000"),
    (["m4_step_cost.py", "--random", "100000"], "--random must be 0 .. 1000"),  # the tables would not fit the board
    (["m4_step_cost.py", "--random", "5", "--dir", "tools"], "leave out --dir"),
    (["m4_selftest.py", "--app", "--app-seconds", "0"], "--app-seconds"),
    (["m4_selftest.py", "--app", "--app-faults", "no_such_profile"], "--app-faults"),
    (["cycle_report.py", "--config", "no/such/robot.toml"], "--config"),
    (["bench_cores.py", "--config", "no/such/robot.toml"], "--config"),
    (["accuracy_report.py", "--config", "no/such/robot.toml"], "--config"),
    (["accuracy_report.py", "-n", "1", "--out", "no/such/folder/accuracy.md"], "--out"),
    (["accuracy_report.py", "-n", "1", "--out", "tools"], "--out"),
    (["accuracy_report.py", "-n", "1", "--out", "/proc/accuracy.md"], "--out /proc/accuracy.md: cannot write"),
    (["accuracy_report.py", "-n", "1", "--seed", "-1"], "--seed"),        # numpy's ValueError traceback
    (["accuracy_report.py", "-n", "99999999999999"], "-n must be 1 .."),  # a MemoryError traceback
    (["bench_cores.py", "--seconds", "inf"], "--seconds"),                 # each timing loop ran for ever
    (["bench_cores.py", "--seconds", "1e300"], "--seconds"),               # as good as for ever
    (["bench_cores.py", "--rounds", "99999999999999999999"], "--rounds"),
    (["bench_late_feedback.py", "--duration", "nan"], "--duration"),       # ConfigError tracebacks
    (["bench_late_feedback.py", "--scenario", "fig99"], "fig99"),
    (["posture_probe.py", "--seeds", "1", "--workers", "1", "--stuck-s", "inf"], "--stuck-s"),  # OverflowError
    (["posture_probe.py", "--seeds", "1", "--workers", "1", "--stuck-s", "nan"], "--stuck-s"),  # ran, pull always on
    (["posture_probe.py", "--seeds", "1", "--workers", "1", "--stuck-s", "-1"], "--stuck-s"),
    (["continuous_check.py", "--fine", "100"], "--fine"),          # the probe's refinement would not stop at 100
    (["continuous_check.py", "--seed", "-1"], "--seed"),            # numpy's ValueError in every worker
    (["continuous_check.py", "--workers", "3"], "--workers"),
    (["planner_probe.py", "--workers", "3"], "--workers"),
    (["planner_probe.py", "--replan", "0"], "--replan"),
    (["planner_probe.py", "--plan-cap", "inf"], "--plan-cap"),
    (["planner_probe.py", "--json", "no/such/folder/x.json"], "--json"),
    (["continuous_check.py", "--json", "/proc/x.json"], "--json /proc/x.json: cannot write"),  # after the run
    (["vcan_check.py", "--core", "bogus"], "--core 'bogus'"),               # a JSON report of a failed run, status 1
    (["vcan_check.py", "--out", "README.md"], "--out README.md: is a file"),  # FileExistsError traceback
    (["vcan_check.py", "--out", ""], "--out ''"),
    (["vcan_check.py", "--mode", "native", "--out", "README.md/check"], "README.md is a file"),  # 77, or late
])
def test_bad_arguments_are_one_line(args, needle):
    r = subprocess.run([sys.executable, str(ROOT / "tools" / args[0]), *args[1:]], capture_output=True, text=True,
                       cwd=ROOT, timeout=60)
    assert r.returncode == 2, r.stdout + r.stderr
    assert needle in r.stderr and "Traceback" not in r.stderr


def test_bench_cores_without_a_compiler_is_one_line():
    import os

    env = dict(os.environ, LCE_CC="/no/such/cc")
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "bench_cores.py"), "--rounds", "1", "--seconds", "0.01"],
                       capture_output=True, text=True, cwd=ROOT, timeout=120, env=env)
    assert r.returncode == 2 and "LCE_CC" in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_cycle_report_headline_follows_the_period():
    """The share of the period is of the config's dt_s: a 10 ms step has twice the share of a 20 ms one."""
    import casadi as ca

    from lce_ctrl.codegen import cost
    from lce_ctrl.codegen.program import Program

    mod = load_tool("cycle_report")
    u, x = ca.SX.sym("u", 2), ca.SX.sym("x", 1)
    y = u[0] * u[1] + x
    for _ in range(300):  # enough cycles for the share to show in two decimals
        y = ca.sqrt(y / u[0] + 1)
    prog = Program.from_function(ca.Function("f", [u, x], [y, x + 1]))
    c = cost.estimate(prog)["cycles_per_step"]
    assert c > 30_000
    line20, line10 = mod.headline(prog, 0.02), mod.headline(prog, 0.01)
    assert f"{c} estimated C28x cycles" in line20
    assert f"({c / 3_000_000 * 100:.2f} % of 20 ms at 150 MHz)" in line20
    assert f"({c / 1_500_000 * 100:.2f} % of 10 ms at 150 MHz)" in line10


def test_cycle_report_follows_a_non_default_config(cfg):
    """A 2-slot arm with 1 point per link: the ablation said 'x 4 obstacles' (the shipped count) and
    the scaling table printed its W=2 row twice and each row's P=1 twice."""
    mod = load_tool("cycle_report")
    two = cfg.with_overrides(max_obstacles=2, critical_points_per_link=1, arm_gains=(38.0, 74.0))
    labels = [label for label, _ in mod.ablations(two)]
    assert any("x 2 obstacle slots" in label for label in labels) and not any("x 4" in label for label in labels)
    assert mod.scaling_grid(two) == ([1, 2], [1])
    assert mod.scaling_grid(cfg) == ([1, 2, 4], [1, 5])


def test_cycle_report_says_what_fusing_if_else_saved():
    """Two if_else: one fused (3 instructions fewer: not, two if_else_zero and the add become one
    select), one kept because its first if_else_zero is read again."""
    import types

    import casadi as ca

    from lce_ctrl.codegen import cost
    from lce_ctrl.codegen.program import Program

    mod = load_tool("cycle_report")
    u, x = ca.SX.sym("u", 4), ca.SX.sym("x", 1)
    kept = ca.if_else(u[0], u[1], u[2])
    f = ca.Function("f", [u, x], [ca.vertcat(ca.if_else(u[3], u[1], u[2]), kept, kept.dep(0) + u[3]), x])
    line = mod.fusion_line(types.SimpleNamespace(function=f), Program.from_function(f))
    one = (cost.instruction_cycles("not") + 2 * cost.instruction_cycles("if_else_zero")
           + cost.instruction_cycles("add") - cost.instruction_cycles("select"))
    assert line.startswith("if_else(c, a, b): 1 of CasADi's 2 "), line
    assert f"one select each, {one} cycles fewer; if_else_zero sums left: 1 " in line, line
    assert "\nfmin / fmax of a constant that is not NaN: 0 of 0 without the NaN test, 0 cycles fewer\n" in line
    raw_n = len(Program.from_function(f, fuse=False).instrs)
    assert line.endswith(f"all rewrites: {raw_n} -> {raw_n - 3} instructions, {one} cycles fewer"), line
    g = ca.Function("g", [u, x], [ca.vertcat(ca.fmax(u[0], 2.0), ca.fmin(u[1], u[2])), x])
    line = mod.fusion_line(types.SimpleNamespace(function=g), Program.from_function(g))
    each = cost.instruction_cycles("fmax") - cost.instruction_cycles("fmax_const")
    assert f"of a constant that is not NaN: 1 of 2 without the NaN test, {each} cycles fewer\n" in line, line
    assert "one select each, 0 cycles fewer" in line, line
    v = 3.0 * u[0]
    h = ca.Function("h", [u, x], [ca.vertcat(ca.floor(ca.fmin(ca.fmax(u[1], 1.0), 5.0)), ca.sin(v) + ca.cos(v)), x])
    line = mod.fusion_line(types.SimpleNamespace(function=h), Program.from_function(h))
    floor_each = cost.instruction_cycles("floor") - cost.instruction_cycles("floor_bounded")
    pair_each = (cost.instruction_cycles("sin") + cost.instruction_cycles("cos")
                 - cost.instruction_cycles("sincos"))
    assert f"clipped into [0, 2^22]: 1 inline, {floor_each} cycles fewer\n" in line, line
    assert f"sin and cos of one angle: 1 pairs as one sincos call each, {pair_each} cycles fewer\n" in line, line


def _fuzzers(streams: str) -> list[int]:
    """Pids of fw_fuzz processes started with ``streams`` (read from /proc: no pgrep needed)."""
    pids = []
    for d in Path("/proc").iterdir():
        try:
            argv = (d / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if argv and argv[0].endswith(b"fw_fuzz") and streams.encode() in argv:
            pids.append(int(d.name))
    return pids


def test_fuzz_firmware_interrupted_is_one_line_and_stops_its_fuzzers():
    # SIGINT to the script was a KeyboardInterrupt traceback and its fuzzer processes ran on
    import shutil
    import signal
    import time

    if shutil.which("gcc") is None:
        pytest.skip("no gcc")
    streams = "4000000001"
    p = subprocess.Popen([sys.executable, str(ROOT / "tools" / "fuzz_firmware.py"), "--streams", streams,
                          "--seeds", "1", "2"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while len(_fuzzers(streams)) < 2 and time.monotonic() < deadline and p.poll() is None:
            time.sleep(0.05)
        assert len(_fuzzers(streams)) == 2, p.poll()
        p.send_signal(signal.SIGINT)  # to the script only, as kill -INT does
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
        for pid in _fuzzers(streams):
            os.kill(pid, signal.SIGKILL)
    assert p.returncode == 130 and err.strip() == "fuzz_firmware.py: interrupted", err
    time.sleep(0.2)
    assert _fuzzers(streams) == []


@pytest.mark.parametrize("args", [["cycle_report.py"], ["fmath_accuracy.py", "-n", "1000"],
                                  pytest.param(["fuzz_firmware.py", "--streams", "1", "--seeds", "1"],
                                               marks=pytest.mark.skipif(__import__("shutil").which("gcc") is None,
                                                                        reason="needs gcc")),
                                  pytest.param(["m4_selftest.py", "--levels", "O0", "O0"], marks=pytest.mark.skipif(
                                      not all(map(__import__("shutil").which, ("arm-none-eabi-gcc", "qemu-system-arm"))),
                                      reason="needs arm-none-eabi-gcc and qemu-system-arm"))])
def test_a_tool_writing_into_a_closed_pipe_stops_quietly(args):
    # ``python tools/cycle_report.py | head -1`` ended in a BrokenPipeError traceback
    r, w = os.pipe()
    os.close(r)
    try:
        p = subprocess.run([sys.executable, str(ROOT / "tools" / args[0]), *args[1:]], cwd=ROOT, stdout=w,
                           stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(w)
    assert p.returncode == 141 and p.stderr == ""


_M4_TOOLS = all(map(__import__("shutil").which, ("arm-none-eabi-gcc", "qemu-system-arm")))


@pytest.mark.parametrize("args", [
    # the first line is the manifest's histogram: the ablations (seconds of work) follow
    ["cycle_report.py"],
    # the first line is the first level's verdict: the next build is under way (m4_selftest.py had no
    # handler when the other tools had it)
    pytest.param(["m4_selftest.py", "--levels", "O0", "O0", "O0"],
                 marks=pytest.mark.skipif(not _M4_TOOLS, reason="needs arm-none-eabi-gcc and qemu-system-arm")),
])
def test_a_tool_interrupted_is_one_line_and_status_130(args):
    # Ctrl-C in a tool was a KeyboardInterrupt traceback
    import signal

    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen([sys.executable, str(ROOT / "tools" / args[0]), *args[1:]], cwd=ROOT, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline()  # the tool is under way
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130 and err.strip() == f"{args[0]}: interrupted", err


def test_fuzz_firmware_interrupted_while_starting_its_fuzzers_stops_those_started(monkeypatch, capsys):
    # the fuzzers were started in one list comprehension: a Ctrl-C at the second left the first running

    tool = load_tool("fuzz_firmware", "fuzz_firmware_tool")
    started = []

    class Fuzzer:
        def __init__(self, cmd, **kw):
            if started:
                raise KeyboardInterrupt  # Ctrl-C while the second one starts
            self.killed = False
            started.append(self)

        def poll(self):
            return 0 if self.killed else None

        def kill(self):
            self.killed = True

        def wait(self):
            return 0

    monkeypatch.setattr(tool.subprocess, "run", lambda *a, **k: None)  # the build
    monkeypatch.setattr(tool.subprocess, "Popen", Fuzzer)
    monkeypatch.setattr(sys, "argv", ["fuzz_firmware.py", "--streams", "10", "--seeds", "1", "2"])
    assert tool.main() == 130
    assert len(started) == 1 and started[0].killed
    assert capsys.readouterr().err.strip() == "fuzz_firmware.py: interrupted"


def test_accuracy_report_a_failed_write_keeps_the_earlier_report(tmp_path, monkeypatch, capsys):
    # the report was written in place: a write that failed half-way (disk full) left half a report
    import dataclasses
    import errno

    tool = load_tool("accuracy_report", "accuracy_report_tool")
    real_load = tool.load_scenario
    monkeypatch.setattr(tool, "load_scenario", lambda name: dataclasses.replace(real_load(name), duration_s=0.1))
    real_write = Path.write_text

    def half_then_full(self, text, *a, **k):
        real_write(self, text[:100], *a, **k)
        raise OSError(errno.ENOSPC, "No space left on device")

    out = tmp_path / "accuracy.md"
    out.write_text("the earlier report\n")
    monkeypatch.setattr(Path, "write_text", half_then_full)
    with pytest.raises(OSError):
        tool.main(["-n", "1", "--out", str(out)])
    monkeypatch.undo()
    assert out.read_text() == "the earlier report\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["accuracy.md"]  # no temporary file left
    tool.main(["-n", "1", "--out", str(out)])  # and a good run replaces it whole, with a plain file's mode
    assert out.read_text().startswith("# Float32 versus float64")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["accuracy.md"]
    umask = os.umask(0)
    os.umask(umask)
    assert out.stat().st_mode & 0o777 == 0o666 & ~umask


def test_fuzz_firmware_into_a_closed_pipe_stops_its_fuzzers(monkeypatch):
    # ``fuzz_firmware.py | head -2``: a BrokenPipeError traceback after the first seed's line, and the
    # other seeds' fuzzers ran on
    tool = load_tool("fuzz_firmware", "fuzz_firmware_tool")
    started = []

    class Fuzzer:
        def __init__(self, cmd, **kw):
            self.killed, self.returncode = False, None
            started.append(self)

        def poll(self):
            return self.returncode

        def communicate(self):
            self.returncode = 0
            return '{"streams": 10}', ""

        def kill(self):
            self.killed, self.returncode = True, -9

        def wait(self):
            return self.returncode

    class ClosedAfterOneLine:
        lines = 0

        def write(self, text):
            if self.lines >= 1:
                raise BrokenPipeError(32, "Broken pipe")
            self.lines += text.count("\n")
            return len(text)

        def flush(self):
            pass

    monkeypatch.setattr(tool.subprocess, "run", lambda *a, **k: None)  # the build
    monkeypatch.setattr(tool.subprocess, "Popen", Fuzzer)
    monkeypatch.setattr(sys, "argv", ["fuzz_firmware.py", "--streams", "10", "--seeds", "1", "2", "3"])
    monkeypatch.setattr(sys, "stdout", ClosedAfterOneLine())
    with pytest.raises(BrokenPipeError):  # the "seed 1" line: __main__ turns it into a quiet 141
        tool.main()
    assert len(started) == 3 and not started[0].killed and started[1].killed and started[2].killed


def test_bench_cores_timing_loop_stops_on_an_interrupt_casadi_swallowed():
    # CasADi drops a KeyboardInterrupt now and then (lce_ctrl/interrupts.py); the timing loop did not look
    # at the flag, so a Ctrl-C while it ran CasADi was lost until the end of every round
    from lce_ctrl import interrupts

    tool = load_tool("bench_cores", "bench_cores_tool")
    calls = 0

    def swallowed() -> None:  # a call into which a Ctrl-C came and was dropped
        nonlocal calls
        calls += 1
        interrupts._requested = True
        if calls > 10_000:
            raise RuntimeError("per_call went on after the interrupt")

    with interrupts.interrupts_raise(), pytest.raises(KeyboardInterrupt):
        tool.per_call(swallowed, 1e9)
    assert calls == 50


@pytest.mark.parametrize("tool", sorted(p.name for p in (ROOT / "tools").glob("*.py")))
def test_help_describes_every_option(tool):
    # --scenario, --pairs, --core, --config, --workers, --mode ... were listed in --help with no word on them
    import re

    r = subprocess.run([sys.executable, str(ROOT / "tools" / tool), "--help"], capture_output=True, text=True,
                       cwd=ROOT, timeout=60)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    lines = r.stdout.split("\noptions:\n", 1)[1].splitlines()
    bare = [ln.strip() for k, ln in enumerate(lines) if ln.startswith("  -") and not re.search(r"\S {2,}\S", ln)
            and not (k + 1 < len(lines) and lines[k + 1].startswith(" " * 6))]
    assert bare == [], f"{tool} --help: no description for {bare}"


def test_bench_cores_ablations_keep_the_config_clearance_table():
    """--ablate rebuilt the clearance limit from its defaults: a --config's [clearance] table was
    timed as 5 / 25 mm and 4 evade passes in every row, "full" included."""
    import dataclasses

    from lce_ctrl.config import load_controller
    from lce_ctrl.law.limits.clearance_scale import ClearanceScale

    mod = load_tool("bench_cores")
    cfg = dataclasses.replace(load_controller(), clearance_margin_mm=12.0, clearance_guard_mm=40.0,
                              clearance_margin_time_s=0.2, clearance_evade_passes=7)
    for opts in mod.ABLATIONS.values():
        (cs,) = [m for m in mod.ablated_limits(cfg, opts) if isinstance(m, ClearanceScale)]
        assert (cs.margin, cs.guard, cs.margin_time, cs.evade_passes) == (12.0, 40.0, 0.2, 7)
        assert all(getattr(cs, k) == v for k, v in opts.items())


def test_bench_cores_math_times_every_math_function_the_step_calls():
    """--math timed sqrt, sin, cos, atan2, tanh and exp: since sin and cos of one angle became one
    lce_sincosf call (fuse.py), it printed 0 sin and 0 cos calls per step and left the 8 sincos
    calls (and the one lce_floorf) out of the math share it reports."""
    import json

    from lce_ctrl.codegen import ops

    mod = load_tool("bench_cores")
    counts = json.loads((ROOT / "firmware" / "generated" / "lce_core_manifest.json").read_text())["op_counts"]
    called = {name for name, spec in ops.BY_NAME.items() if spec.primitives.get("call")}
    assert {"sincos", "sqrt"} <= called
    missing = sorted(name for name in called if counts.get(name) and name not in mod.MATH_CALLS)
    assert missing == [], f"bench_cores.py --math does not time {missing}"
    r = subprocess.run([sys.executable, str(ROOT / "tools" / "bench_cores.py"), "--math", "--rounds", "1",
                        "--seconds", "0.01"], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    rows = {ln.split()[0]: ln.split()[1:] for ln in r.stdout.splitlines()[2:] if ln.startswith("  ") and
            not ln.lstrip().startswith("all:")}
    assert rows["sincos"][1] == str(counts["sincos"]), r.stdout


def test_a_progress_bar_redraws_rarely_into_a_log(monkeypatch):
    """A calibration's bar left hundreds of redraws in a CI log: off a terminal it redraws every 15 s."""
    import io

    from lce_ctrl import progress

    monkeypatch.setattr("sys.stderr", io.StringIO())
    assert progress.redraw_interval() == progress.LOG_INTERVAL_S == 15.0

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    monkeypatch.setattr("sys.stderr", Tty())
    assert progress.redraw_interval() == 0.1
