"""``lce-bench compare EXPERIMENT``: run the methods, write comparison.json / comparison.md / plots."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from tqdm import tqdm

from ..config import load_controller, load_scenario
from ..config.controller import ControllerConfig
from ..law.tuning import PAPER_FIRST_STEP, first_step_tuning
from .experiments import EXPERIMENTS, Experiment, PAPER_FIG8_T
from .measure import MethodRun, run_method
from .plots import write_overlays

COLUMNS = [
    ("method", "method"), ("converged", "converged"), ("t_converge_s", "t_converge_s"),
    ("t_converge_position_s", "t position (s)"), ("t_converge_attitude_s", "t attitude (s)"),
    ("path_length_mm", "path (mm)"), ("min_clearance_mm", "min clearance (mm)"), ("collisions", "collisions"),
    ("max_joint_speed_rad_s", "peak speed (rad/s)"), ("peak_joint_accel_rad_s2", "peak accel (rad/s^2)"),
    ("peak_joint_jerk_rad_s3", "peak jerk (rad/s^3)"),
]


#: the files ``compare`` writes into its output folder (figure experiments, ``random``, ``random --scene``)
OUTPUT_GLOBS = ("comparison.json", "comparison.md", "errors.png", "paths.png", "joints.png", "suite.png", "failure-*.png",
                "failures-*.md", "failures-*/scene-*.png")
#: names an ``lce-bench run`` folder has too
SHARED_NAMES = ("errors.png", "joints.png")


def owns_shared_plots(out: Path) -> bool:
    """Whether errors.png / joints.png in ``out`` are a comparison's (not an ``lce-bench run``'s).

    A comparison's when its comparison.json / .md are there, unless a run's metrics.json is too: a run
    may share a random suite's folder (the suite draws neither plot), and compare NAME refuses a folder
    with a run's results, so beside metrics.json the plots are the run's."""
    was_compare = (out / "comparison.json").exists() or (out / "comparison.md").exists()
    return was_compare and not (out / "metrics.json").exists()


def clear_compare_files(out: Path) -> None:
    """Remove an earlier compare run's files from ``out`` (a reused ``--out``), so the folder holds only
    the new run's: a scene's ``failure-apf.png`` must not sit beside another scene's table. Other
    files are kept."""
    # errors.png and joints.png are also an ``lce-bench run`` folder's: only a compare folder loses them
    was_compare = owns_shared_plots(out)
    for pattern in OUTPUT_GLOBS:
        if pattern in SHARED_NAMES and not was_compare:
            continue
        for old in out.glob(pattern):
            old.unlink()
    for folder in out.glob("failures-*"):
        if folder.is_dir() and not any(folder.iterdir()):
            folder.rmdir()


def check_compare_replaceable(out: Path) -> None:
    """ConfigError unless every earlier compare file in ``out`` could be replaced (each renamed away and back).

    For ``compare random``, which replaces them only after its last scene: a file it cannot remove is
    found before the suite, not after it."""
    import os

    from ..config import ConfigError
    from ..interrupts import interrupts_held

    was_compare = owns_shared_plots(out)
    for pattern in OUTPUT_GLOBS:
        if pattern in SHARED_NAMES and not was_compare:
            continue
        for old in out.glob(pattern):
            if old.is_dir() and not old.is_symlink():
                raise ConfigError("(command line)", "--out", str(out),
                                  f"a folder whose earlier compare files can be replaced "
                                  f"({old.relative_to(out)}: a folder, not a file)")
            probe = old.with_name(f".{old.name}.replace-check")
            try:
                with interrupts_held():
                    os.rename(old, probe)
                    os.rename(probe, old)
            except OSError as exc:
                raise ConfigError("(command line)", "--out", str(out),
                                  f"a folder whose earlier compare files can be replaced "
                                  f"({old.relative_to(out)}: {exc.strerror or exc})") from None


def _cell(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "-"
        return f"{v:.0f}" if abs(v) >= 1000 else f"{v:.2f}"
    return str(v)


#: the columns a scenario whose object moves adds: "converged" (held to the end) hid a method that lost the
#: moving object and caught it again after the stop (fig12's APF: converged at 11.02 s, 5.84 mm off on the way)
MOVING_COLUMNS = [("max_tracking_error_while_moving_mm", "max error while the object moves (mm)"),
                  ("max_position_error_after_stop_mm", "max error from 3 s after its stop (mm)")]


def columns_for(rows: list[dict[str, Any]], columns: list[tuple[str, str]]) -> list[tuple[str, str]]:
    """``columns``, with :data:`MOVING_COLUMNS` where some row tracked a moving object."""
    if any(r.get(MOVING_COLUMNS[0][0]) is not None for r in rows):
        return [*columns, *MOVING_COLUMNS]
    return columns


def table(rows: list[dict[str, Any]], columns: list[tuple[str, str]] = COLUMNS) -> list[str]:
    columns = columns_for(rows, columns)
    lines = ["| " + " | ".join(h for _, h in columns) + " |", "|" + "---|" * len(columns)]
    for r in rows:
        lines.append("| " + " | ".join(_cell(r.get(k)) for k, _ in columns) + " |")
    return lines


def tuning_notes(cfg: ControllerConfig, exp: Experiment) -> dict[str, Any]:
    if exp.name != "fig8":
        return {}
    return {m.key: first_step_tuning(m.planner, cfg) for m in exp.methods if m.planner != "neuron_pid"}


def planner_first_steps(cfg: ControllerConfig, exp: Experiment) -> dict[str, list[float]]:
    """Each planner's own first output on the fig8 start (before the safety layer)."""
    if exp.name != "fig8":
        return {}
    from .firststep import planner_first_step

    return {m.key: planner_first_step(cfg, m.planner) for m in exp.methods}


def run_experiment(name: str, out: Path | None = None, config: str | None = None,
                   progress: bool = True) -> dict[str, Any]:
    if name not in EXPERIMENTS:
        raise KeyError(name)
    exp = EXPERIMENTS[name]
    cfg = load_controller(config)
    scenario = load_scenario(exp.scenario)
    runs: dict[str, MethodRun] = {}
    for m in tqdm(exp.methods, desc=f"compare {name}", unit="method", disable=not progress, leave=False):
        law = m.build(cfg)
        runs[m.key] = run_method(m.key, m.label, law, scenario)
        runs[m.key].row.update(method=m.label, key=m.key, modules=law.describe())
    order = list(runs)
    if name == "fig8":
        order.sort(key=lambda k: (runs[k].row["t_converge_position_s"] is None,
                                  runs[k].row["t_converge_position_s"] or 0.0))
    rows = [runs[k].row for k in order]
    claims = exp.claims(runs)
    doc: dict[str, Any] = {
        "experiment": name, "scenario": scenario.name, "scenario_source": scenario.source, "paper": exp.paper,
        "paper_reports": exp.reported, "config": cfg.source, "notes": exp.notes,
        "methods": [{"key": m.key, "label": m.label, "planner": m.planner, "ee": m.ee, "arm": m.arm} for m in exp.methods],
        "rows": rows, "claims": claims,
    }
    if name == "fig8":
        doc["paper_first_step"] = list(PAPER_FIRST_STEP)
        doc["tuning"] = tuning_notes(cfg, exp)
        doc["planner_first_step"] = planner_first_steps(cfg, exp)
        doc["paper_t_converge_s"] = PAPER_FIG8_T
    doc["markdown"] = markdown(doc)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        clear_compare_files(out)
        title = f"{name} ({exp.paper})"
        plots = write_overlays([runs[k] for k in order], out, title)
        doc["plots"] = plots
        md = doc["markdown"] + "\n" + "\n".join(f"![{p}]({p})" for p in plots) + "\n"
        (out / "comparison.md").write_text(md)
        (out / "comparison.json").write_text(json.dumps({k: v for k, v in doc.items() if k != "markdown"},
                                                        indent=2, default=_json) + "\n")
    doc["runs"] = runs
    return doc


def _json(v: Any) -> Any:
    if hasattr(v, "tolist"):
        return v.tolist()
    return str(v)


def markdown(doc: dict[str, Any]) -> str:
    name = doc["experiment"]
    lines = [f"# Comparison {name} ({doc['paper']})", "",
             f"Scenario `{doc['scenario']}` ({doc['scenario_source']}), config `{doc['config']}`.", "",
             f"Paper reports: {doc['paper_reports']}.", ""]
    if name == "fig8":
        lines += ["Rows in order of position convergence (the paper orders by the EE position).", ""]
    lines += table(doc["rows"]) + [""]
    if name == "fig8":
        lines += ["| method | paper t (s) | our t position (s) | planner first step | executed first step |",
                  "|---|---|---|---|---|"]
        for r in doc["rows"]:
            ps = doc["planner_first_step"].get(r["key"])
            ex = r["first_step_dx"]
            lines.append(f"| {r['method']} | {doc['paper_t_converge_s'].get(r['key'], '-')} | "
                         f"{_cell(r['t_converge_position_s'])} | "
                         f"({ps[0]:.4g}, {ps[1]:.4g}, {ps[2]:.4g}) | ({ex[0]:.4g}, {ex[1]:.4g}, {ex[2]:.4g}) |")
        lines += ["", "Tuning (first step = the paper's dX0 = (-20.8 mm, 6.34 mm, 0.03 rad)):", ""]
        for k, t in doc["tuning"].items():
            lines.append(f"- `{k}`: " + ", ".join(f"{a} = {_short(b)}" for a, b in t.items()))
        lines.append("")
    lines += ["## The paper's claims", "", "| claim | verdict | measured |", "|---|---|---|"]
    for c in doc["claims"]:
        lines.append(f"| {c['claim']} | **{c['verdict']}** | {c['evidence']} |")
    lines.append("")
    if doc["notes"]:
        lines += ["Notes:", ""] + [f"- {n}" for n in doc["notes"]] + [""]
    lines += ["Peak acceleration and jerk are from rest (the jump to the first commanded speed counts); "
              "`max_joint_accel_rad_s2` in comparison.json starts after the first step. Modules per method "
              "are in comparison.json (`modules`).", ""]
    return "\n".join(lines)


def _short(v: Any) -> str:
    if isinstance(v, (list, tuple)):
        return "(" + ", ".join(f"{x:.4g}" for x in v) + ")"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)
