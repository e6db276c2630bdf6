#!/usr/bin/env python3
"""How much of the feasibility probe's ceiling survives without the oracle? A receding-horizon probe.

    python tools/planner_probe.py [--scenes failed|all|4,15,...] [--seeds 200] [--seed 0]
                                  [--predict cv|model|hedge|oracle] [--replan 0.2] [--plan-cap 2] [--goals 24]
                                  [--margin-mm 1] [--substeps 4] [--workers 2] [--json FILE]

tools/feasibility_probe.py showed, with the obstacles' TRUE future, that 30 of the 32 suite scenes
LCE fails have a solution. A controller only sees the past. Here every ``--replan`` seconds (on
the 20 ms grid) a planner plans from the current joint state over the rest of the scene with
obstacle centres from ``--predict``:

* ``cv``: constant velocity from the last two observed positions (what a vision host sees: each
  obstacle's centre at every 20 ms step up to now; at step 0 the obstacle is taken as static);
* ``model``: each obstacle's motion learned from its past (``lce_ctrl.plan.motion``: a circle, a
  patrol once it has reversed, else constant velocity);
* ``hedge``: ``model`` plus ghosts of every mover that may still reverse within 0.4 s
  (``motion.ghosts``), avoided as well;
* ``oracle``: the true future (the reference: feasibility_probe's knowledge, replanned).

The plan is feasibility_probe's own ``search`` (space-time RRT, goal configurations from
``goal_configurations``, retreats, cross-entropy escapes) on a ``Problem.from_scene(start_step,
q0, centres_at)``: the remaining scene, with predicted centres. The object's final pose is taken
as known (the target the task gives; only the obstacles are predicted). At a replan the
previous plan is kept when its remainder is still clear under the new prediction (no search);
otherwise a new one is searched for (``--plan-cap`` seconds). When none is found the arm FOLLOWS
THE PREVIOUS PLAN (its remainder; it holds the current posture if there never was one). The
next ``--replan`` seconds of the plan are executed: joint positions on the 20 ms grid, straight
moves within the joint speed limits. The executed 500 steps are then judged against the TRUE
obstacles by feasibility_probe's ``verify`` (the suite's own ``Recorder`` and
``compute_metrics``): success = converged and no collision step (the suite's rule); otherwise
collision (>= 1 collision step) or stall (no collision, not converged).

Results (base seed 0, the 32 scenes LCE fails, LCE_FAILED_SEED0; 2 workers on a shared 2-core
machine, replan 0.2 s, plan cap 2 s, 24 goals, 4 sub-steps, Dec 2026):

    predict  fallback   margin    success   collision   stall    wall
    oracle   previous    1 mm     30 / 32   41, 196         0     44 s
    cv       previous    1 mm     17 / 32   15              0    206 s
    cv       previous   20 mm     14 / 32   18              0    262 s
    cv       escape      1 mm     20 / 32   8               4    267 s
    model    previous    1 mm     20 / 32   12              0    137 s
    hedge    previous    1 mm     20 / 32   12              0    224 s

    cv, previous:  collisions 41 66 69 79 82 83 86 114 118 127 134 139 175 185 196
    cv, escape:    collisions 41 69 86 114 127 139 185 196; stalls 79 82 155 175
    model:         collisions 15 41 66 68 69 83 127 134 139 155 185 196
    hedge:         collisions 15 41 66 68 69 79 83 127 134 139 185 196

The oracle rows reproduce feasibility_probe (30 of 32, the same traps 41 and 196 lost; a single search
in each of the 30, its plan then kept). With only the past, constant velocity keeps 17 (20 with the escape
fallback) of the 30: about 10-13 solvable scenes are lost to prediction. The collisions are
15-22 mm deep (min clearance), less than a 0.4 m/s obstacle that reverses covers inside one
0.2 s replan period; in those scenes the search found no plan under the prediction at 2-31 of
the 50 replans, the arm then following a stale plan (not traced step by step). A larger margin
(20 mm) makes the search fail more often and is worse. All 200 scenes, cv, previous (after the fix below), 699 s: success 138 / 200 = 69.0 % (LCE's own
run: 168 / 200 = 84.0 %), collision 62, stall 0; of the 32 LCE failures 16 succeed, of its 168
successes 122. So a cv receding-horizon planner on this search is below the shipped law overall.

Every executed trajectory keeps the joint speed limits (worst per-step ratio <= 1) and
every success is also proven clear in continuous time (feasibility_probe's ``continuous_gaps``).
Caveats: the plan cap is wall time, so reruns differ by a scene or two (scene 15: t_conv
6.30 s vs 4.32 s in two runs); the "cv, previous" rows ran before a fix that stops a fallback
hold from being kept as a plan (it had never stalled there: 0 stalls); the object's final pose
is known to the planner.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import pathlib
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

import feasibility_probe as fp  # noqa: E402

from lce_ctrl.compare.random_suite import random_scene  # noqa: E402
from lce_ctrl.config import load_controller  # noqa: E402
from lce_ctrl.plan import motion, route  # noqa: E402
from lce_ctrl.config.controller import ControllerConfig  # noqa: E402
from lce_ctrl.config.scenario import Scenario  # noqa: E402
from lce_ctrl.interrupts import run_tool  # noqa: E402

PREDICTORS = ("cv", "model", "hedge", "oracle")
#: what the arm does at a replan with no plan found: the previous plan's remainder (the current posture
#: held if there never was one), or the longest-surviving motion of feasibility_probe's ``escape``
FALLBACKS = ("previous", "escape")


@dataclass(frozen=True)
class Settings:
    """The probe's options, handed to every worker."""

    seed: int
    predict: str = "cv"
    replan: float = 0.2
    plan_cap: float = 2.0
    goals: int = 24
    margin: float = 1.0
    substeps: int = 4
    fallback: str = "previous"
    cv_horizon: float = math.inf


def observed(sc: Scenario, dt: float, step: int) -> np.ndarray:
    """What a vision host has seen by control step ``step``: centres (step + 1) x n x 2 at steps 0..step."""
    ts = np.arange(step + 1) * dt
    if not sc.obstacles:
        return np.zeros((len(ts), 0, 2))
    return np.stack([o.trajectory.at_many(ts)[:, :2] for o in sc.obstacles], axis=1)


def predictor(sc: Scenario, dt: float, step: int, kind: str,
              cv_horizon: float = math.inf) -> Callable[[np.ndarray], np.ndarray]:
    """Obstacle centres at absolute times, T -> T x n x 2, as ``kind`` predicts them at control step ``step``
    (``cv``: extrapolated up to ``cv_horizon`` s ahead, held there after)."""
    if kind == "oracle":
        def truth(ts: np.ndarray) -> np.ndarray:
            if not sc.obstacles:
                return np.zeros((len(ts), 0, 2))
            return np.stack([o.trajectory.at_many(ts)[:, :2] for o in sc.obstacles], axis=1)
        return truth
    if kind not in ("cv", "model", "hedge"):
        raise ValueError(f"unknown predictor {kind!r}")
    seen = observed(sc, dt, step)  # only the past is used below
    if kind in ("model", "hedge"):
        learned = motion.predict(seen, dt)
        return lambda ts: learned(np.asarray(ts, float) - step * dt)
    now = seen[-1]
    vel = (seen[-1] - seen[-2]) / dt if len(seen) >= 2 else np.zeros_like(now)
    t_now = step * dt

    def cv(ts: np.ndarray) -> np.ndarray:
        ahead = np.minimum(np.asarray(ts, float) - t_now, cv_horizon)
        return now[None] + ahead[:, None, None] * vel[None]
    return cv


def hedge(prob: route.Problem, seen: np.ndarray) -> None:
    """Add motion_model's ghosts (a mover's possible reversals) to the problem's obstacles."""
    at, owners = motion.ghosts(seen, prob.arm.dt)
    if not owners:
        return
    tau = np.arange(len(prob.centres)) * (prob.arm.dt / prob.sub)
    prob.centres = np.concatenate([prob.centres, at(tau)], axis=1)
    prob.radii = np.concatenate([prob.radii, prob.radii[owners]])


def run_scene(cfg: ControllerConfig, arm: route.Arm, retreats: np.ndarray, sc: Scenario, s: Settings,
              rng: np.random.Generator) -> dict[str, Any]:
    """Replan every ``s.replan`` s, execute, and judge the executed trajectory on the true obstacles."""
    t0 = time.perf_counter()
    steps = int(round(sc.duration_s / arm.dt))
    every = max(1, int(round(s.replan / arm.dt)))
    traj = np.zeros((steps, len(arm.links)))
    traj[0] = np.asarray(sc.theta0_rad, float)
    plan: np.ndarray | None = None  # absolute-step plan: plan[p] is the joint vector at step p
    to_goal = False  # whether ``plan`` is a search's (ends holding a goal), not a fallback
    searched = kept = failed = 0
    for p in range(0, steps - 1, every):
        q = traj[p]
        prob = route.Problem.from_scene(arm, sc, s.substeps, s.margin, start_step=p, q0=q,
                                     centres_at=predictor(sc, arm.dt, p, s.predict, s.cv_horizon))
        if s.predict == "hedge":
            hedge(prob, observed(sc, arm.dt, p))
        if plan is not None and to_goal and route.stays_clear(prob, plan[p:]):
            kept += 1
        else:
            searched += 1
            goals, free, cands = route.goal_configurations(prob, rng, s.goals)
            res = route.search(prob, goals, free, retreats, rng, s.plan_cap, cands)
            if res.trajectory is not None:
                plan = np.concatenate([np.zeros((p, len(q))), res.trajectory])
                plan[:p] = traj[:p]
                to_goal = True
            else:
                failed += 1
                if s.fallback == "escape":  # the motion that survives the prediction longest, then hold
                    path = route.escape(prob, q.copy(), 0, rng, deadline=time.perf_counter() + s.plan_cap / 4)
                    plan = np.concatenate([traj[:p], path, np.tile(path[-1], (max(steps - p - len(path), 0), 1))])
                    to_goal = False
                elif plan is None:  # never had one: hold the current posture
                    plan = np.tile(q, (steps, 1))
                    plan[:p] = traj[:p]
        end = min(p + every, steps - 1)
        traj[p + 1:end + 1] = plan[p + 1:end + 1]
    check = fp.verify(cfg, sc, traj)
    if check["converged"] and check["collisions"] == 0:
        outcome = "success"
    elif check["collisions"]:
        outcome = "collision"
    else:
        outcome = "stall"
    return {"scene": sc.name, "outcome": outcome, "replans": searched + kept, "searched": searched,
            "kept": kept, "no_plan": failed, "collisions": check["collisions"],
            "converged": check["converged"], "t_converge_s": check["t_converge_s"],
            "min_clearance_mm": check["min_clearance_mm"], "max_joint_speed_ratio": check["max_joint_speed_ratio"],
            "continuous": check["continuous"], "problems": check["problems"],
            "wall_s": round(time.perf_counter() - t0, 2), "trajectory": traj}


_W: dict[str, Any] = {}


def _init(settings: Settings) -> None:
    cfg = load_controller(None)
    arm = route.Arm.from_config(cfg)
    _W.update(cfg=cfg, arm=arm, s=settings, retreats=route.retreat_configurations(arm, np.random.default_rng(7)))


def _worker_init(settings: Settings) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _init(settings)


def _run(job: tuple[int, int]) -> tuple[int, dict[str, Any]]:
    seed, index = job
    cfg, s = _W["cfg"], _W["s"]
    sc = random_scene(seed, index, cfg.link_lengths_mm, cfg.joint_min_rad, cfg.joint_max_rad)
    row = run_scene(cfg, _W["arm"], _W["retreats"], sc, s, np.random.default_rng([s.seed, seed, index]))
    row.pop("trajectory")
    return index, row


def describe(index: int, r: dict[str, Any]) -> str:
    t = f"{r['t_converge_s']:.2f} s" if r["t_converge_s"] is not None else "-"
    return (f"scene {index:3d}: {r['outcome']:>9s}  collision steps {r['collisions']}, t_conv {t}, "
            f"min clearance {r['min_clearance_mm']:.1f} mm, replans {r['replans']} (searched {r['searched']}, "
            f"no plan {r['no_plan']}), {r['wall_s']:.1f} s")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenes", default="failed",
                    help="'failed' (the scenes LCE fails, as feasibility_probe takes them), 'all', or '4,15,23'")
    ap.add_argument("--seeds", type=int, default=200, help="scene count with --scenes all (default 200)")
    ap.add_argument("--seed", type=int, default=0, help="the suite's base seed (default 0)")
    ap.add_argument("--predict", choices=PREDICTORS, default="cv",
                    help="cv: constant velocity from the last two observed positions; oracle: the true future")
    ap.add_argument("--cv-horizon", type=float, default=math.inf,
                    help="cv: extrapolate this many seconds ahead, then hold the obstacle there (default: no limit)")
    ap.add_argument("--replan", type=float, default=0.2, help="seconds between replans (default 0.2)")
    ap.add_argument("--plan-cap", type=float, default=2.0, help="search seconds per replan (default 2)")
    ap.add_argument("--goals", type=int, default=24, help="goal configurations per replan (default 24)")
    ap.add_argument("--fallback", choices=FALLBACKS, default="previous",
                    help="with no plan found at a replan: follow the previous plan (default; hold if none) or "
                         "the longest-surviving cross-entropy escape under the prediction")
    ap.add_argument("--margin-mm", type=float, default=1.0, help="clearance the planner keeps (default 1 mm)")
    ap.add_argument("--substeps", type=int, default=4, help="collision checks per 20 ms step (default 4)")
    ap.add_argument("--workers", type=int, default=min(2, mp.cpu_count()), help="processes (default 2, at most 2)")
    ap.add_argument("--json", type=pathlib.Path, default=None, help="write the per-scene rows here")
    a = ap.parse_args(argv)
    if not 1 <= a.workers <= 2:
        ap.error(f"--workers must be 1 or 2 (got {a.workers})")
    for option, value in (("--seeds", a.seeds), ("--goals", a.goals), ("--substeps", a.substeps)):
        if value < 1:
            ap.error(f"{option} must be at least 1 (got {value})")
    for option, value in (("--replan", a.replan), ("--plan-cap", a.plan_cap)):
        if not (value > 0 and math.isfinite(value)):
            ap.error(f"{option} must be a positive number of seconds (got {value})")
    if not a.cv_horizon > 0:
        ap.error(f"--cv-horizon must be a positive number of seconds (got {a.cv_horizon})")
    if not (a.margin_mm >= 0 and math.isfinite(a.margin_mm)):
        ap.error(f"--margin-mm must be 0 mm or more (got {a.margin_mm})")
    if a.json is not None and not a.json.resolve().parent.is_dir():
        ap.error(f"--json {a.json}: its folder does not exist")
    if a.scenes == "failed":
        if fp.SUITE_RESULTS.exists():
            indices, suite_seed, _ = fp.failed_scenes(fp.SUITE_RESULTS)
            if suite_seed != a.seed:
                ap.error(f"--scenes failed: the suite run is of base seed {suite_seed}, not {a.seed}")
        elif a.seed == 0:
            indices = list(fp.LCE_FAILED_SEED0)
        else:
            ap.error(f"--scenes failed: no suite run of base seed {a.seed}; give --scenes all or indices")
    elif a.scenes == "all":
        indices = list(range(a.seeds))
    else:
        try:
            indices = [int(v) for v in a.scenes.split(",") if v.strip()]
        except ValueError:
            ap.error(f"--scenes: 'failed', 'all' or comma-separated indices (got {a.scenes!r})")
    settings = Settings(a.seed, a.predict, a.replan, a.plan_cap, a.goals, a.margin_mm, a.substeps, a.fallback, a.cv_horizon)
    rows, wall = fp.run_scenes(a.seed, indices, a.workers, settings, _init, _worker_init, _run, describe)
    by = {k: [i for i in indices if rows[i]["outcome"] == k] for k in ("success", "collision", "stall")}
    print(f"\n{len(indices)} scenes in {wall:.0f} s ({a.workers} workers, predict {a.predict}, replan "
          f"{a.replan:g} s, cap {a.plan_cap:g} s, margin {a.margin_mm:g} mm, fallback {a.fallback}): success {len(by['success'])}, collision "
          f"{len(by['collision'])}, stall {len(by['stall'])}")
    for k, v in by.items():
        print(f"  {k}: {v}")
    if a.json is not None:
        a.json.write_text(json.dumps({str(i): rows[i] for i in indices}, indent=1, default=float) + "\n")
    return 0


if __name__ == "__main__":
    run_tool(main)
