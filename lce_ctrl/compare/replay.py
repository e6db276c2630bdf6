"""``lce-bench compare random --scene I``: one scene of the randomized suite, every method, in detail.

The suite's table says *that* a method failed scene I; this says *how*: the same comparison
table as the figure experiments (convergence, path, clearance, collisions, peak joint
speed / acceleration / jerk), the overlay plots (errors vs time, EE paths with obstacles, joint
trajectories) and, for each method that failed, the failure record and its picture
(``failures.classify`` / ``failures.plot_case``). The scene is ``random_scene(seed, I, ...)``,
so it is the very scene the suite ran.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from tqdm import tqdm

from ..config import load_controller
from . import failures
from .measure import MethodRun, run_method
from .methods import ALL
from .plots import write_overlays
from .random_suite import DEFAULT_METHODS, random_scene
from .run import clear_compare_files, table


def replay_scene(index: int, seed: int = 0, out: Path | None = None, config: str | None = None,
                 methods: tuple[str, ...] = DEFAULT_METHODS, progress: bool = True) -> dict[str, Any]:
    """Run scene ``index`` of base seed ``seed`` with ``methods``; write the report to ``out``."""
    if index < 0:
        raise ValueError(f"--scene {index}: a scene index is 0 or more")
    cfg = load_controller(config)
    scene = random_scene(seed, index, cfg.link_lengths_mm, cfg.joint_min_rad, cfg.joint_max_rad)
    runs: dict[str, MethodRun] = {}
    cases: dict[str, dict[str, Any]] = {}
    for key in tqdm(methods, desc=f"scene {index}", unit="method", disable=not progress, leave=False):
        m = ALL[key]
        law = m.build(cfg)
        run = run_method(key, m.label, law, scene, rng_key=(seed, index))
        run.row.update(method=m.label, key=key, modules=law.describe())
        ok = bool(run.row["converged"]) and int(run.row["collisions"]) == 0
        run.row["success"] = ok
        runs[key] = run
        if not ok:
            cases[key] = failures.classify(run.result.recorder, scene)
    doc: dict[str, Any] = {"experiment": "random-scene", "seed": seed, "index": index, "scenario": scene.name,
                           "description": scene.description, "config": cfg.source,
                           "rows": [r.row for r in runs.values()], "failures": cases}
    lines = [f"# Randomized suite, scene {index} (seed {seed})", "", f"{scene.description}; "
             f"{len(scene.obstacles)} obstacle(s); `random_scene({seed}, {index}, ...)` in "
             "lce_ctrl/compare/random_suite.py.", ""]
    lines += table(doc["rows"]) + [""]
    for key, case in cases.items():
        lines.append(f"- {ALL[key].label} fails: {case['kind']}, {case['category']} at t = {case['t_s']:.2f} s: "
                     f"{failures.describe(case)}")
    if not cases:
        lines.append("- Every method succeeds.")
    lines.append("")
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        clear_compare_files(out)
        plots = write_overlays(list(runs.values()), out, f"random scene {index} (seed {seed})")
        for key, case in cases.items():
            name = f"failure-{key}.png"
            failures.plot_case(runs[key].result.recorder, scene, case, out / name,
                               failures.picture_title(ALL[key].label, index, seed, case))
            plots.append(name)
        doc["plots"] = plots
        lines += [f"![{p}]({p})" for p in plots] + [""]
        (out / "comparison.json").write_text(json.dumps(doc, indent=1, default=str) + "\n")
        (out / "comparison.md").write_text("\n".join(lines))
    doc["markdown"] = "\n".join(lines)
    doc["runs"] = runs
    return doc
