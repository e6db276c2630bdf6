"""``lce-bench compare all``: every comparison and the randomized suite, and the results page.

    lce-bench compare all --out runs/compare --results docs/results.md

The page puts our tables next to the paper's reported numbers (SPEC section
4), lists each claim with the verdict the measurements give, and says why
we agree or not. Verdicts are computed, so the page follows the law as it
changes; the "why" notes name the mechanism behind each verdict.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

from .experiments import EXPERIMENTS
from .failures import tally_text
from .run import _cell, run_experiment, table

#: how the claim of issue 6's own bar is named (experiments.zero_collisions): counted apart from the paper's
ISSUE_BAR = "(issue 6's bar)"

SHORT = [("method", "method"), ("converged", "conv."), ("t_converge_position_s", "t pos (s)"),
         ("t_converge_attitude_s", "t att (s)"), ("path_length_mm", "path (mm)"),
         ("min_clearance_mm", "min clear. (mm)"), ("collisions", "coll. steps"),
         ("peak_joint_accel_rad_s2", "peak acc. (rad/s^2)"), ("max_joint_accel_rad_s2", "acc. after start"),
         ("peak_joint_jerk_rad_s3", "peak jerk")]

WHY: dict[str, list[str]] = {
    "fig8": [
        "All our times are shorter than the paper's (ideal plant: each commanded angle is reached in the step; "
        "no bus or servo lag). Far from the object every baseline runs at the 0.7 m/s EE limit, because the "
        "paper's common first step (21.7 mm per step = 1.09 m/s) is above that limit, so the baselines' order "
        "is decided near the object by each law's gain there: clamping takes the whole remaining error once "
        "it is below D, our sliding mode has a stiff boundary layer (0.28 per step), the critically damped "
        "virtual controller follows, fixed proportion keeps 0.06 per step, and the textbook PID (no "
        "anti-windup) overshoots on its integral and is slowest. The paper defines none of the baselines, so "
        "this order is a property of our definitions (lce_ctrl/law/planners/*.py) as much as of the methods.",
        "The proposed planner is slower than the fast baselines but faster than fixed proportion and PID, as "
        "in the paper, and starts gently (a first step below 0.01 mm: the last claim below) which is why its acceleration from rest "
        "is the lowest; after the start its learning ramps the gain up, so its peak acceleration during the "
        "motion is higher than the smooth linear laws' (the paper: 'the slope increases gradually').",
        "Attitude: with the attitude row weighted by 100 mm/rad in the DLS, every planner's attitude "
        "converges well within 14 s; the paper's baselines apparently had a weak attitude loop.",
    ],
    "fig9": [
        "Under our FK the paper's obstacle (325, 237) lies about 72 mm (52 mm from its surface) off the straight EE path, on the base side: "
        "the EE itself never comes near it (f(d) = 1), but the arm between base and EE would have to wrap "
        "it (the wrapped arm is longer than the arm). LCE's arm-aware routing (ee_lce.py: the obstacle's "
        "'shadow') takes the EE around the obstacle's base side and reaches the object; APF and LRCM lack "
        "it and are stopped by the clearance limit (no collision, object not reached). The turn, path and "
        "attitude claims are about EE methods on an obstacle on the EE path: fig9_onpath tests those.",
    ],
    "fig9_onpath": [
        "The obstacle sits on the EE path the law takes without obstacles, so the EE avoiders act. LCE's EE "
        "turns around it at about the critical distance d0 and converges first; APF gets past late, and LRCM "
        "presses the arm against it and is stopped by the clearance limit (no collision, object not reached).",
    ],
    "fig10": [
        "The cosine-curve parameters are matched to LCE's (the [d_min, d_max] band is where theta(d) goes "
        "from 0.02 to 0.98, the push is LCE's at its approach floor). The EE motion comes out the same (same "
        "convergence times, paths and clearances within a few per cent), but the joint angles do not: the "
        "cosine gain depends on the distance alone, while LCE's push scales with the critical point's "
        "approach speed (eq 31-33), so the two null-space motions differ, and a redundant arm turns that "
        "into different joint angles for the same EE path. Hence the verdict on the paper's 'nearly the same "
        "arm motion' (our bar: joint-angle RMS below 5 deg).",
    ],
    "fig11": [
        "LRCM here keeps the LCE arm module (only the EE method differs), so obstacle 4 (an arm obstacle) is "
        "handled by the same code in both; the EE method decides obstacle 1. LCE's EE passes obstacle 1 below "
        "and goes between obstacles 2 and 4; the arm slides along obstacle 4 at the clearance limit's 5 mm "
        "margin (its null-space pass) and reaches the object. LRCM's EE passes obstacle 1 on the other side "
        "and the arm stalls there (no collision).",
    ],
    "fig12": [
        "Our obstacle trajectories are ours (the paper gives none; scenario fig12.toml); the claim is "
        "checked on them.",
    ],
}



#: What the randomized suite taught us (measured on these 200 scenes; static text: update it
#: when the law changes). Success rates in percent, LCE / APF / no avoidance.
RANDOM_NOTES = [
    "What moved the success rate (same 200 scenes unless noted; LCE / APF / no avoidance):",
    "",
    "| change | LCE | APF | none |",
    "|---|---|---|---|",
    "| before (old scene rules) | 65.0 | 68.5 | 69.5 |",
    "| scenes: the goal must be holdable (9 of 200 scenes redrawn); clearance evade no longer "
    "scaled down by the joint speed limit, and not relying on joints at a limit | 71.5 | 74.0 | 73.0 |",
    "| clearance margin and guard grow by 0.1 s of the obstacle's speed; LCE EE unwinds an "
    "obstacle the arm has wrapped | 77.5 | 76.5 | 74.5 |",
    "| evade order from the EE's link toward the base | 80.5 | - | 74.0 |",
    "| null-space joint-limit margin (20 deg band) | 83.0 | 75.5 | 76.5 |",
    "| constraints checked after the position clamp (collisions become stalls) | 82.5 | 75.0 | 76.5 |",
    "| eq (24)'s attitude blend taken on the circle (no jump when one of the two errors crosses +-pi; "
    "4 scenes change, 53 now collides) | 82.0 | 75.0 | 76.5 |",
    "| the clearance evade in three passes (cyclic projections: a proximal link's correction no "
    "longer swings a distal link back in; collisions 14.0 -> 10.5 %, most become stalls) "
    "| 83.0 | 77.5 | 78.0 |",
    "| the evade counts on the clamped motion only (a joint driven past its limit by the avoidance "
    "part no longer stands in for the correction; scene 192 no longer collides) | 83.5 | 77.5 | 78.0 |",
    "| a fourth evade pass, paid for by a cheaper sqrt, floor and evade test (same bits for the first "
    "two; scene 182 no longer collides) | 84.0 | 77.0 | 78.5 |",
    "",
]
#: the suite RANDOM_NOTES were measured on (seeds, base seed)
NOTES_SUITE = (200, 0)
#: the command that writes docs/results.md
DEFAULT_COMMAND = "lce-bench compare all --out runs/compare --results docs/results.md"

#: Why the remaining failures are hard for this law (static: the counts come from the run).
FAILURE_WHY = ("These are the limits of a reactive, one-step law against obstacles that reverse instantly "
               "at 0.4 m/s: measured, doubling every joint's speed limit does not raise the rate (81.0%), "
               "so the arm is not too slow, it moves the wrong way or is pinned between two constraints. What "
               "they need is a timed, global decision (which posture to hold the object in, and when to go): with "
               "the obstacles' true future `tools/feasibility_probe.py` finds a collision-free trajectory for 30 of "
               "the 32 scenes LCE fails (198 of the 200), and `lce_route` above makes that decision from the "
               "obstacles' learned motion (`docs/arm-avoidance.md`).")


def route_note(rnd: dict[str, Any]) -> str:
    """What the route supervisor adds to the law, from the run: its rate, where it took over, what it
    fixed and broke against the law alone."""
    s = rnd["summary"]["lce_route"]
    rows = [sc["methods"] for sc in rnd["scenes"]]
    routed = sum(bool(m["lce_route"].get("routed")) for m in rows)
    fixed = [sc["index"] for sc in rnd["scenes"] if "lce" in sc["methods"]
             and sc["methods"]["lce_route"]["success"] and not sc["methods"]["lce"]["success"]]
    broken = [sc["index"] for sc in rnd["scenes"] if "lce" in sc["methods"]
              and sc["methods"]["lce"]["success"] and not sc["methods"]["lce_route"]["success"]]
    left = [sc["index"] for sc in rnd["scenes"] if not sc["methods"]["lce_route"]["success"]]
    return (f"LCE + route planner (`lce_route`: the same law with the vision-host supervisor of "
            f"lce_ctrl/plan/supervisor.py, which rolls the law forward on learned obstacle motion every 0.2 s and "
            f"hands the arm to a timed joint-space route where that future is unsafe or the law stalls) succeeds in "
            f"{100 * s['success_rate']:.1f}% (collisions {100 * s['collision_rate']:.1f}%). It took over in "
            f"{routed} of the {len(rows)} scenes; against the law alone it fixes {len(fixed)} "
            f"({', '.join(map(str, fixed)) or 'none'}) and breaks {len(broken)} ({', '.join(map(str, broken)) or 'none'}). "
            f"It still fails {', '.join(map(str, left)) or 'none'}. The supervisor is not in the generated firmware: "
            f"it is a vision-host layer that sends joint positions in place of the law's command "
            f"(docs/arm-avoidance.md).")


def failure_notes(rnd: dict[str, Any]) -> list[str]:
    """Where LCE still fails, from the run's own failure classification."""
    f = rnd.get("failures", {}).get("lce")
    if not f:
        return []
    t = f["tally"]
    everyone = sum(1 for s in rnd["scenes"] if not any(m["success"] for m in s["methods"].values()))
    return [f"Where LCE still fails ({t['failed']} of {rnd['seeds']}, classified by "
            f"lce_ctrl/compare/failures.py; one picture per scene in `random/failures-lce/`, the list in "
            f"`random/failures-lce.md`): {tally_text(t)}. "
            f"Across those categories (a scene counts in one category, by priority), {t['hooked']} of the "
            f"collisions have the obstacle inside the loop of arm and base-EE chord (the arm is hooked around "
            f"it) and {t['early']} come in the first second. {everyone} "
            f"{'scene fails' if everyone == 1 else 'scenes fail'} for every method run ({', '.join(rnd['summary'])}), so the best of them per scene would reach "
            f"{100 * (1 - everyone / rnd['seeds']):.1f}%. " + FAILURE_WHY, ""]


def run_all(out: Path, config: str | None = None, seeds: int = 200, seed: int = 0, workers: int | None = None,
            progress: bool = True, command: str = DEFAULT_COMMAND) -> str:
    from ..cli.outdir import staged_out
    from .run import clear_compare_files

    t0 = time.perf_counter()
    docs = {}
    for name in EXPERIMENTS:
        # written aside and moved in, as `compare NAME` does: Ctrl-C while an experiment wrote its plots left
        # its folder with the earlier run's files cleared and half of the new ones, unmarked
        with staged_out(out / name, clear_compare_files) as stage:
            docs[name] = run_experiment(name, stage, config=config, progress=progress)
    # aside too, as `compare random` does: run_random into OUT/random cleared an earlier suite's tables and
    # pictures before its first scene (Ctrl-C then, or a scene that raised, left none of them)
    from ..cli.outdir import prepare_out
    from .cli import run_random_staged

    rnd, kept = run_random_staged(prepare_out(out / "random"), seeds=seeds, seed=seed, config=config, workers=workers,
                               progress=progress, explain=("lce",))
    if rnd["aborted"]:  # its finished scenes are written; a results page of part of the suite is not
        where = (f"no scene finished: the earlier suite in {out / 'random'} is left as it was" if kept else
                 f"the finished scenes are in {out / 'random'}")
        print(f"compare all: random {rnd['aborted']}; {where}, no results page", file=sys.stderr)
        raise KeyboardInterrupt
    return page(docs, rnd, out, time.perf_counter() - t0, command, config)


def page(docs: dict[str, dict[str, Any]], rnd: dict[str, Any], out: Path, wall: float,
         command: str = DEFAULT_COMMAND, config: str | None = None) -> str:
    """The results page; ``command`` is the command line that made it (named in its header), ``config``
    its controller file (None: the shipped one, on which the static notes were measured)."""
    lines = ["# Results: the paper's comparisons, reproduced", "",
             f"Generated by `{command}` "
             f"({wall:.0f} s; run folders with plots in `{out}/`). Do not edit by hand.", "",
             "Every method runs behind the same safety layer as the paper's law (law/registry.py) on the "
             "ideal plant (casadi64 core). Baseline definitions: lce_ctrl/law/planners/ and "
             "lce_ctrl/law/avoiders/ (equations in each docstring). Convergence: |e_pos| < 4 mm and "
             "|e_att| < 0.02 rad held to the end of the run. Peak acceleration / jerk count the start from "
             "rest; 'acc. after start' is metrics.json's max_joint_accel_rad_s2.", ""]
    agree = disagree = untestable = 0
    bar_met = bar_missed = 0  # issue 6's zero-collision bar: ours, not a claim of the paper (counted apart)
    for name, doc in docs.items():
        lines += [f"## {name} ({doc['paper']})", "", f"Paper reports: {doc['paper_reports']}.", ""]
        if name == "fig8":
            lines += ["| method | paper t (s) | our t position (s) | our t attitude (s) |", "|---|---|---|---|"]
            for r in doc["rows"]:
                lines.append(f"| {r['method']} | {doc['paper_t_converge_s'].get(r['key'], '-')} | "
                             f"{_cell(r['t_converge_position_s'])} | {_cell(r['t_converge_attitude_s'])} |")
            lines.append("")
        lines += table(doc["rows"], SHORT) + ["", "| paper's claim | verdict | measured |", "|---|---|---|"]
        for c in doc["claims"]:
            lines.append(f"| {c['claim']} | **{c['verdict']}** | {c['evidence']} |")
            if ISSUE_BAR in c["claim"]:
                bar_met += c["verdict"] == "confirms"
                bar_missed += c["verdict"] != "confirms"
                continue
            agree += c["verdict"] == "confirms"
            disagree += c["verdict"] == "contradicts"
            untestable += c["verdict"] == "not testable"
        lines.append("")
        why = WHY.get(name) or WHY.get(name.split("_")[0], [])
        if why:
            lines += ["Why:", ""] + [f"- {w}" for w in why] + [""]
        if doc["notes"]:
            lines += [f"- Note: {n}" for n in doc["notes"]] + [""]
    lines += [f"## Randomized suite ({rnd['seeds']} scenes, seed {rnd['seed']})", "",
              "Not in the paper. Scenes as in lce_ctrl/compare/random_suite.py: random start, a moving object "
              "that stops by 6 s, 1-4 obstacles at up to 0.4 m/s, the first patrolling across the straight "
              "way to the object where it can be placed there (the count is given with the table).", ""]
    lines += rnd["markdown"].splitlines()[2:] + [""]
    lines += [f"At a glance: `{out}/random/suite.png` (each method's successes, stalls and collisions, the "
              "distributions of minimum clearance and convergence time, and the scenes where some method "
              "fails).", ""]
    s = rnd["summary"]
    if "lce" in s and "apf" in s:
        lines += [f"LCE succeeds in {100 * s['lce']['success_rate']:.1f}% of the scenes, APF in "
                  f"{100 * s['apf']['success_rate']:.1f}% (issue 6 asks for LCE >= 90% and above APF); "
                  f"no avoidance: {100 * s['none']['success_rate']:.1f}%." if "none" in s else "", ""]
    if "lce_route" in s:
        lines += [route_note(rnd), ""]
    if (rnd["seeds"], rnd["seed"]) == NOTES_SUITE and config is None:  # measured there only
        lines += RANDOM_NOTES
    lines += failure_notes(rnd)
    lines += ["## Summary", "", f"{agree} of the paper's claims confirmed, {disagree} contradicted"
              + (f", {untestable} not testable (a method the claim compares never reached the object)"
                 if untestable else "")
              + f"; apart from those, issue 6's zero-collision bar for LCE is met in {bar_met} of the "
              f"{bar_met + bar_missed} experiments that have obstacles.", ""]
    return "\n".join(lines) + "\n"
