"""The run folder's report: errors.png (linear panels as in the paper, and log panels where the tracking
error after the first approach, far below the start's hundreds of mm, can be read) and the verdict
line at the top of report.md."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from lce_ctrl.sim import plots


def _recorder(n: int = 100, moving_from: int = 60) -> SimpleNamespace:
    t = list(np.arange(n) * 0.02)
    err = np.c_[np.geomspace(300, 0.2, n), np.zeros(n), np.geomspace(0.8, 1e-3, n)]
    err[10, :] = 0.0  # an exact zero: a gap on the log axes, not a warning or -inf
    obj = np.zeros((n, 3))
    obj[moving_from:, 0] = np.arange(n - moving_from)  # the object moves from step moving_from on
    return SimpleNamespace(t=t, output=lambda name: err, object_pose=list(obj))


def test_errors_plot_has_log_panels_with_tolerances_and_the_moving_object_shaded(tmp_path, monkeypatch):
    figs = []
    monkeypatch.setattr(plots.plt, "close", figs.append)
    plots.plot_errors(_recorder(), tmp_path / "errors.png", "demo")
    assert (tmp_path / "errors.png").stat().st_size > 0
    log_axes = [ax for ax in figs[0].axes if ax.get_yscale() == "log"]
    assert len(log_axes) == 2
    for ax, tol in zip(log_axes, (plots.POS_TOL_MM, plots.ATT_TOL_RAD)):
        assert ax.get_ylim()[0] == tol * 1e-4
        assert any(list(ln.get_ydata()) == [tol, tol] for ln in ax.get_lines())  # the tolerance line
        curve = ax.get_lines()[0].get_ydata()
        assert np.isnan(curve[10]) and np.all(curve[np.arange(len(curve)) != 10] > 0)
        (band,) = ax.collections  # one band: the pose first changes at step 61 (1.22 s), then to the end
        xs = np.concatenate([p.vertices[:, 0] for p in band.get_paths()])
        assert np.isclose(xs.min(), 1.22) and np.isclose(xs.max(), 99 * 0.02)


def test_no_band_for_a_static_object(tmp_path, monkeypatch):
    figs = []
    monkeypatch.setattr(plots.plt, "close", figs.append)
    rec = _recorder(moving_from=100)
    plots.plot_errors(rec, tmp_path / "errors.png", "static")
    log_axes = [ax for ax in figs[0].axes if ax.get_yscale() == "log"]
    assert len(log_axes) == 2  # position and attitude (never an empty check)
    assert all(not ax.collections for ax in log_axes)


# ------------------------------------------------------------------ report.md's verdict line
def test_verdict_of_a_clean_tracking_run():
    from lce_ctrl.sim.summary import run_verdict

    m = {"converged": True, "t_converge_s": 1.46, "t_converge_position_s": 1.46, "t_converge_attitude_s": 1.22,
         "max_tracking_error_while_moving_mm": 1.178, "tracking_bound_mm": 4.0, "collisions": 0,
         "min_clearance_mm": 9.332, "fault_steps": 0, "hold_steps": 0, "limited_steps": 16, "steps": 1000}
    assert run_verdict(m) == ("Converged at 1.46 s (position 1.46 s, attitude 1.22 s), tracked the moving object "
                              "within 1.18 mm (bound 4 mm), no collision, minimum clearance 9.3 mm, no fault or "
                              "hold step, a safety limit acted in 16 of 1000 steps.")


def test_verdict_names_what_went_wrong():
    from lce_ctrl.sim.summary import run_verdict

    m = {"aborted": "EmulatorDied: the plant emulator exited", "steps": 212, "converged": False,
         "t_first_reach_s": 2.3, "collisions": 3, "min_clearance_mm": -1.25, "fault_steps": 5, "hold_steps": 7,
         "limited_steps": 0}
    assert run_verdict(m) == ("Aborted (EmulatorDied: the plant emulator exited) after 212 steps, reached the "
                              "object at 2.30 s but did not hold it to the end, COLLIDED in 3 steps, minimum "
                              "clearance -1.2 mm, 7 hold steps (watchdogs), 5 fault steps (fault_flags).")
    one = {"converged": True, "t_converge_s": 1.0, "max_tracking_error_while_moving_mm": 6.5, "tracking_bound_mm": 4.0,
           "collisions": 1, "hold_steps": 1, "fault_steps": 1}
    assert run_verdict(one) == ("Converged at 1.00 s, lost the moving object: 6.50 mm while it moved, over the 4 mm "
                                "bound, COLLIDED in 1 step, 1 hold step (watchdogs), 1 fault step (fault_flags).")
    assert run_verdict({"converged": False, "final_position_error_mm": 158.4}) == (
        "Did not reach the object (final error 158.4 mm).")


def test_report_md_opens_with_the_verdict(tmp_path):
    from lce_ctrl.config import load_controller, load_scenario
    from lce_ctrl.core import make_core
    from lce_ctrl.law.default import build_paper_law
    from lce_ctrl.sim.runner import simulate, write_run_folder
    from lce_ctrl.sim.summary import run_verdict

    law = build_paper_law(load_controller())
    scenario = load_scenario("fig8")
    result = simulate(law, make_core("casadi64", law), scenario, progress=False)
    write_run_folder(result, tmp_path, scenario, {})
    lines = (tmp_path / "report.md").read_text().splitlines()
    assert lines[4] == f"**{run_verdict(result.metrics)}**" and lines[4].startswith("**Converged at ")


def test_bench_report_counts_hand_cases(tmp_path):
    """The bench's records on hand inputs: injected faults summed over the harness and every
    emulator (a key in two of them is the sum); flag steps counted per bit of bench_flags (hold
    and no_vision_yet are bits 5 and 7: 0xA0 counts both); serial link ends named by owner and
    link; report.md's bench section: the abort reason, the core note, parser counters that are
    not 0, the link table only when a link dropped bytes, loop timing to 4 significant digits."""
    from lce_ctrl.bench import report

    harness = SimpleNamespace(injected=lambda: {"rs485_noise_bytes": 3},
                              rows=[(0.0, 1, 0xA0), (0.02, 1, 0x20), (0.04, 0, 0x01)])
    emu = {"plant": {"injected": {"can_dropped": 2, "feedback_outage_samples": 1}},
           "vision": {"injected": {"can_dropped": 5, "vision_outage_frames": 4}}}
    assert report._injected(harness, emu) == {"rs485_noise_bytes": 3, "can_dropped": 7, "feedback_outage_samples": 1,
                                              "vision_outage_frames": 4}
    # an emulator process that wrote no statistics: its counters are unknown, the others' still summed
    gone = report._injected(harness, {"vision": {"injected": {"vision_outage_frames": 4}}}, processes=True)
    assert gone["vision_outage_frames"] == 4 and gone["rs485_noise_bytes"] == 3
    assert gone["feedback_outage_samples"] is None and gone["can_delayed"] is None and gone["can_dropped"] is None
    assert report._count_cell("can_delayed", None) == "unknown (the plant emulator wrote no statistics)"
    counts = report._flag_counts(harness)
    assert (counts["hold"], counts["no_vision_yet"], counts["feedback_stale"], counts["vision_timeout"]) == (2, 1, 1, 0)
    link = {"tx_bytes": 10, "rx_bytes": 9, "tx_overflow": 0}
    bench = {"link": "virtual", "channel": "vcan0", "clock": "lockstep", "core": "casadi64", "faults": "none",
             "processes": False, "core_note": "a note", "injected_faults": {"b": 2, "a": 1},
             "parser_stats": {"vision": {"frames_ok": 5, "bad_crc": 0}},
             "serial_links": {"rs485": link},
             "emulators": {"plant": {"rs485_link": {**link, "tx_overflow": 4}}, "vision": {"sci_link": link}},
             "loop_timing": {"ticks": 3, "jitter_ms_p50": 0.123456}}
    assert report._serial_links(bench) == {"controller rs485": link, "plant rs485": {**link, "tx_overflow": 4},
                                           "vision sci": link}
    md = tmp_path / "report.md"
    report._append_report(md, {"aborted": "stopped by Ctrl-C"}, bench, ["bench.png"])
    text = md.read_text()
    assert "**Aborted:** stopped by Ctrl-C" in text and "Note: a note." in text
    assert "| a | 1 |\n| b | 2 |" in text                        # sorted by name
    assert "| vision | frames_ok | 5 |" in text and "bad_crc" not in text
    assert "| plant rs485 | 10 | 4 |" in text and "| vision sci | 10 | 0 |" in text
    assert "| jitter_ms_p50 | 0.1235 |" in text and "| ticks | 3 |" in text and "![bench.png](bench.png)" in text
    bench["emulators"]["plant"]["rs485_link"]["tx_overflow"] = 0
    report._append_report(tmp_path / "clean.md", {"aborted": None}, bench, [])
    clean = (tmp_path / "clean.md").read_text()
    assert "Aborted" not in clean and "bytes dropped" not in clean


def test_bench_folder_of_a_run_with_no_recorded_step(tmp_path):
    """write_bench_folder on a hand-made harness of two ticks and no recorded step: metrics.json
    (wall time to the millisecond, lockstep realtime factor = bench time / wall time, the watchdog's
    steps before the first feedback, the can.log line count, under realtime an unknown foreign
    frame count as null) written without a temporary file left over; bench.csv's floats to 6
    significant digits; timing.png only for the realtime clock."""
    import json

    from lce_ctrl.bench.clock import LoopTiming
    from lce_ctrl.bench.report import write_bench_folder
    from lce_ctrl.bench.watchdog import WatchdogParams
    from lce_ctrl.config import load_scenario

    rows = [(0.0, 1, 0x60, 0, "", "", "", 0, 0, 0, 0.1234567), (0.02, 0, 0, 7, 1.5, 2.0, 3.25, 7, 1, 1, 0.5)]
    harness = SimpleNamespace(rec=SimpleNamespace(t=[], write_csv=lambda p: p.write_text("t\n")), dt=0.02, holds=1,
                              no_feedback_ticks=2, canlog=SimpleNamespace(lines=14), rows=rows,
                              watchdog=WatchdogParams(), injected=lambda: {}, bus_stats={"rx_frames": 7},
                              parser_stats=lambda: {"vision": {"frames_ok": 1}})
    timing = LoopTiming(0.02)
    timing.add(0.0, 0.0001, 0.001)
    timing.add(0.02, 0.0203, 0.021)
    sc = load_scenario("fig12")
    for clock in ("lockstep", "realtime"):
        out = tmp_path / clock
        out.mkdir()
        info = {"clock": clock, "link": "virtual", "channel": "vcan0", "core": "casadi64", "faults": "none",
                "config": "default", "loop_wall_s": 0.123456, "bench_time_s": 0.04, "processes": False}
        write_bench_folder(out, harness, sc, info, {}, timing, None)  # type: ignore[arg-type]
        m = json.loads((out / "metrics.json").read_text())
        assert m["wall_s"] == 0.123 and m["steps"] == 0 and m["hold_steps"] == 1
        assert m["bench"]["watchdog"]["steps_before_first_feedback"] == 2 and m["bench"]["can_log_lines"] == 14
        assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == []
        assert (out / "bench.csv").read_text().splitlines()[1].endswith(",0.123457")
        assert (out / "timing.png").exists() == (clock == "realtime")
        if clock == "lockstep":
            assert m["realtime_factor"] == 0.32 and "rx_foreign_frames" not in m["bench"]["bus_stats"]
        else:
            assert m["bench"]["bus_stats"] == {"rx_frames": 7, "rx_foreign_frames": None}


def test_timing_plot_of_ticks_all_as_late(tmp_path):
    """Two realtime ticks 0.1 ms late each: their lateness (start - k dT) differs by a rounding of
    1e-18 s, and the 60-bin histogram raised "Too many bins for data range" while the run folder
    was written (no timing.png, no report.md). Such a plot now has one bin."""
    from lce_ctrl.bench.clock import LoopTiming
    from lce_ctrl.bench.report import _plot_timing

    timing = LoopTiming(0.02)
    timing.add(0.0, 0.0001, 0.001)
    timing.add(0.02, 0.0201, 0.021)
    assert timing.late[0] != timing.late[1] and abs(timing.late[0] - timing.late[1]) < 1e-15
    _plot_timing(timing, tmp_path / "timing.png")
    assert (tmp_path / "timing.png").stat().st_size > 0
