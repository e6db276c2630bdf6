#!/usr/bin/env python3
"""Does a joint-space goal posture get the randomized suite to 90 %? A probe, not a controller.

    python tools/posture_probe.py [--seeds 200] [--gain 0.05] [--pick clear|near] [--workers 2]

The shipped law finds its own posture: the DLS step of eq (1)-(3) keeps the
arm wherever the null space leaves it, and the arm avoider of eq (26)-(35)
only pushes points away from obstacles one step at a time. The failures left
on the suite are mostly arms hooked around a patrol line or squeezed
(docs/arm-avoidance.md): a route in joint space, not a step, is missing.

This probe gives the law that route from an oracle: per scene it samples the
static configurations that reach the object's final pose
(``compare.holdable.hold_configurations``, the suite's own holdability test)
and picks one that clears the obstacles' sweep over the hold window
(``--pick clear``: the largest clearance; ``near``: of those within 10 mm of
the largest, capped at 40 mm, the nearest to the start in joint space). The
law then adds a null-space pull toward it to the arm avoider's z,

    z += g (q_goal - Theta)        (g = --gain per step; projected by eq (25))

and the clearance limit still guards every step. With ``--stuck-s T`` the
pull is only on while the EE has not come 5 mm nearer the object in the last
T seconds (and for T seconds after). It runs every scene twice, plain and with
the pull, on the CasADi double core, and prints both rates.

Measured (200 scenes, seed 0; plain LCE 82.0 %, collisions 14.0 %; about
4 min per run on 2 loaded cores):

    settings                         success  collisions  fixed  broken
    --pick near  --gain 0.05          80.5 %     11.5 %      8     11
    --pick clear --gain 0.05          77.5 %     11.5 %     11     20
    --pick near  --gain 0.15          71.0 %      9.0 %     10     32
    near  0.05, --stuck-s 1           82.5 %     13.5 %      3      2
    near  0.15, --stuck-s 1           78.5 %     12.0 %      5     12
    clear 0.10, --stuck-s 1           82.0 %     12.5 %      7      7

A pull that is always on takes collisions down (14 -> 9 % at 0.15) but turns
more scenes into stalls: pulled against an obstacle, the link meets the
clearance limit, which then scales the task down too. Gated on "stuck", it
unwinds the three arms that went the wrong way around the base (scenes 15,
82, 145) and breaks about as many. Even knowing the obstacles' whole future,
one goal posture per scene is not what the 90 % bar needs: the 17 scenes that
some setting fixes are different scenes for different settings.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import pathlib
import signal
import sys
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from lce_ctrl.compare.holdable import hold_configurations  # noqa: E402
from lce_ctrl.compare.random_suite import DURATION_S, SAMPLE_DT, random_scene  # noqa: E402
from lce_ctrl.config import load_controller  # noqa: E402
from lce_ctrl.interrupts import run_tool  # noqa: E402
from lce_ctrl.law.context import StepContext  # noqa: E402
from lce_ctrl.law.default import paper_modules  # noqa: E402
from lce_ctrl.law.step import Law, build_step  # noqa: E402
from lce_ctrl.sim.runner import simulate  # noqa: E402


class PosturePull:
    """The LCE arm avoider's z plus g (q_goal - Theta); q_goal and g are law parameters."""

    def __init__(self, inner: Any, params: ca.SX) -> None:
        self.inner, self.params = inner, params
        self.name = f"{getattr(inner, 'name', 'arm')} + posture pull"

    def declare_state(self, layout: Any) -> None:
        self.inner.declare_state(layout)

    def null_motion(self, ctx: StepContext, dtheta_task: ca.SX) -> ca.SX:
        s = ctx.cfg.n_joints
        q_goal, gain = self.params[:s], self.params[s]
        return self.inner.null_motion(ctx, dtheta_task) + gain * (q_goal - ctx.theta)


@dataclass
class ParamCore:
    """A core over the law's CasADi function with the pull's parameters (double).

    ``stuck_s`` > 0: the pull is only on while the EE is stuck, that is, its
    position error has not fallen by 5 mm over the last ``stuck_s`` seconds
    and is above 4 mm; once on it stays on for ``stuck_s`` more seconds.
    """

    law: Law
    q_goal: np.ndarray
    gain: float
    stuck_s: float = 0.0
    dt_s: float = 0.02
    name: str = "casadi64+posture"
    dtype: type = np.float64

    def __post_init__(self) -> None:
        self.errors: list[float] = []
        self.on_until = -1

    def step(self, u: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        gain = self.gain
        if self.stuck_s > 0:
            n = len(self.errors)
            window = max(int(round(self.stuck_s / self.dt_s)), 1)
            if n > window and self.errors[-1] > 4.0 and min(self.errors[-window:]) > self.errors[-window - 1] - 5.0:
                self.on_until = n + window
            gain = gain if n < self.on_until else 0.0
        y, xn = self.law.function(u, x, np.r_[self.q_goal, gain])
        y = np.asarray(y).ravel()
        self.errors.append(float(np.linalg.norm(y[self.law.outputs.slice("pose_error")][:2])))
        return y, np.asarray(xn).ravel()


_W: dict[str, Any] = {}


def _worker_init(gain: float, pick: str, stuck_s: float) -> None:
    """A pool worker's start: Ctrl-C is the parent's (one line, not one traceback per worker), and the
    pool's SIGTERM ends the worker (fork handed it run_tool's handler, which raises KeyboardInterrupt:
    a traceback per worker at the end of every run, when the pool terminates its workers)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _init(gain, pick, stuck_s)


def _init(gain: float, pick: str, stuck_s: float) -> None:
    """The law with the pull and the settings of this process (a worker, or a test calling ``_run``)."""
    cfg = load_controller(None)
    params = ca.SX.sym("p", cfg.n_joints + 1)
    mods = paper_modules(cfg)
    mods.arm_avoider = PosturePull(mods.arm_avoider, params)
    _W.update(cfg=cfg, law=build_step(cfg, mods, parameters=params), gain=gain, pick=pick, stuck_s=stuck_s)


def goal_posture(sc: Any, cfg: Any, pick: str) -> tuple[np.ndarray, float]:
    """The oracle's goal configuration for scene ``sc`` and the clearance it keeps over the hold."""
    ts = np.arange(0.0, DURATION_S + 1e-9, SAMPLE_DT)
    t_stop = max(w[0] for w in sc.object.waypoints)
    hold = ts >= t_stop
    obstacles = [(np.array([o.trajectory.at(t)[:2] for t in ts[hold]]), o.radius_mm) for o in sc.obstacles]
    goal = np.asarray(sc.object.at(DURATION_S)[:3], float)
    q, clear = hold_configurations(goal, obstacles, np.asarray(cfg.link_lengths_mm), np.asarray(cfg.joint_min_rad),
                                   np.asarray(cfg.joint_max_rad), np.random.default_rng(1), samples=20000)
    if pick == "clear":
        k = int(np.argmax(clear))
    else:
        good = clear >= min(float(clear.max()), 40.0) - 10.0
        dist = np.linalg.norm(q - np.asarray(sc.theta0_rad), axis=1)
        k = int(np.argmin(np.where(good, dist, np.inf)))
    return q[k], float(clear[k])


def _run(job: tuple[int, bool]) -> tuple[int, bool, dict[str, Any]]:
    index, pulled = job
    cfg, law = _W["cfg"], _W["law"]
    sc = random_scene(0, index, cfg.link_lengths_mm, cfg.joint_min_rad, cfg.joint_max_rad)
    q_goal, clear = goal_posture(sc, cfg, _W["pick"])
    core = ParamCore(law, q_goal, _W["gain"] if pulled else 0.0, _W["stuck_s"], cfg.dt_s)
    m = simulate(law, core, sc, progress=False).metrics
    return index, pulled, {"success": bool(m["converged"]) and int(m["collisions"]) == 0,
                           "collision": int(m["collisions"]) > 0, "converged": bool(m["converged"]),
                           "goal_clearance": clear}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=200, help="scenes 0..N-1 of base seed 0 (the suite's)")
    ap.add_argument("--gain", type=float, default=0.05, help="posture pull per step (fraction of the offset)")
    ap.add_argument("--pick", choices=("clear", "near"), default="near", help="which goal configuration")
    ap.add_argument("--stuck-s", type=float, default=0.0,
                    help="pull only while the EE has made no progress for this long (0: always)")
    ap.add_argument("--workers", type=int, default=min(2, mp.cpu_count()), help="processes (default 2)")
    a = ap.parse_args(argv)
    if a.seeds < 1 or a.workers < 1:
        ap.error("--seeds and --workers must be at least 1")
    if not (math.isfinite(a.gain) and 0 <= a.gain <= 1):
        ap.error(f"--gain must be between 0 and 1 (got {a.gain})")
    # inf was an OverflowError traceback from every worker; nan and below 0 silently meant "always"
    if not (math.isfinite(a.stuck_s) and 0 <= a.stuck_s <= DURATION_S):
        ap.error(f"--stuck-s must be 0 .. {DURATION_S:g} s, the scene's length (got {a.stuck_s})")
    jobs = [(i, p) for i in range(a.seeds) for p in (False, True)]
    rows: dict[tuple[int, bool], dict[str, Any]] = {}
    with mp.Pool(a.workers, initializer=_worker_init, initargs=(a.gain, a.pick, a.stuck_s)) as pool:
        for index, p, r in tqdm(pool.imap_unordered(_run, jobs), total=len(jobs), unit="run"):
            rows[(index, p)] = r
    n = a.seeds
    print(f"{n} scenes, posture pull {a.gain:g} per step toward the oracle's '{a.pick}' goal configuration"
          + (f", only when stuck for {a.stuck_s:g} s" if a.stuck_s > 0 else ""))
    for p, label in ((False, "plain LCE"), (True, "LCE + posture pull")):
        rs = [rows[(i, p)] for i in range(n)]
        print(f"  {label:20s} success {100 * sum(r['success'] for r in rs) / n:5.1f} %   "
              f"collision {100 * sum(r['collision'] for r in rs) / n:5.1f} %   "
              f"converged {100 * sum(r['converged'] for r in rs) / n:5.1f} %")
    fixed = [i for i in range(n) if rows[(i, True)]["success"] and not rows[(i, False)]["success"]]
    broken = [i for i in range(n) if rows[(i, False)]["success"] and not rows[(i, True)]["success"]]
    def why(r: dict[str, Any]) -> str:
        return "collision" if r["collision"] else "stall"

    print(f"  fixed by the pull: {[(i, why(rows[(i, False)])) for i in fixed]}")
    print(f"  broken by it: {[(i, why(rows[(i, True)])) for i in broken]}")
    return 0


if __name__ == "__main__":
    run_tool(main)
