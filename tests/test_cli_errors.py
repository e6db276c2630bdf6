"""Command-line mistakes are one line on stderr and exit 2, checked before any work, leaving nothing behind."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from lce_ctrl.cli.bench import main as bench_main

FIG12 = Path(__file__).resolve().parents[1] / "lce_ctrl" / "data" / "scenarios" / "fig12.toml"


def _scenario(tmp_path: Path, old: str, new: str) -> str:
    text = FIG12.read_text()
    assert old in text
    p = tmp_path / "s.toml"
    p.write_text(text.replace(old, new, 1))
    return str(p)


def _one_line_error(capsys, argv: list[str], *needles: str) -> str:
    assert bench_main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("lce-bench: error:"), err
    for n in needles:
        assert n in err, err
    return err


@pytest.mark.parametrize("link", ["direct", "virtual"])
@pytest.mark.parametrize("old,new,needles", [
    ("theta0_deg = [-40.0,", "theta0_deg = [200.0,", ("theta0_deg[0]", "200", "[-170, 170]")),
    ("theta0_deg = [-40.0, 5.0, 5.0, 10.0, 10.0, 20.0, 20.0]", "theta0_deg = [0.0, 0.0]",
     ("theta0_deg", "2 values", "7 values")),
    ("arm_gains = [38.0, 74.0, 38.0]", "arm_gains = [1, 2, 3, 4, 5, 6]", ("arm_gains", "6 values", "at most 4")),
    ("object_stops_at_s = 15.0", "object_stops_at_s = 50.0", ("object_stops_at_s", "before the end")),
    ("object_stops_at_s = 15.0", "object_stops_at_s = 12.0", ("object_stops_at_s", "last waypoint (15 s)")),
])
def test_a_scenario_that_does_not_fit_the_robot(tmp_path, capsys, link, old, new, needles):
    out = tmp_path / "run"
    _one_line_error(capsys, ["run", _scenario(tmp_path, old, new), "--link", link, "--out", str(out)], *needles)
    assert not out.exists()


@pytest.mark.parametrize("value", ["-5", "0", "nan", "inf"])
def test_duration_must_be_a_positive_time(tmp_path, capsys, value):
    _one_line_error(capsys, ["run", "fig8", "--duration", value, "--out", str(tmp_path / "r")], "--duration")


@pytest.mark.parametrize("link", ["direct", "virtual"])
def test_duration_must_cover_one_step(tmp_path, capsys, link):
    out = tmp_path / "r"
    _one_line_error(capsys, ["run", "fig8", "--link", link, "--duration", "0.005", "--out", str(out)],
                    "--duration", "at least one control step")
    assert not out.exists()


def test_duration_decides_where_the_object_must_stop(tmp_path, capsys):
    late = _scenario(tmp_path, "object_stops_at_s = 15.0", "object_stops_at_s = 22.0")  # the file says 20 s
    _one_line_error(capsys, ["run", late, "--out", str(tmp_path / "a")], "object_stops_at_s", "20 s")
    assert bench_main(["run", late, "--duration", "24", "--out", str(tmp_path / "b"), "--quiet"]) == 0  # extended
    assert bench_main(["run", "fig12", "--duration", "0.4", "--out", str(tmp_path / "c"), "--quiet"]) == 0  # a cut


def test_duration_shortens_a_direct_run_too(tmp_path, capsys):
    import csv

    assert bench_main(["run", "fig8", "--duration", "0.2", "--out", str(tmp_path / "r"), "--quiet"]) == 0
    with open(tmp_path / "r" / "states.csv") as fh:
        assert sum(1 for _ in csv.reader(fh)) - 1 == 10  # 0.2 s of 20 ms steps


def test_out_that_is_a_file_or_a_folder_as_config(tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("x")
    _one_line_error(capsys, ["run", "fig8", "--out", str(f)], "--out", "is a file")
    _one_line_error(capsys, ["run", "fig8", "--config", str(tmp_path), "--out", str(tmp_path / "r")], "a folder")
    _one_line_error(capsys, ["run", str(tmp_path), "--out", str(tmp_path / "r")], "a folder")


def test_fault_profile_errors_say_what_is_wrong(tmp_path, capsys):
    _one_line_error(capsys, ["run", "fig12", "--link", "virtual", "--faults", str(tmp_path / "nope.toml")],
                    "no such file")
    ctrl = Path(__file__).resolve().parents[1] / "lce_ctrl" / "data" / "planar7.toml"
    err = _one_line_error(capsys, ["run", "fig12", "--link", "virtual", "--faults", str(ctrl)], "is this a fault profile")
    assert "link_lengths_mm" not in err  # the table is named, not dumped


@pytest.mark.parametrize("link", ["direct", "virtual"])
@pytest.mark.parametrize("spec", ["", "  "])
def test_an_empty_fault_profile_is_refused_not_taken_as_none(tmp_path, capsys, link, spec):
    """``--faults "$PROFILE"`` with the variable unset ran a fault-free run and exited 0."""
    out = tmp_path / "run"
    _one_line_error(capsys, ["run", "fig8", "--link", link, "--faults", spec, "--out", str(out)],
                    "--faults", "leave --faults out for no faults")
    assert not out.exists()


def test_an_unusable_socketcan_link_is_one_line_and_leaves_no_run_folder(tmp_path, capsys):
    try:
        s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)  # type: ignore[attr-defined]
        s.close()
        pytest.skip("this kernel has AF_CAN: the socketcan link may open (covered by the vcan tests)")
    except (AttributeError, OSError):
        pass
    out = tmp_path / "sc"
    _one_line_error(capsys, ["run", "fig12", "--link", "socketcan", "--out", str(out)], "socketcan", "vcan-guest")
    assert not out.exists()


@pytest.mark.parametrize("extra,needles", [
    (["--faults", "can_mixed"], ("--faults", "can_mixed", "no fault profile with --link direct")),
    (["--faults", "nonsense_profile"], ("--faults", "nonsense_profile", "a built-in profile")),
    (["--clock", "realtime"], ("--clock", "realtime", "--link direct")),
    (["--processes"], ("--processes", "--link direct")),
    (["--channel", "vcan0"], ("--channel", "vcan0", "--link direct")),
])
def test_direct_refuses_the_bench_options_it_would_ignore(tmp_path, capsys, monkeypatch, extra, needles):
    monkeypatch.delenv("CAN_INTERFACE", raising=False)
    out = tmp_path / "r"
    _one_line_error(capsys, ["run", "fig12", "--link", "direct", *extra, "--out", str(out)], *needles)
    assert not out.exists()


def test_direct_from_the_environment_does_not_drop_the_faults(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("CAN_INTERFACE", "direct")
    out = tmp_path / "r"
    _one_line_error(capsys, ["run", "fig12", "--faults", "can_drop10_sci_corrupt1", "--out", str(out)],
                    "--faults", "$CAN_INTERFACE=direct")
    assert not out.exists()
    # a profile that injects nothing is what the simulator does anyway
    assert bench_main(["run", "fig12", "--faults", "none", "--duration", "0.1", "--quiet", "--out", str(out)]) == 0


CONTROLLER = Path(__file__).resolve().parents[1] / "lce_ctrl" / "data" / "planar7.toml"


def _controller_with_dt(tmp_path: Path, dt: str) -> str:
    text = CONTROLLER.read_text()
    assert "\ndt_s = 0.02 " in text
    p = tmp_path / f"dt{dt}.toml"
    p.write_text(text.replace("\ndt_s = 0.02 ", f"\ndt_s = {dt} ", 1))
    return str(p)


@pytest.mark.parametrize("link", ["virtual", "udp"])
def test_the_bench_refuses_a_period_other_than_20ms(tmp_path, capsys, link):
    cfg = _controller_with_dt(tmp_path, "0.01")
    out = tmp_path / "r"
    _one_line_error(capsys, ["run", "fig12", "--link", link, "--config", cfg, "--out", str(out)],
                    "dt0.01.toml", "control.dt_s", "0.01", "0.02", "--link direct")
    assert not out.exists()
    # the simulator takes any period
    assert bench_main(["run", "fig12", "--link", "direct", "--config", cfg, "--duration", "0.1", "--quiet",
                       "--out", str(tmp_path / "d")]) == 0


@pytest.mark.parametrize("command,port", [("plant", "--rs485"), ("vision", "--sci")])
def test_an_emulator_refuses_a_period_other_than_20ms(capsys, command, port):
    _one_line_error(capsys, [command, "--scenario", "fig12", port, "/dev/null", "--dt", "0.01"], "--dt", "0.02")


def test_processes_on_the_virtual_link_is_one_line_and_leaves_no_run_folder(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("CAN_INTERFACE", raising=False)
    out = tmp_path / "r"
    _one_line_error(capsys, ["run", "fig12", "--processes", "--out", str(out)], "--processes", "udp or socketcan",
                    "'virtual'")
    assert not out.exists()


@pytest.mark.parametrize("var,value,argv", [("CAN_INTERFACE", "pcan", []), ("CAN_UDP_PORT", "abc", ["--link", "udp"])])
def test_a_bad_environment_value_is_named(tmp_path, capsys, monkeypatch, var, value, argv):
    monkeypatch.setenv(var, value)
    out = tmp_path / "r"
    _one_line_error(capsys, ["run", "fig12", *argv, "--out", str(out)], f"${var} '{value}'")
    assert not out.exists()


def _open_fds() -> int:
    import os

    return len(os.listdir("/proc/self/fd"))


def test_an_unusable_udp_channel_is_one_line_and_leaves_nothing_behind(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("CAN_CHANNEL", "can0")  # a socketcan channel name with --link udp
    out = tmp_path / "new"
    fds = _open_fds()
    _one_line_error(capsys, ["run", "fig12", "--link", "udp", "--out", str(out)], "udp channel 'can0'", "$CAN_CHANNEL")
    assert not out.exists() and _open_fds() == fds
    # an existing folder (an earlier run's) is left as it was
    old = tmp_path / "old"
    old.mkdir()
    _earlier_run(old)
    (old / "can.log").write_text("(0.000000) vcan0 101#00\n")
    _one_line_error(capsys, ["run", "fig12", "--link", "udp", "--out", str(old)], "can0")
    assert sorted(p.name for p in old.iterdir()) == ["can.log", "metrics.json"]
    assert (old / "can.log").read_text().startswith("(0.0")
    assert _open_fds() == fds


@pytest.mark.parametrize("command,port", [("plant", "--rs485"), ("vision", "--sci")])
def test_an_emulator_with_a_bad_port_or_bus_is_one_line_and_closes_what_it_opened(tmp_path, capsys, command, port):
    import os

    fds = _open_fds()
    for spec in (str(tmp_path / "no-such-port"), "nosuchproto://x"):
        _one_line_error(capsys, [command, "--scenario", "fig12", "--link", "udp", port, spec], port, spec)
        assert _open_fds() == fds
    master, slave = os.openpty()  # a port that opens, then a bus that does not
    try:
        fds = _open_fds()
        _one_line_error(capsys, [command, "--scenario", "fig12", "--link", "udp", "--channel", "can0",
                                 port, os.ttyname(slave)], "udp channel 'can0'")
        assert _open_fds() == fds
    finally:
        os.close(master)
        os.close(slave)


@pytest.mark.parametrize("argv,needles", [
    (["compare", "fig8", "--seeds", "5"], ("--seeds", "only with random or all")),
    (["compare", "fig10", "--scene", "3"], ("--scene", "only with random")),
    (["compare", "all", "--explain", "apf"], ("--explain", "only with random")),
    (["compare", "random", "--seed", "-1"], ("--seed", "0 or more")),
    (["compare", "random", "--workers", "0"], ("--workers", "at least 1")),
    (["compare", "random", "--scene", "2", "--seeds", "3"], ("--seeds", "not with --scene")),
    (["compare", "random", "--scene", "2", "--explain", "apf"], ("--explain", "not with --scene")),
    (["compare", "random", "--scene", "2", "--workers", "2"], ("--workers", "not with --scene")),
])
def test_compare_rejects_options_it_would_ignore(capsys, argv, needles):
    _one_line_error(capsys, argv, *needles)


def test_printed_metrics_carry_no_float_noise(tmp_path, capsys):
    assert bench_main(["run", "fig8", "--link", "direct", "--out", str(tmp_path / "r"), "--quiet"]) == 0
    line = capsys.readouterr().out.strip()
    assert "t_converge_s=1.26 " in line  # 63 steps of 20 ms, not 1.2600000000000002


def test_a_final_error_that_is_not_finite_prints_none_not_a_traceback(tmp_path, capsys, monkeypatch):
    """metrics.json keeps a non-finite final error as null; the summary line formatted it with :.3f."""
    from lce_ctrl.sim import runner

    real = runner.simulate

    def nan_end(*args, **kwargs):
        result = real(*args, **kwargs)
        result.metrics["final_position_error_mm"] = None
        return result

    monkeypatch.setattr(runner, "simulate", nan_end)
    assert bench_main(["run", "fig8", "--link", "direct", "--duration", "0.2", "--out", str(tmp_path / "r"),
                       "--quiet"]) == 0
    assert "final_position_error_mm=None " in capsys.readouterr().out


def _earlier_run(out: Path, steps: int = 1000) -> None:
    """An earlier run's metrics.json in ``out`` (the keys every run's has: cli.outdir.RUN_METRICS_KEYS)."""
    (out / "metrics.json").write_text(json.dumps({"scenario": "fig8", "core": "c", "steps": steps, "note": "earlier run"}))


def test_a_reused_run_folder_holds_only_the_new_runs_files(tmp_path):
    # an earlier bench run's captures must not sit next to a later direct run's results
    out = tmp_path / "run"
    out.mkdir()
    for name in ("bench.csv", "can.log", "rs485_tx.bin", "plant_stats.json"):
        (out / name).write_text("earlier run\n")
    _earlier_run(out)
    (out / "notes.txt").write_text("mine\n")
    r = subprocess.run([sys.executable, "-m", "lce_ctrl.cli.bench", "run", "fig8", "--link", "direct",
                        "--duration", "0.2", "--quiet", "--out", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    names = sorted(p.name for p in out.iterdir())
    assert "bench.csv" not in names and "can.log" not in names and "plant_stats.json" not in names
    assert "notes.txt" in names and "earlier run" not in (out / "metrics.json").read_text()


@pytest.mark.parametrize("argv,needles", [
    (["run", "fig8", "--link", "direct", "--config", ""], ("''", "an empty path")),
    (["run", "", "--link", "direct"], ("(scenario)", "fig8", "found ''")),
    (["calibrate", "--episodes", "1", "--rounds", "0", "--write", ""], ("--write", "found ''")),
])
def test_an_empty_path_is_one_line_not_a_folder_or_a_silent_no_write(tmp_path, capsys, monkeypatch, argv, needles):
    # e.g. --config "$CFG" with CFG unset; --write '' printed the table, wrote nothing and exited 0
    import lce_ctrl.calibrate as cal

    monkeypatch.setattr(cal, "calibrate", lambda *a, **k: pytest.fail("calibrated with nowhere to write"))
    monkeypatch.chdir(tmp_path)
    _one_line_error(capsys, argv + (["--out", str(tmp_path / "r")] if argv[0] == "run" else []), *needles)
    assert not (tmp_path / "r").exists()


_OWN = ('[scenario]\nname = "own"\nduration_s = 2.0\ntheta0_deg = [-10.0, 10.0, 10.0, 10.0, 0.0, 20.0, 20.0]\n'
        '[object]\npose = [203.0, 296.0, 1.535]\n')


@pytest.mark.parametrize("link", ["virtual"])
@pytest.mark.parametrize("extra,argv,needles", [
    ('[[obstacles]]\nposition_mm = [-1500.0, -1500.0]\nradius_mm = 600.0\n', [],
     ("obstacles[0].radius_mm", "600", "at most 500 mm", "vision packet")),
    ('[[obstacles]]\nmotion = "linear"\nposition_mm = [1990.0, 0.0]\nvelocity = [10.0, 0.0]\n', [],
     ("obstacles[0]", "x = 2000.2 mm at t = 1.02 s", "|x| <= 2000 mm")),
    ('[[obstacles]]\nmotion = "linear"\nposition_mm = [1960.0, 0.0]\nvelocity = [10.0, 0.0]\n', ["--duration", "6"],
     ("obstacles[0]", "at t = 4.02 s")),                          # inside the file's 2 s, out in the extension
])
def test_a_scenario_the_vision_link_cannot_carry(tmp_path, capsys, link, extra, argv, needles):
    # the bench's vision emulator raised EncodeError mid-run (a traceback); now one line before anything runs
    p = tmp_path / "own.toml"
    p.write_text(_OWN + extra)
    out = tmp_path / "r"
    _one_line_error(capsys, ["run", str(p), "--link", link, *argv, "--out", str(out)], *needles)
    assert not out.exists()


def test_the_simulator_runs_what_the_vision_packet_could_not_carry(tmp_path):
    # --link direct sends no packets: the packet's range must not refuse it (it did for a few hours)
    p = tmp_path / "own.toml"
    p.write_text(_OWN + '[[obstacles]]\nposition_mm = [-1500.0, -1500.0]\nradius_mm = 600.0\n')
    assert bench_main(["run", str(p), "--link", "direct", "--quiet", "--out", str(tmp_path / "r")]) == 0


def test_an_object_attitude_beyond_two_pi_is_refused(tmp_path, capsys):
    p = tmp_path / "own.toml"
    p.write_text(_OWN.replace('[object]\npose = [203.0, 296.0, 1.535]\n',
                              '[object]\nmotion = "linear"\npose = [203.0, 296.0, 6.0]\nvelocity = [0.0, 0.0, 0.5]\n'))
    _one_line_error(capsys, ["run", str(p), "--link", "virtual", "--out", str(tmp_path / "r")],
                    "key 'object'", "phi = 6.29 rad at t = 0.58 s", "|phi| <= 6.28319 rad")


@pytest.mark.parametrize("argv,needles", [
    (["--duration", "1e300"], ("--duration", "at most 86400 s")),       # sampled its trajectories for ever
    (["--duration", "100000"], ("--duration", "at most 86400 s")),
    (["--duration", "1e308"], ("--duration", "at most 86400 s")),       # run_s / dt_s overflowed round()
])
def test_a_run_longer_than_a_day_is_refused(tmp_path, capsys, argv, needles):
    out = tmp_path / "r"
    _one_line_error(capsys, ["run", "fig8", "--link", "direct", *argv, "--out", str(out)], *needles)
    assert not out.exists()


def test_a_scenario_longer_than_a_day_is_refused(tmp_path, capsys):
    # np.arange over 1e300 s raised "Maximum allowed size exceeded" (a traceback)
    p = _scenario(tmp_path, "duration_s = 20.0", "duration_s = 1e300")
    _one_line_error(capsys, ["run", p, "--link", "direct", "--out", str(tmp_path / "r")],
                    "scenario.duration_s", "<= 86400.0")


def test_a_period_too_small_for_the_run_is_refused(tmp_path, capsys):
    cfg = _controller_with_dt(tmp_path, "1e-9")
    _one_line_error(capsys, ["run", "fig8", "--link", "direct", "--config", cfg, "--out", str(tmp_path / "r")],
                    "scenario.duration_s", "10,000,000 steps")


@pytest.mark.parametrize("command,port", [("plant", "--rs485"), ("vision", "--sci")])
def test_an_emulator_stats_path_that_cannot_be_written_is_refused_at_start(tmp_path, capsys, monkeypatch,
                                                                          command, port):
    """--stats is written on exit: a bad one was a traceback after the whole session, the statistics lost."""
    import lce_ctrl.bench.plant
    import lce_ctrl.bench.vision

    # the emulator itself would run until stopped: here it ends at once (refused before it starts)
    monkeypatch.setattr(lce_ctrl.bench.plant, "plant_main", lambda args: 0)
    monkeypatch.setattr(lce_ctrl.bench.vision, "vision_main", lambda args: 0)
    for bad in (str(tmp_path / "no-such-folder" / "s.json"), str(tmp_path)):
        _one_line_error(capsys, [command, "--scenario", "fig12", "--link", "virtual", port, "loop://",
                                 "--stats", bad], "--stats", bad)


@pytest.mark.parametrize("command,port", [("plant", "--rs485"), ("vision", "--sci")])
@pytest.mark.parametrize("epoch", ["nan", "inf", "-inf", "0", "ahead"])
def test_an_emulator_epoch_that_is_not_a_recent_time_is_refused(capsys, monkeypatch, command, port, epoch):
    """The emulator catches up on every event since --epoch at once: NaN sent frames without end, 0 (the
    boot) the whole uptime's feedback in one burst, inf nothing ever; one a million seconds ahead waited
    11 days without a word."""
    import time

    import lce_ctrl.bench.plant
    import lce_ctrl.bench.vision

    monkeypatch.setattr(lce_ctrl.bench.plant, "plant_main", lambda args: 0)  # refused before it starts
    monkeypatch.setattr(lce_ctrl.bench.vision, "vision_main", lambda args: 0)
    value = str(time.monotonic() + 1e6) if epoch == "ahead" else epoch
    _one_line_error(capsys, [command, "--scenario", "fig12", "--link", "virtual", port, "loop://", "--clock",
                             "realtime", f"--epoch={value}"], "--epoch", "time.monotonic()", "60 s ahead")


@pytest.mark.parametrize("command,port", [("plant", "--rs485"), ("vision", "--sci")])
def test_an_empty_emulator_port_is_one_line(capsys, monkeypatch, command, port):
    """--rs485 "$PORT" with PORT unset said "could not open port : [Errno 2] No such file or directory: ''"."""
    import lce_ctrl.bench.plant
    import lce_ctrl.bench.vision

    monkeypatch.setattr(lce_ctrl.bench.plant, "plant_main", lambda args: pytest.fail("started"))
    monkeypatch.setattr(lce_ctrl.bench.vision, "vision_main", lambda args: pytest.fail("started"))
    _one_line_error(capsys, [command, "--scenario", "fig12", "--link", "virtual", port, " "], port,
                    "the path is empty: an unset variable?")


@pytest.mark.parametrize("command,port", [("plant", "--rs485"), ("vision", "--sci")])
def test_an_emulator_epoch_under_lockstep_is_refused(capsys, monkeypatch, command, port):
    """Lockstep steps on the controller's SYNC frames: an --epoch there was accepted and did nothing."""
    import time

    import lce_ctrl.bench.plant
    import lce_ctrl.bench.vision

    monkeypatch.setattr(lce_ctrl.bench.plant, "plant_main", lambda args: 0)
    monkeypatch.setattr(lce_ctrl.bench.vision, "vision_main", lambda args: 0)
    _one_line_error(capsys, [command, "--scenario", "fig12", "--link", "virtual", port, "loop://", "--clock",
                             "lockstep", f"--epoch={time.monotonic()}"], "--epoch", "--clock lockstep",
                    "add --clock realtime")
    assert bench_main([command, "--scenario", "fig12", "--link", "virtual", port, "loop://", "--clock", "realtime",
                       f"--epoch={time.monotonic()}"]) == 0


def test_a_robot_with_more_joints_than_the_can_feedback_carries_is_refused_on_the_bench(tmp_path, capsys):
    # the CAN decoder raised "n_joints=9: expected 1..8" (a traceback) and left a half-made run folder
    import re

    from lce_ctrl.config import default_controller_path

    text = Path(default_controller_path()).read_text()
    for key, row in (("link_lengths_mm", "[100.0, 80.0, 80.0, 80.0, 80.0, 60.0, 40.0, 40.0, 30.0]"),
                     ("joint_min_deg", "[-170.0" + ", -150.0" * 8 + "]"),
                     ("joint_max_deg", "[170.0" + ", 150.0" * 8 + "]"),
                     ("joint_speed_max_deg_s", "[150.0" + ", 180.0" * 8 + "]")):
        text = re.sub(rf"^{key} = .*$", f"{key} = {row}", text, flags=re.M)
    cfg = tmp_path / "nine.toml"
    cfg.write_text(text)
    scene = tmp_path / "nine_scene.toml"
    scene.write_text('[scenario]\nname = "nine"\nduration_s = 0.1\ntheta0_deg = [-10.0, 10.0, 10.0, 10.0, 0.0, 20.0, '
                     '20.0, 0.0, 0.0]\n[object]\npose = [203.0, 296.0, 1.535]\n')
    out = tmp_path / "r"
    _one_line_error(capsys, ["run", str(scene), "--config", str(cfg), "--link", "virtual", "--out", str(out)],
                    "robot.link_lengths_mm", "9 joints", "at most 8 joints on the bench", "--link direct")
    assert not out.exists()
    assert bench_main(["run", str(scene), "--config", str(cfg), "--link", "direct", "--out", str(out), "--quiet"]) == 0


def test_output_into_a_closed_pipe_stops_quietly():
    # ``lce-bench list | head -1`` ended in a BrokenPipeError traceback
    import os

    r, w = os.pipe()
    os.close(r)
    try:
        p = subprocess.run([sys.executable, "-m", "lce_ctrl.cli.bench", "list"], stdout=w, stderr=subprocess.PIPE,
                           text=True, timeout=120)
    finally:
        os.close(w)
    assert p.returncode == 141 and p.stderr == ""


def test_a_c_core_without_a_compiler_leaves_no_run_folder(tmp_path, capsys, monkeypatch):
    # the error was one line, but an empty runs/... folder was left behind
    monkeypatch.setenv("LCE_CC", str(tmp_path / "no-such-cc"))
    monkeypatch.setenv("LCE_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "r"
    _one_line_error(capsys, ["run", "fig8", "--core", "c", "--out", str(out)], "LCE_CC", "--core casadi64")
    assert not out.exists()


@pytest.mark.parametrize("command,port,scene,needles", [
    ("vision", "--sci", '[[obstacles]]\nposition_mm = [300.0, 0.0]\nradius_mm = 600.0\n',
     ("obstacles[0].radius_mm", "at most 500 mm")),
    ("vision", "--sci", '[[obstacles]]\nmotion = "linear"\nposition_mm = [1990.0, 0.0]\nvelocity = [10.0, 0.0]\n',
     ("obstacles[0]", "|x| <= 2000 mm")),
    ("plant", "--rs485", None, ("scenario.theta0_deg", "9 joints", "at most 8 joints")),
])
def test_an_emulator_alone_refuses_what_the_bench_refuses(tmp_path, capsys, command, port, scene, needles):
    # run alone, the vision emulator stopped with an EncodeError traceback (radius) or pinned the pose at
    # the range without a word; the plant raised "joint index 8 out of range"
    p = tmp_path / "s.toml"
    p.write_text(_OWN + scene if scene else _OWN.replace("20.0, 20.0]", "20.0, 20.0, 0.0, 0.0]"))
    _one_line_error(capsys, [command, "--scenario", str(p), "--link", "virtual", port, "loop://"], *needles)


@pytest.mark.parametrize("argv,needles", [
    (["run", "fig8", "--link", "direct", "--duration", "0.1", "--out", ""], ("--out", "found ''", "empty")),
    (["run", "fig8", "--duration", "0.1", "--out", " "], ("--out", "found ' '", "empty")),
    (["compare", "fig8", "--out", ""], ("--out", "found ''", "empty")),
    (["compare", "all", "--results", ""], ("--results", "found ''", "empty")),
])
def test_an_empty_output_path_is_refused_before_any_work(tmp_path, capsys, monkeypatch, argv, needles):
    # e.g. --out "$OUT" with OUT unset: run / compare wrote to the default runs/... folder instead and
    # compare all --results '' ran the whole suite and wrote no page, all with status 0
    import lce_ctrl.compare.results as results
    import lce_ctrl.sim.runner as runner

    monkeypatch.setattr(results, "run_all", lambda *a, **k: pytest.fail("ran with an empty path"))
    monkeypatch.setattr(runner, "simulate", lambda *a, **k: pytest.fail("ran with an empty path"))
    monkeypatch.chdir(tmp_path)
    _one_line_error(capsys, argv, *needles)
    assert list(tmp_path.iterdir()) == []


def test_codegen_refuses_an_empty_output_folder(tmp_path, capsys, monkeypatch):
    # lce-codegen --out '' wrote its seven files into the current folder (Path('') is '.'), status 0
    from lce_ctrl.cli.codegen import main as codegen_main

    monkeypatch.chdir(tmp_path)
    assert codegen_main(["--out", ""]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--out" in err and "empty" in err, err
    assert list(tmp_path.iterdir()) == []


def test_codegen_into_a_dangling_symlink_names_its_target(tmp_path, capsys):
    """lce-codegen --out LINK whose target is gone said 'cannot create the output folder (File exists)'."""
    from lce_ctrl.cli.codegen import main as codegen_main

    link = tmp_path / "gen"
    link.symlink_to(tmp_path / "gone")
    assert codegen_main(["--out", str(link), "--quiet"]) != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"symbolic link to {tmp_path / 'gone'}" in err, err
    assert "File exists" not in err
    assert link.is_symlink() and not (tmp_path / "gone").exists()


@pytest.mark.parametrize("old,new,needles", [
    ("arm_gains = [38.0, 74.0, 38.0]", "arm_gains = [1e300, 74.0, 38.0]", ("scenario.arm_gains[0]", "1e+300")),
    ("[0.0, 275.1, 235.25, 1.535],", "[0.0, 275.1, 235.25, 1e300],", ("key 'object'", "phi = 1e+300 rad at t = 0 s")),
    ("orbit_radius_mm = 25.0", "orbit_radius_mm = 1e300", ("obstacles[1]", "x = 1e+300 mm at t = 0 s")),
    ("position_mm = [60.0, -160.0]", "position_mm = [60.0, -160.0]\nradius_mm = 1e300",
     ("obstacles[2].radius_mm", "1e+300")),
    ("velocity = [2.0, -1.0]", "velocity = [1e39, -1.0]", ("obstacles[2]", "velocity x = 1e+39 mm/s at t = 0.02 s")),
])
def test_a_scenario_value_beyond_float32_is_refused_before_the_run(tmp_path, capsys, old, new, needles):
    # the guard counts such an input as infinite and held the arm at every step: the direct run went to the
    # end doing nothing and reported "converged in 0 s, final error 0.000 mm"
    out = tmp_path / "r"
    _one_line_error(capsys, ["run", _scenario(tmp_path, old, new), "--link", "direct", "--duration", "0.2",
                             "--out", str(out)], *needles, "float32")
    assert not out.exists()


def _interrupt_after_one_file(monkeypatch, module, name: str, written: str) -> None:
    """Make ``module.name`` (a writer taking the folder second) write one file into it, then get Ctrl-C."""
    def writer(*a, **k):
        (a[1] / written).write_text("half")
        raise KeyboardInterrupt
    monkeypatch.setattr(module, name, writer)


@pytest.mark.parametrize("reused", [False, True])
def test_ctrl_c_while_a_direct_run_writes_leaves_the_folder_as_it_was(tmp_path, capsys, monkeypatch, reused):
    # Ctrl-C during the run left an empty folder; during the plots, some new files beside none of the
    # earlier run's (already deleted)
    import lce_ctrl.sim.runner as runner

    out = tmp_path / "r"
    if reused:
        out.mkdir()
        _earlier_run(out)
        earlier = (out / "metrics.json").read_text()
        (out / "notes.txt").write_text("mine")
    _interrupt_after_one_file(monkeypatch, runner, "write_run_folder", "states.csv")
    assert bench_main(["run", "fig8", "--link", "direct", "--duration", "0.1", "--quiet", "--out", str(out)]) == 130
    if reused:
        assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "notes.txt"]
        assert (out / "metrics.json").read_text() == earlier
    else:
        assert not out.exists()


@pytest.mark.parametrize("reused", [False, True])
def test_ctrl_c_while_compare_writes_leaves_the_folder_as_it_was(tmp_path, capsys, monkeypatch, reused):
    # compare fig9 interrupted while plotting left errors.png alone in its folder
    import lce_ctrl.compare.run as crun

    out = tmp_path / "c"
    if reused:
        out.mkdir()
        (out / "comparison.json").write_text("earlier")
    _interrupt_after_one_file(monkeypatch, crun, "run_experiment", "errors.png")
    assert bench_main(["compare", "fig8", "--quiet", "--out", str(out)]) == 130
    if reused:
        assert [p.name for p in out.iterdir()] == ["comparison.json"]
    else:
        assert not out.exists()


def test_a_direct_run_into_a_reused_folder_replaces_its_run_files(tmp_path):
    out = tmp_path / "r"
    out.mkdir()
    _earlier_run(out)
    (out / "bench.csv").write_text("earlier bench run")
    (out / "notes.txt").write_text("mine")
    assert bench_main(["run", "fig8", "--link", "direct", "--duration", "0.1", "--quiet", "--out", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["errors.png", "joints.png", "metrics.json", "notes.txt", "path.png", "report.md", "states.csv"]


@pytest.mark.parametrize("link", ["direct", "virtual"])
@pytest.mark.parametrize("files", [{"errors.png": b"my plot"}, {"metrics.json": b'{"mine": 1}', "can.log": b"my log"},
                                   {"metrics.json": b"not json", "report.md": b"my notes"}])
def test_files_named_like_a_runs_but_no_runs_are_refused_and_kept(tmp_path, capsys, link, files):
    """A folder of the user's own can.log, metrics.json or errors.png lost them to a run's files without a word
    (errors.png even under --no-plots): they are a run's only beside a run's metrics.json."""
    out = tmp_path / "mine"
    out.mkdir()
    for name, data in files.items():
        (out / name).write_bytes(data)
    _one_line_error(capsys, ["run", "fig8", "--link", link, "--duration", "0.1", "--quiet", "--no-plots",
                             "--out", str(out)], "'--out'", *files, "no run's metrics.json", "choose another folder")
    assert _folder(out) == files


def test_ctrl_c_before_the_bench_loop_leaves_no_run_folder(tmp_path, capsys, monkeypatch):
    # Ctrl-C while the law was built (the first second of a bench run) left an empty run folder
    import lce_ctrl.law.default as default

    def interrupted(cfg):
        raise KeyboardInterrupt

    monkeypatch.setattr(default, "build_paper_law", interrupted)
    out = tmp_path / "r"
    assert bench_main(["run", "fig8", "--link", "virtual", "--duration", "0.1", "--quiet", "--out", str(out)]) == 130
    assert not out.exists()


def _earlier_bench_run(out: Path) -> dict[str, bytes]:
    """A reused --out: an earlier run's files and one of the user's, with their contents."""
    out.mkdir()
    files = {"metrics.json": b'{"scenario": "fig8", "core": "c", "steps": 5, "note": "earlier run"}',
             "can.log": b"earlier frames", "states.csv": b"earlier states",
             "notes.txt": b"mine"}
    for name, data in files.items():
        (out / name).write_bytes(data)
    return files


def _folder(out: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in out.iterdir()}  # (a staging folder would show as a directory)


@pytest.mark.parametrize("where", ["plots", "flush"])
@pytest.mark.parametrize("reused", [False, True])
def test_a_full_disk_leaves_a_bench_run_folder_as_it_was(tmp_path, capsys, monkeypatch, where, reused):
    # the earlier run's files were deleted up front, then a full disk cut the new ones short: a folder with
    # a truncated states.csv, no report.md and a metrics.json saying the run was complete (aborted: null);
    # a disk full at the captures' last flush left the staging folder too
    import errno

    import lce_ctrl.bench.report as report
    from lce_ctrl.bench.canlog import CanLog

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")  # as a buffered flush reports it: no file name

    if where == "plots":
        monkeypatch.setattr(report, "_plot_bench", full)
    else:
        monkeypatch.setattr(CanLog, "close", full)
    out = tmp_path / "r"
    before = _earlier_bench_run(out) if reused else None
    assert bench_main(["run", "fig8", "--link", "virtual", "--duration", "0.1", "--quiet", "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert err == f"lce-bench: error: cannot read or write a file {out} (the run folder): No space left on device"
    if reused:
        assert _folder(out) == before
    else:
        assert not out.exists()


def test_a_second_bench_run_into_a_folder_in_use_is_refused(tmp_path, capsys):
    # two runs into one --out at once replaced each other's files as they went; both said they wrote it
    from lce_ctrl.cli.outdir import lock_out

    out = tmp_path / "r"
    before = _earlier_bench_run(out)
    with lock_out(out):  # the first run, still going
        _one_line_error(capsys, ["run", "fig8", "--link", "virtual", "--duration", "0.1", "--quiet", "--out",
                                 str(out)], "'--out'", str(out), "another lce-bench run is using this one")
        assert _folder(out) == before
    assert bench_main(["run", "fig8", "--link", "virtual", "--duration", "0.1", "--quiet", "--out", str(out)]) == 0
    after = _folder(out)  # once it is free: this run's files in place of the earlier run's
    assert after["notes.txt"] == b"mine" and after["metrics.json"] != before["metrics.json"]
    assert "bench.csv" in after and not [p for p in out.iterdir() if p.name.startswith(".")]


def test_an_earlier_run_file_that_cannot_be_replaced_is_found_before_the_bench_run(tmp_path, capsys, monkeypatch):
    # replaced only at the end (the run is written aside), it was found after the run: exit 2 with the
    # results left in a hidden staging folder
    import lce_ctrl.bench.run as bench_run

    out = tmp_path / "r"
    before = _earlier_bench_run(out)
    (out / "bench.csv").mkdir()  # not a file: cannot be replaced by one
    monkeypatch.setattr(bench_run, "Harness", lambda *a, **k: pytest.fail("ran"))
    _one_line_error(capsys, ["run", "fig8", "--link", "virtual", "--duration", "0.1", "--quiet", "--out", str(out)],
                    "'--out'", "earlier run files can be replaced (bench.csv: a folder, not a file)")
    assert sorted(p.name for p in out.iterdir()) == sorted([*before, "bench.csv"])
    assert all((out / name).read_bytes() == data for name, data in before.items())


_SIGTERM_WHILE_THE_LAW_IS_BUILT = """
import os, signal, sys
import lce_ctrl.law.default as default
from lce_ctrl.cli.bench import main

signal.signal(signal.SIGTERM, signal.SIG_DFL)  # as a shell or a service manager starts it

def build(cfg):  # the first second or two of a bench run
    os.kill(os.getpid(), signal.SIGTERM)
    raise AssertionError("SIGTERM did not stop the run")

default.build_paper_law = build
sys.exit(main(["run", "fig8", "--link", "virtual", "--duration", "0.1", "--quiet", "--out", sys.argv[1]]))
"""


def test_sigterm_before_the_bench_loop_leaves_no_run_folder(tmp_path):
    # at its default, SIGTERM killed a bench run still building its law (status 143): its empty run
    # folder stayed behind
    out = tmp_path / "r"
    r = subprocess.run([sys.executable, "-c", _SIGTERM_WHILE_THE_LAW_IS_BUILT, str(out)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 130 and r.stderr.strip() == "lce-bench: interrupted", (r.returncode, r.stderr[-2000:])
    assert not out.exists()


@pytest.mark.parametrize("link,module,writer", [("direct", "lce_ctrl.sim.runner", "write_run_folder"),
                                                ("virtual", "lce_ctrl.bench.report", "write_bench_folder")])
def test_a_full_disk_while_writing_is_one_line_and_leaves_no_half_made_folder(tmp_path, capsys, monkeypatch,
                                                                               link, module, writer):
    # a full disk ended in an OSError traceback (the bench also left its captures without metrics)
    import errno
    import importlib

    def full(out: Path) -> None:
        (out / "states.csv").write_text("half")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(importlib.import_module(module), writer,  # the run folder: 2nd / 1st argument
                        (lambda result, out, *a, **k: full(out)) if link == "direct" else (lambda out, *a, **k: full(out)))
    out = tmp_path / "r"
    assert bench_main(["run", "fig8", "--link", link, "--duration", "0.1", "--quiet", "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    # (a buffered file's flush has no file name: the message names the folder)
    assert err == f"lce-bench: error: cannot read or write a file {out} (the run folder): No space left on device"
    assert not out.exists()


def test_a_results_page_that_cannot_be_written_keeps_the_earlier_one_whole(tmp_path, capsys, monkeypatch):
    # compare all --results wrote with Path.write_text, which truncates first: a full disk at the end of
    # the suite left docs/results.md empty (and a traceback)
    import errno
    import io
    import os

    import lce_ctrl.compare.results as results

    page = tmp_path / "results.md"
    page.write_text("the earlier page\n")
    monkeypatch.setattr(results, "run_all", lambda out, **k: "the new page\n")
    real_open = io.open

    def full_disk_open(file, *a, **k):  # any file opened by name in the page's folder: the disk is full
        fh = real_open(file, *a, **k)
        name = os.readlink(f"/proc/self/fd/{file}") if isinstance(file, int) else file
        if Path(name).parent == tmp_path:
            fh.write = lambda data: (_ for _ in ()).throw(OSError(errno.ENOSPC, "No space left on device"))
        return fh

    monkeypatch.setattr(io, "open", full_disk_open)
    status = bench_main(["compare", "all", "--quiet", "--out", str(tmp_path / "c"), "--results", str(page)])
    monkeypatch.setattr(io, "open", real_open)
    err = capsys.readouterr().err.strip()
    assert status == 1 and len(err.splitlines()) == 1, err
    assert "not written (No space left on device)" in err and "unchanged" in err
    assert page.read_text() == "the earlier page\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c", "results.md"]  # no temporary file left


def test_a_results_page_is_written_with_the_earlier_ones_permissions(tmp_path, monkeypatch):
    import lce_ctrl.compare.results as results

    page = tmp_path / "results.md"
    page.write_text("old\n")
    page.chmod(0o640)
    monkeypatch.setattr(results, "run_all", lambda out, **k: "the new page\n")
    assert bench_main(["compare", "all", "--quiet", "--out", str(tmp_path / "c"), "--results", str(page)]) == 0
    assert page.read_text() == "the new page\n" and (page.stat().st_mode & 0o777) == 0o640


def test_a_udp_group_on_no_such_interface_is_exactly_one_line(tmp_path):
    # python-can's __del__ of the half-made bus added "UdpMulticastBus was not properly shut down" at exit
    import os

    env = dict(os.environ, CAN_CHANNEL="ff15::1%nosuchif")
    r = subprocess.run([sys.executable, "-m", "lce_ctrl.cli.bench", "run", "fig8", "--link", "udp", "--quiet",
                        "--duration", "0.1", "--out", str(tmp_path / "r")], capture_output=True, text=True,
                       timeout=120, env=env)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "udp channel 'ff15::1%nosuchif'" in lines[0], r.stderr
    assert not (tmp_path / "r").exists()


def test_sigterm_during_a_direct_run_leaves_no_folder(tmp_path):
    # SIGTERM killed a direct run outright: its (staging) folder stayed behind
    import signal
    import time

    out = tmp_path / "r"
    p = subprocess.Popen([sys.executable, "-m", "lce_ctrl.cli.bench", "run", "fig12", "--link", "direct", "--quiet",
                          "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not (out.exists() and any(out.iterdir())) and time.monotonic() < deadline and p.poll() is None:
            time.sleep(0.02)
        assert p.poll() is None, p.communicate()
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130 and err.strip() == "lce-bench: interrupted", err
    assert not out.exists()


@pytest.mark.parametrize("argv", [["compare", "random", "--seeds", "10000000000"], ["compare", "all", "--seeds", "100001"]])
def test_compare_refuses_more_scenes_than_a_day_holds(tmp_path, capsys, monkeypatch, argv):
    # --seeds 10**10 built a list of ten billion jobs before the first scene: it never started
    import lce_ctrl.compare.random_suite as suite
    import lce_ctrl.compare.results as results

    monkeypatch.setattr(suite, "run_random", lambda *a, **k: pytest.fail("ran"))
    monkeypatch.setattr(results, "run_all", lambda *a, **k: pytest.fail("ran"))
    _one_line_error(capsys, argv + ["--out", str(tmp_path / "c")], "--seeds", "at most 100,000")
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize("delay", ["nan", "inf", "-1", "1e9"])
def test_the_plant_start_delay_hook_takes_only_a_sane_delay(capsys, monkeypatch, delay):
    """The plant's hidden --start-delay test hook went to time.sleep: nan was a ValueError traceback, 1e9 a hang."""
    import lce_ctrl.bench.plant

    monkeypatch.setattr(lce_ctrl.bench.plant, "plant_main", lambda args: 0)  # refused before it starts
    _one_line_error(capsys, ["plant", "--scenario", "fig12", "--link", "virtual", "--rs485", "loop://",
                             f"--start-delay={delay}"], "--start-delay", "between 0 and 60 s")


@pytest.mark.parametrize("link", ["direct", "virtual"])
def test_a_killed_runs_staging_folder_is_kept_visible_by_the_next_run(tmp_path, capsys, link):
    """kill -9 (or a power cut) leaves the run's hidden staging folder: they piled up, one per killed run, and
    then were deleted with the captures in them (all there was of that run). The next run holds the folder's
    lock, so any marked staging folder then is a dead run's: one with files becomes a visible killed-run-*,
    an empty one goes, and a .partial-* folder without lce-bench's mark (the user's own) is left alone."""
    from lce_ctrl.cli.outdir import STAGE_MARK

    out = tmp_path / "r"
    stale = out / ".partial-killed1"
    stale.mkdir(parents=True)
    (stale / STAGE_MARK).write_text("staging folder of lce-bench")
    (stale / "can.log").write_text("half a run")
    (out / ".partial-killed2").mkdir()
    (out / ".partial-killed2" / STAGE_MARK).write_text("staging folder of lce-bench")
    (out / ".partial-mine").mkdir()           # no mark: the user's own, left alone
    (out / ".partial-mine" / "important.txt").write_text("precious")
    (out / ".partialnot").mkdir()             # not a staging folder (no '-'): left alone
    assert bench_main(["run", "fig8", "--link", link, "--duration", "0.1", "--quiet", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    (kept,) = [p for p in out.iterdir() if p.name.startswith("killed-run-")]
    assert f"kept what 1 earlier run(s) killed before they finished had written, in {out}: {kept.name}" in err
    assert "removed 1 empty staging folder(s)" in err and ".partial-killed2" in err
    assert sorted(p.name for p in kept.iterdir()) == ["can.log"] and (kept / "can.log").read_text() == "half a run"
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == [".partial-mine", ".partialnot"]
    assert (out / ".partial-mine" / "important.txt").read_text() == "precious"
    assert (out / "metrics.json").is_file() and not (out / STAGE_MARK).exists()


def test_a_live_runs_staging_folder_is_left_alone(tmp_path, capsys):
    # a run that is still going holds the lock: the second run is refused and touches nothing of it
    from lce_ctrl.cli.outdir import lock_out

    out = tmp_path / "r"
    live = out / ".partial-live"
    live.mkdir(parents=True)
    with lock_out(out) as locked:
        assert locked
        _one_line_error(capsys, ["run", "fig8", "--link", "direct", "--duration", "0.1", "--quiet", "--out",
                                 str(out)], "'--out'", "another lce-bench run is using this one")
        assert live.is_dir()


def test_a_default_run_folder_is_never_an_earlier_runs(tmp_path):
    # two runs started in the same second without --out got the same folder
    from lce_ctrl.cli.outdir import default_run_folder

    now = 1800000000.0
    first = default_run_folder("fig8-casadi64", tmp_path, now)
    assert first.parent == tmp_path and first.name.startswith("fig8-casadi64-20")
    first.mkdir()
    second = default_run_folder("fig8-casadi64", tmp_path, now)
    assert second.name == first.name + "-2"
    second.mkdir()
    (tmp_path / (first.name + "-3")).write_text("a file takes the name too")
    assert default_run_folder("fig8-casadi64", tmp_path, now).name == first.name + "-4"


def test_two_direct_runs_in_one_second_without_out_get_two_folders(tmp_path, monkeypatch):
    import lce_ctrl.cli.outdir as outdir

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(outdir.time, "time", lambda: 1800000000.0)   # the same second for both
    for _ in range(2):
        assert bench_main(["run", "fig8", "--link", "direct", "--duration", "0.1", "--quiet"]) == 0
    folders = sorted(p.name for p in (tmp_path / "runs").iterdir())
    assert len(folders) == 2 and folders[1] == folders[0] + "-2"
    assert all((tmp_path / "runs" / f / "metrics.json").is_file() for f in folders)


@pytest.mark.parametrize("argv,needle", [
    (["run", "Fig8", "--link", "direct"], "(did you mean 'fig8'?)"),
    (["run", "fig_9", "--link", "direct"], "(did you mean 'fig9'?)"),
    (["run", "fig9_on", "--link", "direct"], "(did you mean 'fig9_onpath'?)"),
    (["run", "fig8.toml", "--link", "direct"], "did you mean the shipped scenario 'fig8'? name it without .toml"),
    # a name with a folder is a file: ./fig8 used to run the shipped fig8 though no such file exists
    (["run", "./fig8", "--link", "direct"], "./fig8: key '(file)': found 'no such file'; expected an existing "
                                            "scenario file (the shipped scenario is named 'fig8', without a folder)"),
    (["run", "scenes/fig9", "--link", "direct"], "scenes/fig9: key '(file)': found 'no such file'"),
    (["plant", "--scenario", "fig13", "--link", "virtual", "--rs485", "/dev/null"], "(did you mean 'fig12'?)"),
    (["compare", "Random"], "(did you mean 'random'?)"),
    (["run", "fig8", "--link", "direct", "--faults", "None"], "(did you mean 'none'?)"),
    (["run", "fig8", "--faults", "feedback_outage"], "(did you mean 'feedback_outage_200ms'?)"),
])
def test_a_mistyped_name_gets_a_did_you_mean(tmp_path, monkeypatch, capsys, argv, needle):
    monkeypatch.chdir(tmp_path)  # (no fig8.toml here)
    _one_line_error(capsys, argv + (["--out", str(tmp_path / "o")] if argv[0] != "plant" else []), needle)
    assert not (tmp_path / "o").exists()


def test_a_name_far_from_every_choice_gets_no_guess(capsys):
    err = _one_line_error(capsys, ["run", "xyz", "--link", "direct"], "one of fig8, fig9, fig9_onpath, fig10")
    assert "did you mean" not in err


@pytest.mark.parametrize("experiment", ["random", "all"])
def test_compare_refuses_more_workers_than_the_cores_can_use(tmp_path, monkeypatch, capsys, experiment):
    """--workers 100000 started one process per scene (200, about 18 GB) on a 2-core machine."""
    import argparse

    from lce_ctrl.compare import cli as compare_cli
    from lce_ctrl.compare import random_suite

    monkeypatch.setattr(random_suite, "usable_cores", lambda: 2)
    out = tmp_path / "o"
    _one_line_error(capsys, ["compare", experiment, "--workers", "100000", "--out", str(out)],
                    "--workers", "at most 8 processes", "2 core(s)")
    assert not out.exists()
    ns = argparse.Namespace(experiment=experiment, seeds=None, seed=None, workers=8, scene=None, explain=None,
                            methods=None, results=None)
    compare_cli._check_options(ns)  # 4 per core is still allowed
    assert ns.workers == 8


def test_the_default_worker_count_follows_the_cores_the_process_may_use(monkeypatch):
    """The default and the --workers bound count the same cores (the CPU affinity, not os.cpu_count:
    under taskset or in a container the default started more workers than the bound allows)."""
    from lce_ctrl.compare import random_suite

    monkeypatch.setattr(random_suite.os, "sched_getaffinity", lambda pid: {0}, raising=False)
    monkeypatch.setattr(random_suite.os, "cpu_count", lambda: 64)
    assert random_suite.usable_cores() == 1


@pytest.mark.parametrize("command,port", [("plant", "--rs485"), ("vision", "--sci")])
@pytest.mark.parametrize("extra,env,needles", [
    (["--link", "direct"], None, ("key '--link'", "'direct'", "virtual, udp or socketcan")),
    ([], "direct", ("$CAN_INTERFACE (=direct)", "virtual, udp or socketcan")),
    (["--link", "virtual", "--udp-port", "5000"], None, ("--udp-port", "5000", "link 'virtual'", "--link udp")),
    (["--link", "socketcan", "--udp-port", "5000"], None, ("--udp-port", "link 'socketcan'")),
])
def test_an_emulator_needs_a_bus_and_a_udp_port_only_on_udp(capsys, monkeypatch, command, port, extra, env, needles):
    """--link direct said only "link 'direct' has no bus" after opening the port; --udp-port elsewhere was ignored."""
    import lce_ctrl.bench.plant
    import lce_ctrl.bench.vision

    for module, name in ((lce_ctrl.bench.plant, "plant_main"), (lce_ctrl.bench.vision, "vision_main")):
        monkeypatch.setattr(module, name, lambda args: pytest.fail("the emulator ran (it would run for ever)"))
    if env is None:
        monkeypatch.delenv("CAN_INTERFACE", raising=False)
    else:
        monkeypatch.setenv("CAN_INTERFACE", env)
    _one_line_error(capsys, [command, "--scenario", "fig12", port, "loop://", *extra], *needles)


def test_emulator_processes_get_a_udp_port_only_on_udp(capsys):
    """lce-bench run --processes passed --udp-port to its emulators on socketcan too (now refused by them)."""
    from lce_ctrl.bench.cli import check_emulator_link
    from lce_ctrl.bench.run import BenchOptions, emulator_common_args
    from lce_ctrl.cli.bench import build_parser
    from lce_ctrl.transports.can_bus import resolve_link

    for name, channel in (("socketcan", "vcan0"), ("udp", None)):
        link = resolve_link(name, channel, 47000 if name == "udp" else None, env={})
        args = emulator_common_args(BenchOptions(scenario="fig12", link=link, faults_spec="all"), link, 0.02)
        assert ("--udp-port" in args) == (name == "udp") and args[-2:] == ["--faults", "all"]
        for command, port in (("plant", "--rs485"), ("vision", "--sci")):
            check_emulator_link(build_parser().parse_args([command, *args, port, "loop://"]))  # accepted


def test_a_refused_compare_all_leaves_no_folders_of_its_results_page(tmp_path, capsys):
    """--results new/sub/r.md made new/sub when checked; a bad --out refused next left them, empty."""
    from lce_ctrl.compare.cli import _write_page

    afile = tmp_path / "afile"
    afile.write_text("")
    page = tmp_path / "new" / "sub" / "r.md"
    _one_line_error(capsys, ["compare", "all", "--results", str(page), "--out", str(afile)], "--out", "a folder")
    assert not (tmp_path / "new").exists()
    _write_page(page, "# results\n")  # the page's folders are made when it is written, at the end
    assert page.read_text() == "# results\n"


@pytest.mark.parametrize("failure", ["interrupt", "no compiler"])
def test_a_bench_run_that_never_started_removes_the_folders_it_made_above_its_run_folder(tmp_path, capsys,
                                                                                        monkeypatch, failure):
    """--out new/dir/r: Ctrl-C / SIGTERM while the law was built (or no C compiler) removed r, and left new/dir."""
    import lce_ctrl.law.default as default

    if failure == "interrupt":
        def interrupted(cfg):
            raise KeyboardInterrupt

        monkeypatch.setattr(default, "build_paper_law", interrupted)
        argv, status = ["--core", "ref32"], 130
    else:
        monkeypatch.setenv("LCE_CC", str(tmp_path / "no-such-cc"))
        monkeypatch.setenv("LCE_CACHE", str(tmp_path / "cache"))
        argv, status = ["--core", "c"], 2
    (tmp_path / "kept").mkdir()  # a folder that was there stays
    out = tmp_path / "kept" / "new" / "dir" / "r"
    assert bench_main(["run", "fig8", "--link", "virtual", "--duration", "0.1", "--quiet", "--out", str(out),
                       *argv]) == status
    assert (tmp_path / "kept").is_dir() and not (tmp_path / "kept" / "new").exists()


@pytest.mark.parametrize("experiment", ["random", "all"])
def test_a_suite_folder_that_cannot_be_written_is_refused_before_the_suite(tmp_path, capsys, monkeypatch, experiment):
    """compare random / all into a folder that takes no files (read-only, immutable) ran every scene, then
    failed (exit 1) writing its tables: the results were lost. As root, chmod does not show it: the
    folder's refusal is simulated where a file is first made in it."""
    import tempfile

    import lce_ctrl.compare.random_suite as suite
    import lce_ctrl.compare.results as results

    out = tmp_path / "ro"
    out.mkdir()
    real_mkstemp = tempfile.mkstemp

    def mkstemp(*a, **k):
        if Path(k.get("dir") or "") == out:
            raise PermissionError(13, "Permission denied")
        return real_mkstemp(*a, **k)

    monkeypatch.setattr(tempfile, "mkstemp", mkstemp)
    monkeypatch.setattr(suite, "run_random", lambda *a, **k: pytest.fail("the suite ran"))
    monkeypatch.setattr(results, "run_all", lambda *a, **k: pytest.fail("the suite ran"))
    _one_line_error(capsys, ["compare", experiment, "--seeds", "2", "--quiet", "--out", str(out)],
                    "'--out'", str(out), "a folder that can be written (Permission denied)")
    assert list(out.iterdir()) == []


def _option_help(argv: list[str], option: str) -> str:
    from lce_ctrl.cli.bench import build_parser

    parser = build_parser()
    for action in parser._subparsers._group_actions[0].choices[argv[0]]._actions:  # the subcommand's options
        if option in action.option_strings:
            return action.help
    raise AssertionError(f"{argv[0]} has no {option}")


def test_compare_help_names_every_experiment_an_option_applies_to():
    """--seeds, --seed and --workers said 'random:' in --help, yet compare all takes (and passes on) them."""
    from lce_ctrl.compare.cli import _SUITE_OPTIONS

    for option, (_, where) in _SUITE_OPTIONS.items():
        text = _option_help(["compare"], option)
        prefix = text.split(":", 1)[0]
        assert all(name in prefix for name in where), (option, text)


@pytest.mark.parametrize("command,port", [("plant", "--rs485"), ("vision", "--sci")])
def test_an_emulator_alone_needs_a_bus_another_process_can_reach(capsys, monkeypatch, command, port):
    """Started alone with no --link and no $CAN_INTERFACE, it ran on python-can's in-process virtual bus
    and sent ~1,000 frames no controller could see, without a word."""
    monkeypatch.delenv("CAN_INTERFACE", raising=False)
    _one_line_error(capsys, [command, "--scenario", "fig12", port, "loop://"], "'--link'", "--link udp",
                    "inside one process only")


@pytest.mark.parametrize("command", ["plant", "vision"])
def test_emulator_help_says_dt_takes_only_the_bench_period(capsys, command):
    """--help offered '--dt: control period in s (default 0.02)', and every other value is refused."""
    text = _option_help([command], "--dt")
    assert "only 0.02" in text and "refused" in text, text
    port = "--rs485" if command == "plant" else "--sci"
    _one_line_error(capsys, [command, "--scenario", "fig8", "--link", "virtual", port, "loop://", "--dt", "0.01"],
                    "'--dt'", "0.02")


@pytest.mark.parametrize("name,folder", [("../../evil", "_.._evil-casadi64-"), ("a/b", "a_b-casadi64-"),
                                         (".hidden", "hidden-casadi64-"), ("...", "run-casadi64-"),
                                         ("my scene", "my_scene-casadi64-")])
def test_a_scenario_name_makes_one_plain_folder_under_runs(tmp_path, monkeypatch, name, folder):
    """The default folder of a direct run is named after [scenario] name, free text in the user's file:
    '../../evil' wrote the run outside runs/ (two folders up), 'a/b' made runs/a/b-..., '' runs/-casadi64-...
    (an empty name is refused now: ``test_an_empty_or_overlong_scenario_name``)."""
    work = tmp_path / "w" / "x"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    scene = _scenario(tmp_path, 'name = "fig12"', f'name = "{name}"')
    assert bench_main(["run", scene, "--link", "direct", "--duration", "0.1", "--quiet"]) == 0
    assert sorted(p.name for p in work.iterdir()) == ["runs"] and sorted(p.name for p in tmp_path.iterdir()) == ["s.toml", "w"]
    (made,) = list((work / "runs").iterdir())
    assert made.name.startswith(folder) and (made / "metrics.json").is_file(), made


def test_an_empty_or_overlong_scenario_name(tmp_path, monkeypatch, capsys):
    """name = "" named nothing (the summary began ': converged=...'): refused in one line. A name of 300
    characters made a folder name over 255 bytes ("File name too long" after the run, an empty runs/
    left behind): the default folder's name is cut to 100 characters of it."""
    monkeypatch.chdir(tmp_path)
    _one_line_error(capsys, ["run", _scenario(tmp_path, 'name = "fig12"', 'name = "  "'), "--link", "direct"],
                    "scenario.name", "a non-empty string")
    assert not (tmp_path / "runs").exists()
    scene = _scenario(tmp_path, 'name = "fig12"', f'name = "{"a" * 300}"')
    assert bench_main(["run", scene, "--link", "direct", "--duration", "0.1", "--quiet", "--no-plots"]) == 0
    (made,) = list((tmp_path / "runs").iterdir())
    assert made.name == "a" * 100 + made.name[100:] and made.name[100:].startswith("-casadi64-"), made.name


@pytest.mark.parametrize("option", ["--out", "--results"])
def test_a_path_option_with_a_name_over_255_bytes_is_refused_before_the_work(tmp_path, monkeypatch, capsys, option):
    monkeypatch.chdir(tmp_path)
    argv = ["compare", "fig8", option, str(tmp_path / ("b" * 300) / "x")]
    _one_line_error(capsys, argv, f"'{option}'", "at most 255 bytes", "is 300")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv", [["run", "fig8", "--link", "direct", "--duration", "0.1"],
                                  ["run", "fig8", "--link", "virtual", "--duration", "0.1"],
                                  ["compare", "fig8"], ["compare", "random", "--seeds", "1"]])
def test_an_out_that_is_a_dangling_symlink_says_so(tmp_path, capsys, argv):
    """--out LINK whose target is gone said 'expected a folder that can be created (File exists)'."""
    link = tmp_path / "r"
    link.symlink_to(tmp_path / "gone")
    _one_line_error(capsys, [*argv, "--quiet", "--out", str(link)], "'--out'",
                    f"symbolic link to {tmp_path / 'gone'}, which does not resolve")
    assert link.is_symlink() and not (tmp_path / "gone").exists()


@pytest.mark.parametrize("argv", [["run", "fig8", "--link", "direct", "--duration", "0.1"],
                                  ["compare", "random", "--seeds", "1"]])
def test_an_out_that_is_a_symlink_loop_says_so(tmp_path, capsys, argv):
    """--out LINK where LINK points to itself (or a loop of links) was told to 'make that folder'."""
    a, b = tmp_path / "a", tmp_path / "b"
    a.symlink_to(b)
    b.symlink_to(a)
    _one_line_error(capsys, [*argv, "--quiet", "--out", str(a)], "'--out'",
                    f"symbolic link to {b}, which leads back to itself: remove the link")
    assert a.is_symlink() and b.is_symlink()


def test_the_default_cores_fallback_to_casadi64_is_a_warning_on_the_terminal(tmp_path, capsys, monkeypatch):
    """Without --core, a C core that cannot be built (a wrong $LCE_CC or $LCE_CACHE) fell back to casadi64
    with nothing on the terminal but core=casadi64 in the summary; why was only in metrics.json."""
    import json

    monkeypatch.setenv("LCE_CC", str(tmp_path / "no-such-cc"))
    monkeypatch.setenv("LCE_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "r"
    assert bench_main(["run", "fig8", "--duration", "0.1", "--quiet", "--out", str(out)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("lce-bench: warning: core 'c' unavailable (LCE_CC="), err
    assert "running casadi64" in err[0] and "--core c makes this an error" in err[0]
    assert json.loads((out / "metrics.json").read_text())["bench"]["core"] == "casadi64"


def test_the_default_folder_of_a_fallback_run_names_the_core_that_ran(tmp_path, capsys, monkeypatch):
    """The default folder was named from the core asked for before the run: after the fallback, a folder
    fig8-virtual-c-STAMP held a run of casadi64 (double). It is renamed, keeping its time stamp."""
    import json

    monkeypatch.setenv("LCE_CC", str(tmp_path / "no-such-cc"))
    monkeypatch.setenv("LCE_CACHE", str(tmp_path / "cache"))
    monkeypatch.chdir(tmp_path)
    assert bench_main(["run", "fig8", "--link", "virtual", "--duration", "0.1", "--quiet"]) == 0
    (folder,) = (tmp_path / "runs").iterdir()
    assert folder.name.startswith("fig8-virtual-casadi64-"), folder.name
    assert json.loads((folder / "metrics.json").read_text())["bench"]["core"] == "casadi64"
    assert capsys.readouterr().out.rstrip().endswith(f"-> {Path('runs') / folder.name}")


def test_the_bench_summary_line_gives_the_convergence_time(tmp_path, capsys):
    """The --link direct line gave t_converge_s and the bench's did not: the README's bench times could be
    checked only in metrics.json."""
    import json

    out = tmp_path / "r"
    assert bench_main(["run", "fig8", "--link", "virtual", "--duration", "3", "--quiet", "--out", str(out)]) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["converged"] and 0.5 < m["t_converge_s"] < 3.0, m["t_converge_s"]  # (fig8 converges in about 1.3 s)
    line = capsys.readouterr().out.strip()
    assert f" converged=True t_converge_s={m['t_converge_s']:.4g} collisions=0 " in line, line


def test_run_help_puts_exactly_the_options_direct_refuses_in_the_bench_group(tmp_path, capsys):
    """run --help listed --channel, --clock, --faults and --processes beside the others; --link direct
    refuses each (and --processes is for udp / socketcan only): the help now says so, and this keeps the
    group and the refusals the same."""
    from lce_ctrl.cli.bench import build_parser

    run = build_parser()._subparsers._group_actions[0].choices["run"]
    (group,) = [g for g in run._action_groups if g.title == "bench options"]
    assert "--link direct refuses them" in group.description
    values = {"--channel": ["vcan0"], "--clock": ["realtime"], "--faults": ["can_mixed"], "--processes": []}
    grouped = sorted(o for a in group._group_actions for o in a.option_strings)
    assert grouped == sorted(values)
    for option, value in values.items():
        _one_line_error(capsys, ["run", "fig8", "--link", "direct", "--quiet", "--out", str(tmp_path / "r"),
                                 option, *value], f"'{option}'", "--link direct")
    assert "udp and socketcan only" in _option_help(["run"], "--processes")


@pytest.mark.parametrize("first,second", [
    (["run", "fig8", "--link", "direct", "--duration", "0.1"], ["compare", "fig8"]),
    (["run", "fig8", "--link", "virtual", "--duration", "0.1"], ["compare", "random", "--scene", "1"]),
    (["compare", "fig8"], ["run", "fig8", "--link", "direct", "--duration", "0.1"]),
    (["compare", "fig8"], ["run", "fig8", "--link", "virtual", "--duration", "0.1"]),
])
def test_run_and_compare_do_not_share_a_folder_whose_plots_they_would_replace(tmp_path, capsys, first, second):
    """Both write errors.png and joints.png: compare fig8 --out RUN replaced a run's plots with the overlays
    (its report.md then showed them as the run's), run --out CMP deleted the comparison's plots."""
    out = tmp_path / "f"
    assert bench_main([*first, "--quiet", "--out", str(out)]) == 0
    capsys.readouterr()
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    kind = first[0]
    _one_line_error(capsys, [*second, "--quiet", "--out", str(out)], "'--out'",
                    f"holds no lce-bench {kind} results", "errors.png and joints.png")
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before


def test_a_run_may_share_a_folder_with_a_random_suite(tmp_path):
    """The suite draws no errors.png or joints.png: nothing of either is lost, so neither is refused."""
    out = tmp_path / "f"
    assert bench_main(["compare", "random", "--seeds", "1", "--workers", "1", "--quiet", "--out", str(out)]) == 0
    assert bench_main(["run", "fig8", "--link", "direct", "--duration", "0.1", "--quiet", "--out", str(out)]) == 0
    assert (out / "comparison.json").is_file() and (out / "metrics.json").is_file()
    # and both again: the run's own errors.png beside the suite's comparison.json was refused as a
    # comparison's, and the suite deleted the run's errors.png and joints.png (its report.md showed none)
    assert bench_main(["run", "fig8", "--link", "direct", "--duration", "0.1", "--quiet", "--out", str(out)]) == 0
    plots = {n: (out / n).read_bytes() for n in ("errors.png", "joints.png")}
    assert bench_main(["compare", "random", "--seeds", "1", "--workers", "1", "--quiet", "--out", str(out)]) == 0
    assert {n: (out / n).read_bytes() for n in plots} == plots


def test_explain_takes_a_comma_list_with_spaces(tmp_path, monkeypatch, capsys):
    """--explain "lce, apf" was refused: "key '--explain': found ' apf'"."""
    import lce_ctrl.compare.random_suite as suite

    seen = {}

    def run_random(*a, **k):
        seen["explain"] = k["explain"]
        raise KeyboardInterrupt  # (enough: the methods were accepted)

    monkeypatch.setattr(suite, "run_random", run_random)
    assert bench_main(["compare", "random", "--seeds", "1", "--explain", "lce, apf ,", "--quiet",
                       "--out", str(tmp_path / "c")]) == 130
    assert seen["explain"] == ("lce", "apf")


def test_ctrl_c_while_compare_all_writes_an_experiment_leaves_its_folder_as_it_was(tmp_path, capsys, monkeypatch):
    """compare all ran each experiment straight into OUT/NAME: Ctrl-C while fig9 drew its plots left
    OUT/fig9 with the earlier run's files deleted and one new plot, unmarked."""
    import lce_ctrl.compare.results as results

    real, done = results.run_experiment, []

    def experiment(name, out, **k):
        if name == "fig9":
            (out / "errors.png").write_text("half")
            raise KeyboardInterrupt
        done.append(name)
        return real(name, out, **k)

    monkeypatch.setattr(results, "run_experiment", experiment)
    out = tmp_path / "c"
    (out / "fig9").mkdir(parents=True)
    (out / "fig9" / "comparison.json").write_text("earlier")
    (out / "fig9" / "errors.png").write_text("earlier plot")
    assert bench_main(["compare", "all", "--seeds", "1", "--quiet", "--out", str(out)]) == 130
    assert done == ["fig8"] and (out / "fig8" / "comparison.json").is_file()
    assert {p.name: p.read_text() for p in (out / "fig9").iterdir()} == {"comparison.json": "earlier",
                                                                         "errors.png": "earlier plot"}


@pytest.mark.parametrize("argv", [["run", "fig8", "--link", ""], ["run", "fig8", "--channel", ""],
                                  ["run", "fig8", "--link", "udp", "--channel", " "],
                                  ["run", "fig8", "--link", "direct", "--channel", ""],
                                  ["plant", "--scenario", "fig8", "--rs485", "loop://", "--link", ""],
                                  ["vision", "--scenario", "fig8", "--sci", "loop://", "--channel", ""]])
def test_an_empty_link_or_channel_is_refused_not_taken_as_the_default(tmp_path, capsys, monkeypatch, argv):
    """--link "$LINK" / --channel "$CH" with the variable unset ran on $CAN_INTERFACE or the default bus
    (an emulator alone then waited on a bus nobody sends on), with status 0."""
    monkeypatch.delenv("CAN_INTERFACE", raising=False)
    monkeypatch.delenv("CAN_CHANNEL", raising=False)
    option = "--link" if "--link" in argv and argv[argv.index("--link") + 1].strip() == "" else "--channel"
    extra = ["--duration", "0.1", "--quiet", "--out", str(tmp_path / "r")] if argv[0] == "run" else []
    _one_line_error(capsys, [*argv, *extra], option, "empty (an unset variable?)")
    assert not (tmp_path / "r").exists()


def test_the_top_level_help_names_every_command_in_plain_text():
    """lce-bench --help showed the module docstring: ``lce-bench`` markup, and only run, calibration, listing."""
    from lce_ctrl.cli.bench import build_parser

    parser = build_parser()
    text = parser.description
    assert "``" not in text
    for command in parser._subparsers._group_actions[0].choices:
        assert f"({command}" in text or f", {command}" in text, (command, text)
    # "a mistake in an option ... is one line": argparse's own errors print the usage first
    assert "print the usage first" in text, text


_SIGTERM_DURING_CALIBRATE = """
import os, signal, sys
import lce_ctrl.calibrate as calibrate
from lce_ctrl.cli.bench import main

signal.signal(signal.SIGTERM, signal.SIG_DFL)  # as a shell or a service manager starts it

def search(cfg, **k):  # a search of a minute or more
    os.kill(os.getpid(), signal.SIGTERM)
    raise AssertionError("SIGTERM did not stop the search")

calibrate.calibrate = search
sys.exit(main(["calibrate", "--episodes", "1", "--rounds", "0"]))
"""


def test_sigterm_during_calibrate_is_an_interrupt(tmp_path):
    """run, compare and the emulators took SIGTERM as Ctrl-C (exit 130, one line); calibrate died of it (143)."""
    r = subprocess.run([sys.executable, "-c", _SIGTERM_DURING_CALIBRATE], capture_output=True, text=True,
                       timeout=120, cwd=tmp_path)
    assert r.returncode == 130 and r.stderr.strip() == "lce-bench: interrupted", (r.returncode, r.stderr[-2000:])


def test_compare_all_refuses_an_experiment_folder_that_holds_a_run(tmp_path, capsys, monkeypatch):
    """compare NAME --out RUN is refused (both write errors.png and joints.png), but compare all wrote
    fig9's overlays over a run's plots in OUT/fig9 (the run's report.md then showed them as its own)."""
    import lce_ctrl.compare.results as results

    monkeypatch.setattr(results, "run_all", lambda *a, **k: pytest.fail("compare all ran"))
    out = tmp_path / "c"
    assert bench_main(["run", "fig8", "--link", "direct", "--duration", "0.1", "--quiet",
                       "--out", str(out / "fig9")]) == 0
    capsys.readouterr()
    before = {p.name: p.read_bytes() for p in (out / "fig9").iterdir()}
    _one_line_error(capsys, ["compare", "all", "--seeds", "1", "--quiet", "--out", str(out)], "'--out'",
                    str(out / "fig9"), "holds no lce-bench run results")
    assert {p.name: p.read_bytes() for p in (out / "fig9").iterdir()} == before


def test_a_scenario_file_named_with_a_folder_but_without_toml_is_pointed_to(tmp_path, monkeypatch, capsys):
    """``run scenes/fig12`` with scenes/fig12.toml there said only that the shipped scenario is named
    'fig12' without a folder: the user's own file was meant, and the message led away from it."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes" / "fig12.toml").write_text("[scenario]\n")
    err = _one_line_error(capsys, ["run", "scenes/fig12", "--link", "direct", "--out", str(tmp_path / "o")],
                          "scenes/fig12: key '(file)': found 'no such file'", "did you mean scenes/fig12.toml?")
    assert "shipped" not in err and not (tmp_path / "o").exists()


@pytest.mark.parametrize("link", ["direct", "virtual"])
def test_no_plots_writes_every_file_but_the_pngs_and_the_same_states(tmp_path, link):
    """--no-plots (batch runs, runs in the vcan guest where matplotlib takes minutes): the same run, no PNG,
    and report.md links no picture; an earlier run's PNGs in the folder go with the rest of its files."""
    base = ["run", "fig12", "--link", link, "--duration", "0.3", "--quiet"]
    assert bench_main(base + ["--out", str(tmp_path / "with")]) == 0
    assert bench_main(base + ["--out", str(tmp_path / "without"), "--no-plots"]) == 0
    with_pngs = sorted(p.name for p in (tmp_path / "with").glob("*.png"))
    assert "errors.png" in with_pngs and (link == "direct" or "bench.png" in with_pngs)
    assert not list((tmp_path / "without").glob("*.png"))
    assert "![" not in (tmp_path / "without" / "report.md").read_text()
    assert (tmp_path / "with" / "states.csv").read_bytes() == (tmp_path / "without" / "states.csv").read_bytes()
    others = {p.name for p in (tmp_path / "with").iterdir() if p.suffix != ".png"}
    assert others == {p.name for p in (tmp_path / "without").iterdir()}
    assert bench_main(base + ["--out", str(tmp_path / "with"), "--no-plots"]) == 0  # over the earlier run
    assert not list((tmp_path / "with").glob("*.png"))


@pytest.mark.parametrize("kind", ["controller key", "fault key", "link"])
def test_a_misspelt_key_or_link_gets_a_did_you_mean(tmp_path, capsys, kind):
    from lce_ctrl.config.controller import default_controller_path

    if kind == "controller key":
        cfg = tmp_path / "c.toml"
        cfg.write_text(Path(default_controller_path()).read_text().replace("dls_lambda_mm2 =", "dls_lamda_mm2 =", 1))
        argv, needle = ["run", "fig9", "--link", "direct", "--config", str(cfg)], "did you mean 'dls_lambda_mm2'?"
    elif kind == "fault key":
        prof = tmp_path / "f.toml"
        prof.write_text("[can]\ndorp = 0.2\n")
        argv, needle = ["run", "fig9", "--link", "direct", "--faults", str(prof)], "did you mean 'drop'?"
    else:
        argv, needle = ["run", "fig9", "--link", "dierct"], "did you mean 'direct'?"
    _one_line_error(capsys, argv, needle)
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("argv_tail", [["compare", "all", "--results", "afile/x.md", "--out", "cmp"],
                                       ["run", "fig9", "--link", "direct", "--out", "afile/run"]])
def test_a_path_below_a_file_says_that_the_file_is_not_a_folder(tmp_path, monkeypatch, capsys, argv_tail):
    """mkdir's "File exists" said nothing about which part of the path was wrong."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("mine")
    _one_line_error(capsys, argv_tail, f"{tmp_path / 'afile'} is a file, not a folder")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_a_bench_run_whose_drives_never_report_says_so(tmp_path, capsys):
    """A fault profile dropping every CAN frame gave converged=None, exit 0 and "No step was recorded." alone:
    the cause (no feedback, so no law step) was one number deep in metrics.json."""
    prof = tmp_path / "drop_all.toml"
    prof.write_text("[can]\ndrop = 1.0\n")
    out = tmp_path / "r"
    assert bench_main(["run", "fig8", "--faults", str(prof), "--duration", "0.2", "--quiet", "--no-plots",
                       "--out", str(out)]) == 0
    err = capsys.readouterr().err.strip()
    assert err.startswith("lce-bench: warning: no step was recorded: no joint feedback arrived in the run's 10 ticks")
    assert len(err.splitlines()) == 1
    m = json.loads((out / "metrics.json").read_text())
    assert m["steps"] == 0 and m["bench"]["watchdog"]["steps_before_first_feedback"] == 10
    assert m["bench"]["watchdog"]["flag_steps"]["hold"] == 10 and m["bench"]["watchdog"]["hold_steps"] == 0
    assert m["bench"]["injected_faults"]["can_dropped"] == 70
    assert "no joint feedback arrived in the run's 10 ticks" in (out / "report.md").read_text()


@pytest.mark.parametrize("script,module", [("bench", "lce_ctrl.cli.bench"), ("codegen", "lce_ctrl.cli.codegen")])
def test_ctrl_c_while_the_command_loads_is_one_line(monkeypatch, capsys, script, module):
    """A Ctrl-C in the first 0.7 s (numpy, CasADi, matplotlib loading) printed a traceback: the console scripts
    import their command inside the entry point, where it is caught."""
    import importlib.abc

    import lce_ctrl.cli.entry as entry
    from lce_ctrl.config.schema import parse_toml_text

    class Interrupted(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path, target=None):
            if name == module:
                raise KeyboardInterrupt
            return None

    monkeypatch.delitem(sys.modules, module, raising=False)
    monkeypatch.setattr(sys, "meta_path", [Interrupted(), *sys.meta_path])
    assert getattr(entry, script)() == 130
    assert capsys.readouterr().err == f"lce-{script}: interrupted\n"
    scripts = parse_toml_text((Path(__file__).parents[1] / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts[f"lce-{script}"] == f"lce_ctrl.cli.entry:{script}"
