#!/usr/bin/env python3
"""How far does looking ahead get on the randomized suite? A probe, not a controller.

    python tools/lookahead_probe.py [--seeds 200] [--horizon 25] [--every 5]
                                    [--safe-mm 15] [--oracle] [--stuck-mm 0] [--workers 2]

The shipped law is a one-step reactive law. This probe puts a sampling
lookahead supervisor in front of it, the way a vision host could: every
``--every`` steps it rolls the C core (the firmware's own bits) forward
``--horizon`` steps with the obstacles predicted at constant velocity (or, with
``--oracle``, their true future). If that rollout comes closer than
``--safe-mm`` to an obstacle, it also rolls out the candidates below and sends
the law the best one until the next decision: among the candidates that stay
safe, the one ending nearest the object; if none does, the one with the largest
predicted clearance (unless it is not better than the plain law by 1 mm).
With ``--stuck-mm D`` it also tries them when the plain rollout is safe but
ends less than D mm closer to the object (where the object will be), and
takes a safe candidate that ends at least D mm nearer than the plain one.
Candidates: hold (the law's ``hold`` input), EE targets 80 and 160 mm from the
EE in 8 directions (same attitude), and the object with the arm gains x0 / x3.

It runs every scene twice, plain and supervised, on the C core (one per
worker process), and prints both rates and which scenes the supervisor fixes
or breaks.
Measured (200 scenes, seed 0, 2 cores) with the current law (eq (24)'s blend on
the circle; plain LCE on the C core 82.0 %, collisions 14.0 %, as on the
suite's casadi64 core), ~4.5 min per run on a loaded machine:

    settings                             success  collisions  fixed  broken
    default (0.5 s, every 0.1 s, 15 mm)   85.5 %      6.5 %      8      1
    --oracle (true obstacle future)       86.0 %      5.0 %      8      0
    --joint-escapes                       83.0 %      7.0 %      7      5

(``--joint-escapes``: the candidates also include commanding joint rates
directly instead of the law's step, each joint alone both ways and 6 random
directions at half the speed limits; it fixes 53, 85, 118, 133, 176, 192, 195
and breaks 30, 36, 89, 111, 156) and with the law before that fix (plain 82.5 %, collisions 13.0 %):

    default                               85.0 %      7.0 %      6      1
    --oracle                              86.5 %      5.0 %      8      0
    --horizon 15 (0.3 s)                  85.5 %      6.5 %      6      0
    --safe-mm 25                          85.5 %      7.0 %     13      7
    --stuck-mm 10 (also when no progress) 86.0 %      7.0 %     10      3

Collisions fall by about half, but most of the scenes saved from a
collision become stalls, and a perfect predictor does only one point better. What is left:
collisions in the first second, squeezes between two obstacles, arms hooked
around a patrol or wound the wrong way around the base. So a lookahead over EE
targets is not what the 90 % bar needs either (docs/arm-avoidance.md).
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import pathlib
import signal
import sys
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from lce_ctrl.compare.random_suite import random_scene  # noqa: E402
from lce_ctrl.config import load_controller  # noqa: E402
from lce_ctrl.core import make_core  # noqa: E402
from lce_ctrl.law.default import build_paper_law  # noqa: E402
from lce_ctrl.sim.geometry import arm_clearance, joint_positions  # noqa: E402
from lce_ctrl.sim.inputs import ObstacleSample, pack_inputs  # noqa: E402
from lce_ctrl.sim.metrics import compute_metrics  # noqa: E402
from lce_ctrl.sim.record import Recorder  # noqa: E402
from lce_ctrl.sim.runner import arm_gains_for  # noqa: E402
from lce_ctrl.sim.world import World  # noqa: E402
from lce_ctrl.interrupts import run_tool  # noqa: E402

RADII_MM = (80.0, 160.0)
GAIN_SCALES = (0.0, 3.0)
ESCAPE_SPEED_FRACTION = 0.5


@dataclass(frozen=True)
class Candidate:
    """What the supervisor sends the law: a fixed EE target (None: the object), hold, arm gain scale."""

    name: str
    target: np.ndarray | None = None
    hold: bool = False
    gain_scale: float = 1.0
    #: a joint-space escape: these joint rates (rad/s) are commanded instead of the law's step
    joint_velocity: tuple[float, ...] | None = None


@dataclass(frozen=True)
class Settings:
    horizon: int
    every: int
    safe_mm: float
    oracle: bool
    stuck_mm: float
    joint_escapes: bool = False


_W: dict[str, Any] = {}


def _worker_init(settings: Settings) -> None:
    """A pool worker's start: Ctrl-C is the parent's (one line, not one traceback per worker), and the
    pool's SIGTERM ends the worker (fork handed it run_tool's handler, which raises KeyboardInterrupt:
    a traceback per worker at the end of every run, when the pool terminates its workers)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _init(settings)


def _init(settings: Settings) -> None:
    """The law, the C core and the settings of this process (a worker, or a test calling ``_run``)."""
    cfg = load_controller(None)
    law = build_paper_law(cfg)
    _W.update(cfg=cfg, law=law, core=make_core("c", law), links=np.asarray(cfg.link_lengths_mm), s=settings,
              escapes=joint_escapes(np.asarray(cfg.joint_speed_max_rad_s)))


def _candidates(theta: np.ndarray) -> list[Candidate]:
    ee = joint_positions(_W["links"], theta.astype(float))[-1]
    att = float(np.sum(theta))
    out = [Candidate("hold", hold=True)]
    for r in RADII_MM:
        for k in range(8):
            d = np.array([math.cos(k * math.pi / 4), math.sin(k * math.pi / 4)])
            out.append(Candidate(f"ee+{r:.0f}@{45 * k}", np.array([*(ee + r * d), att])))
    out += [Candidate(f"gains x{g:g}", gain_scale=g) for g in GAIN_SCALES]
    if _W["s"].joint_escapes:
        out += _W["escapes"]
    return out


def joint_escapes(vmax: np.ndarray, fraction: float = ESCAPE_SPEED_FRACTION, n_random: int = 6,
                  seed: int = 0) -> list[Candidate]:
    """Joint-space escapes: each joint alone both ways, and ``n_random`` fixed random directions,
    at ``fraction`` of the joint speed limits (a unit direction d gives the rates fraction vmax d)."""
    n = len(vmax)
    dirs = [sign * np.eye(n)[i] for i in range(n) for sign in (1.0, -1.0)]
    rng = np.random.default_rng(seed)
    for _ in range(n_random):
        d = rng.normal(size=n)
        dirs.append(d / np.linalg.norm(d))
    return [Candidate(f"joints {k}", joint_velocity=tuple(float(v) for v in fraction * vmax * d))
            for k, d in enumerate(dirs)]


def _escape_step(theta: np.ndarray, cand: Candidate) -> np.ndarray:
    """The joint angles one step of a joint-space escape reaches (within the joint limits)."""
    cfg = _W["cfg"]
    v = np.asarray(cand.joint_velocity, float)
    th = theta.astype(float) + v * cfg.dt_s
    return np.clip(th, cfg.joint_min_rad, cfg.joint_max_rad).astype(np.float32)


def _inputs(theta: np.ndarray, cand: Candidate, obj: Callable[[float], np.ndarray], obj_vel: np.ndarray,
            obstacles: list[ObstacleSample], gains: np.ndarray, t: float) -> np.ndarray:
    law = _W["law"]
    if cand.target is None and not cand.hold:
        return pack_inputs(law.inputs, theta, obj(t), obj_vel, obstacles, gains * cand.gain_scale, dtype=np.float32)
    target = cand.target if cand.target is not None else obj(t)
    return pack_inputs(law.inputs, theta, target, np.zeros(3), obstacles, gains * cand.gain_scale,
                       hold=cand.hold, dtype=np.float32)


def _rollout(theta: np.ndarray, state: np.ndarray, t: float, cand: Candidate, world: World,
             gains: np.ndarray) -> tuple[float, np.ndarray]:
    """Predicted (smallest clearance over the horizon, final EE position) of sending ``cand``."""
    law, core, s, dt = _W["law"], _W["core"], _W["s"], _W["cfg"].dt_s
    now = world.obstacles(t)
    pose0, vel0 = np.asarray(world.object_pose(t)), np.asarray(world.object_velocity(t))

    def obj(tt: float) -> np.ndarray:
        return pose0 + vel0 * (tt - t)

    def obstacles_at(h: int) -> list[ObstacleSample]:
        if s.oracle:
            return world.obstacles(t + h * dt)
        return [ObstacleSample(o.pos + o.vel * (h * dt), o.vel, o.radius) for o in now]

    th, st, worst = theta.copy(), state.copy(), math.inf
    for h in range(s.horizon):
        out, st = core.step(_inputs(th, cand, obj, vel0, obstacles_at(h), gains, t + h * dt), st)
        th = _escape_step(th, cand) if cand.joint_velocity is not None else \
            out[law.outputs.slice("theta_cmd")].astype(np.float32)
        # the pose this step commands is reached at t + (h + 1) dt: check it against the obstacles then
        joints = joint_positions(_W["links"], th.astype(float))
        worst = min([worst] + [arm_clearance(joints, np.asarray(o.pos, float), o.radius) for o in obstacles_at(h + 1)])
    return worst, joint_positions(_W["links"], th.astype(float))[-1]


def _decide(theta: np.ndarray, state: np.ndarray, t: float, world: World, gains: np.ndarray) -> Candidate:
    s = _W["s"]
    plain = Candidate("plain")
    safe, end_plain = _rollout(theta, state, t, plain, world, gains)
    goal_now = np.asarray(world.object_pose(t)[:2])
    # where the object will be at the end of the horizon (constant velocity)
    goal = goal_now + np.asarray(world.object_velocity(t)[:2]) * (s.horizon * _W["cfg"].dt_s)
    if safe >= s.safe_mm:
        d_now = float(np.linalg.norm(joint_positions(_W["links"], theta.astype(float))[-1] - goal_now))
        d_plain = float(np.linalg.norm(end_plain - goal))
        if not (s.stuck_mm > 0 and d_now > 4.0 and d_plain > d_now - s.stuck_mm):
            return plain
        best, key = plain, (1, s.stuck_mm - d_plain)  # stuck: a safe candidate must beat it by stuck_mm
    else:
        best, key = plain, (0, safe + 1.0)
    for cand in _candidates(theta):
        clear, end = _rollout(theta, state, t, cand, world, gains)
        k = (1, -float(np.linalg.norm(end - goal))) if clear >= s.safe_mm else (0, clear)
        if k > key:
            best, key = cand, k
    return best


def _run(job: tuple[int, bool]) -> tuple[int, bool, dict[str, Any]]:
    index, supervised = job
    cfg, law, core, s = _W["cfg"], _W["law"], _W["core"], _W["s"]
    sc = random_scene(0, index, cfg.link_lengths_mm, cfg.joint_min_rad, cfg.joint_max_rad)
    world, gains, dt = World(sc, cfg.dt_s), arm_gains_for(cfg, sc), cfg.dt_s
    theta = np.array(sc.theta0_rad, dtype=np.float32)
    state = np.zeros(law.state.size, dtype=np.float32)
    rec, cand, switches = Recorder(law), Candidate("plain"), 0
    for p in range(int(round(sc.duration_s / dt))):
        t = p * dt
        if supervised and p % s.every == 0:
            cand = _decide(theta, state, t, world, gains)
            switches += cand.name != "plain"
        obs = world.obstacles(t)
        obj = world.object_pose(t)
        out, state = core.step(_inputs(theta, cand, world.object_pose, world.object_velocity(t), obs, gains, t), state)
        rec.add(t, theta, out, obj, [(o.pos, o.radius) for o in obs])
        theta = _escape_step(theta, cand) if cand.joint_velocity is not None else \
            out[law.outputs.slice("theta_cmd")].astype(np.float32)
    m = compute_metrics(rec, sc.name, dt)
    return index, supervised, {"success": bool(m["converged"]) and int(m["collisions"]) == 0,
                               "collision": int(m["collisions"]) > 0, "converged": bool(m["converged"]),
                               "switches": switches}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=200, help="scenes 0..N-1 of base seed 0 (the suite's)")
    ap.add_argument("--horizon", type=int, default=25, help="rollout length in steps (25 = 0.5 s)")
    ap.add_argument("--every", type=int, default=5, help="steps between decisions")
    ap.add_argument("--safe-mm", type=float, default=15.0, help="predicted clearance that counts as safe")
    ap.add_argument("--oracle", action="store_true", help="predict with the obstacles' true future")
    ap.add_argument("--stuck-mm", type=float, default=0.0,
                    help="also try the candidates when the plain law is safe but gets less than this much "
                         "closer to the object over the horizon (0: off)")
    ap.add_argument("--joint-escapes", action="store_true",
                    help="also try joint-space escapes (each joint alone both ways and 6 random directions at "
                         "half the joint speed limits), commanded instead of the law's step")
    ap.add_argument("--workers", type=int, default=min(2, mp.cpu_count()), help="processes (default 2)")
    a = ap.parse_args(argv)
    for option, value in (("--seeds", a.seeds), ("--horizon", a.horizon), ("--every", a.every), ("--workers", a.workers)):
        if value < 1:
            ap.error(f"{option} must be at least 1 (got {value})")
    for option, value in (("--safe-mm", a.safe_mm), ("--stuck-mm", a.stuck_mm)):
        if not (math.isfinite(value) and value >= 0):
            ap.error(f"{option} must be a distance of 0 mm or more (got {value})")
    settings = Settings(a.horizon, a.every, a.safe_mm, a.oracle, a.stuck_mm, a.joint_escapes)
    jobs = [(i, sup) for i in range(a.seeds) for sup in (False, True)]
    rows: dict[tuple[int, bool], dict[str, Any]] = {}
    with mp.Pool(a.workers, initializer=_worker_init, initargs=(settings,)) as pool:
        for index, sup, r in tqdm(pool.imap_unordered(_run, jobs), total=len(jobs), unit="run"):
            rows[(index, sup)] = r
    n = a.seeds
    print(f"{n} scenes, horizon {a.horizon} steps, decision every {a.every}, safe {a.safe_mm:g} mm, "
          f"{'oracle' if a.oracle else 'constant-velocity'} prediction"
          + (f", stuck below {a.stuck_mm:g} mm of progress" if a.stuck_mm > 0 else "")
          + (", joint-space escapes" if a.joint_escapes else ""))
    for sup, label in ((False, "plain LCE (C core)"), (True, "LCE + lookahead")):
        rs = [rows[(i, sup)] for i in range(n)]
        print(f"  {label:20s} success {100 * sum(r['success'] for r in rs) / n:5.1f} %   "
              f"collision {100 * sum(r['collision'] for r in rs) / n:5.1f} %   "
              f"converged {100 * sum(r['converged'] for r in rs) / n:5.1f} %")
    fixed = [i for i in range(n) if rows[(i, True)]["success"] and not rows[(i, False)]["success"]]
    broken = [i for i in range(n) if rows[(i, False)]["success"] and not rows[(i, True)]["success"]]
    print(f"  fixed by the lookahead: {fixed}\n  broken by it: {broken}")
    print(f"  scenes where it ever overrode the law: {sum(rows[(i, True)]['switches'] > 0 for i in range(n))}")
    return 0


if __name__ == "__main__":
    run_tool(main)  # Ctrl-C: one line and 130 (a KeyboardInterrupt lost inside CasADi too); | head: quiet 141
