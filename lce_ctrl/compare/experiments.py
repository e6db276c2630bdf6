"""The paper's comparisons (section IV, SPEC section 4): scenario, methods, reported numbers, claims.

Each claim is checked against the measured rows and gets a verdict,
``confirms`` or ``contradicts``, with the numbers behind it; ``not testable``
when the run cannot decide it (a path-length comparison with a method that
never reached the object: its path stops short, so it is not a path to the object).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

from .measure import MethodRun, joint_rms_difference_deg
from .methods import APF, COSINE, LCE, LRCM, PLANNER_METHODS, Method
from ..sim.metrics import format_seconds

Runs = dict[str, MethodRun]
Claim = dict[str, str]

#: Paper fig8 position convergence times (s), section IV-B.
PAPER_FIG8_T = {"virtual_controller": 2.5, "fixed_clamping": 3.5, "proposed": 4.0, "classical_pid": 4.5,
                "sliding_mode": 5.1, "fixed_proportion": 6.1}
PAPER_FIRST_STEP_PROPOSED = (-0.000041, 0.00024, 0.028)
SIMILAR_ARM_RMS_DEG = 5.0


def _t(v: Any) -> float:
    return math.inf if v is None else float(v)


def _fmt(v: Any, nd: int = 2) -> str:
    if v is None:
        return "never"
    if isinstance(v, float):
        return "inf" if math.isinf(v) else f"{v:.{nd}f}"
    return str(v)


def verdict(ok: bool, claim: str, evidence: str) -> Claim:
    return {"claim": claim, "verdict": "confirms" if ok else "contradicts", "evidence": evidence}


def not_testable(claim: str, evidence: str) -> Claim:
    return {"claim": claim, "verdict": "not testable", "evidence": evidence}


def zero_collisions(runs: Runs, key: str = "lce") -> Claim:
    c = runs[key].row["collisions"]
    return verdict(c == 0, f"{runs[key].label} has no collision (issue 6's bar)",
                   f"{c} collision steps, min clearance {_fmt(runs[key].row['min_clearance_mm'], 1)} mm")


def fig8_claims(runs: Runs) -> list[Claim]:
    keys = list(PAPER_FIG8_T)
    ours = sorted(keys, key=lambda k: _t(runs[k].row["t_converge_position_s"]))
    paper = sorted(keys, key=lambda k: PAPER_FIG8_T[k])
    pairs = [(a, b) for i, a in enumerate(paper) for b in paper[i + 1:]]
    agree = sum(1 for a, b in pairs if _t(runs[a].row["t_converge_position_s"]) < _t(runs[b].row["t_converge_position_s"]))
    lab = {k: runs[k].label for k in keys}
    out = [verdict(ours == paper, "position convergence order: " + " < ".join(lab[k] for k in paper),
                   "ours: " + " < ".join(f"{lab[k]} {format_seconds(runs[k].row['t_converge_position_s'])}" for k in ours)
                   + f"; {agree} of {len(pairs)} pairs in the paper's order")]
    prop_att = _t(runs["proposed"].row["t_converge_attitude_s"])
    others_att = {k: _t(runs[k].row["t_converge_attitude_s"]) for k in keys if k != "proposed"}
    out.append(verdict(prop_att <= 7.4, "the proposed attitude converges within 7.4 s",
                       f"{format_seconds(prop_att)}"))
    out.append(verdict(all(v > 14.0 for v in others_att.values()), "the other five attitudes do not converge within 14 s",
                       ", ".join(f"{lab[k]} {format_seconds(v)}" for k, v in others_att.items())))
    acc = {k: runs[k].row["peak_joint_accel_rad_s2"] for k in keys}
    low = min(acc, key=acc.get)
    out.append(verdict(low == "proposed", "the proposed planner has the lowest peak joint acceleration (smooth start from rest)",
                       ", ".join(f"{lab[k]} {acc[k]:.1f}" for k in keys) + " rad/s^2 (from rest)"))
    acc2 = {k: runs[k].row["max_joint_accel_rad_s2"] for k in keys}
    out.append(verdict(min(acc2, key=acc2.get) == "proposed",
                       "... and also after the first step (metrics.json's max_joint_accel_rad_s2)",
                       ", ".join(f"{lab[k]} {acc2[k]:.1f}" for k in keys) + " rad/s^2"))
    pl = {k: runs[k].row["path_length_mm"] for k in keys}
    out.append(verdict(all(pl["proposed"] > v for k, v in pl.items() if k != "proposed"),
                       "the proposed EE path is slightly longer than the others'",
                       ", ".join(f"{lab[k]} {pl[k]:.0f}" for k in keys) + " mm"))
    dx = runs["proposed"].row["first_step_dx"]
    out.append(verdict(math.hypot(dx[0], dx[1]) < 0.01 and abs(dx[2]) < 0.05,
                       "the proposed first step is near 0: paper (-0.000041 mm, 0.00024 mm, 0.028 rad)",
                       f"ours ({dx[0]:.6f} mm, {dx[1]:.6f} mm, {dx[2]:.4f} rad); near 0 here: below 0.01 mm "
                       f"and 0.05 rad (its position part {_ratio(math.hypot(dx[0], dx[1]), PAPER_FIRST_POS_MM)} the "
                       f"paper's, {_ratio(PAPER_DX0_POS_MM, math.hypot(dx[0], dx[1]))} below the baselines' "
                       f"{PAPER_DX0_POS_MM:.1f} mm)"))
    return out


#: |dX| of the paper's first steps (mm): the proposed planner's (-0.000041, 0.00024) and the baselines' common one
PAPER_FIRST_POS_MM = math.hypot(0.000041, 0.00024)
PAPER_DX0_POS_MM = math.hypot(20.8, 6.34)


def _ratio(a: float, b: float) -> str:
    """``a / b`` as "36x" (or "-" when b is 0)."""
    return f"{a / b:,.0f}x" if b else "-"


#: fig9: a turn counts as large against APF's small one when its deviation is at least this multiple
LARGE_TURN_RATIO = 2.0


def _shorter_path(runs: Runs, a: str, b: str) -> Claim:
    """'a's path is shorter than b's': decidable only when both reach the object and hold it."""
    ra, rb = runs[a].row, runs[b].row
    claim = f"the {runs[a].label} path is shorter than {runs[b].label}'s"
    lengths = f"{runs[a].label} {ra['path_length_mm']:.0f} mm, {runs[b].label} {rb['path_length_mm']:.0f} mm"
    short = [k for k in (a, b) if not runs[k].row["converged"]]
    if short:
        return not_testable(claim, lengths + "; " + ", ".join(
            f"{runs[k].label} never reaches the object (stops {_fmt(runs[k].row['final_position_error_mm'], 0)} mm "
            "from it)" for k in short))
    return verdict(ra["path_length_mm"] < rb["path_length_mm"], claim, lengths)


def fig9_claims(runs: Runs) -> list[Claim]:
    r = {k: runs[k].row for k in ("lce", "lrcm", "apf")}
    dev = {k: r[k]["path_deviation_mm"] for k in r}
    # "large" against "small": at least LARGE_TURN_RATIO times APF's deviation, not merely more
    out = [verdict(dev["lce"] >= LARGE_TURN_RATIO * dev["apf"] and dev["lrcm"] >= LARGE_TURN_RATIO * dev["apf"],
                   f"LCE and LRCM make a large turn, APF only a small one (large: at least {LARGE_TURN_RATIO:g}x APF's)",
                   "largest distance from the straight path: " + ", ".join(f"{runs[k].label} {dev[k]:.0f} mm" for k in r)),
           _shorter_path(runs, "lce", "lrcm"),
           verdict(r["lce"]["max_joint_accel_rad_s2"] < r["lrcm"]["max_joint_accel_rad_s2"],
                   "the LCE motion is smoother than LRCM's (LRCM's path fluctuations shake the joints)",
                   f"peak joint acceleration after the start: LCE {r['lce']['max_joint_accel_rad_s2']:.1f}, "
                   f"LRCM {r['lrcm']['max_joint_accel_rad_s2']:.1f} rad/s^2"),
           verdict(_t(r["lce"]["t_converge_attitude_s"]) < min(_t(r["lrcm"]["t_converge_attitude_s"]),
                                                             _t(r["apf"]["t_converge_attitude_s"])),
                   "the LCE attitude converges fastest",
                   ", ".join(f"{runs[k].label} {format_seconds(r[k]['t_converge_attitude_s'])}" for k in r)),
           zero_collisions(runs)]
    return out


def fig10_claims(runs: Runs) -> list[Claim]:
    rms, mx = joint_rms_difference_deg(runs["cosine"].result, runs["lce"].result)
    return [verdict(rms < SIMILAR_ARM_RMS_DEG, "the cosine-curve model and LCE give nearly the same arm motion",
                    f"joint angle difference RMS {rms:.2f} deg, max {mx:.2f} deg (bar: RMS < {SIMILAR_ARM_RMS_DEG} deg); "
                    f"min clearance cosine {_fmt(runs['cosine'].row['min_clearance_mm'], 1)} mm, "
                    f"LCE {_fmt(runs['lce'].row['min_clearance_mm'], 1)} mm"),
            zero_collisions(runs)]


def fig11_claims(runs: Runs) -> list[Claim]:
    lce, lrcm = runs["lce"].row, runs["lrcm"].row
    e1 = (lce["min_ee_clearance_per_obstacle_mm"][0], lrcm["min_ee_clearance_per_obstacle_mm"][0])
    a4 = (lce["min_clearance_per_obstacle_mm"][3], lrcm["min_clearance_per_obstacle_mm"][3])
    return [verdict(e1[0] > max(e1[1], 0.0), "LCE keeps the EE at a distance from obstacle 1, LRCM brings it near",
                    f"EE clearance to obstacle 1: LCE {e1[0]:.1f} mm, LRCM {e1[1]:.1f} mm"),
            verdict(a4[0] > max(a4[1], 0.0), "LCE keeps the arm off obstacle 4, LRCM's arm passes near it",
                    f"arm clearance to obstacle 4: LCE {a4[0]:.1f} mm, LRCM {a4[1]:.1f} mm"),
            zero_collisions(runs)]


def _follows(row: dict[str, Any]) -> bool:
    """Follows the object while it moves (after first reaching it) and holds it after the stop, within the
    scenario's tracking bound; ``tracked`` alone only looks at the rest from 3 s after the stop."""
    moving = row.get("max_tracking_error_while_moving_mm")
    bound = row.get("tracking_bound_mm") or 4.0
    return bool(row.get("tracked")) and moving is not None and moving < bound


def _tracking(label: str, row: dict[str, Any]) -> str:
    return (f"{label}: error while the object moves {_fmt(row.get('max_tracking_error_while_moving_mm'))} mm, "
            f"from 3 s after it stops {_fmt(row.get('max_position_error_after_stop_mm'))} mm "
            f"(bound {_fmt(row.get('tracking_bound_mm') or 4.0, 0)} mm), {row['collisions']} collision steps")


def fig12_claims(runs: Runs) -> list[Claim]:
    r = runs["lce"].row
    return [verdict(_follows(r) and r["collisions"] == 0,
                    "LCE tracks the moving object without collision",
                    _tracking("LCE", r) + "; " + _tracking("APF", runs["apf"].row)),
            zero_collisions(runs)]


@dataclass(frozen=True)
class Experiment:
    name: str
    scenario: str
    paper: str
    methods: list[Method]
    claims: Callable[[Runs], list[Claim]]
    reported: str
    notes: list[str] = field(default_factory=list)


EXPERIMENTS: dict[str, Experiment] = {
    "fig8": Experiment("fig8", "fig8", "Fig 8", PLANNER_METHODS, fig8_claims,
                       "position convergence: virtual controller 2.5 s, fixed clamping 3.5, proposed 4.0, PID 4.5, "
                       "sliding mode 5.1, fixed proportion 6.1; proposed attitude within 7.4 s, others not within 14 s; "
                       "common baseline first step dX = (-20.8 mm, 6.34 mm, 0.03 rad); proposed first step "
                       "(-0.000041 mm, 0.00024 mm, 0.028 rad); proposed path slightly longer, joints smoother",
                       ["Baselines are tuned so that their planner's first output is the paper's dX0 "
                        "(law/tuning.py; each planner's docstring says how), except fixed clamping, whose first "
                        "step lies along the initial error: its least-squares match is (-20.25, 7.78) mm "
                        "against (-20.8, 6.34) (the planner first step column). |dX0_pos| = 21.7 mm per step is "
                        "1.09 m/s, above the paper's own 0.7 m/s EE limit: our safety layer scales every "
                        "baseline's executed first step to 14 mm (first_step_dx in comparison.json).",
                        "The baselines' peak acceleration from rest, 130.9 rad/s^2 for all five, is the safety "
                        "layer's: joint 1 reaches its speed limit (150 deg/s, 2.618 rad/s) in the first 20 ms "
                        "step. The planners differ in what they ask for, not in what the arm is allowed to do, "
                        "so the 'lowest peak acceleration' claim rests on the proposed planner asking for less "
                        "than that limit at the start; 'acc. after start' compares the motions after it.",
                        "The LCE avoiders are in every fig8 law; without obstacles they are inactive (f = 1, z = 0)."]),
    "fig9": Experiment("fig9", "fig9", "Fig 9", [APF, LRCM, LCE], fig9_claims,
                       "LCE and LRCM make a large turn, APF only a small one; LCE path shorter and smoother "
                       "than LRCM's; LCE attitude converges fastest",
                       ["Under our FK the paper's obstacle (325, 237) is not on the EE path (scenario fig9); "
                        "fig9_onpath puts it there."]),
    "fig9_onpath": Experiment("fig9_onpath", "fig9_onpath", "Fig 9 (variant)", [APF, LRCM, LCE], fig9_claims,
                              "as fig9", ["The obstacle moved onto the EE path the law takes without obstacles: (355, 302) mm, its midpoint."]),
    "fig10": Experiment("fig10", "fig10", "Fig 10", [COSINE, LCE], fig10_claims,
                        "cosine-curve model and LCE give nearly the same arm motion"),
    "fig11": Experiment("fig11", "fig11", "Fig 11", [LRCM, LCE], fig11_claims,
                        "LCE keeps distance from obstacle 1 and the arm off obstacle 4; LRCM passes close to both"),
    "fig12": Experiment("fig12", "fig12", "Fig 12-13", [APF, LCE], fig12_claims,
                        "tracks the moving object among moving obstacles without collision"),
}
