"""lce-bench sweep: --set parsing, the variants' product and checks, and a sweep's folder."""

from __future__ import annotations

import json

import pytest

from lce_ctrl.cli.bench import main
from lce_ctrl.compare import random_suite
from lce_ctrl.compare.sweep import MAX_VARIANTS, Axis, assignments, build_variants, parse_set
from lce_ctrl.config import ConfigError, load_controller


@pytest.mark.parametrize("text,key,values", [
    ("control.dls_lambda_mm2=100,400", "control.dls_lambda_mm2", (100, 400)),
    ("control.dls_lambda_mm2 = 1e2 , 400.0", "control.dls_lambda_mm2", (100.0, 400.0)),
    ("arm_avoid.gains=[38, 74, 38, 38],[10, 10, 10, 10]", "arm_avoid.gains", ([38, 74, 38, 38], [10, 10, 10, 10])),
    ("control.feedforward=true,false", "control.feedforward", (True, False)),
    ('robot.name="a,b","c"', "robot.name", ("a,b", "c")),
    ("supervisor.max_iters=50", "supervisor.max_iters", (50,)),
])
def test_a_set_is_a_key_and_its_toml_values(text, key, values):
    axis = parse_set(text)
    assert axis.key == key and axis.values == values


@pytest.mark.parametrize("text,needle", [
    ("control.dls_lambda_mm2", "TABLE.KEY=V1,V2"),
    ("contrl.dls_lambda_mm2=1", "did you mean 'control'"),
    ("control.dls_lamda_mm2=1", "did you mean 'dls_lambda_mm2'"),
    ("control=1", "a key of [control]"),
    ("control.dls_lambda_mm2=abc", "'abc' is not one"),
    ("control.dls_lambda_mm2=1,,2", "'' is not one"),
    ("control.dls_lambda_mm2=100,100.0", "given twice"),
    ("arm_avoid.gains=[38, 74, 38, 38],[38.0, 74, 38, 38.0]", "given twice"),  # 1 and 1.0 in a list too
    ("control.dls_lambda_mm2=1 # a note", "'1 # a note' is not one"),  # TOML read it as 1
])
def test_a_bad_set_is_one_error_naming_the_option(text, needle):
    with pytest.raises(ConfigError) as err:
        parse_set(text)
    assert err.value.key == "--set" and needle in str(err.value), str(err.value)


def test_the_variants_are_every_combination_first_axis_slowest():
    got = assignments([Axis("control.dls_lambda_mm2", (100, 400)), Axis("clearance.margin_mm", (5, 8, 10))])
    assert [tuple(a.values()) for a in got] == [(100, 5), (100, 8), (100, 10), (400, 5), (400, 8), (400, 10)]
    with pytest.raises(ConfigError, match="each key in one --set"):
        assignments([Axis("clearance.margin_mm", (5,)), Axis("clearance.margin_mm", (8,))])
    with pytest.raises(ConfigError, match=f"at most {MAX_VARIANTS} variants"):
        assignments([Axis("control.dls_lambda_mm2", tuple(range(1, 10))), Axis("clearance.margin_mm", tuple(range(8)))])


def test_a_bad_value_of_the_last_variant_is_found_before_anything_runs():
    axes = [Axis("clearance.margin_mm", (5.0, 8.0)), Axis("clearance.guard_mm", (25.0, 6.0))]  # 8 mm > 6 mm guard
    with pytest.raises(ConfigError) as err:
        build_variants(None, assignments(axes))
    msg = str(err.value)
    assert "clearance.guard_mm" in msg and "guard_mm > margin_mm" in msg and "--set" in msg, msg
    _, cfgs = build_variants(None, assignments([Axis("control.dls_lambda_mm2", (100.0, 400.0))]))
    assert [c.dls_lambda_mm2 for c in cfgs] == [100.0, 400.0]


def test_a_slot_count_swept_against_the_files_gains_says_what_to_do(tmp_path):
    """control.max_obstacles=4,5 on a file that lists 4 gains: the error named the gains only."""
    with pytest.raises(ConfigError) as err:
        build_variants(None, assignments([Axis("control.max_obstacles", (4, 5))]))
    msg = str(err.value)
    assert msg.startswith("(--set control.max_obstacles=5): key 'arm_avoid.gains': found '4 values'; expected 5 values")
    assert "leave arm_avoid.gains out of a copy of the file" in msg, msg
    # ... which works: each count takes the default gains per slot
    from lce_ctrl.config.controller import default_controller_path

    lines = open(default_controller_path()).read().splitlines()
    mine = tmp_path / "mine.toml"
    mine.write_text("\n".join(ln for ln in lines if not ln.startswith("gains ")) + "\n")
    _, cfgs = build_variants(str(mine), assignments([Axis("control.max_obstacles", (4, 5))]))
    assert [len(c.arm_gains) for c in cfgs] == [4, 5]


def test_a_sweep_writes_one_table_and_each_variants_file_and_suite(tmp_path, capsys):
    out = tmp_path / "sw"
    code = main(["sweep", "--set", "clearance.margin_mm=5,8", "--seeds", "2", "--workers", "1", "--quiet",
                 "--out", str(out)])
    assert code == 0
    doc = json.loads((out / "sweep.json").read_text())
    assert [r["values"] for r in doc["variants"]] == [{"clearance.margin_mm": 5}, {"clearance.margin_mm": 8}]
    assert [r["is_base"] for r in doc["variants"]] == [True, False] and doc["aborted"] is None
    base, moved = load_controller(out / "variant-00.toml"), load_controller(out / "variant-01.toml")
    assert base.digest() == load_controller().digest()  # the base variant is the shipped controller
    assert moved.clearance_margin_mm == 8.0 and moved.digest() != base.digest()
    for r in doc["variants"]:  # each variant's own suite, on the same two scenes
        suite = json.loads((out / r["name"] / "comparison.json").read_text())
        assert [s["index"] for s in suite["scenes"]] == [0, 1] and suite["summary"] == r["summary"]
    md = (out / "sweep.md").read_text()
    assert "| variant-00 (base) | 5 |" in md and "| variant-01 | 8 |" in md and (out / "sweep.png").stat().st_size > 0
    printed = capsys.readouterr().out
    assert "variant-01 clearance.margin_mm=8: lce success" in printed and "2 variants x 2 scenes" in printed


def test_a_folder_with_files_in_it_is_refused_before_anything_runs(tmp_path, capsys):
    (tmp_path / "mine.txt").write_text("keep")
    assert main(["sweep", "--set", "clearance.margin_mm=5,8", "--seeds", "2", "--out", str(tmp_path)]) == 2
    assert "a new or empty folder" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.txt"]


def test_a_supervisor_sweep_without_lce_route_is_refused(tmp_path, capsys):
    """Only lce_route reads [supervisor]: with --methods lce every variant ran the same suite, unsaid."""
    out = tmp_path / "sw"
    assert main(["sweep", "--set", "supervisor.safe_mm=4,6", "--seeds", "2", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "'--methods'" in err and "lce_route" in err, err
    assert not out.exists()


def test_a_stopped_sweep_keeps_the_variants_it_finished(tmp_path, monkeypatch, capsys):
    real, calls = random_suite.run_random, []

    def stopped_in_the_second(*args, **kw):
        calls.append(kw["config"])
        doc = real(*args, **kw)
        if len(calls) == 2:  # as run_random reports a Ctrl-C: the finished scenes, and why it stopped
            doc["aborted"] = "interrupted after 2 of 2 scenes"
        return doc

    monkeypatch.setattr(random_suite, "run_random", stopped_in_the_second)
    out = tmp_path / "sw"
    code = main(["sweep", "--set", "clearance.margin_mm=5,8,10", "--seeds", "2", "--workers", "1", "--quiet",
                 "--out", str(out)])
    assert code == 130 and len(calls) == 2  # the third variant never started
    doc = json.loads((out / "sweep.json").read_text())
    assert len(doc["variants"]) == 2 and doc["aborted"].startswith("variant 2 of 3")
    assert "**Incomplete" in (out / "sweep.md").read_text() and "(incomplete)" in (out / "sweep.md").read_text()
    assert "the finished variants are in" in capsys.readouterr().err
