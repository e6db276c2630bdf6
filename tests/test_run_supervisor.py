"""lce-bench run --supervisor: the suite's route supervisor on one scenario, its settings from the file."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from lce_ctrl.cli.bench import main
from lce_ctrl.config import load_scenario
from lce_ctrl.config.controller import default_controller_path


def _run(tmp_path: Path, name: str, *extra: str, plots: bool = False) -> tuple[dict, list[list[str]]]:
    out = tmp_path / name
    assert main(["run", "fig9", "--link", "direct", "--quiet", "--out", str(out), *extra]
                + ([] if plots else ["--no-plots"])) == 0
    with open(out / "states.csv") as fh:
        rows = list(csv.reader(fh))
    return json.loads((out / "metrics.json").read_text()), rows


def _config(tmp_path: Path, old: str, new: str) -> str:
    text = Path(default_controller_path()).read_text()
    assert old in text
    path = tmp_path / "mine.toml"
    path.write_text(text.replace(old, new))
    return str(path)


def test_where_the_law_is_safe_the_supervised_run_is_the_laws_own(tmp_path):
    plain, plain_rows = _run(tmp_path, "plain")
    watched, watched_rows = _run(tmp_path, "watched", "--supervisor")
    steps = round(load_scenario("fig9").duration_s / 0.02)
    assert watched["supervisor_decisions"] == len(range(0, steps - 1, 10))  # every 0.2 s, the shipped table
    assert watched["supervisor_searches"] == 0 and watched["supervisor_events"] == "none"
    assert watched_rows == plain_rows and "supervisor_decisions" not in plain


def test_the_files_supervisor_table_decides_when_and_what_is_unsafe(tmp_path):
    # every rollout within 1 m of an obstacle is unsafe: the first decision searches and follows a route
    unsafe = _config(tmp_path, "safe_mm = 5.0 ", "safe_mm = 1000.0 ")
    m, rows = _run(tmp_path, "routed", "--supervisor", "--config", unsafe, plots=True)
    assert (tmp_path / "routed" / "errors.png").stat().st_size > 0  # (the routed steps shaded)
    assert m["supervisor_searches"] >= 1 and m["supervisor_routes"] >= 1 and m["supervisor_routed_steps"] > 0
    assert m["supervisor_events"].startswith("0.00 s route") and m["supervisor_first_route_s"] == 0.0
    assert m["collisions"] == 0 and m["converged"]  # the route keeps its margin and ends holding the object
    rare = _config(tmp_path, "every_steps = 10 ", "every_steps = 35 ")
    m2, _ = _run(tmp_path, "rare", "--supervisor", "--config", rare)
    assert m2["supervisor_decisions"] == len(range(0, len(rows) - 2, 35))  # (states.csv: a header row)


def test_the_supervisor_is_refused_on_the_bench_links(tmp_path, capsys):
    assert main(["run", "fig9", "--link", "virtual", "--supervisor", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert "--supervisor" in err and "--link direct" in err and "'virtual'" in err
    assert not (tmp_path / "b").exists()
