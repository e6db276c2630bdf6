"""bench.png's data: the columns it plots are bench.csv's by name, and the hold spans it shades."""

import numpy as np
import pytest

from lce_ctrl.bench.harness import BENCH_COLUMNS
from lce_ctrl.bench.report import bench_series, hold_spans


def _row(**values) -> tuple:
    return tuple(values.get(name, 0) for name in BENCH_COLUMNS)


def test_series_are_bench_csv_columns_by_name():
    rows = [_row(t_s=0.0, hold=0, feedback_min_age_ms=1.0, feedback_max_age_ms=3.0, vision_age_ms=7.0,
                 can_frames=7),
            _row(t_s=0.02, hold=1, feedback_min_age_ms=20.0, feedback_max_age_ms=40.0, vision_age_ms="",
                 can_frames=0)]
    s = bench_series(rows)
    assert set(s) == set(BENCH_COLUMNS)
    assert s["feedback_min_age_ms"].tolist() == [1.0, 20.0]   # the newest joint's age
    assert s["feedback_max_age_ms"].tolist() == [3.0, 40.0]   # the oldest joint's age
    assert s["vision_age_ms"][0] == 7.0 and np.isnan(s["vision_age_ms"][1])  # not known yet: a gap
    assert s["can_frames"].tolist() == [7.0, 0.0] and s["hold"].tolist() == [0.0, 1.0]


@pytest.mark.parametrize("hold, spans", [
    ([0, 0, 0, 0], []),
    ([0, 1, 1, 0], [(0.02, 0.06)]),
    ([1, 0, 1, 1], [(0.0, 0.02), (0.04, 0.08)]),   # the last tick's hold lasts one tick
])
def test_hold_spans_join_consecutive_held_ticks(hold, spans):
    t = np.array([0.0, 0.02, 0.04, 0.06])
    got = hold_spans(t, np.array(hold))
    assert len(got) == len(spans)
    for (a, b), (c, d) in zip(got, spans):
        assert a == pytest.approx(c) and b == pytest.approx(d)


def test_a_run_of_one_held_tick_shades_one_period():
    got = hold_spans(np.array([0.0]), np.array([1]), 0.02)
    assert len(got) == 1 and got[0][0] == 0.0 and got[0][1] == pytest.approx(0.02)


@pytest.mark.parametrize("t, spacing, text", [(2.0, 2.0, "2.0 s"), (0.04, 0.02, "0.04 s"), (0.06, 0.02, "0.06 s"),
                                              (0.0, 0.0, "0.0 s"), (1.5, 0.1, "1.5 s")])
def test_path_snapshot_labels_keep_the_decimals_their_spacing_needs(t, spacing, text):
    """path.png labelled a 0.1 s run's snapshots 0.0, 0.0, 0.0, 0.1 s."""
    from lce_ctrl.sim.plots import time_label

    assert time_label(t, spacing) == text


def test_bench_title_names_the_shaded_holds_or_none():
    from lce_ctrl.bench.report import bench_title

    assert bench_title("fig8", 0) == "fig8: watchdogs (no hold step)"
    assert bench_title("fig8", 1) == "fig8: watchdogs (1 hold step, shaded)"
    assert bench_title("fig8", 3) == "fig8: watchdogs (3 hold steps, shaded)"
    # the steps before the drives first report are held too: named apart, so that the
    # count matches metrics.json's hold_steps
    assert bench_title("fig9", 17, 1) == "fig9: watchdogs (17 hold steps + 1 before the first feedback, shaded)"
    assert bench_title("fig9", 0, 2) == "fig9: watchdogs (2 before the first feedback, shaded)"


def test_the_last_hold_lasts_the_median_tick():
    """Ticks 0, 20, 40, 100 ms (a late tick): the last tick's hold lasts the median tick (20 ms),
    not the mean (33.3 ms)."""
    got = hold_spans(np.array([0.0, 0.02, 0.04, 0.1]), np.array([0, 0, 0, 1]))
    assert len(got) == 1 and got[0][0] == 0.1 and got[0][1] == pytest.approx(0.12)
