"""Emulator processes on the wall clock: how late they put their data out, and the priority they ask for."""

from __future__ import annotations

import pytest

from lce_ctrl.bench.lateness import LATE_FEEDBACK_GRACE_S, SendLateness, late_emulators


def test_an_item_is_missed_only_when_it_comes_after_its_tick_and_the_grace():
    lat = SendLateness(0.02, grace_s=0.005)
    lat.add(0.0185, 0.0190)   # drive frame due 1.5 ms before the tick at 0.02, 0.5 ms late: in time
    lat.add(0.0197, 0.0240)   # after the tick, inside the 5 ms the controller waits: taken
    lat.add(0.0185, 0.0260)   # 1 ms past the wait: that tick used the sample before
    lat.add(0.0285, 0.0290)   # a frame the fault profile delayed past its tick: due for the next one (0.04)
    s = lat.stats()
    assert s["items"] == 4 and s["missed_tick"] == 1 and s["grace_ms"] == 5.0
    assert s["late_ms_max"] == pytest.approx(7.5) and s["late_ms_p50"] == pytest.approx((0.5 + 4.3) / 2)


def test_an_item_sent_early_counts_as_on_time_and_no_grace_means_the_tick_itself():
    lat = SendLateness(0.02)
    lat.add(0.038, 0.0375)    # (the wall clock read before the event time: 0 late)
    lat.add(0.038, 0.0401)    # the camera's packet after its tick: nothing waits for it
    s = lat.stats()
    assert s["missed_tick"] == 1 and s["late_ms_p50"] == pytest.approx(1.05) and s["late_ms_max"] == pytest.approx(2.1)
    assert SendLateness(0.02).stats() == {"items": 0, "missed_tick": 0, "grace_ms": 0.0, "late_ms_p50": None,
                                          "late_ms_p99": None, "late_ms_max": None}


def test_a_run_warns_only_past_one_percent_of_missed_items():
    def emu(missed: int, items: int = 700, grace: float = 5.0) -> dict:
        return {"send_lateness": {"items": items, "missed_tick": missed, "grace_ms": grace, "late_ms_max": 17.04},
                "scheduler": "SCHED_OTHER"}

    assert late_emulators({"plant": emu(7), "vision": {"vision": {}}}) == []  # 1 %: within
    (line,) = late_emulators({"plant": emu(8)})
    assert line == ("the plant emulator sent 8 of 700 feedback frames after their tick and the controller's 5 ms "
                    "wait (up to 17.0 ms late; its scheduler SCHED_OTHER): those ticks used the data of the period "
                    "before")
    (line,) = late_emulators({"vision": emu(56, 100, 0.0)})
    assert line.startswith("the vision emulator sent 56 of 100 vision packets after their tick (up to")
    assert late_emulators({"plant": emu(0, 0)}) == []  # a run with nothing sent


@pytest.mark.parametrize("no_priority", [False, True])
def test_realtime_emulator_processes_count_their_lateness_and_share_the_loops_policy(tmp_path, monkeypatch,
                                                                                     no_priority):
    """The plant's frames went out 4-17 ms late at normal priority while the loop ran at SCHED_FIFO
    (fig8: every tick on one-period-old feedback, 2.1 s to converge instead of 1.3 s): the emulator
    processes now ask for the loop's policy (one priority above it), and report how late they were."""
    from lce_ctrl.bench.faults import load_profile
    from lce_ctrl.bench.run import BenchOptions, run_bench
    from lce_ctrl.transports.can_bus import resolve_link

    if no_priority:
        monkeypatch.setenv("LCE_NO_REALTIME_PRIORITY", "1")
    else:
        monkeypatch.delenv("LCE_NO_REALTIME_PRIORITY", raising=False)
    m = run_bench(BenchOptions("fig8", resolve_link("udp", env={}), "realtime", load_profile(None), out=tmp_path,
                               core="casadi64", duration_s=0.4, plots=False))
    assert m["aborted"] is None
    b = m["bench"]
    assert b["scheduler"] in (("SCHED_OTHER",) if no_priority else ("SCHED_FIFO", "SCHED_OTHER"))
    plant, vision = b["emulators"]["plant"], b["emulators"]["vision"]
    for emu in (plant, vision):
        assert emu["scheduler"] == b["scheduler"]  # what the loop got, the emulators got (or neither)
    pl, vl = plant["send_lateness"], vision["send_lateness"]
    assert pl["items"] == plant["plant"]["frames_sent"] == 7 * plant["plant"]["samples"] > 0
    assert vl["items"] == vision["vision"]["packets_sent"] > 0
    assert pl["grace_ms"] == 1e3 * LATE_FEEDBACK_GRACE_S and vl["grace_ms"] == 0.0
    for lat in (pl, vl):
        assert 0 <= lat["missed_tick"] <= lat["items"] and 0 <= lat["late_ms_p50"] <= lat["late_ms_max"]


def test_lockstep_and_in_process_emulators_do_not_count_lateness(tmp_path):
    from lce_ctrl.bench.faults import load_profile
    from lce_ctrl.bench.run import BenchOptions, run_bench
    from lce_ctrl.transports.can_bus import resolve_link

    m = run_bench(BenchOptions("fig8", resolve_link("udp", env={}), "lockstep", load_profile(None), out=tmp_path,
                               core="casadi64", duration_s=0.2, plots=False))
    assert m["aborted"] is None
    assert all("send_lateness" not in e for e in m["bench"]["emulators"].values())
