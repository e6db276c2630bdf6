"""``lce-bench compare random --seeds N``: randomized scenes, success rates per method.

Scene i of base seed S is drawn from ``numpy.random.default_rng([S, i])``, so
it does not depend on N, on the worker that runs it or on the order of runs.
A scene (10 s):

- start configuration: theta_1 ~ U(-60, 60) deg, theta_2..7 ~ U(-35, 35) deg,
  the EE at least 150 mm from the base;
- object: a start pose in the half-ring 200-480 mm from the base (polar angle
  -30..150 deg, attitude = polar angle +- 0.5 rad), static until t0 ~ U(0, 3) s,
  then one or two straight legs at 50-200 mm/s to other poses in that ring,
  compressed in time when they would end after 6 s (4 s left to converge),
  which makes some legs faster (4 of the 200 default scenes exceed 400 mm/s,
  up to 484);
- 1-4 obstacles (radius 15-25 mm) patrolling a segment back and forth or
  circling (orbit 20-80 mm), speeds U(0.05, 0.4) m/s; the first one patrols
  a segment (half-length 40-150 mm) centred on the straight way from the EE's
  start to the object's final position (30-70 % along it), so a scene has
  an obstacle in the way when one of the first 100 tries fits (190 of the 200
  default scenes; the scene's description and the suite's table say so). All
  are kept in the ring r + 130 mm .. 560 mm from the base (the first link
  cannot dodge), at least r + 40 mm from the arm at t = 0, and at least
  r + 60 mm from the object (the goal stays reachable), checked every 50 ms
  (between two samples up to about 1 mm less). An obstacle that cannot be placed
  in 200 tries is dropped (the scene records how many it has);
- the goal must be holdable: some static arm configuration that reaches the
  object's final pose keeps >= 10 mm from every obstacle over the whole hold
  window (object stop to the end; ``holdable.best_hold_clearance``). Otherwise
  every controller must fail the scene, so the obstacle set is drawn again
  (up to 20 times; the scene's description records the redraws).

Per method: success = converged (|e_pos| < 4 mm and |e_att| < 0.02 rad held
to the end) and no collision step; collision rate = share of scenes with a
collision; "reached once, no collision" = the EE was within both tolerances
at some step (it may have lost the object again) and no collision, the
literal reading of the issue's "reached"; median convergence time over the
converged scenes; median of the scenes' minimum clearance. Workers build each method's law once.

``lce_route`` is the paper's law with the vision-host supervisor of ``plan.supervisor`` beside
it (it looks ahead with the law on learned obstacle motion and hands the arm to a timed route
where that future is unsafe). Its searches draw from ``default_rng([S, i])`` as the scene does,
with an iteration budget, so its results are as reproducible as the others'; its law rollouts
run on the C core when a C compiler is at hand (the run itself, like every method's, on casadi64).

``explain``: for these methods every failed scene is also classified (``failures.classify``:
collision squeeze / hooked / early / open, or stall at a joint limit / blocked / slow) and,
with an output folder, drawn to ``failures-METHOD/scene-NNN.png``; ``failures-METHOD.md`` lists
them. That costs nothing extra to simulate (the worker has the run already).

Ctrl-C or SIGTERM stops the suite: the workers are stopped, and the scenes that finished are
written as usual, marked incomplete (``aborted`` and ``scenes_done`` in comparison.json, a line
on top of comparison.md; the rates are over those scenes); the command exits with status 130.
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import signal
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from ..config import ConfigError, load_controller
from ..config.controller import ControllerConfig
from ..config.scenario import ObstacleSpec, Scenario, Trajectory
from ..interrupts import interrupts_raise
from ..progress import redraw_interval
from ..sim.geometry import arm_clearance, joint_positions
from . import failures
from .holdable import best_hold_clearance
from .methods import ALL, rollout_core_for
from .run import clear_compare_files

DEFAULT_METHODS = ("lce", "lce_route", "apf", "lrcm", "cosine", "none")
DURATION_S = 10.0
#: a scene has 1 to this many obstacles (the controller needs as many slots)
MAX_OBSTACLES = 4
SAMPLE_DT = 0.05
#: the object's poses lie in this ring around the base (mm)
OBJECT_RING_MM = (200.0, 480.0)
#: the goal must be holdable: some static configuration clears every obstacle by this much
HOLD_CLEARANCE_MM = 10.0
#: obstacle sets drawn at most per scene for that test (the last one is kept regardless)
HOLD_DRAWS = 20


def _ring_point(rng: np.random.Generator, r_lo: float, r_hi: float, a_lo: float, a_hi: float) -> np.ndarray:
    r = math.sqrt(rng.uniform(r_lo ** 2, r_hi ** 2))
    a = rng.uniform(a_lo, a_hi)
    return np.array([r * math.cos(a), r * math.sin(a)])


def _object(rng: np.random.Generator) -> Trajectory:
    def pose() -> np.ndarray:
        p = _ring_point(rng, OBJECT_RING_MM[0], OBJECT_RING_MM[1], math.radians(-30), math.radians(150))
        return np.array([p[0], p[1], math.atan2(p[1], p[0]) + rng.uniform(-0.5, 0.5)])

    t = rng.uniform(0.0, 3.0)
    rows = [(0.0, *pose())]
    if t > 0:
        rows.append((t, *rows[0][1:]))
    for _ in range(int(rng.integers(1, 3))):
        nxt = pose()
        dist = float(np.linalg.norm(nxt[:2] - np.array(rows[-1][1:3])))
        t = t + max(dist / rng.uniform(50.0, 200.0), 0.2)
        rows.append((t, *nxt))
    if rows[-1][0] > 6.0:  # compress in time so the object stops by 6 s (its legs get faster)
        k = 6.0 / rows[-1][0]
        rows = [(r[0] * k, *r[1:]) for r in rows]
    return Trajectory("waypoints", tuple(rows[0][1:]), waypoints=tuple(tuple(float(v) for v in r) for r in rows))


def _obstacle(rng: np.random.Generator, radius: float, across: tuple[np.ndarray, np.ndarray] | None = None) -> Trajectory:
    speed = rng.uniform(50.0, 400.0)
    if across is not None:  # patrol a segment centred on the straight EE way start -> goal
        mid = across[0] + rng.uniform(0.3, 0.7) * (across[1] - across[0])
        u = np.array([math.cos(a := rng.uniform(0, math.pi)), math.sin(a)])
        half = rng.uniform(40.0, 150.0)
        a, b = mid - half * u, mid + half * u
        patrol = True
    else:
        patrol = rng.uniform() < 0.5
        a = _ring_point(rng, 120.0 + radius, 560.0, math.radians(-60), math.radians(180))
        b = _ring_point(rng, 120.0 + radius, 560.0, math.radians(-60), math.radians(180))
    if patrol:
        leg = max(float(np.linalg.norm(b - a)), 1.0) / speed
        rows, t, here = [], 0.0, 0
        while t <= DURATION_S + leg:
            p = (a, b)[here]
            rows.append((t, float(p[0]), float(p[1])))
            t, here = t + leg, 1 - here
        return Trajectory("waypoints", tuple(rows[0][1:]), waypoints=tuple(rows))
    orbit = rng.uniform(20.0, 80.0)
    centre = _ring_point(rng, 130.0 + radius + orbit, 560.0 - orbit, math.radians(-60), math.radians(180))
    return Trajectory("circle", (float(centre[0]), float(centre[1])), center=(float(centre[0]), float(centre[1])),
                      orbit_radius=orbit, period=2 * math.pi * orbit / speed, phase=rng.uniform(0, 2 * math.pi))


def random_scene(seed: int, index: int, link_lengths: tuple[float, ...],
                 joint_min: tuple[float, ...] | None = None, joint_max: tuple[float, ...] | None = None) -> Scenario:
    """Scene ``index`` of base seed ``seed`` (reproducible, independent of N and of the worker).

    ``joint_min`` / ``joint_max`` (rad, default +-pi) bound the goal
    configurations of the holdability test.
    """
    rng = np.random.default_rng([int(seed), int(index)])
    links = np.asarray(link_lengths, float)
    lo = np.asarray(joint_min if joint_min is not None else [-math.pi] * len(links), float)
    hi = np.asarray(joint_max if joint_max is not None else [math.pi] * len(links), float)
    while True:
        theta0 = np.radians(np.r_[rng.uniform(-60, 60), rng.uniform(-35, 35, len(links) - 1)])
        if np.linalg.norm(joint_positions(links, theta0)[-1]) >= 150.0:
            break
    obj = _object(rng)
    ts = np.arange(0.0, DURATION_S + 1e-9, SAMPLE_DT)
    obj_xy = np.array([obj.at(t)[:2] for t in ts])
    joints0 = joint_positions(links, theta0)
    goal = np.asarray(obj.at(DURATION_S)[:3], float)
    way = (joints0[-1], goal[:2])
    hold = ts >= max(w[0] for w in obj.waypoints)
    n_obstacles = int(rng.integers(1, MAX_OBSTACLES + 1))
    for draw in range(HOLD_DRAWS):
        obstacles = []
        in_the_way = False
        for j in range(n_obstacles):
            radius = float(rng.uniform(15.0, 25.0))
            for _try in range(200):
                traj = _obstacle(rng, radius, way if j == 0 and _try < 100 else None)
                xy = np.array([traj.at(t)[:2] for t in ts])
                rbase = np.linalg.norm(xy, axis=1)
                if rbase.min() < radius + 130.0 or rbase.max() > 560.0 + 1e-6:
                    continue
                if np.min(np.linalg.norm(xy - obj_xy, axis=1)) < radius + 60.0:
                    continue
                if arm_clearance(joints0, xy[0], radius) < 40.0:
                    continue
                obstacles.append((ObstacleSpec(traj, radius), xy[hold]))
                in_the_way = in_the_way or (j == 0 and _try < 100)
                break
        best = best_hold_clearance(goal, [(xy, spec.radius_mm) for spec, xy in obstacles], links, lo, hi, rng)
        if best >= HOLD_CLEARANCE_MM:
            break
    redraws = f", {draw} redraw(s) for holdability" if draw else ""
    way_note = "" if in_the_way else ", no obstacle across the way (the first one could not be placed there)"
    return Scenario(name=f"random-{seed}-{index}", source=f"random_scene(seed={seed}, index={index})", paper="",
                    description=f"randomized scene (goal hold clearance {best:.0f} mm{redraws}{way_note})",
                    variant_of="", duration_s=DURATION_S, theta0_rad=tuple(float(v) for v in theta0), object=obj,
                    obstacles=tuple(spec for spec, _ in obstacles),
                    arm_gains=None, object_stops_at_s=None, tracking_bound_mm=None,
                    raw={"obstacle_in_the_way": in_the_way, "hold_redraws": draw})


def check_config_fits(cfg: ControllerConfig) -> None:
    """Raise :class:`ConfigError` if the suite's scenes cannot run with ``cfg`` (before any work)."""
    if cfg.max_obstacles < MAX_OBSTACLES:
        raise ConfigError(cfg.source, "control.max_obstacles", cfg.max_obstacles,
                          f"at least {MAX_OBSTACLES} for compare random (its scenes have up to {MAX_OBSTACLES} obstacles)")
    if cfg.n_joints < 3:
        raise ConfigError(cfg.source, "robot.link_lengths_mm", f"{cfg.n_joints} links",
                          "at least 3 links for compare random (its holdability test solves the last three)")
    # an arm that reaches part of the ring runs (the scenes whose object lies beyond its reach
    # fail); one that reaches none of it would fail every scene
    reach = sum(cfg.link_lengths_mm)
    if reach <= OBJECT_RING_MM[0]:
        raise ConfigError(cfg.source, "robot.link_lengths_mm", f"a reach of {reach:g} mm",
                          f"more than {OBJECT_RING_MM[0]:g} mm for compare random (its objects are drawn "
                          f"{OBJECT_RING_MM[0]:g} to {OBJECT_RING_MM[1]:g} mm from the base: every scene would fail)")


# ---- workers ---------------------------------------------------------------------------------

_WORKER: dict[str, Any] = {}


def _init_worker(config: str | None, method_keys: tuple[str, ...], explain: tuple[str, ...] = (),
                 images: str | None = None) -> None:
    from ..core import make_core

    cfg = load_controller(config)
    laws = {k: ALL[k].build(cfg) for k in method_keys}
    _WORKER.update(cfg=cfg, laws=laws, cores={k: make_core("casadi64", law) for k, law in laws.items()},
                   rollout_cores={k: rollout_core_for(law) for k, law in laws.items() if ALL[k].supervised},
                   explain=explain, images=images)


def _init_pool_worker(*args: Any) -> None:
    """A pool worker: Ctrl-C is the main process's to handle (it stops the pool), and the pool stops
    a worker with SIGTERM (not the main process's handler inherited through fork)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)  # (a closed terminal: the main process stops the pool)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _init_worker(*args)


def _run_scene(job: tuple[int, int]) -> dict[str, Any]:
    seed, index = job
    cfg = _WORKER["cfg"]
    sc = random_scene(seed, index, cfg.link_lengths_mm, cfg.joint_min_rad, cfg.joint_max_rad)
    out: dict[str, Any] = {"index": index, "obstacles": len(sc.obstacles),
                           "obstacle_in_the_way": bool(sc.raw["obstacle_in_the_way"]), "methods": {}}
    runs: dict[str, Any] = {}
    # a supervised method first: where it never sent a route its run is its law's own run, step for step
    # (tests/test_plan_supervisor.py), so the law-only twin takes that run instead of simulating it again
    for key in sorted(_WORKER["laws"], key=lambda k: not ALL[k].supervised):
        twin = next((r for k, r in runs.items() if ALL[k].supervised and ALL[k].law_modules == ALL[key].law_modules
                     and r.metrics["supervisor"]["routed_steps"] == 0), None)
        if twin is not None and not ALL[key].supervised:
            runs[key] = type(twin)(twin.recorder, {k: v for k, v in twin.metrics.items() if k != "supervisor"},
                                   twin.wall_s)
        else:
            runs[key] = ALL[key].simulate(_WORKER["laws"][key], _WORKER["cores"][key], sc, (seed, index),
                                          _WORKER["rollout_cores"].get(key))
    for key in _WORKER["laws"]:
        run = runs[key]
        m = run.metrics
        out["methods"][key] = {"converged": bool(m["converged"]), "t_converge_s": m["t_converge_s"],
                               "collisions": int(m["collisions"]), "min_clearance_mm": m["min_clearance_mm"],
                               "reached": m["t_first_reach_s"] is not None,
                               "success": bool(m["converged"]) and int(m["collisions"]) == 0}
        if "supervisor" in m:
            log = m["supervisor"]
            out["methods"][key]["routed"] = log["first_route_s"] is not None
            out["methods"][key]["supervisor"] = {k: log[k] for k in ("decisions", "searches", "routes", "handbacks",
                                                                     "first_route_s", "routed_steps")}
        if key in _WORKER.get("explain", ()) and not out["methods"][key]["success"]:
            case = failures.classify(run.recorder, sc)
            out["methods"][key]["failure"] = case
            if _WORKER.get("images"):
                folder = Path(_WORKER["images"]) / f"failures-{key}"
                folder.mkdir(parents=True, exist_ok=True)
                failures.plot_case(run.recorder, sc, case, folder / f"scene-{index:03d}.png",
                                   failures.picture_title(ALL[key].label, index, seed, case))
    return out


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity, as a container or ``taskset`` sets it):
    the suite's default worker count and the bound ``--workers`` is checked against."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not on Linux
        return max(1, os.cpu_count() or 1)



def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float] | None:
    """The 95 % Wilson score interval of a rate of ``successes`` in ``n`` scenes (None for no scene).

    200 scenes leave a rate about +-5 points uncertain: without it, 84.0 % against 83.5 % read as a ranking.
    """
    if n <= 0:
        return None
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return float(max(0.0, centre - half)), float(min(1.0, centre + half))


def summarize(scenes: list[dict[str, Any]], method_keys: tuple[str, ...]) -> dict[str, dict[str, Any]]:
    summary = {}
    n = len(scenes)
    for k in method_keys:
        rows = [s["methods"][k] for s in scenes]
        conv = [r["t_converge_s"] for r in rows if r["converged"]]
        clear = [r["min_clearance_mm"] for r in rows if r["min_clearance_mm"] is not None]
        summary[k] = {
            "method": ALL[k].label, "scenes": n,
            "success_rate": sum(r["success"] for r in rows) / n if n else None,
            "success_ci95": wilson_interval(sum(r["success"] for r in rows), n),
            "collision_rate": sum(r["collisions"] > 0 for r in rows) / n if n else None,
            # no collision and not converged to the end: stopped short, or lost the object again
            "stall_rate": sum(not r["success"] and r["collisions"] == 0 for r in rows) / n if n else None,
            "converged_rate": len(conv) / n if n else None,
            "reached_no_collision_rate": (sum(r.get("reached", False) and r["collisions"] == 0 for r in rows) / n
                                          if n else None),
            "median_t_converge_s": float(np.median(conv)) if conv else None,
            "median_min_clearance_mm": float(np.median(clear)) if clear else None,
        }
    return summary


def run_random(seeds: int, seed: int = 0, out: Path | None = None, config: str | None = None,
               methods: tuple[str, ...] = DEFAULT_METHODS, workers: int | None = None,
               progress: bool = True, explain: tuple[str, ...] = ()) -> dict[str, Any]:
    for k in methods:
        if k not in ALL:
            raise KeyError(k)
    for k in explain:
        if k not in methods:
            raise KeyError(f"explain: '{k}' is not one of the methods run ({', '.join(methods)})")
    images = str(out) if out is not None else None
    cfg_used = load_controller(config)  # (the results say which controller file they are for)
    config_used = (cfg_used.source, cfg_used.digest())
    if out is not None:  # an earlier run's files in this folder (tables, pictures) would mix with this run's
        out.mkdir(parents=True, exist_ok=True)
        clear_compare_files(out)
    workers = max(1, min(workers or usable_cores(), seeds))
    jobs = [(seed, i) for i in range(seeds)]
    t0 = time.perf_counter()
    bar = tqdm(total=seeds, desc=f"compare random ({workers} workers)", unit="scene", disable=not progress,
               mininterval=redraw_interval())
    scenes: list[dict[str, Any]] = []
    aborted = None
    # Ctrl-C or SIGTERM: stop, keep the scenes that are done and write them (nothing finished is lost).
    # interrupts_raise: SIGTERM raises as Ctrl-C does, and one that CasADi swallowed inside a scene
    # run in this process (--workers 1) is raised by the simulator's next step (check_interrupt)
    on_main = threading.current_thread() is threading.main_thread()
    old_int, old_term, old_hup = (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM),
                                  signal.getsignal(signal.SIGHUP)) if on_main else (None, None, None)
    try:
        with interrupts_raise():
            try:
                try:
                    if workers == 1:
                        _init_worker(config, methods, explain, images)
                        for j in jobs:
                            scenes.append(_run_scene(j))
                            bar.update(1)
                    else:
                        ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
                        with ctx.Pool(workers, initializer=_init_pool_worker,
                                      initargs=(config, methods, explain, images)) as pool:
                            for res in pool.imap_unordered(_run_scene, jobs, chunksize=2):
                                scenes.append(res)
                                bar.update(1)
                finally:
                    # first thing on the way out: a second Ctrl-C / SIGTERM must not cut the writing of what
                    # is done (ignored only after the bar's close, one there raised out of run_random)
                    if on_main:
                        signal.signal(signal.SIGINT, signal.SIG_IGN)
                        signal.signal(signal.SIGTERM, signal.SIG_IGN)
                        signal.signal(signal.SIGHUP, signal.SIG_IGN)
                    bar.close()
            except KeyboardInterrupt:   # the pool's exit has terminated and joined its workers
                aborted = f"interrupted after {len(scenes)} of {seeds} scenes"
            return _finish(scenes, seeds, seed, workers, methods, explain, out, time.perf_counter() - t0, aborted,
                           config_used)
    finally:   # also when a scene raised: the caller gets its own handlers back
        if on_main:
            signal.signal(signal.SIGINT, signal.SIG_DFL if old_int is None else old_int)
            signal.signal(signal.SIGTERM, signal.SIG_DFL if old_term is None else old_term)
            signal.signal(signal.SIGHUP, signal.SIG_DFL if old_hup is None else old_hup)


def _finish(scenes: list[dict[str, Any]], seeds: int, seed: int, workers: int, methods: tuple[str, ...],
            explain: tuple[str, ...], out: Path | None, wall: float, aborted: str | None,
            config: tuple[str, str]) -> dict[str, Any]:
    scenes.sort(key=lambda s: s["index"])
    done = len(scenes)
    doc = {"experiment": "random", "seed": seed, "seeds": seeds, "scenes_done": done, "aborted": aborted,
           "config": config[0], "config_digest": config[1],
           "workers": workers, "wall_s": wall,
           "duration_s": DURATION_S, "methods": {k: ALL[k].describe() for k in methods},
           "summary": summarize(scenes, methods), "scenes": scenes}
    if aborted and out is not None:  # pictures a worker drew for a scene whose result never came back
        kept = {s["index"] for s in scenes}
        for k in explain:
            for pic in (out / f"failures-{k}").glob("scene-*.png"):
                if int(pic.stem.split("-")[1]) not in kept:
                    pic.unlink()
    doc["failures"] = {}
    for k in explain:
        cases = [{"index": s["index"], **s["methods"][k]["failure"]} for s in scenes if "failure" in s["methods"][k]]
        doc["failures"][k] = {"tally": failures.tally(cases), "cases": cases,
                              "markdown": failures.markdown(ALL[k].label, done, cases,
                                                            f"failures-{k}" if out is not None else None)}
    doc["markdown"] = markdown(doc)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        for k, f in doc["failures"].items():
            (out / f"failures-{k}.md").write_text(f["markdown"])
        saved = {k: v for k, v in doc.items() if k != "markdown"}
        saved["failures"] = {k: {kk: vv for kk, vv in f.items() if kk != "markdown"} for k, f in doc["failures"].items()}
        (out / "comparison.json").write_text(json.dumps(saved, indent=1) + "\n")
        text = doc["markdown"]
        if scenes:
            from .suite_plots import plot_suite

            plot_suite(saved, out / "suite.png")
            text += "\n![suite.png](suite.png)\n"
        (out / "comparison.md").write_text(text)
    return doc


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:.1f}%"


def _num(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f}"


def _in_the_way_text(placed: int, done: int) -> str:
    """How many scenes got an obstacle patrolling across the way (the sentence for the others only if any)."""
    text = f"{placed} of the {done} scenes have an obstacle patrolling across the straight way to the object"
    if placed == done:
        return text + "."
    return text + " (in the others it could not be placed there and was drawn freely)."


def markdown(doc: dict[str, Any]) -> str:
    done = doc.get("scenes_done", doc["seeds"])
    lines = [f"# Randomized suite: {doc['seeds']} scenes from seed {doc['seed']}", ""]
    if doc.get("aborted"):
        lines += [f"**Incomplete: {doc['aborted']}.** The table is over the {done} scenes that finished "
                  "(comparison.json lists them); run again for the whole suite.", ""]
    if doc.get("config"):
        lines += [f"Controller `{doc['config']}` (config digest `{doc['config_digest'][:16]}`).", ""]
    lines += [
             f"{doc['duration_s']:.0f} s per scene, {doc['workers']} workers, wall time {doc['wall_s']:.1f} s. "
             "Scenes: see lce_ctrl/compare/random_suite.py. Success = converged (held to the end) and no "
             "collision; 'reached once' counts scenes where the EE was within both tolerances at some step "
             "(it may have lost the object again). "
             + _in_the_way_text(sum(sc.get('obstacle_in_the_way', False) for sc in doc['scenes']), done) + " "
             "Success + stall + collision = 100 %; 'converged' counts the scenes that also collided; the "
             "median convergence time is over the converged scenes, the median minimum clearance over all "
             "(a negative one is a contact's depth). The interval is the success rate's 95 % Wilson interval: "
             "two methods whose intervals overlap widely are not told apart by this suite.", "",
             "| method | modules | success (95 % interval) | stall | collision rate | converged | reached once, "
             "no collision | median t_converge (s) | median min clearance (mm) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for k, s in doc["summary"].items():
        ci = s.get("success_ci95")
        ci_text = f" ({100 * ci[0]:.1f}-{100 * ci[1]:.1f})" if ci else ""
        lines.append(f"| {s['method']} | {doc['methods'][k]} | {_pct(s['success_rate'])}{ci_text} | "
                     f"{_pct(s.get('stall_rate'))} | {_pct(s['collision_rate'])} | "
                     f"{_pct(s['converged_rate'])} | {_pct(s.get('reached_no_collision_rate'))} | "
                     f"{_num(s['median_t_converge_s'])} | {_num(s['median_min_clearance_mm'])} |")
    lines.append("")
    paired = paired_text(doc["scenes"], doc["summary"])
    if paired:
        lines += [paired, ""]
    return "\n".join(lines)


def sign_test_p(wins: int, losses: int) -> float:
    """Two-sided exact sign test (McNemar's on the scenes where exactly one method succeeds)."""
    n = wins + losses
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, k) for k in range(0, min(wins, losses) + 1)) / 2.0 ** n
    return min(1.0, 2.0 * tail)


def paired_text(scenes: list[dict[str, Any]], summary: dict[str, dict[str, Any]], first: str = "lce") -> str:
    """LCE against each other method on the same scenes: where only one of the two succeeds, and the sign test.

    Every method runs the same scenes, so the scenes one wins and the other loses say more than two rates
    with overlapping intervals (a difference of 7 points over 200 scenes can be clear when paired).
    """
    if first not in summary or len(summary) < 2 or not scenes:
        return ""
    parts = []
    for k, s in summary.items():
        if k == first:
            continue
        wins = sum(sc["methods"][first]["success"] and not sc["methods"][k]["success"] for sc in scenes)
        losses = sum(sc["methods"][k]["success"] and not sc["methods"][first]["success"] for sc in scenes)
        parts.append(f"{s['method']} {wins} / {losses} (p = {sign_test_p(wins, losses):.2g})")
    return (f"Paired on the same scenes, {summary[first]['method']} alone succeeds / the other alone succeeds, "
            "with the two-sided sign test's p (below 0.05: a difference this suite shows): " + "; ".join(parts) + ".")
